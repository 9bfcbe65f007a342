"""The planning graph and the criteria function of Eq. (4).

The graph is built once per terrain and rover as a CSR matrix (scipy.sparse.csgraph's Dijkstra
is the engine); a weight set only changes its data array. Eq. (4) of the paper:

    C(p) = Σ_{edges of p} ( W_B·B/N_B + W_θx·Θx/N_θx + W_θy·Θy/N_θy + W_L·L/N_L )

with N_* the map maxima over traversable edges, and blocked edges (roll or pitch over the
threshold, nodata) absent from the graph. Every edge also carries a tie-breaking length term
``TIE_BREAK_LENGTH_WEIGHT · L/N_L``: on terrain where several paths cost the same (a flat
plane with W_L = 0, say) Dijkstra then returns the shortest of them, and no edge costs zero.
It is far below any weight a sweep would use and is part of the cost everywhere (planner and
brute force alike), so "optimal" is always with respect to the same function.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import dijkstra

from roverpath.planning.features import HEADINGS, EdgeFeatures

TIE_BREAK_LENGTH_WEIGHT = 1e-6
FEATURES = ("roughness", "roll", "pitch", "length")

_HEADING_LUT = np.full((3, 3), -1, dtype=np.int64)
for _k, (_dr, _dc) in enumerate(HEADINGS):
    _HEADING_LUT[_dr + 1, _dc + 1] = _k


@dataclass(frozen=True)
class Weights:
    """(W_B, W_L, W_θx, W_θy) of Eq. (4)."""

    w_b: float
    w_l: float
    w_roll: float
    w_pitch: float

    def vector(self) -> NDArray[np.float64]:
        """In the order of :data:`FEATURES`: roughness, roll, pitch, length."""
        return np.array([self.w_b, self.w_roll, self.w_pitch, self.w_l], dtype=np.float64)


@dataclass(frozen=True, eq=False)
class PlanningGraph:
    """CSR structure of the traversable edges, built once per terrain and rover.

    Node index ``i = row·cols + col``. In the CSR structure the edges of a node are stored in
    heading order, so the
    per-edge cost array of a weight set is the ``(8, rows, cols)`` dense cost array gathered at
    ``gather`` (flat index ``heading·n_nodes + node`` of each edge, in CSR order).
    """

    rows: int
    cols: int
    normalisation: dict[str, float]
    features: EdgeFeatures

    @property
    def n_nodes(self) -> int:
        return self.rows * self.cols

    @cached_property
    def _csr(self) -> tuple[NDArray[np.int32], NDArray[np.int32], NDArray[np.intp]]:
        """(indptr, indices, gather) of the CSR structure, built on first use."""
        n_nodes = self.n_nodes
        # node-major (n_nodes, 8) layout: the edges come out sorted by source node, CSR order
        mask = np.ascontiguousarray(self.features.traversable.reshape(8, n_nodes).T)
        counts = mask.sum(axis=1)
        indptr = np.zeros(n_nodes + 1, dtype=np.int32)
        np.cumsum(counts, out=indptr[1:])
        heading = np.broadcast_to(np.arange(8, dtype=np.int8), (n_nodes, 8))[mask]
        src = np.repeat(np.arange(n_nodes, dtype=np.int32), counts)
        offsets = np.array([dr * self.cols + dc for dr, dc in HEADINGS], dtype=np.int32)
        indices = src + offsets[heading]
        gather = heading.astype(np.intp) * n_nodes + src
        return indptr, indices, gather

    @property
    def indptr(self) -> NDArray[np.int32]:
        return self._csr[0]

    @property
    def indices(self) -> NDArray[np.int32]:
        return self._csr[1]

    @property
    def gather(self) -> NDArray[np.intp]:
        return self._csr[2]

    @property
    def n_edges(self) -> int:
        return int(self.indices.shape[0])

    def dense_costs(
        self, weight_vector: NDArray[np.float64], *, tie_break: bool = True
    ) -> NDArray[np.float64]:
        """Eq. (4)'s cost of every (heading, row, col) edge, ``(8, rows, cols)``, float64.

        ``weight_vector`` is in :data:`FEATURES` order (W_B, W_θx, W_θy, W_L). Blocked edges
        hold meaningless values; :meth:`edge_costs` drops them.
        """
        w_b, w_roll, w_pitch, w_l = (float(v) for v in weight_vector)
        if tie_break:
            w_l += TIE_BREAK_LENGTH_WEIGHT
        n = self.normalisation
        f = self.features
        footprint = np.zeros(f.roughness_m.shape, dtype=np.float64)
        for weight, values, scale in (
            (w_b, f.roughness_m, n["roughness"]),
            (w_roll, f.roll_rad, n["roll"]),
            (w_pitch, f.pitch_rad, n["pitch"]),
        ):
            if weight != 0.0:
                footprint += np.multiply(values, weight / scale, dtype=np.float64)
        dense = np.concatenate([footprint, footprint])  # opposite headings share the footprint
        if w_l != 0.0:
            dense += np.multiply(f.length_m, w_l / n["length"], dtype=np.float64)
        return dense

    def edge_costs(
        self, weight_vector: NDArray[np.float64], *, tie_break: bool = True
    ) -> NDArray[np.float64]:
        """Per-edge costs in CSR order for a weight vector in :data:`FEATURES` order."""
        dense = self.dense_costs(weight_vector, tie_break=tie_break)
        return np.take(dense.reshape(-1), self.gather)

    def matrix(self, costs: NDArray[np.float64]) -> sp.csr_matrix:
        return sp.csr_matrix(
            (costs, self.indices, self.indptr), shape=(self.n_nodes, self.n_nodes), copy=False
        )

    def out_degree_of(self, node: int) -> int:
        """Traversable edges leaving ``node``."""
        row, col = divmod(node, self.cols)
        return int(self.features.open_bits[row, col]).bit_count()

    def in_degree(self, node: int) -> int:
        row, col = divmod(node, self.cols)
        bits = self.features.open_bits
        count = 0
        for k, (d_row, d_col) in enumerate(HEADINGS):
            r, c = row - d_row, col - d_col
            if 0 <= r < self.rows and 0 <= c < self.cols and (int(bits[r, c]) >> k) & 1:
                count += 1
        return count

    def path_feature_sums(self, nodes: NDArray[np.int_]) -> NDArray[np.float64]:
        """Σ over the path's edges of the normalised features, ``(4,)`` in FEATURES order.

        ``nodes`` is ``(n, 2)`` of [row, col]; consecutive nodes must be 8-neighbours joined by
        a traversable edge.
        """
        nodes = np.asarray(nodes, dtype=np.int64)
        if len(nodes) < 2:
            return np.zeros(4)
        step = nodes[1:] - nodes[:-1]
        if np.any(np.abs(step) > 1) or np.any(np.all(step == 0, axis=1)):
            raise ValueError("consecutive path nodes must be 8-neighbours")
        heading = _HEADING_LUT[step[:, 0] + 1, step[:, 1] + 1]
        r, c = nodes[:-1, 0], nodes[:-1, 1]
        f = self.features
        if not np.all((f.open_bits[r, c] >> heading.astype(np.uint8)) & 1):
            raise ValueError("the path uses a blocked edge")
        o = heading % 4
        n = self.normalisation
        return np.array(
            [
                np.sum(f.roughness_m[o, r, c], dtype=np.float64) / n["roughness"],
                np.sum(f.roll_rad[o, r, c], dtype=np.float64) / n["roll"],
                np.sum(f.pitch_rad[o, r, c], dtype=np.float64) / n["pitch"],
                np.sum(path_edge_lengths(f, nodes), dtype=np.float64) / n["length"],
            ]
        )

    def path_cost(self, nodes: NDArray[np.int_], weight_vector: NDArray[np.float64]) -> float:
        """C(p) of Eq. (4) (with the tie-break term) for a node path."""
        w = np.asarray(weight_vector, dtype=np.float64).copy()
        w[3] += TIE_BREAK_LENGTH_WEIGHT
        return float(self.path_feature_sums(nodes) @ w)


def path_edge_lengths(f: EdgeFeatures, nodes: NDArray[np.int64]) -> NDArray[np.floating]:
    """L_ij of each edge of a node path, the values :attr:`EdgeFeatures.length_m` holds."""
    step = nodes[1:] - nodes[:-1]
    heading = _HEADING_LUT[step[:, 0] + 1, step[:, 1] + 1]
    r, c = nodes[:-1, 0], nodes[:-1, 1]
    z = f.elevation_m
    dz = z[nodes[1:, 0], nodes[1:, 1]] - z[r, c]
    planar = f.resolution_m * np.hypot(step[:, 0], step[:, 1]).astype(np.float64)
    length = np.sqrt(planar * planar + dz * dz).astype(f.dtype)
    if f.length_factor is not None:
        length = length * f.length_factor[heading % 4, r, c]
    return length


def build_graph(features: EdgeFeatures) -> PlanningGraph:
    """The graph of ``features``'s traversable edges, normalised by Eq. (4)'s map maxima.

    The explicit CSR structure (for scipy's Dijkstra, the reference search) is built on first
    use; the compiled searches of :mod:`roverpath.planning.grid_search` do not need it.
    """
    rows, cols = features.shape
    return PlanningGraph(
        rows=rows, cols=cols, normalisation=features.normalisation(), features=features
    )


@dataclass(frozen=True)
class ShortestPath:
    """A least-cost path: ``nodes`` ``(n, 2)`` [row, col] from start to goal, and its cost."""

    nodes: NDArray[np.int64]
    cost: float


def shortest_path(
    graph: PlanningGraph,
    costs: NDArray[np.float64],
    start: int,
    goal: int,
    *,
    limit: float = np.inf,
) -> ShortestPath | None:
    """Dijkstra from ``start``; None when the goal is unreachable (or costs more than ``limit``).

    ``limit`` stops the search once every node cheaper than it is settled: a known upper bound
    on the goal's cost makes the search visit only the region that can matter.
    """
    dist, pred = dijkstra(
        graph.matrix(costs),
        directed=True,
        indices=start,
        return_predecessors=True,
        limit=limit,
    )
    if not np.isfinite(dist[goal]):
        return None
    chain = [goal]
    node = goal
    while node != start:
        node = int(pred[node])
        if node < 0:  # cannot happen for a finite distance; guard against a corrupt tree
            raise RuntimeError("Dijkstra predecessor chain broken")
        chain.append(node)
    chain.reverse()
    flat = np.asarray(chain, dtype=np.int64)
    nodes = np.stack([flat // graph.cols, flat % graph.cols], axis=1)
    return ShortestPath(nodes=nodes, cost=float(dist[goal]))


def reachable_from(graph: PlanningGraph, start: int) -> NDArray[np.bool_]:
    """Cells reachable from ``start`` (any weights: blocking does not depend on them); a
    breadth-first search over the open bits, no per-edge arrays."""
    from roverpath.planning.lattice import Lattice, reach_kernel

    lattice = Lattice.of_features(graph.features)
    seen = reach_kernel(lattice.geometry(), lattice.open_bits, start)
    return np.asarray(seen).reshape(graph.rows, graph.cols)
