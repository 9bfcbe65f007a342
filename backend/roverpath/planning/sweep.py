"""The weight sweep of paper §5.2: many least-cost paths, one per weight set, found exactly.

The paper sweeps W_L from 0 to 0.75 in steps of 0.01 with W_B = 0.25 and
W_θx = W_θy = (0.75 − W_L)/2, runs Dijkstra for each of the 76 weight sets and keeps the distinct
paths. :class:`SweepSpec` generalises that family (every number is an input): the weights are an
affine function of the sweep parameter t = W_L,

    w(t) = w0 + t·w1,  so a path's cost  C_p(t) = S_p·w0 + t·S_p·w1  is a line in t,

where S_p is the vector of the path's summed normalised features. The optimal cost
C*(t) = min_p C_p(t) is therefore concave and piecewise linear, and the optimal path is
piecewise constant in t, and each path is optimal on one interval of t. :func:`parametric_sweep`
finds every path that is optimal at some sweep point with fewer shortest-path searches than sweep
points, by a breakpoint search in the spirit of parametric shortest paths (Gusfield 1980):

1. solve at a few sweep points (both ends and ``n_fields − 2`` between): a lower-bound backward
   field from the goal at each (:meth:`GridSearch.bound_field`), which guides the later
   searches, and an A* search on that field alone for the point's own path;
2. for two neighbouring solved points t_a < t_b with paths p_a, p_b: if p_a = p_b it is optimal
   on all of [t_a, t_b] (a line touching a concave function at two points lies on it in
   between);
3. else solve at the sweep point nearest to where the lines of p_a and p_b cross, the likeliest
   breakpoint, and search the two halves the same way;
4. an interval with no sweep point strictly inside is done.

Every search settles one sweep point, so there are never more searches than points, and usually
about twice the number of distinct paths. Finally each sweep point takes the discovered path
whose line is lowest there: exactly what Dijkstra at that point returns (up to exact ties
between different paths, which the tie-break term of Eq. (4) makes rare on real terrain).
The searches are the compiled ones of :mod:`roverpath.planning.grid_search`;
:func:`brute_force_sweep` (scipy's Dijkstra at every point) is the readable reference the tests
hold this to.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from roverpath.errors import InputError, StopRequestedError
from roverpath.planning.graph import (
    TIE_BREAK_LENGTH_WEIGHT,
    PlanningGraph,
    ShortestPath,
    Weights,
    shortest_path,
)
from roverpath.planning.grid_search import GridSearch, Probe
from roverpath.planning.lattice import Lattice

MAX_SWEEP_POINTS = 10_001
# two costs this close (relative) are the same number: Dijkstra's and our own summation differ
# in rounding only
_COST_RTOL = 1e-9


@dataclass(frozen=True)
class SweepSpec:
    """The weight family of the sweep: W_B fixed, W_L over a grid, the rest shares a total.

    W_θx = roll_share·(inclination_total − W_L), W_θy = (1 − roll_share)·(inclination_total −
    W_L). The paper's defaults: W_B 0.25, W_L 0.00–0.75 step 0.01, total 0.75, share 0.5.
    """

    w_b: float = 0.25
    w_l_min: float = 0.0
    w_l_max: float = 0.75
    w_l_step: float = 0.01
    inclination_total: float = 0.75
    roll_share: float = 0.5

    def __post_init__(self) -> None:
        for name in ("w_b", "w_l_min", "w_l_max", "w_l_step", "inclination_total", "roll_share"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
            ):
                raise InputError(f"sweep {name} must be a finite number, got {value!r}.")
        if self.w_b < 0:
            raise InputError(f"sweep w_b must not be negative, got {self.w_b}.")
        if self.w_l_step <= 0:
            raise InputError(f"sweep w_l_step must be positive, got {self.w_l_step}.")
        if not 0 <= self.w_l_min <= self.w_l_max:
            raise InputError(
                f"sweep range must satisfy 0 ≤ w_l_min ≤ w_l_max, got {self.w_l_min}–"
                f"{self.w_l_max}."
            )
        if self.w_l_max > self.inclination_total + 1e-12:
            raise InputError(
                f"sweep w_l_max {self.w_l_max} exceeds inclination_total "
                f"{self.inclination_total}: the roll and pitch weights would be negative."
            )
        if not 0 <= self.roll_share <= 1:
            raise InputError(f"sweep roll_share must lie in [0, 1], got {self.roll_share}.")
        # compare the ratio first: a vanishing step makes it inf, which floor() cannot take
        ratio = (self.w_l_max - self.w_l_min) / self.w_l_step
        if ratio >= MAX_SWEEP_POINTS or self.n_points > MAX_SWEEP_POINTS:
            raise InputError(
                f"the sweep has {ratio + 1:,.0f} weight sets, over the limit of "
                f"{MAX_SWEEP_POINTS:,}; use a larger w_l_step."
            )

    @property
    def n_points(self) -> int:
        return math.floor((self.w_l_max - self.w_l_min) / self.w_l_step + 1e-9) + 1

    def w_l_values(self) -> NDArray[np.float64]:
        """The sweep points, rounded so 0.01 steps print as 0.01, 0.02 ..."""
        values = self.w_l_min + self.w_l_step * np.arange(self.n_points)
        return np.round(values, 12)

    def weights(self, w_l: float) -> Weights:
        rest = self.inclination_total - w_l
        return Weights(
            w_b=self.w_b,
            w_l=float(w_l),
            w_roll=self.roll_share * rest,
            w_pitch=(1.0 - self.roll_share) * rest,
        )

    def affine(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(w0, w1) with w(t) = w0 + t·w1, in FEATURES order (W_B, W_θx, W_θy, W_L)."""
        w0 = np.array(
            [
                self.w_b,
                self.roll_share * self.inclination_total,
                (1 - self.roll_share) * self.inclination_total,
                0.0,
            ]
        )
        w1 = np.array([0.0, -self.roll_share, -(1 - self.roll_share), 1.0])
        return w0, w1


#: The paper's sweep: the defaults every caller (API schema, CLI, request inputs) shows.
DEFAULT_SWEEP = SweepSpec()


@dataclass(frozen=True, eq=False)
class SweepPath:
    """A distinct optimal path of the sweep with the sweep points where it is optimal."""

    path_id: int
    nodes: NDArray[np.int64]
    feature_sums: NDArray[np.float64]
    point_indices: tuple[int, ...]

    def cost_line(self, w0: NDArray[np.float64], w1: NDArray[np.float64]) -> tuple[float, float]:
        """(intercept, slope) of C_p(t), tie-break term included."""
        tie = np.array([0.0, 0.0, 0.0, TIE_BREAK_LENGTH_WEIGHT])
        return float(self.feature_sums @ (w0 + tie)), float(self.feature_sums @ w1)


@dataclass(frozen=True, eq=False)
class SweepResult:
    """The sweep: per sweep point its weights and path id; the distinct paths; the effort."""

    spec: SweepSpec
    w_l_values: NDArray[np.float64]
    point_path_ids: NDArray[np.int64]
    paths: list[SweepPath]
    dijkstra_runs: int
    point_costs: NDArray[np.float64] = field(repr=False)

    def table(self) -> list[dict[str, float | int]]:
        """The ``sweep`` array of the planning JSON (one entry per weight set)."""
        rows: list[dict[str, float | int]] = []
        for w_l, pid in zip(self.w_l_values, self.point_path_ids, strict=True):
            w = self.spec.weights(float(w_l))
            rows.append(
                {
                    "w_b": w.w_b,
                    "w_l": round(w.w_l, 12),
                    "w_roll": round(w.w_roll, 12),
                    "w_pitch": round(w.w_pitch, 12),
                    "path_id": int(pid),
                }
            )
        return rows


class _Solver:
    """scipy Dijkstra at a sweep parameter t, counting runs; costs(t) = A + t·G per edge."""

    def __init__(self, graph: PlanningGraph, spec: SweepSpec, start: int, goal: int) -> None:
        self.graph = graph
        self.w0, self.w1 = spec.affine()
        self.base = graph.edge_costs(self.w0, tie_break=True)
        self.slope = graph.edge_costs(self.w1, tie_break=False)
        self.start = start
        self.goal = goal
        self.runs = 0

    def solve(self, t: float) -> ShortestPath | None:
        self.runs += 1
        costs = self.base + t * self.slope
        return shortest_path(self.graph, costs, self.start, self.goal)


#: Intervals of the breakpoint search probed at once (their A* searches run side by side).
PROBES_AT_ONCE = 2

#: Maps of more nodes than this get :data:`LARGE_MAP_FIELDS` backward fields instead of 4.
LARGE_MAP_NODES = 2**21
LARGE_MAP_FIELDS = 6


def fields_for(n_nodes: int) -> int:
    """Backward fields of the sweep: 4, or 6 on large maps. More fields cost full searches
    but tighten the A* heuristic between them; on a 2048² fBm map 6 fields settle a third of
    the A* nodes of 4 (docs/planning.md, "Planning at scale"). Results do not depend on it."""
    return LARGE_MAP_FIELDS if n_nodes > LARGE_MAP_NODES else 4


class TiledGraph(Protocol):
    """A graph on a tiled lattice the sweep can search (the coarse-to-fine planner's corridor,
    :class:`~roverpath.planning.hierarchical.Corridor`): its nodes are the lattice's."""

    @property
    def lattice(self) -> Lattice: ...

    @property
    def normalisation(self) -> dict[str, float]: ...

    @property
    def n_nodes(self) -> int: ...

    def path_feature_sums(self, nodes: NDArray[np.int64]) -> NDArray[np.float64]: ...


def _key(nodes: NDArray[np.int64]) -> bytes:
    return np.ascontiguousarray(nodes, dtype=np.int64).tobytes()


def parametric_sweep(
    graph: PlanningGraph | TiledGraph,
    spec: SweepSpec,
    start: int,
    goal: int,
    *,
    n_fields: int | None = None,
    threads: int = 2,
    should_stop: Callable[[], bool] | None = None,
) -> SweepResult | None:
    """Every distinct optimal path of the sweep, by breakpoint search (module docstring).

    The searches are the compiled ones of :mod:`roverpath.planning.grid_search`: a lower-bound
    backward field from the goal at each field point (:mod:`roverpath.planning.bound_field`),
    an A* search guided by that field for its own point, then A* guided by two fields for
    every other point probed.

    ``n_fields`` backward fields (None: :func:`fields_for`) are computed ``threads`` at a time
    (the compiled kernel releases the GIL), and the A* searches of :data:`PROBES_AT_ONCE`
    intervals run ``threads`` at a time; the result depends on neither.

    ``graph`` is the whole map's or a :class:`TiledGraph` (``start`` and ``goal`` are then its
    lattice's node indices); the paths are ``(n, 2)`` map [row, col] either way.

    Returns None when the goal cannot be reached from the start at all (the blocked edges do not
    depend on the weights, so then no weight set has a path). ``should_stop`` is asked before
    each search; when it answers True the sweep raises
    :class:`~roverpath.errors.StopRequestedError`.
    """

    def check_stop() -> None:
        if should_stop is not None and should_stop():
            raise StopRequestedError("the planning sweep was stopped on request")

    w0, w1 = spec.affine()
    if n_fields is None:
        n_fields = fields_for(graph.n_nodes)
    if isinstance(graph, PlanningGraph):
        search = GridSearch(graph, w0, w1)
    else:
        search = GridSearch(None, w0, w1, lattice=graph.lattice, normalisation=graph.normalisation)
    tie = np.array([0.0, 0.0, 0.0, TIE_BREAK_LENGTH_WEIGHT])
    grid = spec.w_l_values()
    known: dict[bytes, NDArray[np.int64]] = {}
    lines: dict[bytes, tuple[float, float]] = {}
    runs = 0

    def add(nodes: NDArray[np.int64]) -> bytes:
        key = _key(nodes)
        if key not in known:
            known[key] = nodes
            sums = graph.path_feature_sums(nodes)
            lines[key] = (float(sums @ (w0 + tie)), float(sums @ w1))
        return key

    # backward fields at a few sweep points: in pairs, the A* heuristic for every point between
    # them
    field_t = np.unique(
        grid[np.round(np.linspace(0, len(grid) - 1, min(len(grid), n_fields))).astype(int)]
    )
    # The fields are lower bounds (GridSearch.bound_field), not exact costs, so each field's
    # own point is solved by an A* search guided by that field alone: a near-exact heuristic,
    # so the search settles little more than the path (one run: field and search settle one
    # point together).
    fields: list[NDArray[np.float32]] = []
    # ``threads`` fields at a time; when the first does not reach the start, no weight set
    # has a path and the sweep stops there
    pending = [float(t) for t in field_t]
    while pending:
        check_stop()
        batch, pending = pending[:threads], pending[threads:]
        for bound in search.bound_fields(batch, goal, threads=threads):
            runs += 1
            if not np.isfinite(bound[start]):
                return None
            fields.append(bound)
    check_stop()
    own = search.astar_many(
        [(float(t), f, f, 1.0, 0.0) for t, f in zip(field_t, fields, strict=True)],
        start,
        goal,
        threads=threads,
    )
    field_keys: list[bytes] = []
    for result in own:
        assert result is not None  # the goal is reachable: the fields said so
        field_keys.append(add(result[1]))

    def probe(t: float) -> Probe:
        """The A* search at t: t and the heuristic of the two fields bracketing it."""
        j = int(np.clip(np.searchsorted(field_t, t), 1, len(field_t) - 1))
        t1, t2 = float(field_t[j - 1]), float(field_t[j])
        alpha = (t2 - t) / (t2 - t1)
        return t, fields[j - 1], fields[j], alpha, 1.0 - alpha

    stack = [
        (float(field_t[i]), field_keys[i], float(field_t[i + 1]), field_keys[i + 1])
        for i in range(len(field_t) - 1)
    ]
    while stack:
        # the top PROBES_AT_ONCE intervals that still need a probe, searched at once (in
        # ``threads`` threads); their answers are then taken in this order, so the result does
        # not depend on ``threads``
        probes: list[tuple[float, bytes, float, bytes, float]] = []
        while stack and len(probes) < PROBES_AT_ONCE:
            ta, ka, tb, kb = stack.pop()
            if ka == kb:
                continue  # optimal at both ends, so on all of [ta, tb]
            interior = grid[(grid > ta + 1e-12) & (grid < tb - 1e-12)]
            if len(interior) == 0:
                continue
            (a_a, b_a), (a_b, b_b) = lines[ka], lines[kb]
            crossing = (a_b - a_a) / (b_a - b_b) if b_a != b_b else 0.5 * (ta + tb)
            # probe the sweep point nearest to where the two lines cross: the likeliest place
            # of the breakpoint, and every probe settles one point, so runs never outnumber
            # points
            t_eval = float(interior[np.argmin(np.abs(interior - crossing))])
            probes.append((ta, ka, tb, kb, t_eval))
        if not probes:
            continue
        check_stop()
        found = search.astar_many([probe(p[4]) for p in probes], start, goal, threads=threads)
        for (ta, ka, tb, kb, t_eval), result in zip(probes, found, strict=True):
            assert result is not None  # the goal is reachable: the fields said so
            cost, nodes = result
            runs += 1
            best = min(lines, key=lambda k: lines[k][0] + lines[k][1] * t_eval)
            if cost >= lines[best][0] + lines[best][1] * t_eval - _COST_RTOL * abs(cost) - 1e-12:
                km = best  # a known path is optimal at t_eval
            else:
                km = add(nodes)
            stack.append((ta, ka, t_eval, km))
            stack.append((t_eval, km, tb, kb))

    keys = list(lines)
    intercepts = np.array([lines[k][0] for k in keys])
    slopes = np.array([lines[k][1] for k in keys])
    winner = np.argmin(intercepts[None, :] + grid[:, None] * slopes[None, :], axis=1)
    return _assemble(graph, spec, grid, [known[keys[w]] for w in winner], runs)


def brute_force_sweep(
    graph: PlanningGraph, spec: SweepSpec, start: int, goal: int
) -> SweepResult | None:
    """The reference: one Dijkstra per sweep point."""
    solver = _Solver(graph, spec, start, goal)
    grid = spec.w_l_values()
    chosen = []
    for t in grid:
        path = solver.solve(float(t))
        if path is None:
            return None
        chosen.append(path.nodes)
    return _assemble(graph, spec, grid, chosen, solver.runs)


def _assemble(
    graph: PlanningGraph | TiledGraph,
    spec: SweepSpec,
    grid: NDArray[np.float64],
    chosen: list[NDArray[np.int64]],
    runs: int,
) -> SweepResult:
    """Number the distinct paths in order of first appearance from the largest W_L down."""
    ids: dict[bytes, int] = {}
    members: dict[int, list[int]] = {}
    nodes_of: dict[int, NDArray[np.int64]] = {}
    point_ids = np.empty(len(grid), dtype=np.int64)
    for index in range(len(grid) - 1, -1, -1):
        key = _key(chosen[index])
        if key not in ids:
            ids[key] = len(ids)
            nodes_of[ids[key]] = chosen[index]
            members[ids[key]] = []
        point_ids[index] = ids[key]
        members[ids[key]].append(index)
    w0, w1 = spec.affine()
    paths = []
    for pid in range(len(ids)):
        sums = graph.path_feature_sums(nodes_of[pid])
        paths.append(
            SweepPath(
                path_id=pid,
                nodes=nodes_of[pid],
                feature_sums=sums,
                point_indices=tuple(sorted(members[pid])),
            )
        )
    point_costs = np.array(
        [
            paths[int(pid)].cost_line(w0, w1)[0] + float(t) * paths[int(pid)].cost_line(w0, w1)[1]
            for t, pid in zip(grid, point_ids, strict=True)
        ]
    )
    return SweepResult(
        spec=spec,
        w_l_values=grid,
        point_path_ids=point_ids,
        paths=paths,
        dijkstra_runs=runs,
        point_costs=point_costs,
    )
