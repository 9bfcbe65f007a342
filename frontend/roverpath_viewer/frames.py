"""The viewer's one place for coordinates: DEM cells, the DEM frame, map coordinates, the scene,
and the rotations the scene is posed with. Every other viewer module converts through here.

Conventions (the backend's, docs/planning.md "DEM frame" and docs/terrain-formats.md):

- **DEM grid.** ``elevation_m[row, col]``, square cells of side d = ``resolution_m``; row 0 is
  the northern edge, column 0 the western edge.
- **DEM frame.** Metres; origin at the centre of the lower-left (south-west) cell; x east along
  the columns, y north up the map, z up (the elevation as it is). Cell [row, col] has its centre
  at x = col·d, y = (rows − 1 − row)·d; the cell centres span x ∈ [0, (cols − 1)·d] and
  y ∈ [0, (rows − 1)·d]. Start, goal, waypoints, candidate paths, trajectories and the CSV
  exports of the API are all in this frame.
- **Coarser grids.** A grid read with ``max_side`` (``GET …/elevation?max_side=N``) is a
  block-mean copy of the DEM: cells of side k·d (k its ``step``) whose lower-left cell has its
  centre at ``offset_m`` in the DEM frame (((k − 1)/2·d, (k − 1)/2·d)). Its cell [row, col] is at
  x = offset_x + col·k·d, y = offset_y + (rows − 1 − row)·k·d: still the DEM frame, so the
  paths, the start and goal and the clicks need no other conversion.
- **Map.** Map = DEM frame + the terrain's ``origin_m`` (the map position of the centre of the
  lower-left cell in the source's CRS; (0, 0) when the source is not georeferenced, so then
  map and DEM frame coincide). Only the API's GeoJSON is in map coordinates.
- **Scene.** viser's world frame (+z up). The viewer uses the DEM frame as it is, so scene ↔
  DEM frame is the identity: the mesh, the paths, the rovers and the clicks are all in the DEM
  frame, also on a georeferenced terrain.
- **Rotations.** Quaternions (w, x, y, z), as viser takes them. A rover's attitude is
  R_world_body = Rz(yaw)·Ry(pitch)·Rx(roll) (the dynamics' ``euler_zyx``,
  docs/dynamics.md); the body frame is x forward, y left, z up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
Quaternion = tuple[float, float, float, float]
Coordinate = FloatArray | float


@dataclass(frozen=True)
class DemFrame:
    """The frame of one grid: its shape, cell size, the DEM-frame centre of its lower-left
    cell (``offset_m``: (0, 0) for the DEM's own grid) and the DEM's map origin."""

    rows: int
    cols: int
    resolution_m: float
    origin_m: tuple[float, float] = (0.0, 0.0)
    offset_m: tuple[float, float] = (0.0, 0.0)

    # --- cells ↔ DEM frame ------------------------------------------------------------------
    def xy_of_cell(self, row: Coordinate, col: Coordinate) -> tuple[FloatArray, FloatArray]:
        """DEM-frame (x, y) of the centre of cell [row, col] (fractional indices allowed)."""
        d = self.resolution_m
        ox, oy = self.offset_m
        row_f = np.asarray(row, dtype=np.float64)
        col_f = np.asarray(col, dtype=np.float64)
        return ox + col_f * d, oy + (self.rows - 1 - row_f) * d

    def cell_of_xy(self, x_m: Coordinate, y_m: Coordinate) -> tuple[FloatArray, FloatArray]:
        """Fractional (row, col) of DEM-frame points; integers at cell centres."""
        d = self.resolution_m
        ox, oy = self.offset_m
        x = np.asarray(x_m, dtype=np.float64) - ox
        y = np.asarray(y_m, dtype=np.float64) - oy
        return (self.rows - 1) - y / d, x / d

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the cell centres, DEM frame."""
        d = self.resolution_m
        ox, oy = self.offset_m
        return ox, ox + (self.cols - 1) * d, oy, oy + (self.rows - 1) * d

    @property
    def size_m(self) -> tuple[float, float]:
        """(x, y) extent covered by the cells themselves: cols·d by rows·d."""
        return self.cols * self.resolution_m, self.rows * self.resolution_m

    def inset_xy(self, fraction: float) -> tuple[float, float]:
        """The DEM-frame point ``fraction`` of the map's size in from the lower-left cell centre
        (both axes), rounded to the centimetre: the page's default start (1/8) and goal (7/8)."""
        sx, sy = self.size_m
        return round(fraction * sx, 2), round(fraction * sy, 2)

    # --- DEM frame ↔ map --------------------------------------------------------------------
    def map_of_dem(self, x_m: Coordinate, y_m: Coordinate) -> tuple[FloatArray, FloatArray]:
        x0, y0 = self.origin_m
        return np.asarray(x_m, dtype=np.float64) + x0, np.asarray(y_m, dtype=np.float64) + y0

    def dem_of_map(self, x_m: Coordinate, y_m: Coordinate) -> tuple[FloatArray, FloatArray]:
        x0, y0 = self.origin_m
        return np.asarray(x_m, dtype=np.float64) - x0, np.asarray(y_m, dtype=np.float64) - y0


# --- DEM frame ↔ scene (the identity: see the module docstring) ------------------------------
def scene_of_dem(points_m: FloatArray) -> FloatArray:
    """Scene positions (…, 3) of DEM-frame points (…, 3)."""
    return np.asarray(points_m, dtype=np.float64)


def dem_of_scene(points_m: FloatArray) -> FloatArray:
    """DEM-frame points (…, 3) of scene positions (…, 3)."""
    return np.asarray(points_m, dtype=np.float64)


def scene_point(x_m: float, y_m: float, z_m: float) -> tuple[float, float, float]:
    """One DEM-frame point as viser's position tuple."""
    x, y, z = scene_of_dem(np.array([x_m, y_m, z_m]))
    return float(x), float(y), float(z)


# --- heights ---------------------------------------------------------------------------------
def bilinear_height(
    elevation_m: FloatArray,
    resolution_m: float,
    x_m: Coordinate,
    y_m: Coordinate,
    offset_m: tuple[float, float] = (0.0, 0.0),
) -> FloatArray:
    """Bilinear elevation at DEM-frame (x, y) on a grid whose lower-left cell centre is at
    ``offset_m``; NaN off the cell centres' extent or next to nodata. On the DEM's own grid it
    equals the planner's ``roverpath.planning.smoothing.elevation_at`` inside the map
    (tests/viewer/test_frames.py)."""
    rows, cols = elevation_m.shape
    row, col = DemFrame(rows, cols, resolution_m, offset_m=offset_m).cell_of_xy(x_m, y_m)
    inside = (col >= 0) & (col <= cols - 1) & (row >= 0) & (row <= rows - 1)
    c0 = np.clip(np.floor(col), 0, max(cols - 2, 0)).astype(int)
    r0 = np.clip(np.floor(row), 0, max(rows - 2, 0)).astype(int)
    c1 = np.minimum(c0 + 1, cols - 1)
    r1 = np.minimum(r0 + 1, rows - 1)
    fc = np.clip(col - c0, 0.0, 1.0)
    fr = np.clip(row - r0, 0.0, 1.0)
    z = elevation_m
    top = z[r0, c0] * (1 - fc) + z[r0, c1] * fc
    bottom = z[r1, c0] * (1 - fc) + z[r1, c1] * fc
    out = top * (1 - fr) + bottom * fr
    return np.asarray(np.where(inside, out, np.nan), dtype=np.float64)


# --- rotations -------------------------------------------------------------------------------
def quat_wxyz_zyx(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quaternion:
    """Quaternion (w, x, y, z) of Rz(yaw)·Ry(pitch)·Rx(roll); the same arithmetic as
    :func:`roverpath.dynamics.rotations.quaternion_from_euler_zyx` (tests/viewer/test_frames.py
    holds them equal), copied so the page does not import the simulation."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quat_about_z(angle_rad: float) -> Quaternion:
    """A turn of ``angle_rad`` about z (a wheel's steering angle)."""
    return quat_wxyz_zyx(0.0, 0.0, angle_rad)


def quat_about_x(angle_rad: float) -> Quaternion:
    """A turn of ``angle_rad`` about x (a tyre's cylinder axis from z onto the axle, y)."""
    return quat_wxyz_zyx(angle_rad, 0.0, 0.0)
