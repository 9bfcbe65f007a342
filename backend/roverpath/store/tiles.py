"""A terrain's elevations as square tiles: the grid of tiles, and each tile's bytes in Redis.

A stored terrain's elevations are cut into tiles of ``tile_cells × tile_cells`` cells (the last
row and column of tiles are smaller where the grid does not divide evenly), tile ``(ti, tj)``
covering rows ``ti·T … min((ti + 1)·T, rows) − 1`` and columns ``tj·T …``, row 0 the northern
edge as in :class:`~roverpath.terrain.model.Terrain`. Each tile is one field of the terrain's
hash, so a reader fetches only the tiles its window touches (:class:`TileGrid.tiles_for`), and
the tiles come and go with the hash: written together, expired and deleted together.

Bytes of one tile (:func:`encode_tile`): the tile's cells in row-major order as little-endian
floats of the terrain's storage dtype, byte-shuffled (the first byte of every value, then the
second …: neighbouring elevations share their sign, exponent and high mantissa bytes, which
then lie side by side), compressed with zlib at level 1. The storage dtype is ``float32`` when
every cell of the terrain converts to float32 and back to the very same float64 bits (a DTM
read from a float32 GeoTIFF, NaN nodata included), else ``float64``: either way the terrain
read back is bit-identical to the one saved (:func:`storage_dtype`). docs/operations.md
("Terrain tiles") gives the bytes per cell this costs.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: cells along a tile's side
TILE_CELLS = 512
#: zlib level of the tiles: level 6 saves 1–2 % on fBm float64 at ~1.4× the time (measured)
TILE_ZLIB_LEVEL = 1
#: how a tile's bytes are laid out (written into the terrain's metadata; a reader refuses others)
TILE_CODEC = "shuffle-zlib"

_DTYPES: dict[str, np.dtype[np.floating]] = {"float32": np.dtype("<f4"), "float64": np.dtype("<f8")}


@dataclass(frozen=True)
class TileGrid:
    """The tiles of a ``rows × cols`` grid, ``tile_cells`` cells along a side."""

    rows: int
    cols: int
    tile_cells: int = TILE_CELLS

    @property
    def tile_rows(self) -> int:
        return -(-self.rows // self.tile_cells)

    @property
    def tile_cols(self) -> int:
        return -(-self.cols // self.tile_cells)

    @property
    def count(self) -> int:
        return self.tile_rows * self.tile_cols

    def bounds(self, ti: int, tj: int) -> tuple[int, int, int, int]:
        """(row0, row1, col0, col1) of tile ``(ti, tj)``, ends exclusive."""
        t = self.tile_cells
        return (ti * t, min((ti + 1) * t, self.rows), tj * t, min((tj + 1) * t, self.cols))

    def tiles_for(self, row0: int, row1: int, col0: int, col1: int) -> Iterator[tuple[int, int]]:
        """The tiles that hold any cell of rows ``row0 … row1 − 1`` × cols ``col0 … col1 − 1``
        (a non-empty window inside the grid), row by row."""
        t = self.tile_cells
        for ti in range(row0 // t, (row1 - 1) // t + 1):
            for tj in range(col0 // t, (col1 - 1) // t + 1):
                yield ti, tj

    def all_tiles(self) -> Iterator[tuple[int, int]]:
        return self.tiles_for(0, self.rows, 0, self.cols)


def tile_field(ti: int, tj: int) -> str:
    """The terrain hash's field that holds tile ``(ti, tj)``."""
    return f"tile:{ti}:{tj}"


def storage_dtype(elevation_m: NDArray[np.float64], grid: TileGrid) -> str:
    """``float32`` when every cell survives float64 → float32 → float64 bit for bit, else
    ``float64``; checked tile by tile, so no second copy of the whole grid is made."""
    for ti, tj in grid.all_tiles():
        r0, r1, c0, c1 = grid.bounds(ti, tj)
        tile = np.asarray(elevation_m[r0:r1, c0:c1], dtype=np.float64)
        with np.errstate(over="ignore", invalid="ignore"):
            back = tile.astype(np.float32).astype(np.float64)
        if not np.array_equal(back.view(np.uint64), tile.view(np.uint64)):
            return "float64"
    return "float32"


def encode_tile(tile_m: NDArray[np.float64], dtype: str) -> bytes:
    """A tile's bytes (module docstring): shuffled little-endian ``dtype`` values, zlib."""
    values = np.ascontiguousarray(tile_m, dtype=_DTYPES[dtype])
    size = values.dtype.itemsize
    shuffled = values.reshape(-1).view(np.uint8).reshape(-1, size).T.tobytes()
    return zlib.compress(shuffled, TILE_ZLIB_LEVEL)


def decode_tile(data: bytes, shape: tuple[int, int], dtype: str) -> NDArray[np.float64]:
    """The float64 ``shape`` tile that :func:`encode_tile` packed; ValueError when the bytes
    do not hold exactly that many values."""
    kind = _DTYPES[dtype]
    raw = np.frombuffer(zlib.decompress(data), dtype=np.uint8)
    cells = shape[0] * shape[1]
    if raw.size != cells * kind.itemsize:
        raise ValueError(f"a stored tile holds {raw.size} bytes, not the {cells} values of {shape}")
    values = raw.reshape(kind.itemsize, cells).T.copy().view(kind).reshape(shape)
    return np.asarray(values, dtype=np.float64)
