"""Edge features of the planning graph: roughness (Eq. 1), roll and pitch (Eq. 2), length (Eq. 3).

Nodes are DEM cells; each connects to its 8 neighbours (paper §2, Fig. 1). The features of edge
i→j depend on the terrain around node n_i and on the heading n_i→n_j only, so they are computed
once per terrain and rover, for every node at once, one heading at a time: a heading's rover
footprint is the same stencil of offsets at every node, and bilinear interpolation at a fixed
offset is a fixed linear combination of four shifted copies of the DEM. No per-edge Python loop.

Definitions, where the paper leaves them open (docs/planning.md):

* Footprint R_ij: the rectangle (wheelbase + wheel diameter) × (track + wheel width) centred on
  n_i, long axis along the heading, sampled by bilinear interpolation on a regular grid of
  ``n_long × n_lat`` points (at least 3×3, spacing at most one cell).
* B_ij (Eq. 1): the standard deviation of those sampled elevations.
* Roll and pitch (Eq. 2): elevations at the four wheel contact points (±wheelbase/2 along the
  heading, ±track/2 across). Each plane through three of them has slope g_u along the heading and
  g_v across it; a rover resting on it has pitch atan|g_u| and roll asin(|g_v| / √(1+g_u²+g_v²))
  (the Z-Y-X Euler angles of the plane's normal). The index is the largest magnitude over the
  four planes. Through three of the corners g_u is the left or the right side's slope and g_v
  the front or the rear axle's, so the largest pitch uses the larger |g_u| and the largest roll
  the larger |g_v| with the smaller |g_u|.
* L_ij (Eq. 3): the 3-D distance between the two cell centres.

Because the footprint is symmetric about n_i, heading k and its opposite k+4 share B, roll and
pitch; only their lengths differ in sign of dz, and not in value. So four orientations are
computed and shared by the eight headings.

Ground off the map is unknown, like nodata: an edge whose footprint, contact points or end cells
reach off the map or touch nodata is blocked, as is one whose roll or pitch exceeds the rover's
inclination threshold (Eq. 4's infinite weight). So the rover keeps half its footprint's length
from the map's edge. (Extending the border values instead would make the edges look flat and
smooth, and the planner would hug them.)
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from roverpath.rover import Rover
from roverpath.terrain.model import Terrain

#: The eight headings as (d_row, d_col), counter-clockwise from east. Heading k+4 is opposite k.
HEADINGS: tuple[tuple[int, int], ...] = (
    (0, 1),  # E
    (-1, 1),  # NE
    (-1, 0),  # N
    (-1, -1),  # NW
    (0, -1),  # W
    (1, -1),  # SW
    (1, 0),  # S
    (1, 1),  # SE
)
HEADING_NAMES = ("E", "NE", "N", "NW", "W", "SW", "S", "SE")


@dataclass(frozen=True, eq=False)
class EdgeFeatures:
    """Per-node, per-heading features of one terrain and rover.

    The footprint features are stored, indexed ``[orientation, row, col]`` (orientation =
    heading mod 4); the length and traversability of the eight headings are not: traversability
    is one bit per heading (``open_bits``) and the length L_ij is recomputed where it is used
    from the two cells' elevations (:attr:`length_m` tabulates it for the readable reference
    and the tests; the compiled searches form it per edge, :mod:`roverpath.planning.lattice`).

    Attributes:
        roughness_m: ``(4, rows, cols)`` B_ij of Eq. (1), metres; NaN where the footprint
            touches nodata.
        roll_rad, pitch_rad: ``(4, rows, cols)`` Θx, Θy of Eq. (2), radians, magnitudes.
        open_bits: ``(rows, cols)`` uint8, bit k set where the edge of heading k exists and is
            not blocked.
        elevation_m: ``(rows, cols)`` float64 DEM the lengths come from (the terrain's own).
        resolution_m: cell size d.
        length_factor: ``(4, rows, cols)`` footprint-mean soil effort factor multiplying every
            length (:func:`with_soil_effort`), or None.
        max_inclination_rad: the threshold that blocked edges.
        n_long, n_lat: footprint samples along and across the heading.
        packed: ``(rows, cols, 4, 3)`` node-major storage whose views the three footprint
            arrays are (orientation, then roughness, roll, pitch), or None: the compiled
            searches read a node's twelve values from one cache line.
    """

    roughness_m: NDArray[np.floating]
    roll_rad: NDArray[np.floating]
    pitch_rad: NDArray[np.floating]
    open_bits: NDArray[np.uint8]
    elevation_m: NDArray[np.float64]
    resolution_m: float
    max_inclination_rad: float
    n_long: int
    n_lat: int
    length_factor: NDArray[np.floating] | None = None
    packed: NDArray[np.floating] | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.open_bits.shape[0]), int(self.open_bits.shape[1]))

    @property
    def dtype(self) -> type[np.floating]:
        return self.roughness_m.dtype.type

    @cached_property
    def traversable(self) -> NDArray[np.bool_]:
        """``(8, rows, cols)`` True where the edge exists and is not blocked (unpacked bits)."""
        return np.stack([(self.open_bits >> k) & 1 for k in range(8)]).astype(bool)

    @cached_property
    def length_m(self) -> NDArray[np.floating]:
        """``(8, rows, cols)`` L_ij of Eq. (3), metres (times the soil factor on open edges,
        with a soil map); NaN where n_j is off the map or nodata. Tabulated on first use."""
        rows, cols = self.shape
        dtype = self.dtype
        length = np.full((8, rows, cols), np.nan, dtype=dtype)
        z64 = self.elevation_m
        for k, (d_row, d_col) in enumerate(HEADINGS):
            src, dst = _src_dst(rows, cols, d_row, d_col)
            dz = z64[dst] - z64[src]
            planar = self.resolution_m * math.hypot(d_row, d_col)
            length[k][src] = np.sqrt(planar * planar + dz * dz)
        if self.length_factor is not None:
            scaled = length * np.concatenate([self.length_factor, self.length_factor])
            length = np.where(self.traversable, scaled, length)
        return length

    def normalisation(self) -> dict[str, float]:
        """N_B, N_θx, N_θy, N_L of Eq. (4): map maxima over traversable edges (1 if none > 0)."""
        from roverpath.planning.lattice import max_open_length

        out: dict[str, float] = {}
        for name, values in (
            ("roughness", self.roughness_m),
            ("roll", self.roll_rad),
            ("pitch", self.pitch_rad),
        ):
            top = 0.0
            for o in range(4):
                ok = ((self.open_bits >> o) & 1) | ((self.open_bits >> (o + 4)) & 1)
                if ok.any():
                    top = max(top, float(np.max(values[o][ok.astype(bool)])))
            out[name] = top if top > 0 else 1.0
        top = max_open_length(self)
        out["length"] = top if top > 0 else 1.0
        return out


def _src_dst(
    rows: int, cols: int, d_row: int, d_col: int
) -> tuple[tuple[slice, slice], tuple[slice, slice]]:
    """Slices of the source cells whose neighbour (row + d_row, col + d_col) is on the map,
    and of those neighbours."""
    src = (
        slice(max(0, -d_row), rows - max(0, d_row)),
        slice(max(0, -d_col), cols - max(0, d_col)),
    )
    dst = (
        slice(max(0, d_row), rows - max(0, -d_row)),
        slice(max(0, d_col), cols - max(0, -d_col)),
    )
    return src, dst


def footprint_stencil(rover: Rover, resolution_m: float) -> tuple[NDArray[np.float64], int, int]:
    """Sample offsets of R_ij in the heading frame: ``(n_long·n_lat, 2)`` (along, across) m."""
    length = rover.footprint_length_m
    width = rover.footprint_width_m
    n_long = max(3, math.ceil(length / resolution_m - 1e-9) + 1)
    n_lat = max(3, math.ceil(width / resolution_m - 1e-9) + 1)
    along = np.linspace(-0.5 * length, 0.5 * length, n_long)
    across = np.linspace(-0.5 * width, 0.5 * width, n_lat)
    grid = np.stack(np.meshgrid(along, across, indexing="ij"), axis=-1).reshape(-1, 2)
    return grid, n_long, n_lat


def contact_points(rover: Rover) -> NDArray[np.float64]:
    """Wheel contact points (front-left, front-right, rear-left, rear-right), heading frame, m."""
    a = 0.5 * rover.wheelbase_m
    w = 0.5 * rover.track_m
    return np.array([[a, w], [a, -w], [-a, w], [-a, -w]])


def heading_frame_to_cells(
    offsets_m: NDArray[np.float64], heading: int, resolution_m: float
) -> NDArray[np.float64]:
    """Turn (along, across) offsets in metres into (d_row, d_col) offsets in cells."""
    d_row, d_col = HEADINGS[heading]
    ux, uy = float(d_col), float(-d_row)  # heading in the DEM frame (x east, y north)
    norm = math.hypot(ux, uy)
    ux, uy = ux / norm, uy / norm
    vx, vy = -uy, ux  # across = to the left of the heading
    dx = offsets_m[:, 0] * ux + offsets_m[:, 1] * vx
    dy = offsets_m[:, 0] * uy + offsets_m[:, 1] * vy
    return np.stack([-dy / resolution_m, dx / resolution_m], axis=1)


class _ShiftedSampler:
    """Bilinear samples of a padded DEM at one fixed (d_row, d_col) offset for every cell.

    ``padded`` is the grid with ``pad`` cells added on every side: NaN off the map (unknown
    ground, like nodata), or real elevations where the grid is a window of a larger map.
    """

    def __init__(self, padded: NDArray[np.floating], pad: int) -> None:
        self.rows = padded.shape[0] - 2 * pad
        self.cols = padded.shape[1] - 2 * pad
        self.pad = pad
        self.padded = padded

    @classmethod
    def of_map(cls, elevation: NDArray[np.floating], pad: int) -> _ShiftedSampler:
        """A sampler of a whole map, NaN beyond its edges."""
        return cls(np.pad(elevation, pad, mode="constant", constant_values=np.nan), pad)

    def window(self, d_row: int, d_col: int) -> NDArray[np.floating]:
        r0 = self.pad + d_row
        c0 = self.pad + d_col
        return self.padded[r0 : r0 + self.rows, c0 : c0 + self.cols]

    def sample(self, d_row: float, d_col: float) -> NDArray[np.floating]:
        r0 = math.floor(d_row)
        c0 = math.floor(d_col)
        fr = d_row - r0
        fc = d_col - c0
        dtype = self.padded.dtype
        out: NDArray[np.floating] | None = None
        for dr, dc, weight in (
            (0, 0, (1 - fr) * (1 - fc)),
            (0, 1, (1 - fr) * fc),
            (1, 0, fr * (1 - fc)),
            (1, 1, fr * fc),
        ):
            if weight < 1e-12:  # a zero-weight corner must not spread its NaN
                continue
            term = self.window(r0 + dr, c0 + dc) * dtype.type(weight)
            out = term if out is None else out + term
        assert out is not None
        return out


#: Rows of the map whose features are computed at once: bounds the temporaries (a few float32
#: arrays of the stripe) and keeps them in cache. The result does not depend on it (tested).
STRIPE_ROWS = 256


def feature_pad_cells(rover: Rover, resolution_m: float) -> int:
    """Cells of real ground (or NaN) a window needs around the cells whose features it gives."""
    stencil, _, _ = footprint_stencil(rover, resolution_m)
    corners = contact_points(rover)
    reach = max(float(np.max(np.abs(stencil))), float(np.max(np.abs(corners)))) / resolution_m
    return math.ceil(reach) + 2


def map_window(
    z64: NDArray[np.float64], row0: int, row1: int, col0: int, col1: int
) -> NDArray[np.float64]:
    """Rows ``row0:row1`` and columns ``col0:col1`` of ``z64``, NaN where they leave the map."""
    rows, cols = z64.shape
    out = np.full((row1 - row0, col1 - col0), np.nan)
    r_a, r_b = max(row0, 0), min(row1, rows)
    c_a, c_b = max(col0, 0), min(col1, cols)
    if r_a < r_b and c_a < c_b:
        out[r_a - row0 : r_b - row0, c_a - col0 : c_b - col0] = z64[r_a:r_b, c_a:c_b]
    return out


def window_features(
    window_m: NDArray[np.float64],
    pad: int,
    z_ref_m: float,
    rover: Rover,
    resolution_m: float,
    dtype: type[np.floating],
) -> tuple[NDArray[np.floating], NDArray[np.floating], NDArray[np.floating], NDArray[np.uint8]]:
    """(roughness, roll, pitch, open_bits) of the inner cells of a window with ``pad`` cells of
    surrounding ground (NaN off the map): the body of :func:`compute_edge_features`, which
    calls it stripe by stripe, as the corridor refinement does tile by tile."""
    d = resolution_m
    finite = np.isfinite(window_m)
    z = (window_m - z_ref_m).astype(dtype)
    stencil, _, _ = footprint_stencil(rover, d)
    corners = contact_points(rover)
    sampler = _ShiftedSampler(z, pad)
    rows, cols = sampler.rows, sampler.cols
    z_in = sampler.window(0, 0)
    roughness = np.empty((4, rows, cols), dtype=dtype)
    roll = np.empty((4, rows, cols), dtype=dtype)
    pitch = np.empty((4, rows, cols), dtype=dtype)
    for k in range(4):
        total = np.zeros((rows, cols), dtype=dtype)
        total_sq = np.zeros((rows, cols), dtype=dtype)
        for d_row, d_col in heading_frame_to_cells(stencil, k, d):
            s = sampler.sample(d_row, d_col) - z_in  # relative to the node: no cancellation
            total += s
            total_sq += s * s
        n = dtype(len(stencil))
        mean = total / n
        variance = np.maximum(total_sq / n - mean * mean, dtype(0))
        roughness[k] = np.sqrt(variance)

        z_fl, z_fr, z_rl, z_rr = (
            sampler.sample(d_row, d_col) for d_row, d_col in heading_frame_to_cells(corners, k, d)
        )
        wheelbase = dtype(rover.wheelbase_m)
        track = dtype(rover.track_m)
        g_u_left = np.abs(z_fl - z_rl) / wheelbase
        g_u_right = np.abs(z_fr - z_rr) / wheelbase
        g_v_front = np.abs(z_fl - z_fr) / track
        g_v_rear = np.abs(z_rl - z_rr) / track
        g_u_max = np.maximum(g_u_left, g_u_right)
        g_u_min = np.minimum(g_u_left, g_u_right)
        g_v_max = np.maximum(g_v_front, g_v_rear)
        pitch[k] = np.arctan(g_u_max)
        roll[k] = np.arctan2(g_v_max, np.sqrt(1 + g_u_min * g_u_min))

    bits = np.zeros((rows, cols), dtype=np.uint8)
    threshold = math.radians(rover.max_inclination_deg)
    finite_in = finite[pad : pad + rows, pad : pad + cols]
    for k, (d_row, d_col) in enumerate(HEADINGS):
        o = k % 4
        finite_dst = finite[pad + d_row : pad + d_row + rows, pad + d_col : pad + d_col + cols]
        ok = (
            finite_in
            & finite_dst
            & np.isfinite(roughness[o])
            & (roll[o] <= threshold)
            & (pitch[o] <= threshold)
        )
        bits |= ok.astype(np.uint8) << np.uint8(k)
    return roughness, roll, pitch, bits


def compute_edge_features(
    terrain: Terrain,
    rover: Rover,
    *,
    dtype: type[np.floating] = np.float32,
    stripe_rows: int = STRIPE_ROWS,
    threads: int = 2,
) -> EdgeFeatures:
    """Features of every edge of ``terrain`` for ``rover``.

    ``dtype`` is the storage type; float32 halves the memory of large maps and is held to the
    float64 result by the tests (same optimal paths). Elevations are referred to the map's mean
    and then to each node's own elevation before sampling, so float32 keeps millimetres on DEMs
    at kilometres of altitude. The map is done ``stripe_rows`` rows at a time, each stripe
    with the ground around it, ``threads`` stripes at once, so the temporaries are a few
    stripes' worth; neither changes a number (tested).
    """
    d = terrain.resolution_m
    rows, cols = terrain.shape
    z64 = terrain.elevation_m
    z_ref = float(np.nanmean(z64))
    _, n_long, n_lat = footprint_stencil(rover, d)
    pad = feature_pad_cells(rover, d)
    packed = np.empty((rows, cols, 4, 3), dtype=dtype)
    roughness, roll, pitch = (packed[:, :, :, i].transpose(2, 0, 1) for i in range(3))
    bits = np.empty((rows, cols), dtype=np.uint8)

    def stripe(r0: int) -> None:
        r1 = min(rows, r0 + stripe_rows)
        window = map_window(z64, r0 - pad, r1 + pad, -pad, cols + pad)
        b, ro, pi, ok = window_features(window, pad, z_ref, rover, d, dtype)
        roughness[:, r0:r1], roll[:, r0:r1], pitch[:, r0:r1], bits[r0:r1] = b, ro, pi, ok

    starts = range(0, rows, stripe_rows)
    if threads > 1 and len(starts) > 1:
        # numpy releases the GIL in the array operations: stripes run side by side
        with ThreadPoolExecutor(max_workers=threads) as pool:
            list(pool.map(stripe, starts))
    else:
        for r0 in starts:
            stripe(r0)
    return EdgeFeatures(
        roughness_m=roughness,
        roll_rad=roll,
        pitch_rad=pitch,
        open_bits=bits,
        elevation_m=z64,
        resolution_m=d,
        max_inclination_rad=math.radians(rover.max_inclination_deg),
        n_long=n_long,
        n_lat=n_lat,
        packed=packed,
    )


def footprint_mean(
    values: NDArray[np.floating], rover: Rover, resolution_m: float, dtype: type[np.floating]
) -> NDArray[np.floating]:
    """``(4, rows, cols)``: the mean over each orientation's footprint R_ij of a per-cell field,
    sampled at the footprint's stencil points by bilinear interpolation (NaN off the map).

    Bilinear, as the elevations are, rather than nearest-cell: stencil points that fall exactly
    between two cells then weigh both alike, so a soil map mirrored about a row gives mirrored
    costs (nearest-cell rounding would favour one side).
    """
    stencil, _, _ = footprint_stencil(rover, resolution_m)
    reach = float(np.max(np.abs(stencil))) / resolution_m
    sampler = _ShiftedSampler.of_map(np.asarray(values, dtype=dtype), pad=math.ceil(reach) + 2)
    out = np.empty((4, *values.shape), dtype=dtype)
    for k in range(4):
        total = np.zeros(values.shape, dtype=dtype)
        for d_row, d_col in heading_frame_to_cells(stencil, k, resolution_m):
            total += sampler.sample(d_row, d_col)
        out[k] = total / dtype(len(stencil))
    return out


def with_soil_effort(
    features: EdgeFeatures,
    rover: Rover,
    resolution_m: float,
    factor: NDArray[np.float64],
    blocked: NDArray[np.bool_],
) -> EdgeFeatures:
    """``features`` with the soil map applied (docs/planning.md, "Spatially varying soil").

    ``factor`` ``(rows, cols)`` is the effort factor of each cell's soil and ``blocked`` marks
    cells of an impassable soil. The length of edge i→j becomes the effort-equivalent length
    L_ij·f̄_ij, f̄ the mean factor over the edge's footprint R_ij; an edge whose footprint
    samples touch a blocked cell (a non-zero bilinear weight) or whose end cell is blocked is
    blocked. Roughness, roll and pitch are unchanged.
    """
    dtype = features.dtype
    rows, cols = blocked.shape
    f = np.where(blocked, 1.0, factor)
    f_mean = footprint_mean(f, rover, resolution_m, dtype)
    touches = footprint_mean(blocked.astype(dtype), rover, resolution_m, dtype) > 0
    bits = features.open_bits.copy()
    for k, (d_row, d_col) in enumerate(HEADINGS):
        o = k % 4
        src, dst = _src_dst(rows, cols, d_row, d_col)
        ok = ~blocked[src] & ~blocked[dst] & ~touches[o][src]
        bits[src] &= np.where(ok, np.uint8(0xFF), np.uint8(0xFF ^ (1 << k)))
    # NaN factors (footprints off the map) only ever meet edges that are blocked already
    return replace(features, open_bits=bits, length_factor=f_mean)
