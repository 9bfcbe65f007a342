"""Compiled shortest-path search on the implicit 8-connected grid graph (the sweep's hot loop).

The reference is :func:`roverpath.planning.graph.shortest_path`: scipy's Dijkstra on the explicit
CSR graph. This module computes the same optima without building per-edge arrays: an edge is
(heading k, source node i), its neighbour is ``i + offset_k``, and its cost under Eq. (4) is
formed where it is relaxed from the per-node features (:mod:`roverpath.planning.lattice`, which
holds the kernels),

    c(k, i; w) = w_B·B[k mod 4, i]/N_B + w_θx·Θx[k mod 4, i]/N_θx + w_θy·Θy[k mod 4, i]/N_θy
                 + (w_L + ε)·L[k, i]/N_L.

Two searches, both with an indexed binary heap (decrease-key, so memory stays O(nodes)), on
the whole map or on the tiles of a corridor:

* :func:`backward_field` — Dijkstra from the goal over reversed edges: every node's exact cost to
  the goal and its next hop there, for one weight vector; and :func:`bound_field`, a consistent
  lower bound of that cost from integer costs and a bucket queue, the sweep's heuristic
  (:mod:`roverpath.planning.bound_field`).
* :func:`astar` — A* from the start that stops when the goal is settled. Its heuristic blends two
  backward fields: for a sweep point t between t1 and t2, every edge cost is the convex
  combination c_t = α·c_t1 + β·c_t2 (α = (t2 − t)/(t2 − t1), β = 1 − α) because costs are affine
  in t, so any path's cost is the same combination and h = α·d_t1 + β·d_t2 never overestimates;
  it is also consistent (a non-negative combination of two consistent potentials). Near the ends
  of the bracket it is almost exact, and the search settles little more than the optimal path.

Tests hold both to scipy's Dijkstra (same costs; the same paths where there is no tie).
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numpy.typing import NDArray

from roverpath.planning.bound_field import bound_field, round_down_32_kernel
from roverpath.planning.graph import TIE_BREAK_LENGTH_WEIGHT, PlanningGraph
from roverpath.planning.lattice import (
    Lattice,
    astar_kernel,
    astar_work,
    backward_kernel,
    backward_lazy_kernel,
    length_table,
    partial_kernel,
    trace_kernel,
)

#: One A* search of :meth:`GridSearch.astar_many`: (t, h1, h2, α, β); the fields are exact
#: (float64, :meth:`GridSearch.backward_field`) or lower bounds (float32, :meth:`bound_field`).
Probe = tuple[float, NDArray[np.floating], NDArray[np.floating], float, float]


def normalised_weights(
    normalisation: dict[str, float], weight_vector: NDArray[np.float64], *, tie_break: bool
) -> NDArray[np.float64]:
    """A weight vector (FEATURES order) divided by Eq. (4)'s N_*, the tie-break added to W_L."""
    w = np.asarray(weight_vector, dtype=np.float64)
    tie = TIE_BREAK_LENGTH_WEIGHT if tie_break else 0.0
    return np.array(
        [
            w[0] / normalisation["roughness"],
            w[1] / normalisation["roll"],
            w[2] / normalisation["pitch"],
            (w[3] + tie) / normalisation["length"],
        ]
    )


class GridSearch:
    """Compiled searches over a lattice for a weight family w(t) = w0 + t·w1.

    Every edge cost is ``base + t·slope``, both formed per edge from the lattice's per-node
    data (nothing tabulated per edge). ``graph`` gives the whole map; ``lattice`` and
    ``normalisation`` instead give any lattice (a corridor's tiles).
    """

    def __init__(
        self,
        graph: PlanningGraph | None,
        w0: NDArray[np.float64],
        w1: NDArray[np.float64],
        *,
        lattice: Lattice | None = None,
        normalisation: dict[str, float] | None = None,
    ) -> None:
        if lattice is None:
            assert graph is not None
            lattice = Lattice.of_features(graph.features)
        if normalisation is None:
            assert graph is not None
            normalisation = graph.normalisation
        self.lattice = lattice
        self.rows, self.cols = lattice.rows, lattice.cols
        self._geom = lattice.geometry()
        self._data = lattice.data()
        self._w0 = normalised_weights(normalisation, w0, tie_break=True)
        self._w1 = normalised_weights(normalisation, w1, tie_break=False)
        self._partial = partial_kernel(lattice.features, self._w0, self._w1)
        self._length4 = length_table(lattice)
        # one set of A* work arrays per search that runs at once (:meth:`astar_many`)
        self._works: list[tuple] = []
        self.settled_nodes = 0

    def backward_field(self, t: float, goal: int) -> tuple[NDArray[np.float64], NDArray[np.int8]]:
        """(cost to goal, heading of the next hop) of every node at t; inf / −1 where the goal
        is unreachable. The lazy-deletion kernel; :meth:`backward_field_indexed` is the
        indexed-heap one it is tested against."""
        dist, hop = backward_lazy_kernel(
            self._geom, self._data, self._partial, self._w0, self._w1, float(t), goal, self._length4
        )
        self.settled_nodes += int(np.isfinite(dist).sum())
        return dist, hop

    def backward_field_indexed(
        self, t: float, goal: int
    ) -> tuple[NDArray[np.float64], NDArray[np.int8]]:
        """:meth:`backward_field` by the indexed binary heap (decrease-key)."""
        dist, hop = backward_kernel(
            self._geom, self._data, self._partial, self._w0, self._w1, float(t), goal
        )
        self.settled_nodes += int(np.isfinite(dist).sum())
        return dist, hop

    def backward_fields(
        self, ts: Sequence[float], goal: int, *, threads: int = 2
    ) -> list[tuple[NDArray[np.float64], NDArray[np.int8]]]:
        """:meth:`backward_field` at each t, ``threads`` at a time (the kernel releases the GIL;
        each field is the same as when computed alone)."""
        if threads <= 1 or len(ts) <= 1:
            return [self.backward_field(t, goal) for t in ts]
        with ThreadPoolExecutor(max_workers=threads) as pool:
            return list(pool.map(lambda t: self.backward_field(t, goal), ts))

    def bound_field(self, t: float, goal: int) -> NDArray[np.float32]:
        """A consistent lower bound of every node's cost to the goal at t, float32, inf where
        the goal is unreachable: the A* heuristic of the sweep, from integer costs rounded
        down and a bucket queue (:mod:`roverpath.planning.bound_field`, which argues why A*
        stays exact with it); tested against :meth:`backward_field`, the exact one it falls
        back to where the integer distances would overflow."""
        field = bound_field(
            self._geom,
            self._data,
            self._partial,
            self._length4,
            self._w0[3],
            self._w1[3],
            float(t),
            goal,
        )
        if field is None:
            dist, _ = self.backward_field(t, goal)
            return round_down_32_kernel(dist)
        self.settled_nodes += int(np.isfinite(field).sum())
        return field

    def bound_fields(
        self, ts: Sequence[float], goal: int, *, threads: int = 2
    ) -> list[NDArray[np.float32]]:
        """:meth:`bound_field` at each t, ``threads`` at a time (the kernels release the GIL;
        each field is the same as when computed alone)."""
        if threads <= 1 or len(ts) <= 1:
            return [self.bound_field(t, goal) for t in ts]
        with ThreadPoolExecutor(max_workers=threads) as pool:
            return list(pool.map(lambda t: self.bound_field(t, goal), ts))

    def follow(self, hop: NDArray[np.int8], start: int, goal: int) -> NDArray[np.int64]:
        """The path start → goal along a backward field's next hops, ``(n, 2)`` [row, col]."""
        nodes = trace_kernel(self._geom, hop, start, goal, True)
        if len(nodes) == 0:
            raise RuntimeError("backward field does not lead to the goal")
        return self.lattice.rc_of(nodes)

    def astar(
        self,
        t: float,
        start: int,
        goal: int,
        h1: NDArray[np.floating],
        h2: NDArray[np.floating],
        alpha: float,
        beta: float,
    ) -> tuple[float, NDArray[np.int64]] | None:
        """Least cost and path start → goal at t, heuristic α·h1 + β·h2 (module docstring)."""
        found, settled = self._astar(0, (t, h1, h2, alpha, beta), start, goal)
        self.settled_nodes += settled
        return found

    def astar_many(
        self,
        probes: Sequence[Probe],
        start: int,
        goal: int,
        *,
        threads: int = 2,
    ) -> list[tuple[float, NDArray[np.int64]] | None]:
        """:meth:`astar` for each probe ``(t, h1, h2, α, β)``, ``threads`` at a time (the kernel
        releases the GIL; each search has its own work arrays, so each answer is the same as
        when searched alone)."""
        if threads <= 1 or len(probes) <= 1:
            return [self.astar(p[0], start, goal, *p[1:]) for p in probes]
        threads = min(threads, len(probes))
        while len(self._works) < threads:
            self._works.append(astar_work(self.lattice.n_nodes))
        out: list[tuple[tuple[float, NDArray[np.int64]] | None, int]] = []
        with ThreadPoolExecutor(max_workers=threads) as pool:
            # ``threads`` probes at a time, each on its own work arrays
            for first in range(0, len(probes), threads):
                chunk = probes[first : first + threads]
                out += pool.map(
                    lambda job: self._astar(job[0], job[1], start, goal),
                    enumerate(chunk),
                )
        self.settled_nodes += sum(settled for _, settled in out)
        return [found for found, _ in out]

    def _astar(
        self, slot: int, probe: Probe, start: int, goal: int
    ) -> tuple[tuple[float, NDArray[np.int64]] | None, int]:
        """One A* search ``(t, h1, h2, α, β)`` on work arrays ``slot``: (cost and path or
        None, settled nodes)."""
        t, h1, h2, alpha, beta = probe
        while len(self._works) <= slot:
            self._works.append(astar_work(self.lattice.n_nodes))
        # shave the heuristic by a relative 1e-12 so rounding never makes it overestimate
        cost, nodes, settled = astar_kernel(
            self._geom,
            self._data,
            self._partial,
            self._w0,
            self._w1,
            float(t),
            start,
            goal,
            h1,
            h2,
            alpha * (1 - 1e-12),
            beta * (1 - 1e-12),
            self._works[slot],
            self._length4,
        )
        if not np.isfinite(cost):
            return None, int(settled)
        return (float(cost), self.lattice.rc_of(nodes)), int(settled)
