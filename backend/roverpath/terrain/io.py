"""Reading and writing DEM files.

:func:`read_dem` turns a file into a validated :class:`~roverpath.terrain.model.Terrain` in the
DEM frame of docs/architecture.md (row 0 the northern edge, origin at the centre of the lower-left
cell); :func:`read_dem_bytes` does the same for an upload; :func:`write_dem` writes a terrain
as a GeoTIFF or a ``.npy`` array.

Formats (docs/terrain-formats.md says what each one needs and how each refusal reads):

- GeoTIFF, PNG height maps, PDS3, PDS4 and ISIS3 go through GDAL (rasterio). The grid shape is
  checked from the dataset header before the pixels are read; band 1 is the elevation.
- ``.npy`` is read with ``numpy.load(allow_pickle=False)`` after its header has been checked
  with ``numpy.lib.format``.
- ESRI ASCII grids and CSV grids are parsed here. GDAL's AAIGrid driver fills a truncated grid
  with zeros without a word (GDAL 3.10), which would turn a damaged file into a cliff, so the
  values are counted instead.

The format is recognised by the file's content first (magic bytes, label keywords, the XML root)
and by its extension second. GDAL runs with PAM off, so it writes no ``.aux.xml`` beside inputs,
and with its messages routed to Python logging (rasterio's handler), so nothing reaches stderr.

References: GeoTIFF 1.1 (OGC 19-008r4); NumPy ``.npy`` format (NEP 1); ESRI ASCII raster format
(ArcGIS "Esri ASCII raster format"); PDS3 Standards Reference (JPL D-7669, ch. 5 and 12);
PDS4 Information Model 1.x (``Product_Observational``, ``Array_2D_Image``); ISIS3 cube format
(USGS Astrogeology, "ISIS Cube Format" and its special pixel values).
"""

from __future__ import annotations

import math
import os
import re
import tempfile
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path, PureWindowsPath
from typing import IO, Any

import numpy as np
import rasterio
from numpy.typing import NDArray
from rasterio._err import CPLE_BaseError  # GDAL errors rasterio raises; not re-exported
from rasterio.crs import CRS
from rasterio.enums import ColorInterp, Resampling
from rasterio.errors import CRSError, NotGeoreferencedWarning, RasterioError
from rasterio.transform import Affine
from rasterio.windows import Window

from roverpath.errors import InputError, TerrainFormatError, TerrainTooLargeError
from roverpath.terrain.labels import MAX_LABEL_BYTES, file_references
from roverpath.terrain.model import DEFAULT_MAX_CELLS, Terrain, check_grid_size, make_terrain
from roverpath.terrain.window import ReadWindow, WindowPlan, area_average, plan_window

__all__ = [
    "SOURCE_FORMATS",
    "SUPPORTED_FORMATS_TEXT",
    "read_dem",
    "read_dem_bytes",
    "read_dem_bytes_at",
    "refuse_label_references",
    "upload_file_name",
    "write_dem",
]

SOURCE_FORMATS = ("geotiff", "npy", "esri-ascii", "csv", "png", "pds3", "pds4", "isis3")

SUPPORTED_FORMATS_TEXT = (
    "GeoTIFF (.tif, .tiff), NumPy array (.npy), ESRI ASCII grid (.asc), CSV grid (.csv), "
    "8- or 16-bit greyscale PNG height map (.png), PDS3 image (.img with attached or .lbl "
    "label), PDS4 product (.xml label) and ISIS3 cube (.cub)"
)

WRITE_SUFFIXES = (".tif", ".tiff", ".npy")

# GDAL settings for every read and write. PAM off: no .aux.xml side files next to inputs or
# outputs. AAIGRID_DATATYPE only matters should GDAL ever be asked for an ASCII grid.
_GDAL_OPTIONS: dict[str, str] = {
    "GDAL_PAM_ENABLED": "NO",
    "CPL_DEBUG": "OFF",
    "AAIGRID_DATATYPE": "Float64",
}

# Uploads: GDAL lists no directory on open (it finds no side files to pick up), uses one thread.
_GDAL_UPLOAD_OPTIONS: dict[str, str] = {
    "GDAL_DISABLE_READDIR_ON_OPEN": "EMPTY_DIR",
    "GDAL_NUM_THREADS": "1",
}

# Formats whose text label can name other files (roverpath.terrain.labels).
_LABEL_FORMATS = ("pds3", "isis3", "pds4")
_ABSOLUTE_PATH = re.compile(r"(?<![\w.])/[^\s'\"(),;]+")

_GDAL_DRIVERS = {
    "geotiff": "GTiff",
    "png": "PNG",
    "pds3": "PDS",
    "pds4": "PDS4",
    "isis3": "ISIS3",
}

_FORMAT_LABELS = {
    "geotiff": "GeoTIFF",
    "npy": ".npy array",
    "esri-ascii": "ESRI ASCII grid",
    "csv": "CSV grid",
    "png": "PNG image",
    "pds3": "PDS3 product",
    "pds4": "PDS4 product",
    "isis3": "ISIS3 cube",
}

_SUFFIX_FORMATS = {
    ".tif": "geotiff",
    ".tiff": "geotiff",
    ".gtiff": "geotiff",
    ".npy": "npy",
    ".asc": "esri-ascii",
    ".csv": "csv",
    ".png": "png",
    ".img": "pds3",
    ".lbl": "pds3",
    ".xml": "pds4",
    ".cub": "isis3",
}

_HEAD_BYTES = 64 * 1024  # enough for any real PDS3/ISIS3 label start or PDS4 root element
_CHUNK_BYTES = 1 << 20

# ISIS3 special pixels (ISIS "SpecialPixel.h"): for 32-bit reals, NULL = 0xFF7FFFFB and the
# saturation values LRS, LIS, HIS, HRS = 0xFF7FFFFC..0xFF7FFFFF are the five most negative
# finite floats; for 16-bit integers they are -32768..-32764. GDAL flags only NULL as nodata.
_ISIS_NULL_REAL4 = float(np.array([0xFF7FFFFB], dtype=np.uint32).view(np.float32)[0])
_ISIS_SPECIAL_MAX_INT2 = -32764


@dataclass(frozen=True)
class _Options:
    resolution_m: float | None
    z_scale_m: float | None
    z_offset_m: float
    max_cells: int
    upload: bool
    display_name: str
    window: ReadWindow | None = None


@dataclass
class _Grid:
    """What a format reader hands back before the common finishing steps."""

    elevation_m: NDArray[np.float64]
    resolution_m: float | None
    origin_m: tuple[float, float] = (0.0, 0.0)
    crs_wkt: str | None = None
    metadata: dict[str, object] = field(default_factory=dict)
    windowed: bool = False  # the reader applied options.window itself


# --- public API -------------------------------------------------------------------------------
def read_dem(
    path: str | os.PathLike[str],
    *,
    resolution_m: float | None = None,
    z_scale_m: float | None = None,
    z_offset_m: float = 0.0,
    max_cells: int = DEFAULT_MAX_CELLS,
    bbox: tuple[float, float, float, float] | None = None,
    resample_m: float | None = None,
) -> Terrain:
    """Read a DEM file into a :class:`Terrain`.

    Args:
        path: the file; for a PDS3 product with a detached label, the ``.lbl`` label (or the
            ``.img`` beside it); for PDS4, the ``.xml`` label.
        resolution_m: cell size in metres; overrides the file's georeferencing. Required for
            ``.npy``, CSV and PNG files without a world file.
        z_scale_m: metres per stored unit; required for PNG (z = value·z_scale_m + z_offset_m),
            optional elsewhere (default 1, applied after any scale/offset the file declares).
        z_offset_m: metres added after scaling.
        max_cells: the largest rows·cols accepted; checked before the pixel data is read
            (of the terrain made: with ``bbox`` or ``resample_m`` the file may be larger).
        bbox: ``(xmin, ymin, xmax, ymax)`` in the map coordinates of the DEM's CRS (the DEM
            frame of the whole file for a DEM without one): read only the cells whose centres
            lie in it (:mod:`roverpath.terrain.window`).
        resample_m: a cell size coarser than the file's: each cell the area-weighted mean of
            the valid fine cells it covers, NaN where none is valid.

    Raises:
        TerrainFormatError: unknown, corrupt or truncated file.
        TerrainTooLargeError: more than ``max_cells`` cells.
        InputError: a grid roverpath cannot plan on (too small, all nodata, rotated, non-square
            or geographic cells without ``resolution_m``, RGB PNG, ...).
    """
    given = Path(path)
    options = _make_options(
        resolution_m,
        z_scale_m,
        z_offset_m,
        max_cells,
        upload=False,
        display_name=given.name,
        window=ReadWindow.of(bbox, resample_m),
    )
    absolute = Path(os.path.abspath(given))
    if not absolute.is_file():
        raise InputError(f"there is no DEM file at {os.fspath(path)!r}.", field="file")
    return _read(absolute, given.name, options)


def read_dem_bytes(
    data: bytes,
    filename: str,
    *,
    resolution_m: float | None = None,
    z_scale_m: float | None = None,
    z_offset_m: float = 0.0,
    max_cells: int = DEFAULT_MAX_CELLS,
    bbox: tuple[float, float, float, float] | None = None,
    resample_m: float | None = None,
) -> Terrain:
    """Read an uploaded DEM held in memory; options as :func:`read_dem`.

    ``filename`` is the client's name for the file. It only hints the format by its extension
    and names the file in messages: the bytes go to a private temporary directory under a fixed
    name, so no client-chosen path is ever opened. Products whose label points to a separate
    data file (detached PDS3 labels, detached ISIS3 labels, every PDS4 product) are refused,
    since one upload holds one file and a label must not make the server open other paths.
    """
    with tempfile.TemporaryDirectory(prefix="roverpath-dem-") as directory:
        stored = Path(directory) / upload_file_name(filename)
        stored.write_bytes(data)
        return read_dem_bytes_at(
            stored,
            filename,
            resolution_m=resolution_m,
            z_scale_m=z_scale_m,
            z_offset_m=z_offset_m,
            max_cells=max_cells,
            bbox=bbox,
            resample_m=resample_m,
        )


def upload_file_name(filename: str) -> str:
    """The fixed name an upload is stored under: ``upload`` plus the client's extension when
    it is one of the known ones (a hint for GDAL), nothing else of the client's name."""
    suffix = Path(_safe_display_name(filename)).suffix.lower()
    return "upload" + (suffix if suffix in _SUFFIX_FORMATS else "")


def read_dem_bytes_at(
    stored: Path,
    filename: str,
    *,
    resolution_m: float | None = None,
    z_scale_m: float | None = None,
    z_offset_m: float = 0.0,
    max_cells: int = DEFAULT_MAX_CELLS,
    bbox: tuple[float, float, float, float] | None = None,
    resample_m: float | None = None,
) -> Terrain:
    """Read an upload the server has written to ``stored`` (a private directory, the name from
    :func:`upload_file_name`), by the rules of :func:`read_dem_bytes`."""
    display = _safe_display_name(filename)
    options = _make_options(
        resolution_m,
        z_scale_m,
        z_offset_m,
        max_cells,
        upload=True,
        display_name=display,
        window=ReadWindow.of(bbox, resample_m),
    )
    return _read(stored, display, options)


def write_dem(terrain: Terrain, path: str | os.PathLike[str]) -> None:
    """Write ``terrain`` as a GeoTIFF (``.tif``/``.tiff``) or a NumPy array (``.npy``).

    The GeoTIFF holds float32 elevations with NaN as nodata, a north-up transform whose pixel
    size is the resolution and whose lower-left cell centre is ``terrain.origin_m``, and the
    terrain's CRS when it has one. The ``.npy`` file holds the float64 elevations only: reading
    it back needs ``resolution_m``. The file is written beside its destination and renamed into
    place, so a reader never sees half a file.
    """
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in WRITE_SUFFIXES:
        raise InputError(
            f"cannot write a DEM to {target.name!r}: the extension must be one of "
            f"{', '.join(WRITE_SUFFIXES)} (GeoTIFF or NumPy array).",
            field="out",
        )
    if not target.parent.is_dir():
        raise InputError(
            f"cannot write {target.name!r}: the directory {os.fspath(target.parent)!r} "
            "does not exist.",
            field="out",
        )
    handle, temporary_name = tempfile.mkstemp(
        prefix=f".{target.name}.", suffix=suffix, dir=target.parent
    )
    os.close(handle)
    temporary = Path(temporary_name)
    try:
        if suffix == ".npy":
            np.save(temporary, np.asarray(terrain.elevation_m, dtype=np.float64))
        else:
            _write_geotiff(terrain, temporary)
        os.replace(temporary, target)
    finally:
        temporary.unlink(missing_ok=True)


# --- dispatch ---------------------------------------------------------------------------------
def _make_options(
    resolution_m: float | None,
    z_scale_m: float | None,
    z_offset_m: float,
    max_cells: int,
    *,
    upload: bool,
    display_name: str,
    window: ReadWindow | None = None,
) -> _Options:
    for name, value in (("z_scale_m", z_scale_m), ("z_offset_m", z_offset_m)):
        if value is None:
            continue
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise InputError(
                f"{name} must be a number of metres, got {value!r}.", field=name
            ) from None
        if not math.isfinite(number) or (name == "z_scale_m" and number == 0.0):
            raise InputError(
                f"{name} must be a finite{' non-zero' if name == 'z_scale_m' else ''} number "
                f"of metres, got {value!r}.",
                field=name,
            )
    # resolution_m itself is validated by make_terrain, with its own message.
    return _Options(
        resolution_m=resolution_m,
        z_scale_m=None if z_scale_m is None else float(z_scale_m),
        z_offset_m=float(z_offset_m),
        max_cells=int(max_cells),
        upload=upload,
        display_name=display_name,
        window=window,
    )


def _read(path: Path, hint_name: str, options: _Options) -> Terrain:
    with path.open("rb") as stream:
        head = stream.read(_HEAD_BYTES)
    source_format, detected_by = _detect_format(head, hint_name)
    if source_format == "pds3" and not _is_pds3_label(head):
        # A raw .img: its detached label sits beside it under the same stem.
        label = None if options.upload else _sibling_pds3_label(path)
        if label is None:
            where = (
                "an upload must carry an attached label"
                if options.upload
                else ("and there is no .lbl label beside it")
            )
            raise _unreadable(
                f"{options.display_name!r} is named like a PDS3 image but has no PDS3 label "
                f"in it, {where}"
            )
        path = label
        with path.open("rb") as stream:
            head = stream.read(_HEAD_BYTES)
    reader = _READERS[source_format]
    grid = reader(path, head, source_format, options)
    if options.window is not None and not grid.windowed:
        _window_after_read(grid, options, source_format)
    z = grid.elevation_m
    scale = options.z_scale_m if options.z_scale_m is not None else 1.0
    if scale != 1.0 or options.z_offset_m != 0.0:
        z = z * scale + options.z_offset_m
        grid.metadata["z_scale_m"] = scale
        grid.metadata["z_offset_m"] = options.z_offset_m
    metadata: dict[str, object] = {
        "file_name": options.display_name,
        "format_detected_by": detected_by,
    }
    metadata.update(grid.metadata)
    return make_terrain(
        z,
        grid.resolution_m,
        source_format,
        origin_m=grid.origin_m,
        crs_wkt=grid.crs_wkt,
        metadata=metadata,
        max_cells=options.max_cells,
    )


def _detect_format(head: bytes, hint_name: str) -> tuple[str, str]:
    """``(source_format, "content" | "extension")``; refuses what matches nothing."""
    if not head:
        raise _unreadable("the file is empty")
    if head.startswith((b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+")):  # TIFF, BigTIFF
        return "geotiff", "content"
    if head.startswith(b"\x93NUMPY"):
        return "npy", "content"
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        return "png", "content"
    if head.startswith(b"PK\x03\x04"):
        raise _unreadable(
            "it is a ZIP archive (or a NumPy .npz); unpack it, or save a single array with "
            "numpy.save to get a .npy file"
        )
    text = head.removeprefix(b"\xef\xbb\xbf").lstrip()
    if _is_pds3_label(head):
        return "pds3", "content"
    if re.match(rb"(?:#[^\n]*\n\s*)*Object\s*=\s*IsisCube\b", text, re.IGNORECASE):
        return "isis3", "content"
    root = _xml_root_name(text)
    if root is not None and root.split(":")[-1].startswith("Product_"):
        return "pds4", "content"
    if re.match(
        rb"(?:ncols|nrows|xllcorner|xllcenter|yllcorner|yllcenter|cellsize)\s",
        text,
        re.IGNORECASE,
    ):
        return "esri-ascii", "content"

    suffix = Path(hint_name).suffix.lower()
    by_suffix = _SUFFIX_FORMATS.get(suffix)
    name = repr(hint_name)
    if by_suffix in ("geotiff", "npy", "png"):
        raise _unreadable(
            f"{name} is named like {_with_article(_FORMAT_LABELS[by_suffix])} but does not "
            "start with its signature bytes, so it is corrupt or not what its name says"
        )
    if by_suffix == "esri-ascii":
        raise _unreadable(
            f"{name} is named like an ESRI ASCII grid but does not start with its header "
            "(ncols, nrows, xllcorner or xllcenter, yllcorner or yllcenter, cellsize)"
        )
    if by_suffix == "isis3":
        raise _unreadable(f"{name} is named like an ISIS3 cube but has no 'Object = IsisCube'")
    if by_suffix == "pds4":
        found = f"its root element is <{root}>" if root else "it is not XML"
        raise _unreadable(
            f"{name} is named like a PDS4 label but {found}, not a PDS4 Product_* element"
        )
    if by_suffix == "pds3":
        if suffix == ".img":
            return "pds3", "extension"  # a raw image whose label may sit beside it
        raise _unreadable(f"{name} is named like a PDS3 label but has no PDS_VERSION_ID")
    if by_suffix == "csv" or _looks_like_csv(head):
        return "csv", "extension" if by_suffix == "csv" else "content"
    raise _unreadable(f"the content of {name} matches none of them")


def _is_pds3_label(head: bytes) -> bool:
    text = head.removeprefix(b"\xef\xbb\xbf").lstrip()
    # An SFDU wrapper line ("CCSD3ZF...") and /* comments */ may precede the keyword.
    return (
        re.match(rb"(?:CCSD[^\n]*\s+)?(?:/\*.*?\*/\s*)*PDS_VERSION_ID\b", text, re.DOTALL)
        is not None
    )


def _sibling_pds3_label(path: Path) -> Path | None:
    # PDS archives mix cases freely (DEM.IMG beside dem.lbl), so the stem match ignores case.
    stem = path.stem.lower()
    for candidate in sorted(path.parent.iterdir()):
        if candidate.suffix.lower() == ".lbl" and candidate.stem.lower() == stem:
            with candidate.open("rb") as stream:
                if _is_pds3_label(stream.read(_HEAD_BYTES)):
                    return candidate
    return None


def _xml_root_name(text: bytes) -> str | None:
    if not text.startswith(b"<"):
        return None
    # Skip the declaration, processing instructions, comments and the DOCTYPE.
    position = 0
    prolog = re.compile(rb"\s*(?:<\?.*?\?>|<!--.*?-->|<!DOCTYPE[^>]*>)", re.DOTALL)
    while match := prolog.match(text, position):
        position = match.end()
    element = re.compile(rb"\s*<([A-Za-z_][\w.:-]*)").match(text, position)
    return element.group(1).decode("ascii") if element else None


_CSV_FIELD = rb"\s*(?:[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|nan|NaN)?\s*"
_CSV_LINE = re.compile(rb"^" + _CSV_FIELD + rb"(?:," + _CSV_FIELD + rb")+$")


def _looks_like_csv(head: bytes) -> bool:
    if b"\x00" in head:
        return False
    for line in head.splitlines()[:50]:
        stripped = line.strip()
        if not stripped or stripped.startswith(b"#"):
            continue
        return _CSV_LINE.match(stripped) is not None
    return False


def _with_article(label: str) -> str:
    return ("an " if label[0] in "AEIO" else "a ") + label


def _unreadable(reason: str) -> TerrainFormatError:
    return TerrainFormatError(
        f"this file is not a DEM roverpath can read: {reason}; supported formats are "
        f"{SUPPORTED_FORMATS_TEXT}.",
        field="file",
    )


def _safe_display_name(filename: str) -> str:
    # Windows browsers may send a full path; keep the last component, printable, bounded.
    name = PureWindowsPath(str(filename)).name
    name = "".join(ch for ch in name if ch.isprintable())[:200]
    return name or "upload"


# --- GDAL formats -----------------------------------------------------------------------------
def _read_gdal(path: Path, head: bytes, source_format: str, options: _Options) -> _Grid:
    """GeoTIFF, PNG, PDS3, PDS4 and ISIS3 through rasterio, band 1."""
    label = _FORMAT_LABELS[source_format]
    if source_format == "png" and options.z_scale_m is None:
        raise InputError(
            "a PNG height map stores grey levels, not metres; give z_scale_m (metres per grey "
            "level) and, if needed, z_offset_m (the height of grey level 0).",
            field="z_scale_m",
        )
    if options.upload:
        _refuse_detached_upload(path, source_format, options.display_name)
    notes: list[str] = []
    gdal_options = {**_GDAL_OPTIONS, **(_GDAL_UPLOAD_OPTIONS if options.upload else {})}
    with rasterio.Env(**gdal_options), warnings.catch_warnings():
        # Not being georeferenced is a normal state here (PNG, npy-like TIFFs), not a warning.
        warnings.simplefilter("ignore", NotGeoreferencedWarning)
        try:
            dataset = rasterio.open(path, driver=_GDAL_DRIVERS[source_format])
        except (RasterioError, CPLE_BaseError, OSError, ValueError) as error:
            raise _unreadable(
                f"{options.display_name!r} looks like {_with_article(label)} but GDAL cannot "
                "open it, so it is truncated or corrupt"
                + _gdal_reason(error, path, options, source_format)
            ) from None
        with dataset:
            if options.upload:
                _refuse_other_files(dataset, path, options.display_name)
            if options.window is None:
                check_grid_size(dataset.height, dataset.width, max_cells=options.max_cells)
            if dataset.count < 1:
                raise _unreadable(f"{options.display_name!r} holds no raster band")
            if source_format == "png":
                _check_png_is_grey(dataset)
            dtype = np.dtype(dataset.dtypes[0])
            if not (np.issubdtype(dtype, np.integer) or np.issubdtype(dtype, np.floating)):
                raise InputError(
                    f"band 1 of {options.display_name!r} holds {dtype} values; a DEM needs "
                    "real-valued elevations.",
                    field="file",
                )
            metadata: dict[str, object] = {
                "driver": dataset.driver,
                "band_count": dataset.count,
                "data_type": str(dtype),
            }
            if dataset.count > 1:
                metadata["band_used"] = 1
                notes.append(
                    f"the file has {dataset.count} bands; band 1 was read as the elevation"
                )
            grid = _georeference(dataset, options, notes)
            read_window = _gdal_window(dataset, grid, options, source_format)
            try:
                band = dataset.read(1, masked=True, **read_window)
            except (RasterioError, CPLE_BaseError, OSError, ValueError) as error:
                raise _unreadable(
                    f"the pixel data of {options.display_name!r} cannot be read, so the "
                    f"{label} is truncated or corrupt"
                    + _gdal_reason(error, path, options, source_format)
                ) from None
            scale = float(dataset.scales[0] or 1.0)
            offset = float(dataset.offsets[0] or 0.0)
            nodata = dataset.nodata
    raw = np.ma.getdata(band)
    z = raw.astype(np.float64)  # one float64 copy; nodata set in place
    z[np.ma.getmaskarray(band)] = np.nan
    if source_format == "isis3":
        z[_isis_special_pixels(raw)] = np.nan
    del band, raw
    if scale != 1.0 or offset != 0.0:
        # The file's own scaling (GeoTIFF scale/offset, PDS3 SCALING_FACTOR/OFFSET, ISIS3
        # Multiplier/Base): stored values are not metres until it is applied.
        z = z * scale + offset
        metadata["file_scale"] = scale
        metadata["file_offset"] = offset
    if nodata is not None:
        metadata["nodata_value"] = float(nodata)
    if grid.metadata.pop("flip_rows", False):
        z = z[::-1, :]
    if grid.metadata.pop("flip_cols", False):
        z = z[:, ::-1]
    metadata.update(grid.metadata)
    if notes:
        metadata["notes"] = notes
    grid.elevation_m = z
    grid.metadata = metadata
    return grid


def _frame_text(georeferenced: bool) -> str:
    if georeferenced:
        return "map coordinates of the DEM's CRS"
    return "DEM frame: metres from the centre of the file's lower-left cell"


def _window_resolution(grid: _Grid, source_format: str) -> float:
    """The file's cell size, needed before a window can be planned."""
    if grid.resolution_m is None:
        raise InputError(
            f"a {source_format} DEM carries no cell size; give resolution_m (metres per cell).",
            field="resolution_m",
        )
    try:
        d = float(grid.resolution_m)
    except (TypeError, ValueError):
        d = math.nan
    if not (math.isfinite(d) and d > 0):
        raise InputError(
            f"resolution_m must be a positive, finite number of metres, got {grid.resolution_m!r}.",
            field="resolution_m",
        )
    return d


def _plan(grid: _Grid, rows: int, cols: int, options: _Options, d: float) -> WindowPlan:
    """Plan ``options.window`` on a whole-file grid and move ``grid`` to the window: its
    resolution, origin (lower-left cell centre) and ``metadata["source"]``."""
    assert options.window is not None
    georeferenced = grid.crs_wkt is not None
    plan = plan_window(
        rows,
        cols,
        d,
        options.window,
        bbox_origin_m=grid.origin_m if georeferenced else (0.0, 0.0),
        frame_text=_frame_text(georeferenced),
    )
    check_grid_size(plan.out_rows, plan.out_cols, max_cells=options.max_cells)
    dx, dy = plan.origin_offset_m
    grid.origin_m = (grid.origin_m[0] + dx, grid.origin_m[1] + dy)
    grid.resolution_m = plan.resolution_m
    grid.metadata["source"] = plan.source_record(
        options.window, (rows, cols), d, georeferenced=georeferenced
    )
    grid.windowed = True
    return plan


def _gdal_window(
    dataset: Any, grid: _Grid, options: _Options, source_format: str
) -> dict[str, Any]:
    """The keyword arguments of ``dataset.read`` for ``options.window`` ({} without one): a
    GDAL window in the file's own pixel order and, to resample, ``out_shape`` with average
    resampling, so only the window is read and only the coarse grid is held."""
    if options.window is None:
        return {}
    if source_format == "isis3" and options.window.resample_m is not None:
        raise InputError(
            "resample_m cannot be used on an ISIS3 cube: GDAL would average its saturation "
            "special pixels (LRS, LIS, HIS, HRS) in as elevations; read it at full resolution "
            "(a bbox alone works) or convert it to GeoTIFF with those pixels as nodata.",
            field="resample_m",
        )
    d = _window_resolution(grid, source_format)
    plan = _plan(grid, dataset.height, dataset.width, options, d)
    # The plan is north-up; a south-up or east-to-west file is flipped after the read.
    row: float = plan.row_off
    col: float = plan.col_off
    if grid.metadata.get("flip_rows"):
        row = dataset.height - plan.row_off - plan.read_rows
    if grid.metadata.get("flip_cols"):
        col = dataset.width - plan.col_off - plan.read_cols
    arguments: dict[str, Any] = {"window": Window(col, row, plan.read_cols, plan.read_rows)}
    if plan.resampled:
        arguments["out_shape"] = (plan.out_rows, plan.out_cols)
        arguments["resampling"] = Resampling.average
    return arguments


def _window_after_read(grid: _Grid, options: _Options, source_format: str) -> None:
    """``options.window`` for a format parsed here (.npy, ESRI ASCII, CSV): cut from the
    parsed grid (a memory-mapped ``.npy``: only the window's rows are read), averaged by the
    reference :func:`~roverpath.terrain.window.area_average`."""
    z = grid.elevation_m
    if z.ndim != 2:
        return  # make_terrain refuses it with its own sentence
    d = _window_resolution(grid, source_format)
    rows, cols = int(z.shape[0]), int(z.shape[1])
    plan = _plan(grid, rows, cols, options, d)
    window = z[plan.row_off : plan.row_off + plan.rows, plan.col_off : plan.col_off + plan.cols]
    if plan.resampled:
        grid.elevation_m = area_average(window, plan)
    else:
        grid.elevation_m = np.array(window, dtype=np.float64)


def _check_png_is_grey(dataset: Any) -> None:
    interpretation = dataset.colorinterp
    if interpretation and interpretation[0] == ColorInterp.palette:
        raise InputError(
            "this PNG is a palette (indexed colour) image; a height map is one grey channel. "
            "Export the heights as an 8- or 16-bit greyscale PNG.",
            field="file",
        )
    if dataset.count >= 3:
        raise InputError(
            f"this PNG has {dataset.count} colour channels (RGB); a height map is one grey "
            "channel. Export the heights as an 8- or 16-bit greyscale PNG.",
            field="file",
        )


def _georeference(dataset: Any, options: _Options, notes: list[str]) -> _Grid:
    """Resolution, lower-left cell centre and CRS from a GDAL dataset's transform."""
    transform: Affine = dataset.transform
    empty = np.empty((0, 0))
    if transform == Affine.identity():
        # GDAL's answer when the file carries no georeferencing at all.
        return _Grid(empty, options.resolution_m, metadata={"georeferenced": False})
    if transform.b != 0.0 or transform.d != 0.0:
        raise InputError(
            "the DEM's grid is rotated or sheared relative to its map axes; roverpath needs a "
            "north-up grid. Warp it first (e.g. gdalwarp to the same CRS without rotation).",
            field="file",
        )
    pixel_x, pixel_y = abs(transform.a), abs(transform.e)
    west_col = 0 if transform.a > 0 else dataset.width - 1
    south_row = dataset.height - 1 if transform.e < 0 else 0
    origin = (
        transform.c + (west_col + 0.5) * transform.a,
        transform.f + (south_row + 0.5) * transform.e,
    )
    crs = dataset.crs
    crs_wkt = crs.to_wkt() if crs else None
    metadata: dict[str, object] = {
        "georeferenced": True,
        "flip_rows": transform.e > 0,  # row 0 was the southern edge
        "flip_cols": transform.a < 0,
    }
    unit, unit_factor = _crs_linear_unit(crs)
    metric = crs is None or (not crs.is_geographic and unit_factor == 1.0)
    square = math.isclose(pixel_x, pixel_y, rel_tol=1e-6)
    if options.resolution_m is None:
        if crs is not None and crs.is_geographic:
            raise InputError(
                "the DEM is in a geographic CRS, so its cells are measured in degrees, not "
                "metres; reproject it to a projected CRS in metres (e.g. gdalwarp -t_srs with "
                "a UTM or equirectangular CRS) or give resolution_m.",
                field="resolution_m",
            )
        if not metric:
            raise InputError(
                f"the DEM's CRS measures distances in {unit}, not metres; reproject it to a "
                "CRS in metres or give resolution_m.",
                field="resolution_m",
            )
        if not square:
            raise InputError(
                f"the DEM's cells are not square ({pixel_x:g} × {pixel_y:g} map units); "
                "resample it to square cells (e.g. gdalwarp -tr D D) or give resolution_m.",
                field="resolution_m",
            )
        return _Grid(empty, pixel_x, origin, crs_wkt, {**metadata, "resolution_from": "file"})
    return _override_resolution(
        options, pixel_x, pixel_y, origin, crs_wkt, metric and square, metadata, notes
    )


def _override_resolution(
    options: _Options,
    pixel_x: float,
    pixel_y: float,
    origin: tuple[float, float],
    crs_wkt: str | None,
    metric_square: bool,
    metadata: dict[str, object],
    notes: list[str],
) -> _Grid:
    """The caller's resolution_m wins; georeferencing survives only when it agrees."""
    empty = np.empty((0, 0))
    metadata = {**metadata, "resolution_from": "caller"}
    try:
        agrees = metric_square and math.isclose(
            float(options.resolution_m),  # type: ignore[arg-type]
            pixel_x,
            rel_tol=1e-9,
        )
    except (TypeError, ValueError):
        agrees = False  # make_terrain refuses the value with its own message
    if agrees:
        return _Grid(empty, options.resolution_m, origin, crs_wkt, metadata)
    # Origin plus col·resolution_m would no longer land on the file's map coordinates, so the
    # map frame is dropped rather than kept wrong; the facts stay in metadata.
    metadata["source_pixel_size"] = [pixel_x, pixel_y]
    metadata["source_origin"] = [origin[0], origin[1]]
    if crs_wkt is not None:
        metadata["source_crs_wkt"] = crs_wkt
    notes.append(
        "resolution_m overrides the file's cell size, so the file's georeferencing was dropped "
        "(origin set to 0, 0; no CRS)"
    )
    return _Grid(empty, options.resolution_m, (0.0, 0.0), None, metadata)


def _crs_linear_unit(crs: CRS | None) -> tuple[str, float]:
    if crs is None or crs.is_geographic:
        return ("metre", 1.0)
    try:
        unit, factor = crs.linear_units_factor
    except CRSError:
        return ("metre", 1.0)  # engineering/local CRSs without a declared unit
    return (str(unit), float(factor))


def _isis_special_pixels(raw: NDArray[Any]) -> NDArray[np.bool_]:
    if raw.dtype == np.float32:
        return raw <= np.float32(_ISIS_NULL_REAL4)
    if raw.dtype == np.int16:
        return raw <= _ISIS_SPECIAL_MAX_INT2
    return np.zeros(raw.shape, dtype=bool)


def _refuse_detached_upload(path: Path, source_format: str, display_name: str) -> None:
    """Uploads are one file: a label naming another file is refused before GDAL opens it.

    Otherwise a crafted label could point GDAL at any file on the server and hand its bytes
    back as elevations. :mod:`roverpath.terrain.labels` says how the label is read (every line
    end GDAL accepts, comments, the whole label rather than up to the first ``END`` line); the
    file list of the opened dataset is checked again in :func:`_read_gdal`.
    """
    if source_format == "pds4":
        raise InputError(
            f"{display_name!r} is a PDS4 label, and PDS4 keeps the pixels in a separate file "
            "that one upload cannot carry; convert the product to GeoTIFF (gdal_translate "
            "label.xml dem.tif) and upload that, or read the label from disk with "
            "`roverpath plan --dem label.xml`.",
            field="file",
        )
    if source_format not in ("pds3", "isis3"):
        return
    with path.open("rb") as stream:
        data = stream.read(MAX_LABEL_BYTES + _HEAD_BYTES)
    references = file_references(data)
    if references:
        raise InputError(_detached_refusal(display_name, references[0].statement), field="file")


def refuse_label_references(upload: IO[bytes] | bytes, filename: str) -> None:
    """The label check of an upload, on its own: cheap, so the API runs it before it starts a
    reader for the file. Refuses a PDS4 label and a PDS3/ISIS3 label naming another file;
    anything else (including files no reader knows) is left to the full read. A stream is
    rewound."""
    if isinstance(upload, bytes | bytearray | memoryview):
        data = bytes(upload[: MAX_LABEL_BYTES + _HEAD_BYTES])
    else:
        upload.seek(0)
        data = upload.read(MAX_LABEL_BYTES + _HEAD_BYTES)
        upload.seek(0)
    display = _safe_display_name(filename)
    try:
        source_format, _ = _detect_format(data[:_HEAD_BYTES], display)
    except InputError:
        return
    if source_format == "pds3" and not _is_pds3_label(data[:_HEAD_BYTES]):
        return  # a raw .img: the read refuses it with its own sentence
    if source_format == "pds4":
        _refuse_detached_upload(Path(os.devnull), source_format, display)
    if source_format in ("pds3", "isis3") and (references := file_references(data)):
        raise InputError(_detached_refusal(display, references[0].statement), field="file")


def _detached_refusal(display_name: str, statement: str) -> str:
    return (
        f"{display_name!r} is a detached label: its {statement} names a separate data file "
        "that one upload cannot carry; upload a product with an attached label, or convert it "
        "to GeoTIFF first."
    )


def _refuse_other_files(dataset: Any, path: Path, display_name: str) -> None:
    """An upload's dataset may consist of the uploaded file alone, whatever its label says.

    Checked after GDAL has opened the file and before a pixel is read, so a reference the label
    scan missed still returns nothing. The names GDAL lists are not echoed: they may hold
    server paths.
    """
    own = os.path.realpath(path)
    others = [name for name in (dataset.files or []) if os.path.realpath(name) != own]
    if others:
        raise InputError(
            f"{display_name!r} refers to {len(others)} other file(s) that GDAL would read "
            "with it; an upload must be self-contained (one file holding label and pixels). "
            "Upload a product with an attached label, or convert it to GeoTIFF first.",
            field="file",
        )


def _gdal_reason(error: BaseException, path: Path, options: _Options, source_format: str) -> str:
    """GDAL's own words on a failed open or read, as " (reason)", or "" for an upload whose
    label could have steered GDAL: its messages then name the files the label points at, and
    whether they exist is nothing a client should learn."""
    if options.upload and source_format in _LABEL_FORMATS:
        return ""
    # rasterio puts GDAL's own message on the chained cause; the server's temporary path is
    # replaced by the client's file name, any other absolute path by "<path>".
    cause = error.__cause__ or error
    text = str(cause).splitlines()[0] if str(cause) else type(cause).__name__
    text = text.replace(os.fspath(path), options.display_name)
    text = text.replace(os.fspath(path.parent) + os.sep, "")
    text = text.replace(path.name, options.display_name)
    if options.upload:
        text = _ABSOLUTE_PATH.sub("<path>", text)
    return f" ({text[:300]})"


# --- .npy -------------------------------------------------------------------------------------
def _read_npy(path: Path, head: bytes, source_format: str, options: _Options) -> _Grid:
    """A NumPy array; the header is checked before any data is read (NEP 1)."""
    name = options.display_name
    with path.open("rb") as stream:
        try:
            version = np.lib.format.read_magic(stream)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(stream)
            elif version == (2, 0):
                shape, _, dtype = np.lib.format.read_array_header_2_0(stream)
            else:
                raise ValueError(f"format version {version[0]}.{version[1]}")
        except (ValueError, EOFError, OSError, SyntaxError) as error:
            raise _unreadable(f"the .npy header of {name!r} cannot be read ({error})") from None
        data_offset = stream.tell()
    if dtype.hasobject or not (
        np.issubdtype(dtype, np.integer) or np.issubdtype(dtype, np.floating)
    ):
        raise InputError(
            f"the array in {name!r} holds {dtype} values; a DEM needs a 2-D array of real "
            "numbers (integers or floats).",
            field="file",
        )
    cells = math.prod(shape)
    if len(shape) == 2:
        if options.window is None:  # else the window's size is checked
            check_grid_size(int(shape[0]), int(shape[1]), max_cells=options.max_cells)
    elif cells > options.max_cells:
        raise TerrainTooLargeError(
            f"the array in {name!r} has shape {tuple(shape)} = {cells:,} values, over the "
            f"limit of {options.max_cells:,} cells; save a 2-D elevation grid within the limit.",
            field="file",
        )
    expected = data_offset + cells * dtype.itemsize
    actual = path.stat().st_size
    if actual < expected:
        raise _unreadable(
            f"{name!r} is truncated: its header promises shape {tuple(shape)} of {dtype} "
            f"({expected - data_offset:,} bytes) but only {max(actual - data_offset, 0):,} "
            "bytes of data follow"
        )
    try:
        # A window is cut from a memory map, so only its rows are read.
        array = np.load(
            path, allow_pickle=False, mmap_mode="r" if options.window is not None else None
        )
    except (ValueError, EOFError, OSError) as error:
        raise _unreadable(f"the data of {name!r} cannot be read ({error})") from None
    if options.window is not None:
        return _Grid(array, options.resolution_m, metadata={"data_type": str(dtype)})
    z = np.asarray(array, dtype=np.float64) if array.ndim == 2 else array
    return _Grid(z, options.resolution_m, metadata={"data_type": str(dtype)})


# --- ESRI ASCII grid --------------------------------------------------------------------------
_ASC_KEYS = {
    "ncols",
    "nrows",
    "xllcorner",
    "xllcenter",
    "yllcorner",
    "yllcenter",
    "cellsize",
    "dx",
    "dy",
    "nodata_value",
}


def _read_esri_ascii(path: Path, head: bytes, source_format: str, options: _Options) -> _Grid:
    """An ESRI ASCII raster: a keyword header, then nrows lines of ncols values, north first."""
    name = options.display_name
    header, body_offset = _parse_asc_header(head, name)
    missing = [key for key in ("ncols", "nrows") if key not in header]
    if "cellsize" not in header and not ("dx" in header and "dy" in header):
        missing.append("cellsize")
    if missing:
        raise _unreadable(f"the ESRI ASCII header of {name!r} lacks {', '.join(missing)}")
    cols, rows = _asc_int(header, "ncols", name), _asc_int(header, "nrows", name)
    check_grid_size(rows, cols, max_cells=options.max_cells)
    cell_x = header.get("cellsize", header.get("dx", 0.0))
    cell_y = header.get("cellsize", header.get("dy", 0.0))
    if not (math.isfinite(cell_x) and math.isfinite(cell_y) and cell_x > 0 and cell_y > 0):
        raise _unreadable(f"the cell size in the header of {name!r} is not a positive number")

    with path.open("rb") as stream:
        stream.seek(body_offset)
        body = stream.read()
    try:
        text = body.decode("ascii")
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # numpy warns, not raises, on a bad token
            values = np.fromstring(text, dtype=np.float64, sep=" ")
    except (UnicodeDecodeError, ValueError, DeprecationWarning):
        raise _unreadable(
            f"the grid of {name!r} holds something that is not a number after its header"
        ) from None
    if values.size != rows * cols:
        raise _unreadable(
            f"the grid of {name!r} has {values.size:,} values but its header promises "
            f"nrows × ncols = {rows} × {cols} = {rows * cols:,}, so the file is truncated or its "
            "header is wrong"
        )
    z = values.reshape(rows, cols)
    metadata: dict[str, object] = {}
    if "nodata_value" in header:
        nodata = header["nodata_value"]
        z[z == nodata] = np.nan
        metadata["nodata_value"] = nodata
    # The header places the lower-left corner or the lower-left cell centre.
    x0 = header.get("xllcenter", header.get("xllcorner", 0.0) + 0.5 * cell_x)
    y0 = header.get("yllcenter", header.get("yllcorner", 0.0) + 0.5 * cell_y)
    crs = _asc_projection(path, options)
    crs_wkt = crs.to_wkt() if crs is not None else None
    notes: list[str] = []
    base: dict[str, object] = {"georeferenced": True}
    unit, factor = _crs_linear_unit(crs)
    metric = crs is None or (not crs.is_geographic and factor == 1.0)
    square = math.isclose(cell_x, cell_y, rel_tol=1e-6)
    if options.resolution_m is None:
        if crs is not None and crs.is_geographic:
            raise InputError(
                "the grid's .prj gives a geographic CRS, so its cells are measured in degrees, "
                "not metres; reproject it to a CRS in metres or give resolution_m.",
                field="resolution_m",
            )
        if not metric:
            raise InputError(
                f"the grid's .prj measures distances in {unit}, not metres; reproject it to a "
                "CRS in metres or give resolution_m.",
                field="resolution_m",
            )
        if not square:
            raise InputError(
                f"the grid's cells are not square (dx = {cell_x:g}, dy = {cell_y:g}); resample "
                "it to square cells or give resolution_m.",
                field="resolution_m",
            )
        grid = _Grid(z, cell_x, (x0, y0), crs_wkt, {**base, "resolution_from": "file"})
    else:
        grid = _override_resolution(
            options, cell_x, cell_y, (x0, y0), crs_wkt, metric and square, base, notes
        )
        grid.elevation_m = z
    grid.metadata.update(metadata)
    if notes:
        grid.metadata["notes"] = notes
    return grid


def _parse_asc_header(head: bytes, name: str) -> tuple[dict[str, float], int]:
    header: dict[str, float] = {}
    offset = 0
    for line in head.splitlines(keepends=True):
        tokens = line.split()
        if not tokens:
            offset += len(line)
            continue
        key = tokens[0].decode("ascii", "replace").lower()
        if key not in _ASC_KEYS:
            break
        if len(tokens) != 2:
            raise _unreadable(f"the ESRI ASCII header line {line.strip()!r} of {name!r} is bad")
        try:
            header[key] = float(tokens[1])
        except ValueError:
            raise _unreadable(
                f"the ESRI ASCII header of {name!r} gives {key} a value that is not a number"
            ) from None
        offset += len(line)
    return header, offset


def _asc_int(header: dict[str, float], key: str, name: str) -> int:
    value = header[key]
    if not value.is_integer():
        raise _unreadable(f"the ESRI ASCII header of {name!r} gives {key} = {value:g}")
    return int(value)


def _asc_projection(path: Path, options: _Options) -> CRS | None:
    if options.upload:
        return None
    prj = path.with_suffix(".prj")
    if not prj.is_file():
        return None
    try:
        with rasterio.Env(**_GDAL_OPTIONS):
            return CRS.from_user_input(prj.read_text(errors="replace").strip())
    except (CRSError, ValueError):
        return None  # a .prj GDAL cannot parse leaves the grid unreferenced, as without one


# --- CSV grid ---------------------------------------------------------------------------------
_EMPTY_FIELD = re.compile(r"(^|,)[ \t]*(?=,|$)")
_LOADTXT_POSITION = re.compile(r"at row (\d+), column (\d+)")


def _read_csv(path: Path, head: bytes, source_format: str, options: _Options) -> _Grid:
    """One DEM row per line, comma separated, northern row first; empty or nan is nodata."""
    name = options.display_name
    if b"\x00" in head:
        raise _unreadable(f"{name!r} is named like a CSV grid but is a binary file")
    rows, cols, line_numbers = _count_csv_grid(path, name, options.max_cells)
    check_grid_size(rows, cols, max_cells=options.max_cells)

    def data_lines(stream: Iterator[str]) -> Iterator[str]:
        for line in stream:
            stripped = line.strip()
            if stripped and not stripped.startswith("#"):
                yield _EMPTY_FIELD.sub(r"\1nan", stripped)

    try:
        with path.open(encoding="utf-8-sig", newline="") as stream:
            z = np.loadtxt(
                data_lines(stream), delimiter=",", dtype=np.float64, ndmin=2, comments="#"
            )
    except UnicodeDecodeError:
        raise _unreadable(f"{name!r} is not a text file") from None
    except ValueError as error:
        where = _LOADTXT_POSITION.search(str(error))
        if where:
            line = line_numbers[int(where.group(1))]
            column = int(where.group(2))  # numpy counts columns from 1
            reason = f"line {line}, field {column} of {name!r} is not a number"
        else:
            reason = f"{name!r} cannot be parsed as a CSV grid ({error})"
        raise _unreadable(
            reason + " (a CSV grid holds one DEM row per line, numbers separated by commas, "
            "empty or nan for nodata; x,y,z point lists are not grids)"
        ) from None
    return _Grid(z, options.resolution_m, metadata={"georeferenced": False})


def _count_csv_grid(path: Path, name: str, max_cells: int) -> tuple[int, int, list[int]]:
    """Rows, fields per row and the data lines' numbers, without holding the file whole.

    Reads in chunks, so one endless line cannot exhaust memory, and stops as soon as the
    grid is known to exceed ``max_cells``.
    """
    rows = 0
    cols: int | None = None
    line_number = 0
    line_numbers: list[int] = []
    commas = 0
    first: int | None = None  # first non-blank byte of the current line

    def finish_line() -> None:
        nonlocal rows, cols
        if first is None or first == ord("#"):
            return
        fields = commas + 1
        if cols is None:
            cols = fields
        elif fields != cols:
            raise _unreadable(
                f"line {line_number} of {name!r} has {fields} fields where the first data line "
                f"(line {line_numbers[0]}) has {cols}; every row of a CSV grid needs the same "
                "number of cells"
            )
        rows += 1
        line_numbers.append(line_number)
        if rows * cols > max_cells:
            too_many(rows * cols)

    def too_many(cells: int) -> None:
        raise TerrainTooLargeError(
            f"the CSV grid {name!r} has more than {max_cells:,} cells (already {cells:,} by "
            f"line {line_number}), over the limit; crop or downsample it (the limit is the "
            "max_cells setting).",
            field="file",
        )

    with path.open("rb") as stream:
        while chunk := stream.read(_CHUNK_BYTES):
            pieces = chunk.split(b"\n")
            for index, piece in enumerate(pieces):
                if first is None:
                    stripped = piece.lstrip()
                    if stripped:
                        first = stripped[0]
                if first != ord("#"):
                    commas += piece.count(b",")
                    if commas + 1 > max_cells:
                        too_many(commas + 1)
                if index < len(pieces) - 1:  # a newline ends this piece
                    line_number += 1
                    finish_line()
                    commas, first = 0, None
        if first is not None:
            line_number += 1
            finish_line()
    if cols is None:
        raise _unreadable(f"{name!r} holds no data line, only blanks or # comments")
    return rows, cols, line_numbers


# --- writing ----------------------------------------------------------------------------------
def _write_geotiff(terrain: Terrain, path: Path) -> None:
    d = terrain.resolution_m
    x0, y0 = terrain.origin_m
    # North-up: the top-left corner lies half a cell west and north of the top-left centre.
    transform = Affine(d, 0.0, x0 - 0.5 * d, 0.0, -d, y0 + (terrain.rows - 1) * d + 0.5 * d)
    profile: dict[str, Any] = {
        "driver": "GTiff",
        "width": terrain.cols,
        "height": terrain.rows,
        "count": 1,
        "dtype": "float32",
        "nodata": float("nan"),
        "transform": transform,
        "compress": "deflate",
        "predictor": 3,  # floating-point predictor: smooth terrain compresses well
    }
    with rasterio.Env(**_GDAL_OPTIONS):
        if terrain.crs_wkt is not None:
            profile["crs"] = CRS.from_wkt(terrain.crs_wkt)
        with rasterio.open(path, "w", **profile) as dataset:
            dataset.write(terrain.elevation_m.astype(np.float32), 1)


_Reader = Callable[[Path, bytes, str, _Options], _Grid]
_READERS: dict[str, _Reader] = {
    "geotiff": _read_gdal,
    "png": _read_gdal,
    "pds3": _read_gdal,
    "pds4": _read_gdal,
    "isis3": _read_gdal,
    "npy": _read_npy,
    "esri-ascii": _read_esri_ascii,
    "csv": _read_csv,
}
