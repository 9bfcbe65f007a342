"""How values are laid out in Redis: compressed JSON documents and compressed terrains.

Elevations are stored as tiles (:mod:`roverpath.store.tiles`: exact, a plan read back from the
store sees the same numbers as one run in-process) beside one JSON ``grid``, the terrain's
metadata (:func:`tiled_grid`). Terrains stored before tiles hold the bytes of one ``.npy`` file
of float64, compressed with zlib (:func:`unpack_elevation` still reads them). JSON documents
are compressed with zlib; non-finite floats become ``null`` (JSON has no NaN).
"""

from __future__ import annotations

import io
import json
import math
import zlib
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from roverpath.terrain.frames import geo_transform
from roverpath.terrain.model import Terrain, make_terrain

if TYPE_CHECKING:
    from roverpath.store.tiles import TileGrid

ZLIB_LEVEL = 6


def dumps_json(value: Any) -> str:
    try:
        return json.dumps(value, allow_nan=False, separators=(",", ":"))
    except ValueError:  # a NaN or infinity somewhere: write it as null
        return json.dumps(_finite(value), allow_nan=False, separators=(",", ":"))


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def pack_json(value: Any) -> bytes:
    return zlib.compress(dumps_json(value).encode(), ZLIB_LEVEL)


def unpack_json(data: bytes) -> Any:
    return json.loads(zlib.decompress(data))


def unpack_json_text(data: bytes) -> bytes:
    return zlib.decompress(data)


def pack_elevation(elevation_m: NDArray[np.float64]) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(elevation_m, dtype=np.float64), allow_pickle=False)
    return zlib.compress(buffer.getvalue(), ZLIB_LEVEL)


def unpack_elevation(data: bytes) -> NDArray[np.float64]:
    array = np.load(io.BytesIO(zlib.decompress(data)), allow_pickle=False)
    return np.asarray(array, dtype=np.float64)


def pack_array(array: NDArray[Any]) -> bytes:
    """zlib-compressed ``.npy`` bytes of any array (no pickles)."""
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array), allow_pickle=False)
    return zlib.compress(buffer.getvalue(), 6)


def unpack_array(data: bytes) -> NDArray[Any]:
    out: NDArray[Any] = np.load(io.BytesIO(zlib.decompress(data)), allow_pickle=False)
    out.setflags(write=False)
    return out


def terrain_grid(terrain: Terrain) -> dict[str, Any]:
    """What besides the elevations rebuilds the terrain."""
    return {
        "resolution_m": terrain.resolution_m,
        "source_format": terrain.source_format,
        "origin_m": list(terrain.origin_m),
        "crs_wkt": terrain.crs_wkt,
        "metadata": json.loads(json.dumps(terrain.metadata, default=str)),
    }


def rebuild_terrain(grid: dict[str, Any], elevation_m: NDArray[np.float64]) -> Terrain:
    origin = grid.get("origin_m") or [0.0, 0.0]
    return make_terrain(
        elevation_m,
        float(grid["resolution_m"]),
        str(grid["source_format"]),
        origin_m=(float(origin[0]), float(origin[1])),
        crs_wkt=grid.get("crs_wkt"),
        metadata=dict(grid.get("metadata") or {}),
        max_cells=elevation_m.size,
    )


def tiled_grid(terrain: Terrain, tiles: TileGrid, dtype: str) -> dict[str, Any]:
    """The metadata of a tiled terrain (its hash's ``grid``): what rebuilds it besides the
    tiles, and what a reader of a window needs without reading any tile."""
    from roverpath.store.tiles import TILE_CODEC

    return {
        **terrain_grid(terrain),
        "rows": terrain.rows,
        "cols": terrain.cols,
        "transform": list(geo_transform(terrain)),
        "z_min_m": terrain.z_min_m,
        "z_max_m": terrain.z_max_m,
        "tile_cells": tiles.tile_cells,
        "dtype": dtype,
        "tile_codec": TILE_CODEC,
    }


def stored_terrain(grid: dict[str, Any], elevation_m: NDArray[np.float64]) -> Terrain:
    """A terrain read back from its tiles, without another copy of ``elevation_m`` (it was
    validated when it was saved; make_terrain would copy the grid once more)."""
    origin = grid.get("origin_m") or [0.0, 0.0]
    return Terrain(
        elevation_m=elevation_m,
        resolution_m=float(grid["resolution_m"]),
        source_format=str(grid["source_format"]),
        origin_m=(float(origin[0]), float(origin[1])),
        crs_wkt=grid.get("crs_wkt"),
        metadata=dict(grid.get("metadata") or {}),
    )


def npy_header(shape: tuple[int, int]) -> bytes:
    """The bytes of a ``.npy`` file's header for a C-order little-endian float64 array."""
    buffer = io.BytesIO()
    header = {"descr": "<f8", "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_1_0(buffer, header)
    return buffer.getvalue()
