"""Lower-bound backward fields: the A* heuristic of the sweep from integer costs and buckets.

The sweep (:mod:`roverpath.planning.sweep`) needs, at a few sweep points t, every node's cost
to the goal, but only as a heuristic for A*: a *consistent lower bound* serves as well as the
exact cost, and A* still returns an exact optimum. This module computes such a bound far more
cheaply than the exact field (:meth:`GridSearch.backward_field`, the readable reference, an
exact Dijkstra on float64 costs with a binary heap):

1. **Quantised edge costs, rounded down.** Every open edge's exact float64 cost c at t (the
   same number the exact searches use, from :func:`~roverpath.planning.lattice._edge_cost_tab`)
   becomes the integer ``q = min(floor(c·s), MAX_STEP)`` with s a power of two chosen so the
   largest edge cost maps to at most ``MAX_STEP`` (65534). Multiplying by a power of two is
   exact in floating point, so ``q/s ≤ c`` holds exactly for every edge. The integers are
   stored per node for its eight *incoming* edges (uint16, 16 bytes a node, 65535 = no edge),
   so a backward relaxation reads one record.
2. **Dial's bucket queue.** Dijkstra on those integers with 65536 circular buckets (every key
   in the queue lies within MAX_STEP of the key being popped, so a bucket holds one key at a
   time): push and pop are O(1), no heap. Stale entries are skipped when popped (lazy
   deletion), the distances are uint32. The integer distance D(u) is the exact optimum of the
   graph with the rounded costs (integer sums do not round).
3. **The field** is h(u) = D(u)/s, rounded down to float32 (h32 ≤ h), inf where the goal is
   unreachable (the same nodes as the exact field: the rounding closes no edge).

**Why A* stays exact.** With c' = q/s ≤ c on every edge, D/s is the optimal cost under c', so
for every edge u → v: D(u)/s ≤ c'(u, v) + D(v)/s ≤ c(u, v) + D(v)/s (consistent for c) and
D(u)/s ≤ h*(u) (admissible: any path's c'-cost is at most its c-cost). The float32 rounding
down keeps admissibility (h32 ≤ D/s ≤ h*) and can break consistency only by one float32 ulp;
the A* kernel reopens a settled node whose cost improves, which makes A* optimal with any
admissible heuristic. The sweep's blend α·h(t₁) + β·h(t₂) of two bounds is a bound at t for
the same reason as the blend of exact fields (every edge cost at t is the same convex
combination). So every path the sweep returns is an optimum at its sweep point, as before;
only the heuristic's tightness changes, by at most ``hops·(1/s)`` (1/s is 1.5·10⁻⁵ to 3.1·10⁻⁵
of the largest edge cost).

**Overflow.** A distance beyond ``2³² − 2 − MAX_STEP`` (a path of more than 65 537 edges of the
largest cost) stops the kernel with a flag; the caller then takes the exact field, rounded
down to float32 the same way.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import NDArray

from roverpath.planning.lattice import D_COL, D_ROW, _edge_cost_tab

#: The largest quantised edge cost; :data:`CLOSED` marks a missing or closed edge.
MAX_STEP = 65534
CLOSED = 65535
#: Circular buckets of the queue (a power of two above MAX_STEP, so key & MASK is the bucket).
BUCKETS = 65536
MASK = BUCKETS - 1
_UNREACHED = np.uint32(0xFFFFFFFF)
_DIST_LIMIT = 2**32 - 2 - MAX_STEP
# below 1 by 2⁻²³: a float64 x times this, rounded to the nearest float32, is never above x
_ROUND_DOWN_32 = 1.0 - 2.0**-23


@nb.njit(cache=True, nogil=True)
def in_costs_kernel(rows, cols, data, partial, length4, wl0, wl1, t, scale):  # type: ignore[no-untyped-def]
    """``(nodes, 8)`` uint16 on a one-tile (row-major) lattice: entry [v, k] is the edge
    u → v of heading k (u = v − step k) quantised down, ``min(floor(c·scale), MAX_STEP)``, or
    CLOSED where there is no open edge (u off the map, or the edge closed). With ``scale``
    0 the table is left empty and only the largest cost is wanted: (table, largest cost).

    (Rows and columns are looped, not divided out of the node index, and a node's eight costs
    are formed first and stored after: either way round, or with the cost formed in a helper
    of its own, this loop ran four to eight times slower.)"""
    bits = data[1]
    factor, has_factor, round32 = data[3], data[4], data[5]
    out = np.empty((rows * cols if scale > 0 else 0, 8), dtype=np.uint16)
    cost = np.empty(8)
    top = 0.0
    for r in range(rows):
        for c in range(cols):
            v = r * cols + c
            for k in range(8):
                x = -1.0
                ru = r - D_ROW[k]
                cu = c - D_COL[k]
                if 0 <= ru < rows and 0 <= cu < cols:
                    u = ru * cols + cu
                    if (bits[u] >> k) & 1:
                        base, slope = _edge_cost_tab(
                            partial, length4, factor, has_factor, round32, u, v, k, wl0, wl1
                        )
                        x = base + t * slope
                cost[k] = x
            if scale > 0:
                for k in range(8):
                    x = cost[k]
                    out[v, k] = CLOSED if x < 0 else min(math.floor(x * scale), MAX_STEP)
            else:
                for k in range(8):
                    top = max(top, cost[k])
    return out, top


@nb.njit(cache=True, nogil=True)
def dial_kernel(cols, in_cost, goal):  # type: ignore[no-untyped-def]
    """Dijkstra from ``goal`` over the reversed quantised edges of a one-tile lattice by Dial's
    bucket queue: (uint32 distance of every node, 0xFFFFFFFF where unreached; False on
    overflow).

    The queue holds entries (node, next entry) in a pool whose free entries are reused last
    in, first out (so the entries in use stay in cache); each bucket is a list of entries.
    An entry whose node's distance has since dropped is stale and skipped when popped (a node
    never has two entries of one key: a new entry needs a strictly lower distance). The table
    is CLOSED wherever the neighbour is off the map, so a neighbour is the node index minus
    the heading's row-major offset, without bounds; a popped node's neighbours and tentative
    distances are gathered first and relaxed after (2.5 times faster than relaxing while
    reading, and than forming the neighbours from row and column)."""
    n = in_cost.shape[0]
    dist = np.full(n, _UNREACHED, dtype=np.uint32)
    head = np.full(BUCKETS, -1, dtype=np.int32)
    # entries in use are at most the pushes not yet popped; a pool of n + BUCKETS entries is
    # allocated but only touched as far as used (LIFO reuse keeps that the frontier's size);
    # running out of it is reported like an overflow
    capacity = n + BUCKETS
    ent_node = np.empty(capacity, dtype=np.int32)
    ent_next = np.empty(capacity, dtype=np.int32)
    key = np.empty(8, dtype=np.int64)
    nbr = np.empty(8, dtype=np.int64)
    offset = D_ROW * cols + D_COL
    free = -1  # first free entry (a list through ent_next)
    used = 1  # entries ever taken from the pool
    dist[goal] = 0
    ent_node[0] = goal
    ent_next[0] = -1
    head[0] = 0
    queued = 1
    cur = 0
    while queued > 0:
        b = cur & MASK
        e = head[b]
        if e < 0:
            cur += 1
            continue
        head[b] = ent_next[e]
        v = ent_node[e]
        ent_next[e] = free
        free = e
        queued -= 1
        if dist[v] != cur:
            continue  # stale
        if cur > _DIST_LIMIT:
            return dist, False
        m = 0
        for k in range(8):
            c = in_cost[v, k]
            if c != CLOSED:
                key[m] = cur + c
                nbr[m] = v - offset[k]
                m += 1
        for i in range(m):
            du = key[i]
            u = nbr[i]
            if du < dist[u]:
                dist[u] = du
                if free >= 0:
                    e = free
                    free = ent_next[e]
                elif used < capacity:
                    e = used
                    used += 1
                else:
                    return dist, False
                bb = du & MASK
                ent_node[e] = u
                ent_next[e] = head[bb]
                head[bb] = e
                queued += 1
    return dist, True


@nb.njit(cache=True, nogil=True)
def to_bound_kernel(dist, inv_scale):  # type: ignore[no-untyped-def]
    """float32 field of :func:`dial_kernel`'s distances: D·inv_scale rounded down, inf where
    unreached."""
    n = dist.shape[0]
    out = np.empty(n, dtype=np.float32)
    for i in range(n):
        d = dist[i]
        if d == _UNREACHED:
            out[i] = np.inf
        else:
            out[i] = np.float32(d * inv_scale * _ROUND_DOWN_32)
    return out


@nb.njit(cache=True, nogil=True)
def round_down_32_kernel(field):  # type: ignore[no-untyped-def]
    """A float64 field as float32, each value rounded down (inf stays inf)."""
    n = field.shape[0]
    out = np.empty(n, dtype=np.float32)
    for i in range(n):
        x = field[i]
        out[i] = np.inf if x == np.inf else np.float32(x * _ROUND_DOWN_32)
    return out


def quantum_scale(max_cost: float) -> float:
    """The power of two s with max_cost·s ≤ MAX_STEP, as large as that allows."""
    if not max_cost > 0:
        return 1.0
    e = math.floor(math.log2(MAX_STEP / max_cost))
    while max_cost * 2.0**e > MAX_STEP:
        e -= 1
    return 2.0**e


def bound_field(
    geom: tuple,
    data: tuple,
    partial: NDArray[np.float64],
    length4: NDArray[np.floating],
    wl0: float,
    wl1: float,
    t: float,
    goal: int,
) -> NDArray[np.float32] | None:
    """The lower-bound field at t (module docstring) of a one-tile lattice; None on overflow
    or for a tiled lattice (the caller then takes the exact field)."""
    rows, cols, tile_rows, tile_cols = geom[:4]
    if (tile_rows, tile_cols) != (rows, cols):
        return None  # a tiled lattice (a corridor): the caller takes the exact field
    _, top = in_costs_kernel(rows, cols, data, partial, length4, wl0, wl1, t, 0.0)
    scale = quantum_scale(float(top))
    in_cost, _ = in_costs_kernel(rows, cols, data, partial, length4, wl0, wl1, t, scale)
    dist, ok = dial_kernel(cols, in_cost, goal)
    del in_cost
    if not ok:
        return None
    return to_bound_kernel(dist, 1.0 / scale)
