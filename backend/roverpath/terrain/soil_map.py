"""The soil-class layer beside a DEM: which soil preset lies under each cell.

A :class:`SoilMap` is a grid of small integer class ids with the DEM's shape and cell
convention (row 0 the northern edge, cell ``[row, col]`` centred at x = col·d,
y = (rows − 1 − row)·d in the DEM frame) and a legend that names the soil preset of each class
(:data:`roverpath.terramechanics.SOIL_PRESETS`). The planner turns it into an effort factor per
cell (docs/planning.md, "Spatially varying soil") and the simulation gives each wheel the soil
of the cell under its contact point (docs/dynamics.md).

Three ways to get one, each validated by :func:`make_soil_map`:

* :func:`read_soil_map`: an integer raster file (``.npy``, GeoTIFF, CSV grid or 8-bit PNG),
  read by the DEM readers of :mod:`roverpath.terrain.io`, plus a legend;
* :func:`soil_map_from_regions`: a default soil and polygons (DEM-frame metres) painted in order,
  later over earlier, as a viewer's painted regions arrive;
* :func:`uniform_soil_map`: one soil everywhere.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from roverpath.errors import InputError, TerrainFormatError, TerrainTooLargeError
from roverpath.terrain.io import read_dem, read_dem_bytes
from roverpath.terrain.model import Terrain
from roverpath.terrain.orthoimage import ImageGrid
from roverpath.terramechanics.soil import SOIL_PRESETS, SoilParams

#: Class ids are stored as uint8.
MAX_CLASS_ID = 255
#: Formats a soil map may come in (``Terrain.source_format`` of the DEM readers).
SOIL_MAP_FORMATS = ("npy", "geotiff", "csv", "png")
SOIL_MAP_FORMATS_TEXT = ".npy array, GeoTIFF (.tif), CSV grid (.csv) or 8-bit greyscale PNG"
#: Caps on painted regions (a request body is bounded elsewhere; these bound the work).
MAX_REGIONS = 256
MAX_POLYGON_VERTICES = 10_000


@dataclass(frozen=True, eq=False)
class SoilMap:
    """Soil classes on the DEM's grid.

    Attributes:
        classes: ``(rows, cols)`` uint8 class ids, row 0 north like the DEM. Read-only.
        legend: class id → soil preset name; every class in ``classes`` has an entry.
        resolution_m: the DEM's cell size d (for :meth:`class_at_xy`).
    """

    classes: NDArray[np.uint8]
    legend: dict[int, str]
    resolution_m: float

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.classes.shape[0]), int(self.classes.shape[1]))

    def class_at_xy(self, x_m: float, y_m: float) -> int:
        """The class of the cell nearest to DEM-frame (x, y), clamped to the map.

        The same rule as the simulation kernel's ``soil_class_at``.
        """
        rows, cols = self.shape
        d = self.resolution_m
        row = int(np.clip(math.floor((rows - 1) - y_m / d + 0.5), 0, rows - 1))
        col = int(np.clip(math.floor(x_m / d + 0.5), 0, cols - 1))
        return int(self.classes[row, col])

    def soil_name_at_xy(self, x_m: float, y_m: float) -> str:
        return self.legend[self.class_at_xy(x_m, y_m)]

    def soil_at_xy(self, x_m: float, y_m: float) -> SoilParams:
        return SOIL_PRESETS[self.soil_name_at_xy(x_m, y_m)]

    @cached_property
    def class_counts(self) -> dict[int, int]:
        """Cells per legend class (0 for a class the legend names but no cell uses)."""
        counts = class_histogram(self.classes)
        return {cid: int(counts[cid]) for cid in sorted(self.legend)}

    @property
    def soils_in_use(self) -> tuple[str, ...]:
        """The distinct soil names some cell uses, sorted."""
        return tuple(sorted({self.legend[c] for c, n in self.class_counts.items() if n > 0}))

    @staticmethod
    def soils_in_use_of(summary: Mapping[str, Any]) -> tuple[str, ...]:
        """:attr:`soils_in_use` of a soil map from its summary (:meth:`to_dict`, as a stored
        soil map's record holds it), without its classes."""
        legend, counts = summary["legend"], summary["class_counts"]
        return tuple(sorted({str(legend[c]) for c, n in counts.items() if int(n) > 0}))

    @property
    def is_uniform(self) -> bool:
        """True when every cell has the same soil (possibly under several class ids)."""
        return len(self.soils_in_use) == 1

    def table(self) -> tuple[NDArray[np.uint8], tuple[str, ...]]:
        """(row grid, soil names): ``classes`` renumbered to rows 0..k−1 of ``names``.

        One row per legend class, in ascending class id, so two classes with the same preset
        still get two (identical) rows. The simulation packs one soil per row.
        """
        ids = sorted(self.legend)
        lut = np.zeros(MAX_CLASS_ID + 1, dtype=np.uint8)
        lut[ids] = np.arange(len(ids), dtype=np.uint8)
        rows = np.ascontiguousarray(lut[self.classes])
        return rows, tuple(self.legend[i] for i in ids)

    def to_dict(self, *, include_classes: bool = False) -> dict[str, Any]:
        """JSON-able summary: legend, cells per class, the area share of each soil; the class
        array itself (a nested list, row 0 north) only when ``include_classes``."""
        total = self.classes.size
        counts = self.class_counts
        share: dict[str, float] = {}
        for cid, n in counts.items():
            name = self.legend[cid]
            share[name] = share.get(name, 0.0) + n / total
        out: dict[str, Any] = {
            "rows": self.shape[0],
            "cols": self.shape[1],
            "resolution_m": self.resolution_m,
            "legend": {str(c): self.legend[c] for c in sorted(self.legend)},
            "class_counts": {str(c): n for c, n in counts.items()},
            "soil_fractions": {k: round(v, 6) for k, v in sorted(share.items())},
        }
        if include_classes:
            out["classes"] = self.classes.tolist()
        return out


# --- validation -----------------------------------------------------------------------------------
def _check_soil_name(name: object, where: str) -> str:
    if not isinstance(name, str) or name not in SOIL_PRESETS:
        known = ", ".join(sorted(SOIL_PRESETS))
        raise InputError(
            f"{where} names the soil {name!r}, which is not a soil preset; known soils: {known}.",
            field="soil_map",
        )
    return name


def _check_legend(legend: object) -> dict[int, str]:
    if not isinstance(legend, Mapping) or not legend:
        raise InputError(
            "a soil map needs a legend mapping each class id to a soil preset name, such as "
            "{0: 'lete-sand', 1: 'dry-sand'}; got "
            f"{'an empty one' if isinstance(legend, Mapping) else repr(legend)}.",
            field="soil_legend",
        )
    out: dict[int, str] = {}
    for key, name in legend.items():
        cid: int | None = None
        if isinstance(key, int | np.integer) and not isinstance(key, bool):
            cid = int(key)
        elif isinstance(key, str) and key.strip().isdigit():
            cid = int(key.strip())  # JSON object keys arrive as strings
        if cid is None or not 0 <= cid <= MAX_CLASS_ID:
            raise InputError(
                f"soil legend key {key!r} is not a class id; class ids are whole numbers from 0 "
                f"to {MAX_CLASS_ID}.",
                field="soil_legend",
            )
        if cid in out:
            raise InputError(f"the soil legend names class {cid} twice.", field="soil_legend")
        out[cid] = _check_soil_name(name, f"the soil legend entry for class {cid}")
    return out


def parse_legend(text: str) -> dict[int, str]:
    """``'0=lete-sand,1=dry-sand'`` → ``{0: 'lete-sand', 1: 'dry-sand'}`` (validated)."""
    pairs: dict[str, str] = {}
    for item in (p.strip() for p in str(text).split(",")):
        if not item:
            continue
        key, sep, name = item.partition("=")
        if not sep or not key.strip() or not name.strip():
            raise InputError(
                f"soil legend item {item!r} is not CLASS=SOIL; write the legend as "
                "'0=lete-sand,1=dry-sand'.",
                field="soil_legend",
            )
        if key.strip() in pairs:
            raise InputError(f"the soil legend names class {key.strip()} twice.")
        pairs[key.strip()] = name.strip()
    return _check_legend(pairs)


def _cell(index: int, cols: int) -> str:
    return f"[{index // cols}, {index % cols}]"


#: cells of class ids :func:`make_soil_map` checks and converts at once
_BAND_CELLS = 1 << 20


def class_histogram(grid: NDArray[np.uint8]) -> NDArray[np.int64]:
    """Cells of each class id 0–255 of a uint8 grid, counted a band at a time (np.bincount
    of the whole grid would first widen it to 8 bytes a cell)."""
    flat = grid.reshape(-1)
    counts = np.zeros(MAX_CLASS_ID + 1, dtype=np.int64)
    for i in range(0, flat.size, _BAND_CELLS):
        counts += np.bincount(flat[i : i + _BAND_CELLS], minlength=MAX_CLASS_ID + 1)
    return counts


def _class_band(values: NDArray[Any], first: int, cols: int) -> NDArray[np.uint8]:
    """A band of class ids (floats or integers) as uint8, refusing the first cell that is no
    class id (``first``: the flat index of the band's first cell in the whole grid)."""
    if np.issubdtype(values.dtype, np.floating):
        bad = ~np.isfinite(values)
        if bad.any():
            raise InputError(
                f"soil map cell {_cell(first + int(np.argmax(bad)), cols)} has no class "
                "(nodata or NaN); give every cell a class id (cells on DEM nodata are never "
                "driven, so any class will do there).",
                field="soil_map",
            )
        frac = values != np.floor(values)
        if frac.any():
            i = int(np.argmax(frac))
            value = values.reshape(-1)[i].item()
            raise InputError(
                f"soil map cell {_cell(first + i, cols)} holds {value!r}; class ids are whole "
                "numbers.",
                field="soil_map",
            )
    out_of_range = (values < 0) | (values > MAX_CLASS_ID)
    if out_of_range.any():
        i = int(np.argmax(out_of_range))
        value = values.reshape(-1)[i].item()
        raise InputError(
            f"soil map cell {_cell(first + i, cols)} holds {value!r}; class ids run from 0 to "
            f"{MAX_CLASS_ID}.",
            field="soil_map",
        )
    return values.astype(np.uint8)


def class_ids(classes: object, shape: tuple[int, int]) -> NDArray[np.uint8]:
    """A 2-D grid of class ids of ``shape`` (rows, cols; row 0 north) as uint8: whole numbers
    0–255, floats accepted when whole (raster files are read as floats). Checked and
    converted a band of rows at a time, so the checks' temporaries are one band's, not the
    grid's (a raster read as float64 is 8 bytes a cell). InputError names the first cell
    that is no class id (by band), or the shapes."""
    array = np.asarray(classes)
    if array.ndim != 2:
        raise InputError(
            f"a soil map must be a 2-D grid of class ids; this one has shape {tuple(array.shape)}.",
            field="soil_map",
        )
    if array.shape != tuple(shape):
        raise InputError(
            f"the soil map is {array.shape[0]}×{array.shape[1]} cells but the DEM is "
            f"{shape[0]}×{shape[1]}; give one class per DEM cell (same shape, row 0 north).",
            field="soil_map",
        )
    cols = int(shape[1])
    if array.dtype == np.bool_:
        array = array.astype(np.uint8)
    if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
        raise InputError(
            f"a soil map must hold integer class ids; its values are of type {array.dtype}.",
            field="soil_map",
        )
    grid = np.empty(array.shape, dtype=np.uint8)
    band = max(1, _BAND_CELLS // max(cols, 1))
    for r0 in range(0, array.shape[0], band):
        grid[r0 : r0 + band] = _class_band(array[r0 : r0 + band], r0 * cols, cols)
    return grid


def make_soil_map(classes: object, legend: Mapping[Any, str], terrain: Terrain) -> SoilMap:
    """Validate a class grid and its legend against ``terrain`` and wrap them.

    ``classes`` is a 2-D array of the DEM's shape (row 0 north) holding whole numbers 0–255;
    float arrays are accepted when every value is whole (raster files are read as floats).
    Every class that occurs must be in ``legend`` and every legend name must be a soil preset.

    Raises:
        InputError: a sentence naming the problem (shape, a non-whole, negative, too large or
            missing value and the first cell holding it, a class without a legend entry, an
            unknown soil).
    """
    legend_ok = _check_legend(legend)
    grid = class_ids(classes, terrain.shape)
    cols = terrain.cols
    present = np.flatnonzero(class_histogram(grid))
    missing = [int(c) for c in present if int(c) not in legend_ok]
    if missing:
        first = int(np.argmax(np.isin(grid, missing)))
        raise InputError(
            f"soil map class(es) {', '.join(map(str, missing))} have no legend entry (first at "
            f"cell {_cell(first, cols)}); the legend names classes "
            f"{', '.join(map(str, sorted(legend_ok)))}. Add them to the legend.",
            field="soil_legend",
        )
    grid.setflags(write=False)
    return SoilMap(classes=grid, legend=legend_ok, resolution_m=float(terrain.resolution_m))


def uniform_soil_map(terrain: Terrain, soil: str) -> SoilMap:
    """One soil (a preset name) under every cell: class 0."""
    name = _check_soil_name(soil, "the uniform soil map")
    return make_soil_map(np.zeros(terrain.shape, dtype=np.uint8), {0: name}, terrain)


# --- readers --------------------------------------------------------------------------------------
_DEM_WORD = re.compile(r"\bDEM\b")


def _as_soil_map_error(error: InputError) -> InputError:
    """The DEM readers' sentence, about a soil map: same class, same field, "DEM" renamed."""
    text = _DEM_WORD.sub("soil map", str(error))
    return type(error)(text, field="soil_map")


def read_soil_map(
    path_or_bytes: str | os.PathLike[str] | bytes | IO[bytes],
    filename: str | None,
    terrain: Terrain,
    legend: Mapping[Any, str],
    *,
    read_classes: Callable[..., NDArray[np.uint8]] | None = None,
) -> SoilMap:
    """Read an integer raster (``.npy``, GeoTIFF, CSV grid, 8-bit PNG) as ``terrain``'s soil map.

    ``path_or_bytes`` is a path, an upload's bytes or an upload's binary stream; ``filename``
    the client's name for the upload (it hints the format and names the file in messages;
    None for a path). The file is read by the DEM readers and checked by
    :func:`soil_classes` (format, cell size, position, shape, class ids); the legend by
    :func:`make_soil_map`. Of ``terrain`` only its grid is read (shape, cell size, origin,
    CRS), never its elevations: a frame without them will do. ``read_classes(upload, name,
    grid)`` reads an upload's bytes or stream into checked class ids
    (:func:`read_soil_classes_bytes` by default); the service passes one that runs it in a
    confined process, which streams the upload in and answers one byte a cell.

    Raises:
        TerrainFormatError: unreadable or unsupported file.
        TerrainTooLargeError: more cells than the DEM.
        InputError: anything :func:`make_soil_map` refuses, or a cell size that differs.
    """
    legend_ok = _check_legend(legend)
    grid = soil_grid(terrain)
    source = path_or_bytes
    if isinstance(source, str | os.PathLike):
        name = filename or os.path.basename(os.fspath(source))
        classes = soil_classes(lambda options: read_dem(source, **options), name, grid)
    else:
        name = filename or "upload"
        data = bytes(source) if isinstance(source, bytes | bytearray | memoryview) else source
        classes = (read_classes or read_soil_classes_bytes)(data, name, grid)
    return make_soil_map(classes, legend_ok, terrain)


def soil_grid(terrain: Terrain) -> ImageGrid:
    """The grid a soil map must have: the terrain's shape, cell size, origin and CRS."""
    return ImageGrid(
        terrain.rows, terrain.cols, terrain.resolution_m, terrain.origin_m, terrain.crs_wkt
    )


def read_soil_classes_bytes(
    data: bytes | IO[bytes], name: str, grid: ImageGrid
) -> NDArray[np.uint8]:
    """:func:`soil_classes` of an upload read in this process (:func:`read_dem_bytes`'s
    rules; a stream is read into memory first: the service reads in a child instead)."""
    held = data if isinstance(data, bytes) else data.read()
    return soil_classes(lambda options: read_dem_bytes(held, name, **options), name, grid)


def soil_classes(
    read: Callable[[dict[str, Any]], Terrain], name: str, grid: ImageGrid
) -> NDArray[np.uint8]:
    """A class raster read by ``read(options)`` (a DEM reader given the options it needs:
    cell size, PNG grey levels as the class ids, at most the grid's cells, checked from the
    file's header before the pixels are read), checked against ``grid``: a soil-map format,
    the grid's cell size (a georeferenced file) and position (both georeferenced), its shape,
    whole class ids 0–255. Answers the ids as uint8, checked a band of rows at a time. What
    the confined reader runs for an upload (the same checks, in the same order, as for a
    file read in-process)."""
    max_cells = grid.rows * grid.cols
    options: dict[str, Any] = {
        "resolution_m": grid.resolution_m,
        "z_scale_m": 1.0,  # PNG grey levels are the class ids
        "max_cells": max_cells,
    }
    try:
        raster = read(options)
    except TerrainTooLargeError:
        raise TerrainTooLargeError(
            f"the soil map {name!r} has more cells than the DEM ({grid.rows}×"
            f"{grid.cols} = {max_cells:,}); give one class per DEM cell (same shape, row 0 "
            "north).",
            field="soil_map",
        ) from None
    except InputError as error:
        raise _as_soil_map_error(error) from None
    if raster.source_format not in SOIL_MAP_FORMATS:
        raise TerrainFormatError(
            f"{name!r} is read as {raster.source_format}; soil maps are read from a "
            f"{SOIL_MAP_FORMATS_TEXT}.",
            field="soil_map",
        )
    meta = raster.metadata
    pixel = meta.get("source_pixel_size")
    if isinstance(pixel, Sequence) and not math.isclose(
        float(pixel[0]), grid.resolution_m, rel_tol=1e-6
    ):
        raise InputError(
            f"the soil map {name!r} has cells of {float(pixel[0]):g} map units but the DEM's "
            f"are {grid.resolution_m:g} m; resample the soil map to the DEM's grid.",
            field="soil_map",
        )
    if raster.crs_wkt is not None and grid.crs_wkt is not None:
        dx = raster.origin_m[0] - grid.origin_m[0]
        dy = raster.origin_m[1] - grid.origin_m[1]
        if math.hypot(dx, dy) > 0.5 * grid.resolution_m:
            raise InputError(
                f"the soil map {name!r} is georeferenced {dx:+g}, {dy:+g} m away from the DEM "
                "(lower-left cell centres); it must cover the DEM's cells exactly.",
                field="soil_map",
            )
    return class_ids(raster.elevation_m, (grid.rows, grid.cols))


# --- painted regions ------------------------------------------------------------------------------
def _polygon(region: object, index: int) -> NDArray[np.float64]:
    where = f"soil region {index}"
    if not isinstance(region, Mapping):
        raise InputError(
            f'{where} must be an object {{"polygon_m": [[x, y], ...], "soil": name}}, got '
            f"{type(region).__name__}.",
            field="regions",
        )
    raw = region.get("polygon_m")
    try:
        poly = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError):
        poly = np.empty((0,))
    if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3:
        raise InputError(
            f"{where}: polygon_m must be a list of at least three [x, y] points in metres "
            f"(DEM frame), got {raw!r:.80}.",
            field="regions",
        )
    if poly.shape[0] > MAX_POLYGON_VERTICES:
        raise InputError(
            f"{where} has {poly.shape[0]:,} vertices, over the limit of "
            f"{MAX_POLYGON_VERTICES:,}; simplify the polygon.",
            field="regions",
        )
    if not np.isfinite(poly).all():
        raise InputError(f"{where}: polygon_m holds NaN or infinite coordinates.", field="regions")
    return poly


def cells_inside_polygon(terrain: Terrain, polygon_m: NDArray[np.float64]) -> NDArray[np.bool_]:
    """``(rows, cols)`` True where the cell centre lies inside the polygon (even–odd rule).

    Crossing test along +x from each centre, half-open in y, so a centre on a shared edge of
    two adjacent polygons belongs to exactly one of them.
    """
    xs, ys = terrain.node_xy_m(*np.indices(terrain.shape))
    px = np.asarray(xs, dtype=np.float64)
    py = np.asarray(ys, dtype=np.float64)
    inside = np.zeros(terrain.shape, dtype=bool)
    x0s, y0s = polygon_m[:, 0], polygon_m[:, 1]
    x1s, y1s = np.roll(x0s, -1), np.roll(y0s, -1)
    for x0, y0, x1, y1 in zip(x0s, y0s, x1s, y1s, strict=True):
        if y0 == y1:
            continue
        spans = (y0 > py) != (y1 > py)
        x_cross = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
        inside ^= spans & (px < x_cross)
    return inside


def soil_map_from_regions(
    terrain: Terrain, default_soil: str, regions: Sequence[Mapping[str, Any]]
) -> SoilMap:
    """A soil map painted from polygons: ``default_soil`` everywhere, then each region's soil
    on the cells whose centres lie inside its ``polygon_m`` ([[x, y], ...] DEM-frame metres),
    later regions over earlier ones.

    Class ids: 0 for the default soil, then 1, 2, ... for each further soil in order of first
    appearance (a region of the default soil paints class 0).
    """
    default = _check_soil_name(default_soil, "the default soil of the painted soil map")
    if isinstance(regions, str | bytes) or not isinstance(regions, Sequence):
        raise InputError(
            'soil regions must be a list of {"polygon_m": [[x, y], ...], "soil": name}.',
            field="regions",
        )
    if len(regions) > MAX_REGIONS:
        raise InputError(
            f"{len(regions)} soil regions is over the limit of {MAX_REGIONS}; merge regions of "
            "the same soil.",
            field="regions",
        )
    legend: dict[int, str] = {0: default}
    class_of: dict[str, int] = {default: 0}
    grid = np.zeros(terrain.shape, dtype=np.uint8)
    for index, region in enumerate(regions):
        poly = _polygon(region, index)
        soil = _check_soil_name(region.get("soil"), f"soil region {index}")
        if soil not in class_of:
            class_of[soil] = len(class_of)
            legend[class_of[soil]] = soil
        grid[cells_inside_polygon(terrain, poly)] = class_of[soil]
    return make_soil_map(grid, legend, terrain)
