"""A coarser copy of an elevation grid for display: block means of step × step cells.

``GET /terrains/{id}/elevation?max_side=N`` answers this grid, so that a client (the viewer)
can show a DTM of 4096² cells or more without reading all of it.

The blocks are anchored at the south-west corner of the grid: block row 0 of the result is
the northernmost, and its lowest row of blocks starts at the DEM's lowest row, its first column
of blocks at the DEM's first column. Blocks along the northern and eastern edges may be partial
(when the grid's side is not a multiple of the step); each block is the mean of the cells it
has that hold data, and a block with none is nodata (NaN).

The result is a regular grid in the DEM frame of the source (docs/planning.md "DEM frame"):
cells of side ``step · d`` with the centre of its lower-left cell at
``offset_m = ((step − 1)/2 · d, (step − 1)/2 · d)``, the centre of the source's lower-left block
of cells. Its block [r, c] has its centre at x = offset_x + c · step · d,
y = offset_y + (rows_out − 1 − r) · step · d. A partial block keeps the centre the regular grid
gives it (it may lie up to (step − 1)/2 cells past the source's last cell centre).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Decimated:
    """A block-mean grid of a DEM: ``elevation_m`` (row 0 north, NaN nodata), its cell size,
    the step it was made with and the DEM-frame position of the centre of its lower-left
    cell."""

    elevation_m: FloatArray
    resolution_m: float
    step: int
    offset_m: tuple[float, float]


def decimation_step(rows: int, cols: int, max_side: int | None) -> int:
    """The smallest step that brings both sides to at most ``max_side`` blocks (1: none)."""
    if max_side is None:
        return 1
    if max_side < 1:
        raise ValueError(f"max_side must be at least 1, not {max_side}")
    return max(1, math.ceil(max(rows, cols) / max_side))


def block_mean(elevation_m: FloatArray, step: int) -> FloatArray:
    """Mean of each step × step block (anchored south-west, see the module docstring),
    ignoring nodata; NaN where a block has no data."""
    z = np.asarray(elevation_m, dtype=np.float64)
    if step == 1:
        return z
    rows, cols = z.shape
    out_rows, out_cols = -(-rows // step), -(-cols // step)
    pad_north = out_rows * step - rows  # partial blocks: north row and east column
    padded = np.full((out_rows * step, out_cols * step), np.nan)
    padded[pad_north:, :cols] = z
    return _block_rows(padded, step)


def _block_rows(padded: FloatArray, step: int) -> FloatArray:
    """The block means of whole rows of blocks: ``padded`` is ``(k·step, out_cols·step)``,
    NaN where a block has no cell."""
    out_rows, out_cols = padded.shape[0] // step, padded.shape[1] // step
    blocks = padded.reshape(out_rows, step, out_cols, step)
    finite = np.isfinite(blocks)
    count = finite.sum(axis=(1, 3))
    total = np.where(finite, blocks, 0.0).sum(axis=(1, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def block_mean_of_bands(bands: Iterable[FloatArray], rows: int, cols: int, step: int) -> FloatArray:
    """:func:`block_mean` of a ``rows × cols`` grid handed over as bands of whole rows, north
    to south (any heights that add up to ``rows``): each row of blocks is reduced as soon as
    its cells are in, so no more than one band and one row of blocks are held at a time (the
    grid itself never is). The same numbers as :func:`block_mean` of the whole grid (tested).
    ValueError when the bands do not add up to the grid."""
    out_rows, out_cols = -(-rows // step), -(-cols // step)
    pad_north = out_rows * step - rows
    out = np.empty((out_rows, out_cols))
    pending = np.full((step, out_cols * step), np.nan)  # the row of blocks being filled
    filled = pad_north  # rows of ``pending`` holding cells (the padding counts as filled)
    done = 0  # rows of blocks reduced
    seen = 0
    for band in bands:
        band = np.asarray(band, dtype=np.float64)
        if band.ndim != 2 or band.shape[1] != cols or seen + band.shape[0] > rows:
            raise ValueError(f"a band of shape {band.shape} does not continue the grid")
        seen += band.shape[0]
        i = 0
        while i < band.shape[0]:
            take = min(step - filled, band.shape[0] - i)
            pending[filled : filled + take, :cols] = band[i : i + take]
            filled += take
            i += take
            if filled == step:
                out[done] = _block_rows(pending, step)[0]
                done += 1
                pending[:, :cols] = np.nan
                filled = 0
    if seen != rows:
        raise ValueError(f"the bands hold {seen} rows, not the grid's {rows}")
    return out


def decimate(elevation_m: FloatArray, resolution_m: float, max_side: int | None) -> Decimated:
    """The grid at most ``max_side`` cells on a side (the grid itself when it already fits)."""
    rows, cols = np.shape(elevation_m)
    step = decimation_step(rows, cols, max_side)
    return decimated(block_mean(elevation_m, step), resolution_m, step)


def decimated(block_means: FloatArray, resolution_m: float, step: int) -> Decimated:
    """The :class:`Decimated` grid of ``block_means`` (:func:`block_mean` of a DEM of cell
    size ``resolution_m`` by ``step``): its cell size and offset (module docstring)."""
    half = (step - 1) / 2 * resolution_m
    return Decimated(block_means, resolution_m * step, step, (half, half))
