"""Orthoimages beside a terrain: a GeoTIFF resampled onto the terrain's grid, as RGBA bytes.

An orthoimage is what operators read a site from. :func:`read_orthoimage_at` opens one
GeoTIFF (greyscale or RGB, with an optional alpha band: 1–4 bands; uint8, uint16 or float) and
resamples it onto the cells of a terrain (:class:`ImageGrid`: the terrain's shape, cell size,
map origin and CRS), reprojecting it with ``rasterio.warp`` when its CRS is another one. The
result is one RGBA pixel per terrain cell, row 0 north like the elevations: grey images are
copied into R, G and B, and A is 255 where the image covers the cell and 0 where it does not
(outside the image, its nodata, or its alpha band below one half).

Values: uint8 bands are kept as they are; uint16 and float bands are stretched linearly from
their 2nd to their 98th percentile (over the valid pixels of all colour bands together, so a
colour image keeps its balance) onto 0–255.

Where the image goes (the CRS rules):

- a terrain with a CRS takes an image with a CRS (the same, or any other PROJ can transform:
  the image is reprojected), and refuses an image without one: an image without a CRS cannot be
  placed on a map;
- a terrain without a CRS takes an image without a CRS: a georeferenced transform is then read
  in the terrain's own map frame (its ``origin_m``, e.g. an ESRI ASCII grid's corner), and an
  image with no transform at all is stretched over the terrain's extent; an image with a CRS is
  refused (the terrain has no CRS to bring it into);
- an image that covers none of the terrain's cells is refused.

Hostile files: the upload is opened as a GeoTIFF only, with GDAL told to list no directory, and
refused when GDAL's dataset names any file but the upload itself, before a pixel is read. The
pixel count is checked from the header first (:data:`MAX_IMAGE_PIXELS`), and a large image is
read already averaged down to about twice the terrain's resolution. The service reads uploads
in the confined child of ``roverpath.isolation``.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rasterio
from numpy.typing import NDArray
from rasterio.crs import CRS
from rasterio.errors import CRSError, NotGeoreferencedWarning, RasterioError
from rasterio.transform import Affine, from_origin
from rasterio.warp import Resampling, reproject, transform_bounds

from roverpath.errors import InputError

#: the most pixels (width × height) an orthoimage file may hold
MAX_IMAGE_PIXELS = 16384 * 16384
MAX_BANDS = 4
_TIFF_MAGIC = (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+")
_GDAL_OPTIONS = {
    "GDAL_PAM_ENABLED": "NO",
    "CPL_DEBUG": "OFF",
    "GDAL_DISABLE_READDIR_ON_OPEN": "EMPTY_DIR",
    "GDAL_NUM_THREADS": "1",
}


@dataclass(frozen=True)
class ImageGrid:
    """The cells an image is resampled onto: a terrain's shape, cell size, the map position
    of its lower-left cell centre and its CRS (WKT, or None)."""

    rows: int
    cols: int
    resolution_m: float
    origin_m: tuple[float, float]
    crs_wkt: str | None

    @property
    def transform(self) -> Affine:
        """North-up affine of the grid's cells (their outer edges, not the centres)."""
        d = self.resolution_m
        x0, y0 = self.origin_m
        return from_origin(x0 - d / 2, y0 + (self.rows - 0.5) * d, d, d)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(west, south, east, north) of the cells' outer edges, map frame."""
        d = self.resolution_m
        x0, y0 = self.origin_m
        return x0 - d / 2, y0 - d / 2, x0 + (self.cols - 0.5) * d, y0 + (self.rows - 0.5) * d


@dataclass(frozen=True)
class Orthoimage:
    """``rgba`` (rows, cols, 4) uint8 on the terrain's cells and what it came from."""

    rgba: NDArray[np.uint8]
    metadata: dict[str, Any]

    @property
    def coverage(self) -> float:
        """The share of the terrain's cells the image covers."""
        return float((self.rgba[..., 3] > 0).mean()) if self.rgba.size else 0.0


def _refuse(message: str) -> InputError:
    return InputError(message, field="file")


def read_orthoimage_at(path: Path, filename: str, grid: ImageGrid) -> Orthoimage:
    """Read the GeoTIFF at ``path`` (the client called it ``filename``) onto ``grid``.

    Raises:
        InputError: not a GeoTIFF, not self-contained, too many pixels or bands, a band type
            that is not a number, the CRS rules above, or no overlap with the terrain.
    """
    name = os.path.basename(filename)[:120] or "the image"
    with path.open("rb") as stream:
        head = stream.read(4)
    if head not in _TIFF_MAGIC:
        raise _refuse(
            f"{name!r} is not a raster image roverpath can read: orthoimages are GeoTIFF files "
            "(greyscale or RGB, 1–4 bands)."
        )
    with rasterio.Env(**_GDAL_OPTIONS), warnings.catch_warnings():
        warnings.simplefilter("ignore", NotGeoreferencedWarning)
        try:
            dataset = rasterio.open(path, driver="GTiff")
        except (RasterioError, OSError, ValueError):
            raise _refuse(
                f"{name!r} starts like a TIFF but GDAL cannot open it as a raster, so it is "
                "truncated or corrupt."
            ) from None
        with dataset:
            own = os.path.realpath(path)
            if any(os.path.realpath(f) != own for f in (dataset.files or [])):
                raise _refuse(
                    f"{name!r} refers to other files that GDAL would read with it; an "
                    "orthoimage upload must be one self-contained GeoTIFF."
                )
            return _read_dataset(dataset, name, grid)


def _read_dataset(dataset: Any, name: str, grid: ImageGrid) -> Orthoimage:
    width, height, bands = int(dataset.width), int(dataset.height), int(dataset.count)
    if width * height > MAX_IMAGE_PIXELS:
        raise _refuse(
            f"{name!r} has {width}×{height} pixels, more than the {MAX_IMAGE_PIXELS:,} an "
            "orthoimage may have; crop it to the terrain or downsample it first."
        )
    if not 1 <= bands <= MAX_BANDS:
        raise _refuse(
            f"{name!r} has {bands} bands; an orthoimage has 1 (grey), 2 (grey and alpha), 3 "
            "(RGB) or 4 (RGB and alpha)."
        )
    dtypes = {np.dtype(t) for t in dataset.dtypes}
    if not all(np.issubdtype(t, np.integer) or np.issubdtype(t, np.floating) for t in dtypes):
        raise _refuse(f"{name!r} holds {', '.join(map(str, dtypes))} pixels, not numbers.")
    src_crs, src_transform = _placement(dataset, name, grid)
    dst_crs = CRS.from_wkt(grid.crs_wkt) if grid.crs_wkt else None
    _check_overlap(name, src_transform, width, height, src_crs, dst_crs, grid)
    # read a large image already averaged down to about twice the terrain's resolution
    pixel = math.hypot(src_transform.a, src_transform.b)
    factor = max(1, int(grid.resolution_m / (2 * pixel))) if src_crs == dst_crs else 1
    factor = max(factor, math.ceil(math.sqrt(width * height / (16 * grid.rows * grid.cols))))
    out_h, out_w = max(1, height // factor), max(1, width // factor)
    raw = dataset.read(
        out_shape=(bands, out_h, out_w),
        resampling=Resampling.average if factor > 1 else Resampling.nearest,
        masked=True,
    )
    transform = src_transform * Affine.scale(width / out_w, height / out_h)
    # float32 throughout (exact for uint8 and uint16; ample for display): half the memory
    data = np.asarray(raw.filled(np.nan) if raw.dtype.kind == "f" else raw.data, dtype=np.float32)
    valid: NDArray[np.bool_] = np.asarray(
        ~np.ma.getmaskarray(raw).any(axis=0) & np.isfinite(data).all(axis=0), dtype=bool
    )
    colour_bands = 1 if bands <= 2 else 3
    if bands in (2, 4):
        alpha = data[-1]
        top = 255.0 if np.dtype(dataset.dtypes[-1]) == np.uint8 else float(np.nanmax(alpha) or 1)
        valid &= alpha >= 0.5 * top
    colour = _to_bytes(data[:colour_bands], valid, np.dtype(dataset.dtypes[0]))
    layers = np.concatenate([colour, valid[None].astype(np.float32) * 255.0]).astype(np.float32)
    del data, raw
    out = np.full((layers.shape[0], grid.rows, grid.cols), np.nan, dtype=np.float32)
    dst_transform = grid.transform
    pixel_out = math.hypot(transform.a, transform.b)
    for i in range(layers.shape[0]):
        reproject(
            np.where(valid, layers[i], np.float32(np.nan))
            if i < layers.shape[0] - 1
            else layers[i],
            out[i],
            src_transform=transform,
            src_crs=src_crs or dst_crs or CRS.from_epsg(3857),
            src_nodata=np.nan,
            dst_transform=dst_transform,
            dst_crs=dst_crs or src_crs or CRS.from_epsg(3857),
            dst_nodata=np.nan,
            resampling=Resampling.average if pixel_out < grid.resolution_m else Resampling.bilinear,
        )
    covered = np.isfinite(out[-1]) & (out[-1] >= 127.5) & np.isfinite(out[:-1]).all(axis=0)
    rgb = np.clip(np.round(np.nan_to_num(out[:-1])), 0, 255).astype(np.uint8)
    if colour_bands == 1:
        rgb = np.repeat(rgb, 3, axis=0)
    rgba = np.concatenate([rgb, (covered * 255).astype(np.uint8)[None]]).transpose(1, 2, 0)
    if not covered.any():
        raise _refuse(
            f"{name!r} covers none of the terrain's cells once resampled (all of it is nodata "
            "or transparent there)."
        )
    metadata = {
        "source_pixels": [width, height],
        "source_bands": bands,
        "source_dtype": str(np.dtype(dataset.dtypes[0])),
        "source_crs": src_crs.to_string() if src_crs else None,
        "reprojected": bool(src_crs and dst_crs and src_crs != dst_crs),
    }
    return Orthoimage(np.ascontiguousarray(rgba), metadata)


def _placement(dataset: Any, name: str, grid: ImageGrid) -> tuple[CRS | None, Affine]:
    """The image's CRS and transform by the rules of the module docstring."""
    try:
        crs = dataset.crs if dataset.crs else None
    except CRSError:
        crs = None
    transform = dataset.transform
    georeferenced = transform != Affine.identity()
    if grid.crs_wkt:
        if crs is None:
            raise _refuse(
                f"{name!r} has no CRS, and the terrain is in one; give the image the DTM's CRS "
                "(or any CRS it can be reprojected from), e.g. gdal_edit.py -a_srs."
            )
        return crs, transform
    if crs is not None:
        raise _refuse(
            f"{name!r} is in a CRS ({crs.to_string()[:60]}), but the terrain has none to "
            "reproject it into; upload the image without a CRS, in the terrain's own frame."
        )
    if not georeferenced:  # stretched over the terrain's extent
        west, south, east, north = grid.bounds
        return None, from_origin(
            west, north, (east - west) / dataset.width, (north - south) / dataset.height
        )
    return None, transform


def _check_overlap(
    name: str,
    transform: Affine,
    width: int,
    height: int,
    src_crs: CRS | None,
    dst_crs: CRS | None,
    grid: ImageGrid,
) -> None:
    xs = [transform.c, transform.c + width * transform.a + height * transform.b]
    ys = [transform.f, transform.f + width * transform.d + height * transform.e]
    bounds = (min(xs), min(ys), max(xs), max(ys))
    if src_crs is not None and dst_crs is not None and src_crs != dst_crs:
        try:
            bounds = transform_bounds(src_crs, dst_crs, *bounds, densify_pts=21)
        except (RasterioError, CRSError, ValueError):
            raise _refuse(
                f"{name!r} is in {src_crs.to_string()[:60]}, which PROJ cannot transform into "
                "the terrain's CRS; reproject it to the DTM's CRS first."
            ) from None
    west, south, east, north = grid.bounds
    if not (bounds[0] < east and bounds[2] > west and bounds[1] < north and bounds[3] > south):
        raise _refuse(
            f"{name!r} does not overlap the terrain: it spans x {bounds[0]:.1f}–{bounds[2]:.1f},"
            f" y {bounds[1]:.1f}–{bounds[3]:.1f} and the terrain x {west:.1f}–{east:.1f}, "
            f"y {south:.1f}–{north:.1f} (map coordinates of the terrain's CRS)."
        )


def _to_bytes(bands: NDArray[Any], valid: NDArray[np.bool_], dtype: np.dtype[Any]) -> Any:
    """0–255 values of the colour bands: uint8 as they are, others stretched 2–98 %."""
    if dtype == np.uint8:
        return bands
    values = bands[:, valid]
    if values.size == 0:
        return np.zeros_like(bands)
    lo, hi = np.percentile(values, [2.0, 98.0])
    if hi <= lo:  # one value throughout: mid-grey
        return np.full_like(bands, 128.0)
    span = hi - lo
    return np.clip((bands - lo) / span * 255.0, 0.0, 255.0)


def fit_rgba(rgba: NDArray[np.uint8], step: int) -> NDArray[np.uint8]:
    """The image on the grid of :func:`roverpath.terrain.decimate.decimate` with ``step``:
    each block the mean colour of its covered cells (blocks anchored south-west), covered where
    any of its cells is."""
    from roverpath.terrain.decimate import block_mean

    if step == 1:
        return rgba
    covered = rgba[..., 3] > 0
    out = []
    for c in range(3):
        channel = np.where(covered, rgba[..., c].astype(np.float64), np.nan)
        out.append(block_mean(channel, step))
    mean = np.stack(out, axis=-1)
    alpha = np.asarray(np.isfinite(mean).all(axis=-1), dtype=np.uint8) * 255
    rgb = np.clip(np.round(np.nan_to_num(mean)), 0, 255).astype(np.uint8)
    return np.concatenate([rgb, alpha[..., None]], axis=-1)
