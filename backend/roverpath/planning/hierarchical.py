"""Coarse-to-fine planning for maps too large for the exact sweep (docs/planning.md).

1. **Coarse level**: the DEM block-averaged by an integer factor f (a block with any nodata
   cell is nodata: unknown ground is never assumed flat), cells f·d; a soil map takes the
   costliest class of each block (:func:`block_soil`). The exact sweep runs there, with the
   same rover and sweep.
2. **Corridor**: every full-resolution cell within ``radius`` cells of a block of a coarse
   path, rounded out to whole tiles of :data:`TILE` × :data:`TILE` cells. Features (and the
   soil's effort factors) are computed for those tiles only, each with the real ground around
   it, so a corridor cell's features are the full map's. Eq. (4)'s N_* are the whole map's
   (:func:`map_normalisation`, stripe by stripe) or the maxima over the corridor's open edges.
3. **Refinement**: the corridor is a :class:`~roverpath.planning.sweep.TiledGraph`, on which
   the planner (:mod:`roverpath.planning.coarse_to_fine`) runs the whole weight sweep;
   :func:`refine` is one least-cost search in it.

The refined paths are exact for the corridor's graph; how far they are from the full map's
optimum is measured by ``python -m bench scale`` (docs/planning.md, "Planning at scale").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from roverpath.planning.features import (
    HEADINGS,
    _ShiftedSampler,
    feature_pad_cells,
    footprint_stencil,
    heading_frame_to_cells,
    map_window,
    window_features,
)
from roverpath.planning.graph import TIE_BREAK_LENGTH_WEIGHT
from roverpath.planning.grid_search import GridSearch
from roverpath.planning.lattice import Lattice, max_length_kernel, planar_lengths
from roverpath.planning.soil_cost import SoilCost
from roverpath.rover import Rover
from roverpath.terrain.model import Terrain
from roverpath.terrain.soil_map import SoilMap

#: Side of the corridor's tiles, cells.
TILE = 64
#: The coarse level aims at this many cells a side (the factor is the smallest that gets there).
COARSE_SIDE_CELLS = 1024
#: A coarse level with fewer cells a side than this is not built (the map is planned exactly).
MIN_COARSE_SIDE_CELLS = 16
#: Times the corridor is widened (no path inside it, or a sweep path along its edge).
MAX_WIDENINGS = 2


def coarse_factor_for(shape: tuple[int, int]) -> int:
    """The block size of the coarse level: the smallest ≥ 2 that brings the longer side to
    :data:`COARSE_SIDE_CELLS` or fewer."""
    return max(2, math.ceil(max(shape) / COARSE_SIDE_CELLS))


def corridor_radius_for(factor: int) -> int:
    """Half-width of the corridor, full-resolution cells: three coarse cells, at least 12."""
    return max(3 * factor, 12)


def block_mean(terrain: Terrain, factor: int) -> Terrain:
    """The terrain averaged over ``factor × factor`` blocks (partial blocks at the south and
    east edges average what they hold); a block with any nodata is nodata."""
    z = terrain.elevation_m
    rows, cols = z.shape
    rb, cb = math.ceil(rows / factor), math.ceil(cols / factor)
    total = np.zeros((rb, cb))
    count = np.zeros((rb, cb))
    for i in range(factor):
        for j in range(factor):
            part = z[i::factor, j::factor]
            total[: part.shape[0], : part.shape[1]] += part  # NaN spreads: nodata blocks
            count[: part.shape[0], : part.shape[1]] += 1
    coarse = total / count
    return Terrain(
        elevation_m=coarse,
        resolution_m=terrain.resolution_m * factor,
        source_format=terrain.source_format,
        metadata={"coarse_factor": factor},
    )


def coarse_node(node: tuple[int, int], factor: int) -> tuple[int, int]:
    return node[0] // factor, node[1] // factor


def coarse_to_fine_nodes(
    nodes: NDArray[np.int64], factor: int, shape: tuple[int, int]
) -> NDArray[np.int64]:
    """Full-resolution cell at (or next to) the centre of each coarse block."""
    out = nodes * factor + factor // 2
    out[:, 0] = np.minimum(out[:, 0], shape[0] - 1)
    out[:, 1] = np.minimum(out[:, 1], shape[1] - 1)
    return out


@dataclass(frozen=True, eq=False)
class Corridor:
    """The full-resolution tiles around the coarse candidates, as a searchable lattice."""

    lattice: Lattice
    normalisation: dict[str, float]
    radius_cells: int
    tiles: int
    n_long: int
    n_lat: int
    max_inclination_rad: float
    extra: dict[str, float] = field(default_factory=dict)

    @property
    def cells(self) -> int:
        return self.lattice.n_nodes

    @property
    def n_nodes(self) -> int:
        return self.lattice.n_nodes

    def node(self, rc: tuple[int, int]) -> int:
        """Lattice node of map cell ``rc`` (−1 outside the corridor)."""
        return int(self.lattice.node_of(np.array([rc[0]]), np.array([rc[1]]))[0])

    def path_feature_sums(self, nodes: NDArray[np.int64]) -> NDArray[np.float64]:
        """:func:`path_sums` (the sweep's :class:`~roverpath.planning.sweep.TiledGraph`)."""
        return path_sums(self, nodes)

    def path_cost(self, nodes: NDArray[np.int64], weight_vector: NDArray[np.float64]) -> float:
        """C(p) of Eq. (4) with the tie-break term (``PlanningGraph.path_cost``)."""
        w = np.asarray(weight_vector, dtype=np.float64).copy()
        w[3] += TIE_BREAK_LENGTH_WEIGHT
        return float(path_sums(self, nodes) @ w)

    def terrain_index(self, nodes: NDArray[np.int64]) -> dict[str, float]:
        return path_terrain_index(self, nodes)


def tile_grid_shape(shape: tuple[int, int]) -> tuple[int, int]:
    """``(tiles down, tiles across)`` of a map of ``shape`` cells."""
    return math.ceil(shape[0] / TILE), math.ceil(shape[1] / TILE)


def corridor_tiles(
    paths: list[NDArray[np.int64]], factor: int, radius: int, shape: tuple[int, int]
) -> NDArray[np.bool_]:
    """``(tiles down, tiles across)`` True for each tile within ``radius`` cells of a block of
    one of the coarse ``paths`` (coarse [row, col] nodes)."""
    rows, cols = shape
    mask = np.zeros(tile_grid_shape(shape), dtype=bool)
    for nodes in paths:
        # consecutive coarse nodes are neighbours: the blocks of both cover the step
        r0 = np.clip(nodes[:, 0] * factor - radius, 0, rows - 1) // TILE
        r1 = np.clip(nodes[:, 0] * factor + factor - 1 + radius, 0, rows - 1) // TILE
        c0 = np.clip(nodes[:, 1] * factor - radius, 0, cols - 1) // TILE
        c1 = np.clip(nodes[:, 1] * factor + factor - 1 + radius, 0, cols - 1) // TILE
        for a, b, c, d in zip(r0, r1, c0, c1, strict=True):
            mask[a : b + 1, c : d + 1] = True
    return mask


@dataclass(frozen=True, eq=False)
class SoilLayer:
    """A soil map as the corridor reads it: each cell's effort factor and whether its soil is
    impassable (``_apply_soil_map`` of the planner, by class row).

    Attributes:
        rows_of: ``(rows, cols)`` uint8 row of each cell's class (``SoilMap.table``).
        factor_of: ``(classes,)`` effort factor of each row (1 where impassable).
        blocked_of: ``(classes,)`` True where the row's soil is impassable.
    """

    rows_of: NDArray[np.uint8]
    factor_of: NDArray[np.float64]
    blocked_of: NDArray[np.bool_]

    def window(
        self, row0: int, row1: int, col0: int, col1: int
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """(factor, blocked) of rows ``row0:row1``, columns ``col0:col1``: NaN and False
        where the window leaves the map (as the whole map's padding is)."""
        rows, cols = self.rows_of.shape
        factor = np.full((row1 - row0, col1 - col0), np.nan)
        blocked = np.zeros((row1 - row0, col1 - col0), dtype=bool)
        r_a, r_b = max(row0, 0), min(row1, rows)
        c_a, c_b = max(col0, 0), min(col1, cols)
        if r_a < r_b and c_a < c_b:
            ids = self.rows_of[r_a:r_b, c_a:c_b]
            inner = (slice(r_a - row0, r_b - row0), slice(c_a - col0, c_b - col0))
            factor[inner] = self.factor_of[ids]
            blocked[inner] = self.blocked_of[ids]
        return factor, blocked


def window_soil_effort(
    factor_m: NDArray[np.float64],
    blocked: NDArray[np.bool_],
    pad: int,
    rover: Rover,
    resolution_m: float,
    dtype: type[np.floating],
) -> tuple[NDArray[np.floating], NDArray[np.uint8]]:
    """(footprint-mean factor ``(4, rows, cols)``, mask of the open bits the soil keeps) of a
    window's inner cells, ``pad`` cells of soil around them: the window form of
    :func:`~roverpath.planning.features.with_soil_effort`, tested equal to it."""
    stencil, _, _ = footprint_stencil(rover, resolution_m)
    f = _ShiftedSampler(np.where(blocked, 1.0, factor_m).astype(dtype), pad)
    b = _ShiftedSampler(np.where(np.isnan(factor_m), np.nan, blocked).astype(dtype), pad)
    rows, cols = f.rows, f.cols
    f_mean = np.empty((4, rows, cols), dtype=dtype)
    touches = np.empty((4, rows, cols), dtype=bool)
    for k in range(4):
        total = np.zeros((rows, cols), dtype=dtype)
        hit = np.zeros((rows, cols), dtype=dtype)
        for d_row, d_col in heading_frame_to_cells(stencil, k, resolution_m):
            total += f.sample(d_row, d_col)
            hit += b.sample(d_row, d_col)
        f_mean[k] = total / dtype(len(stencil))
        touches[k] = hit / dtype(len(stencil)) > 0
    keep = np.full((rows, cols), 0xFF, dtype=np.uint8)
    blocked_in = blocked[pad : pad + rows, pad : pad + cols]
    for k, (d_row, d_col) in enumerate(HEADINGS):
        blocked_dst = blocked[pad + d_row : pad + d_row + rows, pad + d_col : pad + d_col + cols]
        ok = ~blocked_in & ~blocked_dst & ~touches[k % 4]
        keep &= np.where(ok, np.uint8(0xFF), np.uint8(0xFF ^ (1 << k)))
    return f_mean, keep


def _window_layers(
    z64: NDArray[np.float64],
    soil: SoilLayer | None,
    rows: tuple[int, int],
    cols: tuple[int, int],
    pad: int,
    z_ref_m: float,
    rover: Rover,
    resolution_m: float,
) -> tuple[tuple, NDArray[np.float64], NDArray[np.floating] | None]:
    """Features of the cells ``rows[0]:rows[1]``, ``cols[0]:cols[1]`` with the real ground
    (and soil) around them: ((roughness, roll, pitch, open bits), their elevations, the
    footprint-mean soil factor or None), float32."""
    (r0, r1), (c0, c1) = rows, cols
    window = map_window(z64, r0 - pad, r1 + pad, c0 - pad, c1 + pad)
    rough, roll, pitch, ok = window_features(window, pad, z_ref_m, rover, resolution_m, np.float32)
    factor = None
    if soil is not None:
        f, blocked = soil.window(r0 - pad, r1 + pad, c0 - pad, c1 + pad)
        factor, keep = window_soil_effort(f, blocked, pad, rover, resolution_m, np.float32)
        ok = ok & keep
    return (rough, roll, pitch, ok), window[pad:-pad, pad:-pad], factor


def map_normalisation(
    terrain: Terrain, rover: Rover, soil: SoilLayer | None = None, stripe_rows: int = 256
) -> dict[str, float]:
    """Eq. (4)'s N_* of the whole map (``EdgeFeatures.normalisation`` of the planner's
    features, the same numbers), computed stripe by stripe and kept as maxima only: the
    memory of a few stripes, the time of the whole map's features."""
    d = terrain.resolution_m
    rows, cols = terrain.shape
    z64 = terrain.elevation_m
    z_ref = float(np.nanmean(z64))
    pad = feature_pad_cells(rover, d)
    planar = planar_lengths(d)
    top = dict.fromkeys(("roughness", "roll", "pitch", "length"), 0.0)
    for r0 in range(0, rows, stripe_rows):
        r1 = min(rows, r0 + stripe_rows)
        (rough, roll, pitch, bits), _, factor = _window_layers(
            z64, soil, (r0, r1), (0, cols), pad, z_ref, rover, d
        )
        window = map_window(z64, r0 - 1, r1 + 1, -1, cols + 1)
        inner = window[1:-1, 1:-1]
        for o in range(4):
            ok = (((bits >> o) & 1) | ((bits >> (o + 4)) & 1)).astype(bool)
            for name, values in (("roughness", rough), ("roll", roll), ("pitch", pitch)):
                if ok.any():
                    top[name] = max(top[name], float(np.max(values[o][ok])))
        for k, (dr, dc) in enumerate(HEADINGS):
            ok = ((bits >> k) & 1).astype(bool)
            if not ok.any():
                continue
            dz = window[1 + dr : 1 + dr + (r1 - r0), 1 + dc : 1 + dc + cols] - inner
            length = np.sqrt(planar[k] * planar[k] + dz * dz).astype(np.float32)
            if factor is not None:
                length = length * factor[k % 4]
            top["length"] = max(top["length"], float(np.max(length[ok])))
    return {k: v if v > 0 else 1.0 for k, v in top.items()}


def build_corridor(
    terrain: Terrain,
    rover: Rover,
    mask: NDArray[np.bool_],
    radius: int,
    *,
    soil: SoilLayer | None = None,
    normalisation: dict[str, float] | None = None,
) -> Corridor:
    """Features of the tiles in ``mask`` (float32), packed into a tiled :class:`Lattice`.

    Runs of neighbouring tiles in a tile row are computed as one window, with the ground
    around it, by :func:`~roverpath.planning.features.window_features`: the same numbers as
    the whole map's features. With ``soil`` the lengths carry its footprint-mean effort factor
    and impassable soil closes edges, as the planner's soil map does. ``normalisation`` None:
    Eq. (4)'s N_* are the corridor's maxima (:func:`corridor_normalisation`).
    """
    d = terrain.resolution_m
    rows, cols = terrain.shape
    z64 = terrain.elevation_m
    z_ref = float(np.nanmean(z64))
    pad = feature_pad_cells(rover, d)
    _, n_long, n_lat = footprint_stencil(rover, d)
    slot = np.full(mask.shape, -1, dtype=np.int64)
    where = np.argwhere(mask)
    slot[where[:, 0], where[:, 1]] = np.arange(len(where))
    n_slots = len(where)
    per = TILE * TILE
    feats = np.zeros((n_slots, TILE, TILE, 12), dtype=np.float32)
    bits = np.zeros((n_slots, TILE, TILE), dtype=np.uint8)
    elev = np.full((n_slots, TILE, TILE), np.nan)
    length_factor = (
        np.ones((n_slots, TILE, TILE, 4), dtype=np.float32)
        if soil is not None
        else np.ones((1, 4), dtype=np.float32)
    )
    for tr in range(mask.shape[0]):
        present = np.flatnonzero(mask[tr])
        if len(present) == 0:
            continue
        # runs of consecutive tile columns
        breaks = np.flatnonzero(np.diff(present) > 1)
        for run in np.split(present, breaks + 1):
            r0, c0 = tr * TILE, int(run[0]) * TILE
            r1, c1 = r0 + TILE, (int(run[-1]) + 1) * TILE
            (rough, roll, pitch, ok), inner, factor = _window_layers(
                z64, soil, (r0, r1), (c0, c1), pad, z_ref, rover, d
            )
            for i, tc in enumerate(run):
                s = slot[tr, tc]
                cs = slice(i * TILE, (i + 1) * TILE)
                for o in range(4):
                    feats[s, :, :, 3 * o] = rough[o][:, cs]
                    feats[s, :, :, 3 * o + 1] = roll[o][:, cs]
                    feats[s, :, :, 3 * o + 2] = pitch[o][:, cs]
                    if factor is not None:
                        length_factor[s, :, :, o] = factor[o][:, cs]
                bits[s] = ok[:, cs]
                elev[s] = inner[:, cs]
    # cells of a tile beyond the map's south or east edge hold NaN and no open edge
    lattice = Lattice(
        rows=rows,
        cols=cols,
        tile_rows=TILE,
        tile_cols=TILE,
        tile_slot=slot,
        tile_row0=where[:, 0].astype(np.int64) * TILE,
        tile_col0=where[:, 1].astype(np.int64) * TILE,
        features=feats.reshape(n_slots * per, 12),
        open_bits=bits.reshape(n_slots * per),
        elevation_m=elev.reshape(n_slots * per),
        length_factor=length_factor.reshape(-1, 4),
        has_factor=soil is not None,
        planar_m=planar_lengths(d),
    )
    return Corridor(
        lattice=lattice,
        normalisation=normalisation or corridor_normalisation(lattice),
        radius_cells=radius,
        tiles=n_slots,
        n_long=n_long,
        n_lat=n_lat,
        max_inclination_rad=math.radians(rover.max_inclination_deg),
    )


def corridor_normalisation(lattice: Lattice) -> dict[str, float]:
    """Eq. (4)'s N_* over the lattice's open edges (as EdgeFeatures.normalisation does)."""
    bits = lattice.open_bits
    out: dict[str, float] = {}
    for j, name in enumerate(("roughness", "roll", "pitch")):
        top = 0.0
        for o in range(4):
            ok = (((bits >> o) & 1) | ((bits >> (o + 4)) & 1)).astype(bool)
            if ok.any():
                top = max(top, float(np.max(lattice.features[ok, 3 * o + j])))
        out[name] = top if top > 0 else 1.0
    top = float(max_length_kernel(lattice.geometry(), lattice.data()))
    out["length"] = top if top > 0 else 1.0
    return out


def refine(
    corridor: Corridor,
    start: tuple[int, int],
    goal: tuple[int, int],
    weight_vector: NDArray[np.float64],
) -> tuple[float, NDArray[np.int64]] | None:
    """Least-cost path start → goal inside the corridor for one weight set, or None."""
    lat = corridor.lattice
    s = int(lat.node_of(np.array([start[0]]), np.array([start[1]]))[0])
    g = int(lat.node_of(np.array([goal[0]]), np.array([goal[1]]))[0])
    if s < 0 or g < 0:
        return None
    search = GridSearch(
        None, weight_vector, np.zeros(4), lattice=lat, normalisation=corridor.normalisation
    )
    zeros = np.zeros(lat.n_nodes)
    return search.astar(0.0, s, g, zeros, zeros, 0.0, 0.0)


def path_sums(corridor: Corridor, nodes: NDArray[np.int64]) -> NDArray[np.float64]:
    """Σ of the normalised features over a path's edges (``PlanningGraph.path_feature_sums``
    on the corridor), FEATURES order."""
    lat = corridor.lattice
    idx = lat.node_of(nodes[:, 0], nodes[:, 1])
    step = nodes[1:] - nodes[:-1]
    heading = np.array([HEADINGS.index((int(a), int(b))) for a, b in step], dtype=np.int64)
    u = idx[:-1]
    o = heading % 4
    f = lat.features
    z = lat.elevation_m
    dz = z[idx[1:]] - z[u]
    planar = lat.planar_m[heading]
    length = np.sqrt(planar * planar + dz * dz).astype(np.float32)
    if lat.has_factor:
        length = length * lat.length_factor[u, o]
    n = corridor.normalisation
    return np.array(
        [
            np.sum(f[u, 3 * o], dtype=np.float64) / n["roughness"],
            np.sum(f[u, 3 * o + 1], dtype=np.float64) / n["roll"],
            np.sum(f[u, 3 * o + 2], dtype=np.float64) / n["pitch"],
            np.sum(length, dtype=np.float64) / n["length"],
        ]
    )


def path_terrain_index(corridor: Corridor, nodes: NDArray[np.int64]) -> dict[str, float]:
    """Static indices along the path (the planner's ``_terrain_index``, on the corridor)."""
    lat = corridor.lattice
    idx = lat.node_of(nodes[:, 0], nodes[:, 1])
    step = nodes[1:] - nodes[:-1]
    o = np.array([HEADINGS.index((int(a), int(b))) for a, b in step], dtype=np.int64) % 4
    f = lat.features
    rough = f[idx[:-1], 3 * o].astype(np.float64)
    return {
        "max_roughness_m": float(rough.max()),
        "mean_roughness_m": float(rough.mean()),
        "max_roll_deg": float(np.degrees(f[idx[:-1], 3 * o + 1].max())),
        "max_pitch_deg": float(np.degrees(f[idx[:-1], 3 * o + 2].max())),
    }


def touches_edge(corridor: Corridor, nodes: NDArray[np.int64]) -> bool:
    """Whether a path ``(n, 2)`` passes next to a cell of the map outside the corridor: there
    the corridor may be what keeps it from a cheaper route, so the planner widens it."""
    lat = corridor.lattice
    for dr, dc in HEADINGS:
        r, c = nodes[:, 0] + dr, nodes[:, 1] + dc
        on_map = (r >= 0) & (r < lat.rows) & (c >= 0) & (c < lat.cols)
        if np.any(lat.node_of(r[on_map], c[on_map]) < 0):
            return True
    return False


def soil_layer(soil_map: SoilMap, costs: dict[str, SoilCost]) -> SoilLayer:
    """The corridor's view of a soil map, from each soil's planning cost."""
    rows_of, names = soil_map.table()
    return SoilLayer(
        rows_of=rows_of,
        factor_of=np.array([costs[n].factor if costs[n].passable else 1.0 for n in names]),
        blocked_of=np.array([not costs[n].passable for n in names]),
    )


def block_soil(soil_map: SoilMap, factor: int, costs: dict[str, SoilCost]) -> SoilMap:
    """The soil map of the coarse level: each ``factor × factor`` block (partial blocks at the
    south and east edges: what they hold) takes the class of its costliest cell (the largest
    effort factor; an impassable soil's is infinite). So a block with any cell the rover
    cannot drive on is closed at the coarse level, as a block with any nodata is."""
    ids = sorted(soil_map.legend)
    severity = np.array([costs[soil_map.legend[i]].factor for i in ids])
    rank_of_id = np.zeros(max(ids) + 1, dtype=np.int16)
    rank_of_id[ids] = np.argsort(np.argsort(severity, kind="stable"), kind="stable")
    ranks = rank_of_id[soil_map.classes]
    rows, cols = ranks.shape
    rb, cb = math.ceil(rows / factor), math.ceil(cols / factor)
    padded = np.full((rb * factor, cb * factor), -1, dtype=np.int16)
    padded[:rows, :cols] = ranks
    worst = padded.reshape(rb, factor, cb, factor).max(axis=(1, 3))
    id_of_rank = np.empty(len(ids), dtype=np.uint8)
    id_of_rank[rank_of_id[ids]] = ids
    return SoilMap(
        classes=id_of_rank[worst],
        legend=dict(soil_map.legend),
        resolution_m=soil_map.resolution_m * factor,
    )
