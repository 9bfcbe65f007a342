"""A candidate's corridor: the part of the terrain its simulation can touch.

The rover simulation asks the terrain for heights (the bilinear height of
:func:`roverpath.terrain.sampling.bilinear_elevation`, compiled as
:func:`roverpath.dynamics.kernel.terrain_height`) at each wheel's contact point, and at the hub
±d/2 for the local normal; each sample reads the four cell centres around its point. A run ends
as ``deviated`` as soon as the rover's centre is more than ``max_cross_track_m`` from the
reference path, and the path follower aims ``lookahead_m`` ahead along the path, so every
height the run asks for lies within

    margin = max_cross_track_m + lookahead_m + reach + 2·d

of the path, where ``reach`` is the farthest a wheel's rim reaches from the rover's centre
(hub distance + wheel radius) and 2·d covers the ±d/2 of the normal and the bilinear stencil's
cell. :func:`corridor_windows` gives the cell windows within ``margin`` of every point of the
path (the path walked in steps no longer than the margin, a window around each step), which a
job reads instead of the whole map.

The run is then checked, not trusted (:meth:`Corridor.holds`): every recorded position of the
rover, grown by ``reach`` + 2·d + the distance it can drive between two recorded samples, must
lie on cells the corridor read. A run that fails the check is run again on the whole terrain;
one that passes saw exactly the numbers the whole terrain holds at exactly the same DEM-frame
coordinates (the corridor is read into the terrain's own frame), so its trajectory is
bit-identical to the one on the whole terrain (tests/service/test_terrain_tiles.py).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from roverpath.dynamics import DynamicsParams

#: a window: rows row0 … row1 − 1 × cols col0 … col1 − 1 of the terrain
Window = tuple[int, int, int, int]


def reach_m(params: DynamicsParams) -> float:
    """How far from the rover's centre a wheel's rim reaches: the farthest hub + the radius."""
    hubs = params.hub_positions_body_m
    return float(np.max(np.linalg.norm(hubs, axis=1))) + params.rover.wheel_radius_m


def margin_m(params: DynamicsParams, resolution_m: float) -> float:
    """The corridor's half-width around the path (module docstring)."""
    return (
        params.outcome.max_cross_track_m
        + params.follower.lookahead_m
        + reach_m(params)
        + 2.0 * resolution_m
    )


def _cell_box(
    x_m: NDArray[np.float64], y_m: NDArray[np.float64], half_m: float, rows: int, d: float
) -> NDArray[np.int64]:
    """(n, 4) cell windows around DEM-frame points, ``half_m`` each way, ends exclusive."""
    row = (rows - 1) - y_m / d
    col = x_m / d
    h = half_m / d
    return np.stack(
        [
            np.floor(row - h),
            np.floor(row + h) + 2,
            np.floor(col - h),
            np.floor(col + h) + 2,
        ],
        axis=1,
    ).astype(np.int64)


def corridor_windows(
    path_xyz_m: NDArray[np.float64], rows: int, resolution_m: float, half_width_m: float
) -> list[Window]:
    """Cell windows covering every point within ``half_width_m`` of the path (DEM frame; the
    windows may reach past the grid, readers clip them)."""
    path = np.asarray(path_xyz_m, dtype=np.float64)[:, :2]
    step = max(half_width_m, resolution_m)
    points = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(1, math.ceil(float(np.hypot(*(b - a))) / step))
        t = np.arange(1, n + 1, dtype=np.float64)[:, None] / n
        points.append(a + t * (b - a))
    xy = np.concatenate(points)
    # a window around each point, half_width + step/2 each way, covers the stretch to the next
    boxes = _cell_box(xy[:, 0], xy[:, 1], half_width_m + 0.5 * step, rows, resolution_m)
    return [(int(a), int(b), int(c), int(e)) for a, b, c, e in np.unique(boxes, axis=0)]


@dataclass(frozen=True)
class Corridor:
    """The windows a job read for one run, and what :meth:`holds` checks the run against."""

    rows: int
    cols: int
    resolution_m: float
    #: the windows actually read (whole tiles), ends exclusive
    filled: list[Window]
    #: the rover's reach + 2·d + the drive between two recorded samples, metres
    clearance_m: float

    @classmethod
    def of(
        cls,
        params: DynamicsParams,
        rows: int,
        cols: int,
        resolution_m: float,
        filled: list[Window],
    ) -> Corridor:
        between_samples_m = 3.0 * params.follower.speed_m_s / params.sim.output_hz
        clearance = reach_m(params) + 2.0 * resolution_m + between_samples_m
        return cls(rows, cols, resolution_m, list(filled), clearance)

    def holds(self, trajectory: Any) -> bool:
        """True when every recorded position (``x_m``, ``y_m`` columns), grown by the
        clearance, lies on cells the corridor read."""
        if not isinstance(trajectory, dict) or "x_m" not in trajectory:
            return False
        x = np.asarray(trajectory["x_m"], dtype=np.float64)
        y = np.asarray(trajectory["y_m"], dtype=np.float64)
        if x.size == 0:
            return True
        if not (np.isfinite(x).all() and np.isfinite(y).all()):
            return False
        boxes = _cell_box(x, y, self.clearance_m, self.rows, self.resolution_m)
        # the box's cells on a lattice no coarser than the smallest window: each is checked
        side = min(min(b - a, e - c) for a, b, c, e in self.filled)
        covered = np.ones(len(boxes), dtype=bool)
        # cells off the grid are clamped to its edge, as the height samples are
        r_lo = np.clip(boxes[:, 0], 0, self.rows - 1)
        r_hi = np.clip(boxes[:, 1] - 1, 0, self.rows - 1)
        c_lo = np.clip(boxes[:, 2], 0, self.cols - 1)
        c_hi = np.clip(boxes[:, 3] - 1, 0, self.cols - 1)
        span = int(max(np.max(r_hi - r_lo), np.max(c_hi - c_lo)))
        ticks = np.unique(np.append(np.arange(0, span + 1, max(1, side - 1)), span))
        for ti in ticks:
            rr = np.minimum(r_lo + ti, r_hi)
            for tj in ticks:
                cc = np.minimum(c_lo + tj, c_hi)
                inside = np.zeros(len(boxes), dtype=bool)
                for a, b, c, e in self.filled:
                    inside |= (rr >= a) & (rr < b) & (cc >= c) & (cc < e)
                covered &= inside
        return bool(covered.all())
