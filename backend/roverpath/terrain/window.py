"""Which part of a raster to read, and at which cell size: ``bbox`` and ``resample_m``.

A caller may ask for a region of a big DEM (``bbox = (xmin, ymin, xmax, ymax)``) and for a
coarser cell size (``resample_m = D``) instead of the whole file at its own resolution. This
module turns that request into a window of the raster's cells (:func:`plan_window`) and holds
the readable reference of the averaging (:func:`area_average`); :mod:`roverpath.terrain.io`
hands the window to GDAL (a windowed read with ``out_shape`` and average resampling, so the
file is never read whole) or, for the formats it parses itself, cuts it from the parsed grid.

The rules (docs/terrain-formats.md, "Reading part of a raster"):

* ``bbox`` is in the map coordinates of the DEM's CRS, or, for a DEM without one, in its DEM
  frame (metres from the centre of the lower-left cell of the whole file). It must lie within
  the raster's extent (cell edges). The window is the cells whose centres lie in the bbox
  (edges included); it needs at least 3 × 3 of them.
* ``resample_m`` (≥ the file's cell size) tiles the window from its north-west corner with
  cells of D metres; a strip narrower than D along the east or south edge is left out. Each
  coarse cell is the area-weighted mean of the valid fine cells it overlaps (weights: the
  overlapping area, so a fine cell cut by a coarse edge counts in both, in proportion);
  nodata cells are left out of the mean, and a coarse cell that overlaps no valid fine cell is
  nodata (NaN). This is GDAL's ``average`` resampling, and :func:`area_average` computes the
  same numbers in plain numpy.

All windows are in the north-up grid of the whole file: row 0 its northern edge, column 0 its
western edge, as :class:`~roverpath.terrain.model.Terrain` holds a grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from roverpath.errors import InputError
from roverpath.terrain.model import MIN_SIDE_CELLS

__all__ = ["ReadWindow", "WindowPlan", "area_average", "parse_bbox", "plan_window"]

# Slack, in cells, for a bbox edge that falls on a cell centre or a cell edge up to rounding.
_EPS_CELLS = 1e-6


@dataclass(frozen=True)
class ReadWindow:
    """What the caller asked for: a bbox (map frame, or DEM frame without a CRS), a cell size."""

    bbox: tuple[float, float, float, float] | None = None
    resample_m: float | None = None

    @classmethod
    def of(cls, bbox: object = None, resample_m: object = None) -> ReadWindow | None:
        """The validated request, or None when neither is given; InputError on bad numbers."""
        box = None if bbox is None else _checked_bbox(bbox)
        resample = None if resample_m is None else _checked_resample(resample_m)
        if box is None and resample is None:
            return None
        return cls(box, resample)


@dataclass(frozen=True)
class WindowPlan:
    """The cells to read, in the north-up grid of the whole file.

    Attributes:
        row_off, col_off: the window's first row and column (integers).
        rows, cols: the window's size in fine cells (the cells whose centres lie in the bbox).
        read_rows, read_cols: the part of the window the output covers, in fine cells; equal
            to ``rows``/``cols`` without resampling, possibly fractional with it.
        out_rows, out_cols: the shape of the terrain made.
        resolution_m: its cell size (the file's, or ``resample_m``).
        origin_offset_m: (x, y) of the output's lower-left cell centre in the whole file's DEM
            frame; add the file's origin for map coordinates.
    """

    row_off: int
    col_off: int
    rows: int
    cols: int
    read_rows: float
    read_cols: float
    out_rows: int
    out_cols: int
    resolution_m: float
    origin_offset_m: tuple[float, float]
    resampled: bool

    def source_record(
        self,
        request: ReadWindow,
        source_shape: tuple[int, int],
        source_resolution_m: float,
        *,
        georeferenced: bool,
    ) -> dict[str, object]:
        """The terrain's ``source`` entry: what was asked and what was read."""
        return {
            "bbox": None if request.bbox is None else list(request.bbox),
            "bbox_frame": "map" if georeferenced else "dem",
            "window_rc": [self.row_off, self.col_off, self.rows, self.cols],
            "resample_m": request.resample_m,
            "resampling": "average" if self.resampled else None,
            "source_shape": [int(source_shape[0]), int(source_shape[1])],
            "source_resolution_m": float(source_resolution_m),
        }


def parse_bbox(text: str, field: str = "bbox") -> tuple[float, float, float, float]:
    """``"xmin,ymin,xmax,ymax"`` as four finite floats; InputError naming ``field`` if not."""
    parts = str(text).split(",")
    try:
        if len(parts) != 4:
            raise ValueError
        values = tuple(float(part) for part in parts)
    except ValueError:
        raise InputError(
            f"{field} must be four numbers xmin,ymin,xmax,ymax separated by commas, got {text!r}.",
            field=field,
        ) from None
    return _checked_bbox(values, field)


def _checked_bbox(value: object, field: str = "bbox") -> tuple[float, float, float, float]:
    try:
        values = tuple(float(v) for v in value)  # type: ignore[attr-defined]
        if len(values) != 4:
            raise ValueError
    except (TypeError, ValueError):
        raise InputError(
            f"{field} must be four numbers (xmin, ymin, xmax, ymax), got {value!r}.", field=field
        ) from None
    xmin, ymin, xmax, ymax = values
    if not all(math.isfinite(v) for v in values):
        raise InputError(
            f"{field} must be four finite numbers (xmin, ymin, xmax, ymax), got {value!r}.",
            field=field,
        )
    if not (xmin < xmax and ymin < ymax):
        raise InputError(
            f"the {field} ({xmin:g}, {ymin:g}, {xmax:g}, {ymax:g}) is empty or inverted: it "
            "needs xmin < xmax and ymin < ymax.",
            field=field,
        )
    return (xmin, ymin, xmax, ymax)


def _checked_resample(value: object) -> float:
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        number = math.nan
    if not (math.isfinite(number) and number > 0):
        raise InputError(
            f"resample_m must be a positive, finite number of metres, got {value!r}.",
            field="resample_m",
        )
    return number


def plan_window(
    rows: int,
    cols: int,
    resolution_m: float,
    request: ReadWindow,
    *,
    bbox_origin_m: tuple[float, float] = (0.0, 0.0),
    frame_text: str = "DEM frame",
) -> WindowPlan:
    """The window of a ``rows × cols`` grid of ``resolution_m`` cells that ``request`` reads.

    ``bbox_origin_m`` is where the bbox's frame puts the whole file's lower-left cell centre
    (the terrain's ``origin_m`` for map coordinates, (0, 0) for the DEM frame); ``frame_text``
    names that frame in messages. Raises InputError, one sentence each, for a bbox outside the
    raster, one holding fewer than 3 × 3 cell centres, a ``resample_m`` finer than the file's
    cells or one leaving fewer than 3 × 3 cells.
    """
    d = float(resolution_m)
    row_off, col_off, win_rows, win_cols = 0, 0, rows, cols
    if request.bbox is not None:
        ox, oy = bbox_origin_m
        xmin, ymin, xmax, ymax = request.bbox
        # DEM frame of the whole file, in cells: x/d is a column, (rows - 1) - y/d a row.
        west, east = (xmin - ox) / d, (xmax - ox) / d
        south, north = (ymin - oy) / d, (ymax - oy) / d
        half = 0.5 + _EPS_CELLS
        if west < -half or east > cols - 1 + half or south < -half or north > rows - 1 + half:
            raise InputError(
                f"the bbox ({xmin:g}, {ymin:g}, {xmax:g}, {ymax:g}) is not inside the raster, "
                f"which spans x {ox - 0.5 * d:g} to {ox + (cols - 0.5) * d:g} and y "
                f"{oy - 0.5 * d:g} to {oy + (rows - 0.5) * d:g} ({frame_text}); give a bbox "
                "within it.",
                field="bbox",
            )
        col_off = max(0, math.ceil(west - _EPS_CELLS))
        col_end = min(cols - 1, math.floor(east + _EPS_CELLS))
        row_off = max(0, math.ceil(rows - 1 - north - _EPS_CELLS))
        row_end = min(rows - 1, math.floor(rows - 1 - south + _EPS_CELLS))
        win_rows, win_cols = row_end - row_off + 1, col_end - col_off + 1
        if win_rows < MIN_SIDE_CELLS or win_cols < MIN_SIDE_CELLS:
            raise InputError(
                f"the bbox ({xmin:g}, {ymin:g}, {xmax:g}, {ymax:g}) holds the centres of only "
                f"{max(win_rows, 0)}×{max(win_cols, 0)} cells of {d:g} m; roverpath needs at "
                f"least {MIN_SIDE_CELLS}×{MIN_SIDE_CELLS}, so give a larger bbox.",
                field="bbox",
            )
    # The window's north-west corner, in the whole file's DEM frame.
    west_edge_m = (col_off - 0.5) * d
    north_edge_m = (rows - 1 - row_off + 0.5) * d
    resample = request.resample_m
    if resample is None or math.isclose(resample, d, rel_tol=1e-9):
        return WindowPlan(
            row_off,
            col_off,
            win_rows,
            win_cols,
            float(win_rows),
            float(win_cols),
            win_rows,
            win_cols,
            d,
            (col_off * d, (rows - row_off - win_rows) * d),
            resampled=False,
        )
    if resample < d:
        raise InputError(
            f"resample_m = {resample:g} m is finer than the file's cells of {d:g} m; resampling "
            f"only averages to coarser cells, so give resample_m ≥ {d:g}.",
            field="resample_m",
        )
    factor = resample / d
    out_rows = math.floor(win_rows / factor + _EPS_CELLS)
    out_cols = math.floor(win_cols / factor + _EPS_CELLS)
    if out_rows < MIN_SIDE_CELLS or out_cols < MIN_SIDE_CELLS:
        raise InputError(
            f"resample_m = {resample:g} m leaves {out_rows}×{out_cols} cells of the "
            f"{win_rows}×{win_cols} cells of {d:g} m read; roverpath needs at least "
            f"{MIN_SIDE_CELLS}×{MIN_SIDE_CELLS}, so give a smaller resample_m or a larger bbox.",
            field="resample_m",
        )
    return WindowPlan(
        row_off,
        col_off,
        win_rows,
        win_cols,
        out_rows * factor,
        out_cols * factor,
        out_rows,
        out_cols,
        float(resample),
        (west_edge_m + 0.5 * resample, north_edge_m - (out_rows - 0.5) * resample),
        resampled=True,
    )


def _overlap_weights(fine: int, coarse: int, factor: float) -> sparse.csr_array:
    """``(coarse, fine)`` weights: the length of fine cell j (span [j, j+1]) inside coarse
    cell i (span [i·factor, (i+1)·factor]), in fine cells."""
    rows: list[int] = []
    cols: list[int] = []
    weights: list[float] = []
    for i in range(coarse):
        start, end = i * factor, (i + 1) * factor
        for j in range(math.floor(start), min(fine, math.ceil(end))):
            overlap = min(end, j + 1.0) - max(start, float(j))
            if overlap > 0.0:
                rows.append(i)
                cols.append(j)
                weights.append(overlap)
    return sparse.csr_array((weights, (rows, cols)), shape=(coarse, fine))


def area_average(window_m: NDArray[np.floating], plan: WindowPlan) -> NDArray[np.float64]:
    """The readable reference of the resampling: ``window_m`` is the plan's window of fine
    cells (``plan.rows × plan.cols``, NaN where nodata), the answer the ``out_rows × out_cols``
    area-weighted means of its valid cells, NaN where a coarse cell overlaps none."""
    z = np.asarray(window_m, dtype=np.float64)
    w_rows = _overlap_weights(z.shape[0], plan.out_rows, plan.read_rows / plan.out_rows)
    w_cols = _overlap_weights(z.shape[1], plan.out_cols, plan.read_cols / plan.out_cols)
    valid = np.isfinite(z)
    total = w_rows @ np.where(valid, z, 0.0) @ w_cols.T
    weight = w_rows @ valid.astype(np.float64) @ w_cols.T
    out = np.full(total.shape, np.nan)
    np.divide(total, weight, out=out, where=weight > 0.0)
    return out
