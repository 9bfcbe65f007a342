"""The :class:`Terrain` value: a validated elevation grid in the DEM frame.

DEM frame (docs/architecture.md, "Frames"): origin at the centre of the lower-left cell, x
along columns (east), y up the map (north), z up, all in metres. Arrays are stored as GeoTIFF
lays them out, row 0 the northern edge, so cell ``[row, col]`` sits at ``x = col·d``,
``y = (rows − 1 − row)·d``. Cells whose elevation is NaN are nodata and untraversable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from roverpath.errors import InputError, TerrainTooLargeError

DEFAULT_MAX_CELLS = 4096 * 4096
MIN_SIDE_CELLS = 3


@dataclass(frozen=True, eq=False)
class Terrain:
    """An elevation grid.

    Attributes:
        elevation_m: ``(rows, cols)`` float64 elevations in metres, NaN where nodata. Read-only.
        resolution_m: cell size d in metres (square cells).
        source_format: ``"geotiff"``, ``"npy"``, ``"esri-ascii"``, ``"csv"``, ``"png"``,
            ``"pds3"``, ``"pds4"``, ``"isis3"``, ``"fractal"`` ...
        origin_m: map coordinates (x, y) of the centre of the lower-left cell in the source's
            coordinate reference system; (0, 0) when the source is not georeferenced.
        crs_wkt: the source's coordinate reference system as WKT, or None.
        metadata: free-form facts about the source (generator parameters, file name ...).
    """

    elevation_m: NDArray[np.float64]
    resolution_m: float
    source_format: str
    origin_m: tuple[float, float] = (0.0, 0.0)
    crs_wkt: str | None = None
    metadata: dict[str, object] = field(default_factory=dict)

    @property
    def rows(self) -> int:
        return int(self.elevation_m.shape[0])

    @property
    def cols(self) -> int:
        return int(self.elevation_m.shape[1])

    @property
    def shape(self) -> tuple[int, int]:
        return (self.rows, self.cols)

    @property
    def nodata_mask(self) -> NDArray[np.bool_]:
        """True where the cell has no valid elevation."""
        return ~np.isfinite(self.elevation_m)

    @property
    def size_m(self) -> tuple[float, float]:
        """Extent (x, y) covered by the cells, in metres."""
        return (self.cols * self.resolution_m, self.rows * self.resolution_m)

    @property
    def z_min_m(self) -> float:
        return float(np.nanmin(self.elevation_m))

    @property
    def z_max_m(self) -> float:
        return float(np.nanmax(self.elevation_m))

    # --- frame conversions -------------------------------------------------------------------
    def node_xy_m(self, row: int | NDArray[np.int_], col: int | NDArray[np.int_]):  # type: ignore[no-untyped-def]
        """DEM-frame (x, y) in metres of cell centres ``[row, col]`` (scalars or arrays)."""
        d = self.resolution_m
        return np.asarray(col) * d, (self.rows - 1 - np.asarray(row)) * d

    def xy_to_fractional_rc(
        self, x_m: NDArray[np.float64] | float, y_m: NDArray[np.float64] | float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Fractional (row, col) of DEM-frame points; integers at cell centres."""
        d = self.resolution_m
        return (self.rows - 1) - np.asarray(y_m) / d, np.asarray(x_m) / d

    def contains_xy(self, x_m: float, y_m: float) -> bool:
        """True when (x, y) lies on one of the map's cells (cell edges included)."""
        half = 0.5 * self.resolution_m
        return (
            -half <= x_m <= (self.cols - 1) * self.resolution_m + half
            and -half <= y_m <= (self.rows - 1) * self.resolution_m + half
        )

    def nearest_node(self, x_m: float, y_m: float) -> tuple[int, int]:
        """The cell whose centre is nearest to (x, y); the point must be on the map."""
        r, c = self.xy_to_fractional_rc(x_m, y_m)
        row = int(np.clip(np.floor(float(r) + 0.5), 0, self.rows - 1))
        col = int(np.clip(np.floor(float(c) + 0.5), 0, self.cols - 1))
        return row, col

    def summary(self) -> dict[str, object]:
        """The terrain record of the HTTP API (without an id)."""
        return {
            "rows": self.rows,
            "cols": self.cols,
            "resolution_m": self.resolution_m,
            "size_m": list(self.size_m),
            "z_min_m": self.z_min_m,
            "z_max_m": self.z_max_m,
            "nodata_cells": int(self.nodata_mask.sum()),
            "source_format": self.source_format,
            "origin_m": list(self.origin_m),
            "georeferenced": self.crs_wkt is not None,
            # which window and cell size of the file this is (terrain.window), None when whole
            "source": self.metadata.get("source"),
        }


def check_grid_size(rows: int, cols: int, *, max_cells: int = DEFAULT_MAX_CELLS) -> None:
    """Refuse a grid shape before its data is read: too small or over ``max_cells``."""
    if rows < MIN_SIDE_CELLS or cols < MIN_SIDE_CELLS:
        raise InputError(
            f"the DEM is {rows}×{cols} cells; roverpath needs at least "
            f"{MIN_SIDE_CELLS}×{MIN_SIDE_CELLS} cells to plan on.",
            field="file",
        )
    if rows * cols > max_cells:
        raise TerrainTooLargeError(
            f"the DEM is {rows}×{cols} = {rows * cols:,} cells, over the limit of {max_cells:,} "
            "cells; crop or downsample it (the limit is the max_cells setting).",
            field="file",
        )


def make_terrain(
    elevation_m: NDArray[np.floating] | NDArray[np.integer],
    resolution_m: float | None,
    source_format: str,
    *,
    origin_m: tuple[float, float] = (0.0, 0.0),
    crs_wkt: str | None = None,
    metadata: dict[str, object] | None = None,
    max_cells: int = DEFAULT_MAX_CELLS,
    copy: bool = True,
) -> Terrain:
    """Validate an elevation array and wrap it in a read-only :class:`Terrain`.

    Refuses, with a sentence saying what is wrong: a non-2-D array, fewer than 3×3 cells, more
    than ``max_cells`` cells, no valid cell at all, a missing or non-finite or non-positive
    resolution. Infinite elevations count as nodata. ``copy=False``: the caller hands over a
    writable float64 array it will not use again, which becomes the terrain's (no second copy
    of a big grid); otherwise the array is copied.
    """
    array = np.asarray(elevation_m)
    if array.ndim != 2:
        raise InputError(
            f"the DEM must be a 2-D grid of elevations; this one has {array.ndim} "
            f"dimension(s) with shape {tuple(array.shape)}.",
            field="file",
        )
    if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
        raise InputError(
            f"the DEM must hold numbers; its values are of type {array.dtype}.", field="file"
        )
    check_grid_size(int(array.shape[0]), int(array.shape[1]), max_cells=max_cells)
    if resolution_m is None:
        raise InputError(
            f"a {source_format} DEM carries no cell size; give resolution_m (metres per cell).",
            field="resolution_m",
        )
    try:
        resolution = float(resolution_m)
    except (TypeError, ValueError):
        raise InputError(
            f"resolution_m must be a number of metres, got {resolution_m!r}.", field="resolution_m"
        ) from None
    if not math.isfinite(resolution) or resolution <= 0:
        raise InputError(
            f"resolution_m must be a positive, finite number of metres, got {resolution_m!r}.",
            field="resolution_m",
        )
    handed_over = not copy and array.dtype == np.float64 and array.flags.writeable
    z = array if handed_over else np.array(array, dtype=np.float64, copy=True)
    z[~np.isfinite(z)] = np.nan
    if not np.isfinite(z).any():
        raise InputError(
            "every cell of the DEM is nodata; there is no terrain to plan on.", field="file"
        )
    z.setflags(write=False)
    return Terrain(
        elevation_m=z,
        resolution_m=resolution,
        source_format=source_format,
        origin_m=(float(origin_m[0]), float(origin_m[1])),
        crs_wkt=crs_wkt,
        metadata=dict(metadata or {}),
    )
