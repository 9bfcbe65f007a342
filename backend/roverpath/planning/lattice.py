"""The planning graph as compiled code sees it: an implicit 8-connected lattice, whole or tiled.

A node is a DEM cell; its edge of heading k goes to the neighbour ``(row + d_row_k,
col + d_col_k)`` (:data:`~roverpath.planning.features.HEADINGS`). Nothing is stored per edge:
the searches form each edge's Eq. (4) cost where they relax it, from

* the node's footprint features (roughness, roll, pitch of its 4 orientations, float32 by
  default, twelve numbers side by side so one cache line holds them),
* one bit per heading saying whether the edge is open (:attr:`EdgeFeatures.open_bits`),
* the two cells' float64 elevations, for L_ij of Eq. (3), rounded to the feature type exactly
  as the tabulated lengths are (:attr:`EdgeFeatures.length_m`), times the soil factor with a
  soil map,

in the same operations and order as the tabulated costs, so the cost of every edge is the same
float64 number as the reference's (``PlanningGraph.edge_costs``) and the paths are the same.

**Tiles.** The nodes live in tiles of ``tile_rows × tile_cols`` cells; ``tile_slot`` maps a
tile of the map to its slot (−1: not held). The whole map is one tile (node = row·cols + col,
the row-major numbering of :class:`~roverpath.planning.graph.PlanningGraph`); a corridor of
the coarse-to-fine planner (:mod:`roverpath.planning.hierarchical`) is the tiles it touches,
and an edge into a tile that is not held does not exist.

Memory: 48 bytes a node of footprint features (float32), 1 of bits, 8 of elevation; a weight
family adds 64 (the footprint part of each orientation's base and slope, float64, so an edge's
cost is two fused terms and a square root), a backward field 9 (cost, next hop as a heading),
a search 25 (cost, heap, slot index, heading).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import NDArray

from roverpath.planning.features import HEADINGS, EdgeFeatures

D_ROW = np.array([h[0] for h in HEADINGS], dtype=np.int64)
D_COL = np.array([h[1] for h in HEADINGS], dtype=np.int64)


@dataclass(frozen=True, eq=False)
class Lattice:
    """Nodes (whole map or tiles) and the per-node data the compiled searches read.

    Attributes:
        rows, cols: the map's shape.
        tile_rows, tile_cols: tile shape (the map's own for a one-tile lattice).
        tile_slot: ``(tiles down, tiles across)`` int64, the slot of each tile or −1.
        tile_row0, tile_col0: ``(slots,)`` int64, the map row and column of each slot's corner.
        features: ``(nodes, 12)`` footprint features, index ``3·orientation + j`` with j = 0
            roughness (m), 1 roll, 2 pitch (rad).
        open_bits: ``(nodes,)`` uint8, bit k = edge of heading k open.
        elevation_m: ``(nodes,)`` float64, NaN for cells off the map.
        length_factor: ``(nodes, 4)`` soil factor per orientation, or ``(1, 4)`` ones (unused).
        has_factor: whether ``length_factor`` applies.
        planar_m: ``(8,)`` the planar length d·|(d_row, d_col)| of each heading.
    """

    rows: int
    cols: int
    tile_rows: int
    tile_cols: int
    tile_slot: NDArray[np.int64]
    tile_row0: NDArray[np.int64]
    tile_col0: NDArray[np.int64]
    features: NDArray[np.floating]
    open_bits: NDArray[np.uint8]
    elevation_m: NDArray[np.float64]
    length_factor: NDArray[np.floating]
    has_factor: bool
    planar_m: NDArray[np.float64]

    @property
    def n_nodes(self) -> int:
        return int(self.open_bits.shape[0])

    @property
    def round32(self) -> bool:
        return bool(self.features.dtype == np.float32)

    def geometry(self) -> tuple:
        """The layout as the kernels take it."""
        return (
            self.rows,
            self.cols,
            self.tile_rows,
            self.tile_cols,
            self.tile_slot,
            self.tile_row0,
            self.tile_col0,
        )

    def data(self) -> tuple:
        """The per-node data as the kernels take it."""
        return (
            self.features,
            self.open_bits,
            self.elevation_m,
            self.length_factor,
            self.has_factor,
            self.round32,
            self.planar_m,
        )

    @classmethod
    def of_features(cls, f: EdgeFeatures) -> Lattice:
        """The whole map as one tile; views of ``f``'s arrays where its storage allows."""
        rows, cols = f.shape
        n = rows * cols
        if f.packed is not None:
            packed = f.packed.reshape(n, 12)
        else:
            packed = np.stack([f.roughness_m, f.roll_rad, f.pitch_rad], axis=-1)  # (4,r,c,3)
            packed = np.ascontiguousarray(packed.transpose(1, 2, 0, 3)).reshape(n, 12)
        if f.length_factor is not None:
            factor = np.ascontiguousarray(f.length_factor.reshape(4, n).T)
        else:
            factor = np.ones((1, 4), dtype=packed.dtype)
        return cls(
            rows=rows,
            cols=cols,
            tile_rows=rows,
            tile_cols=cols,
            tile_slot=np.zeros((1, 1), dtype=np.int64),
            tile_row0=np.zeros(1, dtype=np.int64),
            tile_col0=np.zeros(1, dtype=np.int64),
            features=packed,
            open_bits=f.open_bits.reshape(n),
            elevation_m=np.ascontiguousarray(f.elevation_m, dtype=np.float64).reshape(n),
            length_factor=factor,
            has_factor=f.length_factor is not None,
            planar_m=planar_lengths(f.resolution_m),
        )

    def node_of(self, row: NDArray[np.int_], col: NDArray[np.int_]) -> NDArray[np.int64]:
        """Node index of map cells ``[row, col]`` (arrays); −1 where the tile is not held."""
        row = np.asarray(row, dtype=np.int64)
        col = np.asarray(col, dtype=np.int64)
        tr, tc = row // self.tile_rows, col // self.tile_cols
        slot = self.tile_slot[tr, tc]
        local = (row - tr * self.tile_rows) * self.tile_cols + (col - tc * self.tile_cols)
        return np.where(slot >= 0, slot * (self.tile_rows * self.tile_cols) + local, -1)

    def rc_of(self, nodes: NDArray[np.int64]) -> NDArray[np.int64]:
        """``(n, 2)`` map [row, col] of node indices."""
        nodes = np.asarray(nodes, dtype=np.int64)
        per = self.tile_rows * self.tile_cols
        slot, local = np.divmod(nodes, per)
        lr, lc = np.divmod(local, self.tile_cols)
        return np.stack([self.tile_row0[slot] + lr, self.tile_col0[slot] + lc], axis=1)


def planar_lengths(resolution_m: float) -> NDArray[np.float64]:
    """d·|(d_row, d_col)| of the eight headings, as the tabulated lengths compute it."""
    return np.array([resolution_m * math.hypot(dr, dc) for dr, dc in HEADINGS])


# --- kernels ---------------------------------------------------------------------------------


@nb.njit(cache=True, inline="always")
def _rc(geom, u):  # type: ignore[no-untyped-def]
    """Map (row, col) of node u."""
    _, _, tr, tc, _, row0, col0 = geom
    per = tr * tc
    slot = u // per
    local = u - slot * per
    lr = local // tc
    return row0[slot] + lr, col0[slot] + local - lr * tc


@nb.njit(cache=True, inline="always")
def _node(geom, r, c):  # type: ignore[no-untyped-def]
    """Node of map cell (r, c), −1 off the map or in a tile not held."""
    rows, cols, tr, tc, slot_of, _, _ = geom
    if r < 0 or r >= rows or c < 0 or c >= cols:
        return -1
    a = r // tr
    b = c // tc
    slot = slot_of[a, b]
    if slot < 0:
        return -1
    return slot * (tr * tc) + (r - a * tr) * tc + (c - b * tc)


@nb.njit(cache=True, inline="always")
def _edge_length(data, u, v, k):  # type: ignore[no-untyped-def]
    """L_ij of Eq. (3) (times the soil factor), rounded as the tabulated lengths are."""
    _, _, z, factor, has_factor, round32, planar = data
    dz = z[v] - z[u]
    length = math.sqrt(planar[k] * planar[k] + dz * dz)
    if round32:
        length = np.float64(np.float32(length))
        if has_factor:
            length = np.float64(np.float32(length) * np.float32(factor[u, k & 3]))
    elif has_factor:
        length = length * factor[u, k & 3]
    return length


@nb.njit(cache=True, inline="always")
def _edge_cost(data, partial, u, v, k, w0, w1):  # type: ignore[no-untyped-def]
    """(base, slope) of edge (u, k): its Eq. (4) cost at t is base + t·slope.

    ``partial`` holds each node's footprint sums per orientation (:func:`partial_kernel`), so
    base = ((w_B·B + w_θx·Θx) + w_θy·Θy) + w_L·L in the reference's order of operations.
    """
    o = 2 * (k & 3)
    length = _edge_length(data, u, v, k)
    return partial[u, o] + w0[3] * length, partial[u, o + 1] + w1[3] * length


def length_table(lattice: Lattice) -> NDArray[np.floating]:
    """``(nodes, 4)`` L_ij of Eq. (3) of headings 0–3 (E, NE, N, NW) from every node, before
    the soil factor, in the feature type, so rounded exactly as :func:`_edge_length` rounds it
    (0 where the neighbour is not held). Heading k + 4 of a node is heading k of the neighbour
    it leads to, read backwards: the same planar step and the same dz² (fl(a − b) = −fl(b − a)),
    so the same number. 16 bytes a node (float32), built once per search object."""
    out = np.zeros((lattice.n_nodes, 4), dtype=lattice.features.dtype)
    length_kernel(lattice.geometry(), lattice.data(), out)
    return out


@nb.njit(cache=True)
def length_kernel(geom, data, out):  # type: ignore[no-untyped-def]
    """Fill :func:`length_table`'s ``out``."""
    _, _, z, _, _, _, planar = data
    for u in range(out.shape[0]):
        r, c = _rc_fast(geom, u)
        for k in range(4):
            v = _neighbour(geom, u, r, c, k, True)
            if v >= 0:
                dz = z[v] - z[u]
                out[u, k] = math.sqrt(planar[k] * planar[k] + dz * dz)


@nb.njit(cache=True, inline="always")
def _edge_cost_tab(partial, length4, factor, has_factor, round32, u, v, k, wl0, wl1):  # type: ignore[no-untyped-def]
    """:func:`_edge_cost` with L_ij read from :func:`length_table`'s table instead of formed
    from the elevations (no square root in the search loop; the same float64 numbers).
    ``factor, has_factor, round32`` are the lattice data's, ``wl0, wl1`` the W_L entries of
    w0 and w1, read once by the caller outside its loop (read here at every edge, they cost a
    quarter of a field: a store to the float64 distances may alias them, so they are
    reloaded)."""
    stored = length4[u, k] if k < 4 else length4[v, k - 4]
    # without a soil map ``factor`` is one row of ones: multiplying by 1 is exact, and the
    # factor is read without a branch (a branch on ``has_factor`` here made every kernel that
    # inlines this 8-12 times slower: the compiled loop no longer kept its values in registers)
    f = factor[u * has_factor, k & 3]
    if round32:
        length = np.float64(np.float32(stored) * np.float32(f))
    else:
        length = np.float64(stored) * np.float64(f)
    o = 2 * (k & 3)
    return partial[u, o] + wl0 * length, partial[u, o + 1] + wl1 * length


@nb.njit(cache=True)
def partial_kernel(feats, w0, w1):  # type: ignore[no-untyped-def]
    """``(nodes, 8)`` float64: per orientation o, the footprint part of the base (column 2o)
    and of the slope (2o + 1) of every edge cost: 64 bytes a node, built once per sweep."""
    n = feats.shape[0]
    out = np.empty((n, 8))
    for u in range(n):
        for o in range(4):
            rough = feats[u, 3 * o]
            roll = feats[u, 3 * o + 1]
            pitch = feats[u, 3 * o + 2]
            out[u, 2 * o] = w0[0] * rough + w0[1] * roll + w0[2] * pitch
            out[u, 2 * o + 1] = w1[0] * rough + w1[1] * roll + w1[2] * pitch
    return out


@nb.njit(cache=True, inline="always")
def _neighbour(geom, u, r, c, k, forward):  # type: ignore[no-untyped-def]
    """Node of (r, c) ± heading k's step, −1 off the map or the held tiles; the one-tile
    lattice takes the row-major shortcut (no divisions)."""
    rows, cols, tr, tc, _, _, _ = geom
    sign = 1 if forward else -1
    r2 = r + sign * D_ROW[k]
    c2 = c + sign * D_COL[k]
    if tr == rows and tc == cols:
        if r2 < 0 or r2 >= rows or c2 < 0 or c2 >= cols:
            return -1
        return u + sign * (D_ROW[k] * cols + D_COL[k])
    return _node(geom, r2, c2)


@nb.njit(cache=True, inline="always")
def _rc_fast(geom, u):  # type: ignore[no-untyped-def]
    rows, cols, tr, tc, _, _, _ = geom
    if tr == rows and tc == cols:
        r = u // cols
        return r, u - r * cols
    return _rc(geom, u)


@nb.njit(cache=True, inline="always")
def _heap_push_or_decrease(heap_node, heap_key, pos, size, node, value):  # type: ignore[no-untyped-def]
    """Insert ``node`` with key ``value`` or lower its key; returns the new heap size.

    An indexed binary min-heap: ``heap_node``/``heap_key`` hold the entries side by side (so
    sifting compares keys without chasing node indices), ``pos[node]`` is the entry's slot,
    −1 when never queued, −2 once popped (settled).
    """
    slot = pos[node]
    if slot < 0:
        slot = size
        size += 1
    while slot > 0:
        parent = (slot - 1) >> 1
        if heap_key[parent] <= value:
            break
        heap_node[slot] = heap_node[parent]
        heap_key[slot] = heap_key[parent]
        pos[heap_node[slot]] = slot
        slot = parent
    heap_node[slot] = node
    heap_key[slot] = value
    pos[node] = slot
    return size


@nb.njit(cache=True, inline="always")
def _heap_pop(heap_node, heap_key, pos, size):  # type: ignore[no-untyped-def]
    """Remove the entry with the smallest key; returns (node, new size)."""
    top = heap_node[0]
    pos[top] = -2
    size -= 1
    if size > 0:
        last = heap_node[size]
        value = heap_key[size]
        slot = 0
        while True:
            child = 2 * slot + 1
            if child >= size:
                break
            if child + 1 < size and heap_key[child + 1] < heap_key[child]:
                child += 1
            if heap_key[child] >= value:
                break
            heap_node[slot] = heap_node[child]
            heap_key[slot] = heap_key[child]
            pos[heap_node[slot]] = slot
            slot = child
        heap_node[slot] = last
        heap_key[slot] = value
        pos[last] = slot
    return top, size


@nb.njit(cache=True, nogil=True)
def backward_kernel(geom, data, partial, w0, w1, t, goal):  # type: ignore[no-untyped-def]
    """Dijkstra from ``goal`` over reversed edges at t: (cost to goal, heading of the next hop
    (−1: none)) of every node."""
    n = data[1].shape[0]
    bits = data[1]
    dist = np.full(n, np.inf)
    hop = np.full(n, -1, dtype=np.int8)
    heap_node = np.empty(n, dtype=np.int32)
    heap_key = np.empty(n)
    pos = np.full(n, -1, dtype=np.int32)
    dist[goal] = 0.0
    size = _heap_push_or_decrease(heap_node, heap_key, pos, 0, goal, 0.0)
    while size > 0:
        v, size = _heap_pop(heap_node, heap_key, pos, size)
        dv = dist[v]
        rv, cv = _rc_fast(geom, v)
        for k in range(8):
            u = _neighbour(geom, v, rv, cv, k, False)
            if u < 0 or pos[u] == -2 or not (bits[u] >> k) & 1:
                continue
            base, slope = _edge_cost(data, partial, u, v, k, w0, w1)
            du = dv + base + t * slope
            if du < dist[u]:
                dist[u] = du
                hop[u] = k
                size = _heap_push_or_decrease(heap_node, heap_key, pos, size, u, du)
    return dist, hop


@nb.njit(cache=True, inline="always")
def _grown(a):  # type: ignore[no-untyped-def]
    """``a`` in an array of twice its length."""
    b = np.empty(2 * a.shape[0], dtype=a.dtype)
    b[: a.shape[0]] = a
    return b


@nb.njit(cache=True, inline="always")
def _lazy_sift_up(keys, nodes, slot, key, node):  # type: ignore[no-untyped-def]
    """Put (key, node) at ``slot`` of a plain binary min-heap and sift it up. A plain heap has
    no decrease-key: a node may sit in it more than once, and the stale entries are skipped
    when popped. The caller grows the arrays (so the helpers never return an array: returning
    one costs reference counting at every push)."""
    while slot > 0:
        parent = (slot - 1) >> 1
        if keys[parent] <= key:
            break
        keys[slot] = keys[parent]
        nodes[slot] = nodes[parent]
        slot = parent
    keys[slot] = key
    nodes[slot] = node


@nb.njit(cache=True, inline="always")
def _lazy_pop(keys, nodes, size):  # type: ignore[no-untyped-def]
    """Remove the root of a :func:`_lazy_sift_up` heap (read it first); returns the new size.

    Bottom-up (Wegener 1993, "Bottom-up heapsort", Theor. Comput. Sci. 118): the hole walks
    down to a leaf along the smaller children, one comparison a level, and the last entry
    sifts up from there, usually a level or two, instead of two comparisons a level on the way
    down. Same heap order, so the same pops."""
    size -= 1
    key = keys[size]
    node = nodes[size]
    slot = 0
    child = 1
    while child + 1 < size:
        child += keys[child + 1] < keys[child]  # (no branch: which child wins is a coin toss)
        keys[slot] = keys[child]
        nodes[slot] = nodes[child]
        slot = child
        child = 2 * slot + 1
    if child < size:
        keys[slot] = keys[child]
        nodes[slot] = nodes[child]
        slot = child
    _lazy_sift_up(keys, nodes, slot, key, node)
    return size


@nb.njit(cache=True, nogil=True)
def backward_lazy_kernel(geom, data, partial, w0, w1, t, goal, length4):  # type: ignore[no-untyped-def]
    """:func:`backward_kernel` with a plain heap and lazy deletion (the heap holds only the
    frontier, no per-node slot index, and a settled node is one byte) and the edge lengths
    from :func:`length_kernel`'s table. Same costs; the same next hops except between exactly
    tied routes (tested against the indexed heap)."""
    n = data[1].shape[0]
    bits = data[1]
    dist = np.full(n, np.inf)
    hop = np.full(n, -1, dtype=np.int8)
    done = np.zeros(n, dtype=np.uint8)
    keys = np.empty(4096)
    nodes = np.empty(4096, dtype=np.int32)
    factor, has_factor, round32 = data[3], data[4], data[5]
    wl0, wl1 = w0[3], w1[3]
    dist[goal] = 0.0
    keys[0] = 0.0
    nodes[0] = goal
    size = 1
    while size > 0:
        dv = keys[0]
        v = nodes[0]
        size = _lazy_pop(keys, nodes, size)
        if done[v]:
            continue
        done[v] = 1
        rv, cv = _rc_fast(geom, v)
        for k in range(8):
            u = _neighbour(geom, v, rv, cv, k, False)
            if u < 0 or not (bits[u] >> k) & 1 or done[u]:
                continue
            base, slope = _edge_cost_tab(
                partial, length4, factor, has_factor, round32, u, v, k, wl0, wl1
            )
            du = dv + base + t * slope
            if du < dist[u]:
                dist[u] = du
                hop[u] = k
                if size == keys.shape[0]:
                    keys = _grown(keys)
                    nodes = _grown(nodes)
                _lazy_sift_up(keys, nodes, size, du, u)
                size += 1
    return dist, hop


@nb.njit(cache=True, nogil=True)
def astar_kernel(geom, data, partial, w0, w1, t, start, goal, h1, h2, alpha, beta, work, length4):  # type: ignore[no-untyped-def]
    """A* start → goal at t with heuristic α·h1 + β·h2 (h arrays may be all zero: Dijkstra),
    edge lengths from :func:`length_kernel`'s table.

    ``work`` is (g, via, pos, heap_node, heap_key, touched) from :func:`astar_work`: reused
    from search to search, so a search costs what it settles, not the map's size; the entries
    it touched are reset before it returns. Returns (cost, the path's nodes start → goal (empty
    when the goal is unreachable), settled nodes).
    """
    g, via, pos, heap_node, heap_key, touched = work
    bits = data[1]
    factor, has_factor, round32 = data[3], data[4], data[5]
    wl0, wl1 = w0[3], w1[3]
    n_touched = 0
    g[start] = 0.0
    touched[n_touched] = start
    n_touched += 1
    size = _heap_push_or_decrease(heap_node, heap_key, pos, 0, start, 0.0)
    settled = 0
    while size > 0:
        u, size = _heap_pop(heap_node, heap_key, pos, size)
        settled += 1
        if u == goal:
            break
        gu = g[u]
        ru, cu = _rc_fast(geom, u)
        b = bits[u]
        for k in range(8):
            if not (b >> k) & 1:
                continue
            v = _neighbour(geom, u, ru, cu, k, True)
            if v < 0:
                continue
            hv = alpha * h1[v] + beta * h2[v]
            if not hv < np.inf:  # v cannot reach the goal (inf, or 0·inf = NaN when α or β is 0)
                continue
            base, slope = _edge_cost_tab(
                partial, length4, factor, has_factor, round32, u, v, k, wl0, wl1
            )
            gv = gu + base + t * slope
            if gv < g[v]:
                if g[v] == np.inf:
                    touched[n_touched] = v
                    n_touched += 1
                g[v] = gv
                via[v] = k
                if pos[v] == -2:
                    pos[v] = -1  # reopened (only by rounding: the heuristic is consistent)
                size = _heap_push_or_decrease(heap_node, heap_key, pos, size, v, gv + hv)
    cost = g[goal]
    if cost < np.inf:
        path = trace_kernel(geom, via, start, goal, False)
    else:
        path = np.empty(0, dtype=np.int64)
    for i in range(n_touched):
        u = touched[i]
        g[u] = np.inf
        via[u] = -1
        pos[u] = -1
    return cost, path, settled


def astar_work(n_nodes: int) -> tuple:
    """Work arrays for :func:`astar_kernel` on a lattice of ``n_nodes``. The heap and the
    touched list are allocated but untouched beyond what a search uses (no resident memory)."""
    return (
        np.full(n_nodes, np.inf),
        np.full(n_nodes, -1, dtype=np.int8),
        np.full(n_nodes, -1, dtype=np.int32),
        np.empty(n_nodes, dtype=np.int32),
        np.empty(n_nodes),
        np.empty(n_nodes, dtype=np.int64),
    )


@nb.njit(cache=True)
def trace_kernel(geom, headings, first, last, forward):  # type: ignore[no-untyped-def]
    """Nodes of the path along per-node headings: from ``first`` following next hops
    (``forward``: a backward field's) or from ``last`` back along arrival headings."""
    n = headings.shape[0]
    out = np.empty(n, dtype=np.int64)
    count = 0
    node = first if forward else last
    end = last if forward else first
    out[0] = node
    count = 1
    while node != end:
        k = headings[node]
        if k < 0 or count >= n:
            return out[:0]
        r, c = _rc(geom, node)
        if forward:
            node = _node(geom, r + D_ROW[k], c + D_COL[k])
        else:
            node = _node(geom, r - D_ROW[k], c - D_COL[k])
        out[count] = node
        count += 1
    path = out[:count].copy()
    if not forward:
        path = path[::-1].copy()
    return path


@nb.njit(cache=True)
def max_length_kernel(geom, data):  # type: ignore[no-untyped-def]
    """The largest L_ij (times the soil factor) over the open edges."""
    bits = data[1]
    top = 0.0
    for u in range(bits.shape[0]):
        b = bits[u]
        if b == 0:
            continue
        r, c = _rc(geom, u)
        for k in range(8):
            if (b >> k) & 1:
                v = _node(geom, r + D_ROW[k], c + D_COL[k])
                if v >= 0:
                    top = max(top, _edge_length(data, u, v, k))
    return top


@nb.njit(cache=True)
def reach_kernel(geom, bits, start):  # type: ignore[no-untyped-def]
    """Nodes reachable from ``start`` over open edges (breadth first)."""
    n = bits.shape[0]
    seen = np.zeros(n, dtype=np.bool_)
    queue = np.empty(n, dtype=np.int64)
    seen[start] = True
    queue[0] = start
    head, tail = 0, 1
    while head < tail:
        u = queue[head]
        head += 1
        r, c = _rc(geom, u)
        for k in range(8):
            if (bits[u] >> k) & 1:
                v = _node(geom, r + D_ROW[k], c + D_COL[k])
                if v >= 0 and not seen[v]:
                    seen[v] = True
                    queue[tail] = v
                    tail += 1
    return seen


def max_open_length(f: EdgeFeatures) -> float:
    """The largest open-edge length of ``f`` (N_L of Eq. (4))."""
    lattice = Lattice.of_features(f)
    return float(max_length_kernel(lattice.geometry(), lattice.data()))


@nb.njit(cache=True)
def tabulate_kernel(geom, data, partial, w0, w1, length4):  # type: ignore[no-untyped-def]
    """``(nodes, 8)`` base and slope of every open edge as the searches form them (inf where
    closed), twice: with the lengths formed from the elevations (:func:`_edge_cost`, the
    indexed-heap field's) and read from ``length4`` (:func:`_edge_cost_tab`, the lazy field's
    and A*'s). The bridge by which the tests hold both to the reference's per-edge costs."""
    bits = data[1]
    n = bits.shape[0]
    base = np.full((2, n, 8), np.inf)
    slope = np.full((2, n, 8), np.inf)
    for u in range(n):
        r, c = _rc_fast(geom, u)
        for k in range(8):
            if (bits[u] >> k) & 1:
                v = _neighbour(geom, u, r, c, k, True)
                if v >= 0:
                    base[0, u, k], slope[0, u, k] = _edge_cost(data, partial, u, v, k, w0, w1)
                    base[1, u, k], slope[1, u, k] = _edge_cost_tab(
                        partial, length4, data[3], data[4], data[5], u, v, k, w0[3], w1[3]
                    )
    return base, slope
