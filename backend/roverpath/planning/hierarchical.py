"""Coarse-to-fine planning for maps too large for the exact sweep (docs/planning.md).

1. **Coarse level**: the DEM block-averaged by an integer factor f (a block with any nodata
   cell is nodata: unknown ground is never assumed flat), cells f·d. The exact sweep and the
   candidate grouping run there, with the same rover and sweep.
2. **Corridor**: every full-resolution cell within ``radius`` cells of a coarse candidate's
   blocks, rounded out to whole tiles of :data:`TILE` × :data:`TILE` cells. Features are
   computed for those tiles only (each with the real ground around it, so a corridor cell's
   features are the full map's), and Eq. (4)'s N_* are the maxima over the corridor's open
   edges.
3. **Refinement**: each candidate's least-cost path at full resolution inside the corridor
   (Dijkstra, start to goal), for the weights of its representative's middle sweep point.
   A candidate with no path inside the corridor is retried with the corridor twice as wide,
   up to :data:`MAX_WIDENINGS` times, and otherwise dropped; the result says which.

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
    feature_pad_cells,
    footprint_stencil,
    map_window,
    window_features,
)
from roverpath.planning.grid_search import GridSearch
from roverpath.planning.lattice import Lattice, max_length_kernel, planar_lengths
from roverpath.rover import Rover
from roverpath.terrain.model import Terrain

#: Side of the corridor's tiles, cells.
TILE = 64
#: The coarse level aims at this many cells a side (the factor is the smallest that gets there).
COARSE_SIDE_CELLS = 1024
#: A coarse level with fewer cells a side than this is not built (the map is planned exactly).
MIN_COARSE_SIDE_CELLS = 16
#: Times a corridor that holds no path for a candidate is doubled in width before giving up.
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


def corridor_tiles(
    paths: list[NDArray[np.int64]], factor: int, radius: int, shape: tuple[int, int]
) -> NDArray[np.bool_]:
    """``(tiles down, tiles across)`` True for each tile within ``radius`` cells of a block of
    one of the coarse ``paths`` (coarse [row, col] nodes)."""
    rows, cols = shape
    nt_r, nt_c = math.ceil(rows / TILE), math.ceil(cols / TILE)
    mask = np.zeros((nt_r, nt_c), dtype=bool)
    for nodes in paths:
        # consecutive coarse nodes are neighbours: the blocks of both cover the step
        r0 = np.clip(nodes[:, 0] * factor - radius, 0, rows - 1) // TILE
        r1 = np.clip(nodes[:, 0] * factor + factor - 1 + radius, 0, rows - 1) // TILE
        c0 = np.clip(nodes[:, 1] * factor - radius, 0, cols - 1) // TILE
        c1 = np.clip(nodes[:, 1] * factor + factor - 1 + radius, 0, cols - 1) // TILE
        for a, b, c, d in zip(r0, r1, c0, c1, strict=True):
            mask[a : b + 1, c : d + 1] = True
    return mask


def build_corridor(
    terrain: Terrain, rover: Rover, mask: NDArray[np.bool_], radius: int
) -> Corridor:
    """Features of the tiles in ``mask`` (float32), packed into a tiled :class:`Lattice`.

    Runs of neighbouring tiles in a tile row are computed as one window, with the ground
    around it, by :func:`~roverpath.planning.features.window_features`: the same numbers as
    the whole map's features.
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
    for tr in range(mask.shape[0]):
        present = np.flatnonzero(mask[tr])
        if len(present) == 0:
            continue
        # runs of consecutive tile columns
        breaks = np.flatnonzero(np.diff(present) > 1)
        for run in np.split(present, breaks + 1):
            r0, c0 = tr * TILE, int(run[0]) * TILE
            r1, c1 = r0 + TILE, (int(run[-1]) + 1) * TILE
            window = map_window(z64, r0 - pad, r1 + pad, c0 - pad, c1 + pad)
            rough, roll, pitch, ok = window_features(window, pad, z_ref, rover, d, np.float32)
            inner = window[pad:-pad, pad:-pad]
            for i, tc in enumerate(run):
                s = slot[tr, tc]
                cs = slice(i * TILE, (i + 1) * TILE)
                for o in range(4):
                    feats[s, :, :, 3 * o] = rough[o][:, cs]
                    feats[s, :, :, 3 * o + 1] = roll[o][:, cs]
                    feats[s, :, :, 3 * o + 2] = pitch[o][:, cs]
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
        length_factor=np.ones((1, 4), dtype=np.float32),
        has_factor=False,
        planar_m=planar_lengths(d),
    )
    return Corridor(
        lattice=lattice,
        normalisation=corridor_normalisation(lattice),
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
