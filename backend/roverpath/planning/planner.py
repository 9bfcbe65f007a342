"""Paper step 1 end to end: from a terrain, start and goal to the candidate paths.

``plan_candidates`` computes the edge features once (Eqs. 1–3), runs the weight sweep of Eq. (4)
(:mod:`roverpath.planning.sweep`), groups the distinct paths into candidates
(:mod:`roverpath.planning.candidates`) and smooths each for simulation
(:mod:`roverpath.planning.smoothing`). The result converts to JSON (:meth:`PlanningResult.to_dict`),
the planning part of a plan's result document.

With a soil map, each edge's length in Eq. (4) becomes its effort-equivalent length (the
footprint-mean flat-ground effort factor of the soil times L, :mod:`roverpath.planning.soil_cost`)
and cells of soil the rover cannot drive on are blocked; without one, nothing changes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from roverpath.errors import InputError, PlacementError
from roverpath.planning.candidates import CandidateGroup, GridXY, group_candidates
from roverpath.planning.features import EdgeFeatures, compute_edge_features, with_soil_effort
from roverpath.planning.graph import _HEADING_LUT, PlanningGraph, build_graph, reachable_from
from roverpath.planning.smoothing import smoothed_path_xyz
from roverpath.planning.soil_cost import SoilCost, soil_costs
from roverpath.planning.sweep import SweepResult, SweepSpec, parametric_sweep
from roverpath.rover import Rover
from roverpath.terrain.model import Terrain
from roverpath.terrain.soil_map import SoilMap

if TYPE_CHECKING:
    from roverpath.dynamics.params import DynamicsParams

MAX_CANDIDATES_LIMIT = 26
#: What the placement and no-path messages add when a soil map can block cells.
SOIL_NOTE = ", or soil the rover cannot drive on"
#: Candidates kept when a request names no ``max_candidates``.
DEFAULT_MAX_CANDIDATES = 6
#: ``planner.mode`` values: the exact full-resolution sweep, coarse-to-fine, or by size.
PLANNER_MODES = ("exact", "hierarchical", "auto")
#: ``auto`` plans maps of more cells than this coarse-to-fine (docs/planning.md, "Planning at
#: scale": the exact sweep of a 2048² map takes about 20 s here, of a 4096² one minutes).
AUTO_HIERARCHICAL_CELLS = 2048 * 2048


@dataclass(frozen=True)
class PlannerSpec:
    """Planner settings. ``similarity_m`` None: the rover's overall width; ``resample_spacing_m``
    None: half a cell, at most 0.1 m. ``mode``: one of :data:`PLANNER_MODES`;
    ``coarse_factor`` None: :func:`~roverpath.planning.hierarchical.coarse_factor_for`."""

    sweep: SweepSpec = field(default_factory=SweepSpec)
    similarity_m: float | None = None
    max_candidates: int = DEFAULT_MAX_CANDIDATES
    resample_spacing_m: float | None = None
    mode: str = "auto"
    coarse_factor: int | None = None

    def __post_init__(self) -> None:
        if self.mode not in PLANNER_MODES:
            raise InputError(
                f"planner mode must be one of {', '.join(PLANNER_MODES)}, got {self.mode!r}.",
                field="mode",
            )
        if self.coarse_factor is not None and (
            isinstance(self.coarse_factor, bool)
            or not isinstance(self.coarse_factor, int)
            or not 2 <= self.coarse_factor <= 64
        ):
            raise InputError(
                f"coarse_factor must be an integer from 2 to 64, got {self.coarse_factor!r}.",
                field="coarse_factor",
            )
        if (
            isinstance(self.max_candidates, bool)
            or not isinstance(self.max_candidates, int)
            or not (1 <= self.max_candidates <= MAX_CANDIDATES_LIMIT)
        ):
            raise InputError(
                f"max_candidates must be an integer from 1 to {MAX_CANDIDATES_LIMIT}, "
                f"got {self.max_candidates!r}."
            )
        for name in ("similarity_m", "resample_spacing_m"):
            value = getattr(self, name)
            if value is not None and (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value) and value > 0)
            ):
                raise InputError(f"{name} must be a positive number of metres, got {value!r}.")


@dataclass(frozen=True, eq=False)
class Endpoint:
    requested_m: tuple[float, float]
    node: tuple[int, int]
    xyz_m: tuple[float, float, float]

    def to_dict(self) -> dict[str, Any]:
        return {
            "requested_m": list(self.requested_m),
            "node": list(self.node),
            "snapped_m": list(self.xyz_m),
        }


@dataclass(frozen=True, eq=False)
class Candidate:
    """A candidate path: the representative of a group of similar sweep paths."""

    label: str
    path_ids: tuple[int, ...]
    representative_path_id: int
    weights: dict[str, float]
    nodes: NDArray[np.int64]
    path_xyz_m: NDArray[np.float64]
    smoothed_xyz_m: NDArray[np.float64]
    length_m: float
    planning_cost: float
    planning_cost_w_l: float
    terrain_index: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "path_ids": list(self.path_ids),
            "representative_path_id": self.representative_path_id,
            "weights": self.weights,
            "nodes": self.nodes.tolist(),
            "path_xyz": np.round(self.path_xyz_m, 6).tolist(),
            "smoothed_xyz": np.round(self.smoothed_xyz_m, 6).tolist(),
            "length_m": self.length_m,
            "planning_cost": self.planning_cost,
            "planning_cost_w_l": self.planning_cost_w_l,
            "terrain_index": self.terrain_index,
        }


@dataclass(frozen=True, eq=False)
class PlanningResult:
    terrain: Terrain
    rover: Rover
    spec: PlannerSpec
    start: Endpoint
    goal: Endpoint
    sweep: SweepResult | None
    candidates: list[Candidate]
    no_path: dict[str, Any] | None
    normalisation: dict[str, float]
    similarity_m: float
    soil_map: SoilMap | None = None
    soil_costs: dict[str, SoilCost] | None = None
    #: which planner ran: ``{"mode": "exact"}`` or the hierarchical run's facts
    mode_info: dict[str, Any] = field(default_factory=lambda: {"mode": "exact"})

    def soil_dict(self) -> dict[str, Any] | None:
        """The soil map's legend and class counts and each soil's planning cost, or None."""
        if self.soil_map is None:
            return None
        return {
            **self.soil_map.to_dict(),
            "costs": {k: v.to_dict() for k, v in (self.soil_costs or {}).items()},
        }

    def to_dict(self) -> dict[str, Any]:
        sweep = self.sweep
        label_of = {pid: c.label for c in self.candidates for pid in c.path_ids}
        paths = []
        if sweep is not None:
            for p in sweep.paths:
                w_l = sweep.w_l_values[list(p.point_indices)]
                paths.append(
                    {
                        "path_id": p.path_id,
                        "candidate": label_of.get(p.path_id),
                        "w_l_min": float(w_l.min()),
                        "w_l_max": float(w_l.max()),
                        "length_m": path_length_m(self.terrain, p.nodes),
                        "nodes": p.nodes.tolist(),
                    }
                )
        return {
            "terrain": self.terrain.summary(),
            "rover": self.rover.to_dict(),
            "planner": {
                "w_b": self.spec.sweep.w_b,
                "w_l_min": self.spec.sweep.w_l_min,
                "w_l_max": self.spec.sweep.w_l_max,
                "w_l_step": self.spec.sweep.w_l_step,
                "inclination_total": self.spec.sweep.inclination_total,
                "roll_share": self.spec.sweep.roll_share,
                "similarity_m": self.similarity_m,
                "max_candidates": self.spec.max_candidates,
                "normalisation": self.normalisation,
                "dijkstra_runs": sweep.dijkstra_runs if sweep else 0,
                "sweep_points": self.spec.sweep.n_points,
                "mode_requested": self.spec.mode,
                **self.mode_info,
                **({"soil": self.soil_dict()} if self.soil_map is not None else {}),
            },
            "start": self.start.to_dict(),
            "goal": self.goal.to_dict(),
            "sweep": sweep.table() if sweep else [],
            "paths": paths,
            "candidates": [c.to_dict() for c in self.candidates],
            "no_path": self.no_path,
        }


def path_length_m(terrain: Terrain, nodes: NDArray[np.int_]) -> float:
    """3-D length of a node path, the sum of Eq. (3) over its edges."""
    x, y = terrain.node_xy_m(nodes[:, 0], nodes[:, 1])
    z = terrain.elevation_m[nodes[:, 0], nodes[:, 1]]
    return float(np.sum(np.sqrt(np.diff(x) ** 2 + np.diff(y) ** 2 + np.diff(z) ** 2)))


def cell_of_point(terrain: Terrain, xy_m: tuple[float, float], which: str) -> tuple[int, int]:
    """The cell of a start or goal given in metres: PlacementError (422) when it is not two
    finite numbers, lies off the map, or falls on nodata. The cheap checks an API can make
    before it queues a plan; :func:`locate_endpoint` adds the rover's own."""
    field_name = f"{which}_m"
    try:
        x, y = (float(v) for v in xy_m)
    except (TypeError, ValueError):
        raise PlacementError(
            f"the {which} must be two numbers x, y in metres, got {xy_m!r}.", field=field_name
        ) from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise PlacementError(f"the {which} ({x}, {y}) is not a finite point.", field=field_name)
    if not terrain.contains_xy(x, y):
        d = terrain.resolution_m
        raise PlacementError(
            f"the {which} ({x:g}, {y:g}) m lies outside the map, which spans x 0–"
            f"{(terrain.cols - 1) * d:g} m and y 0–{(terrain.rows - 1) * d:g} m "
            "(DEM frame: origin at the centre of the lower-left cell).",
            field=field_name,
        )
    row, col = terrain.nearest_node(x, y)
    if not math.isfinite(float(terrain.elevation_m[row, col])):
        raise PlacementError(
            f"the {which} ({x:g}, {y:g}) m falls on cell [{row}, {col}], which has no "
            "elevation (nodata); choose a point on valid terrain.",
            field=field_name,
        )
    return row, col


def locate_endpoint(
    terrain: Terrain,
    graph: PlanningGraph,
    xy_m: tuple[float, float],
    which: str,
    *,
    soil_note: str = "",
) -> Endpoint:
    """Snap a start or goal in metres to its node; refuse it when the rover cannot use it."""
    field_name = f"{which}_m"
    row, col = cell_of_point(terrain, xy_m, which)
    x, y = (float(v) for v in xy_m)
    z = float(terrain.elevation_m[row, col])
    node = row * terrain.cols + col
    # the rover must be able to stand on the cell (some heading open from it) and, for the goal,
    # to arrive there
    usable = graph.out_degree_of(node) > 0 and (which == "start" or graph.in_degree(node) > 0)
    if not usable:
        verb = "leave" if which == "start" else "reach or stand on"
        raise PlacementError(
            f"the rover cannot {verb} the {which} cell [{row}, {col}] at ({x:g}, {y:g}) m: "
            f"every heading is blocked there (roll or pitch over "
            f"{graph.features.max_inclination_rad * 180 / math.pi:g}°, or the rover's "
            f"footprint reaches off the map or onto nodata{soil_note}). Choose a flatter spot "
            "nearby, at least half the rover's length from the map's edge.",
            field=field_name,
        )
    px, py = terrain.node_xy_m(row, col)
    return Endpoint(requested_m=(x, y), node=(row, col), xyz_m=(float(px), float(py), z))


def plan_candidates(
    terrain: Terrain,
    start_m: tuple[float, float],
    goal_m: tuple[float, float],
    rover: Rover | None = None,
    spec: PlannerSpec | None = None,
    *,
    soil_map: SoilMap | None = None,
    dynamics_params: DynamicsParams | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> PlanningResult:
    """Sweep, group and smooth: the candidate paths of paper §5.2 (see the module docstring).

    ``soil_map`` (the DEM's shape) makes the length term soil-aware; ``dynamics_params`` sets
    the drive train and speed its effort factors assume (default: :class:`DynamicsParams`).
    ``should_stop`` is asked between the sweep's searches (:func:`parametric_sweep`).
    """
    rover = rover or Rover()
    spec = spec or PlannerSpec()
    if soil_map is not None and soil_map.shape != terrain.shape:
        raise InputError(
            f"the soil map is {soil_map.shape[0]}×{soil_map.shape[1]} cells but the DEM is "
            f"{terrain.rows}×{terrain.cols}; they must have the same grid.",
            field="soil_map",
        )
    if spec.mode == "hierarchical" or (
        spec.mode == "auto" and terrain.rows * terrain.cols > AUTO_HIERARCHICAL_CELLS
    ):
        from roverpath.planning.coarse_to_fine import plan_hierarchical

        return plan_hierarchical(
            terrain,
            start_m,
            goal_m,
            rover,
            spec,
            soil_map=soil_map,
            dynamics_params=dynamics_params,
            should_stop=should_stop,
        )
    features = compute_edge_features(terrain, rover)
    costs: dict[str, SoilCost] | None = None
    soil_note = ""
    if soil_map is not None:
        costs = soil_costs(soil_map.soils_in_use, rover, dynamics_params)
        features = _apply_soil_map(features, terrain, rover, soil_map, costs)
        soil_note = SOIL_NOTE
    graph = build_graph(features)
    start = locate_endpoint(terrain, graph, start_m, "start", soil_note=soil_note)
    goal = locate_endpoint(terrain, graph, goal_m, "goal", soil_note=soil_note)
    if start.node == goal.node:
        raise PlacementError(
            f"the start and goal snap to the same cell {list(start.node)}; put them at least "
            f"one cell ({terrain.resolution_m:g} m) apart.",
            field="goal_m",
        )
    similarity = spec.similarity_m if spec.similarity_m is not None else rover.footprint_width_m
    s = start.node[0] * terrain.cols + start.node[1]
    g = goal.node[0] * terrain.cols + goal.node[1]
    sweep = parametric_sweep(graph, spec.sweep, s, g, should_stop=should_stop)

    def result(
        sweep: SweepResult | None, candidates: list[Candidate], no_path: dict[str, Any] | None
    ) -> PlanningResult:
        return PlanningResult(
            terrain=terrain,
            rover=rover,
            spec=spec,
            start=start,
            goal=goal,
            sweep=sweep,
            candidates=candidates,
            no_path=no_path,
            normalisation=graph.normalisation,
            similarity_m=similarity,
            soil_map=soil_map,
            soil_costs=costs,
        )

    if sweep is None:
        return result(None, [], _explain_no_path(graph, s, g, soil_note))
    candidates = sweep_candidates(
        terrain,
        sweep,
        spec,
        similarity,
        path_cost=graph.path_cost,
        terrain_index=lambda nodes: _terrain_index(graph, nodes),
    )
    return result(sweep, candidates, None)


def _apply_soil_map(
    features: EdgeFeatures,
    terrain: Terrain,
    rover: Rover,
    soil_map: SoilMap,
    costs: dict[str, SoilCost],
) -> EdgeFeatures:
    """Effort-equivalent lengths and soil blocking (:func:`features.with_soil_effort`).

    One passable soil everywhere changes nothing: its factor multiplies every length and the
    map-maximum normalisation of Eq. (4) divides it out again, so the features are returned
    as they are (and the plan is the no-map plan exactly, not up to rounding).
    """
    if soil_map.is_uniform and costs[soil_map.soils_in_use[0]].passable:
        return features
    rows_of, names = soil_map.table()
    factor_of = np.array([costs[n].factor if costs[n].passable else 1.0 for n in names])
    blocked_of = np.array([not costs[n].passable for n in names])
    return with_soil_effort(
        features, rover, terrain.resolution_m, factor_of[rows_of], blocked_of[rows_of]
    )


def sweep_candidates(
    terrain: Terrain,
    sweep: SweepResult,
    spec: PlannerSpec,
    similarity_m: float,
    *,
    path_cost: Callable[[NDArray[np.int64], NDArray[np.float64]], float],
    terrain_index: Callable[[NDArray[np.int64]], dict[str, float]],
) -> list[Candidate]:
    """The sweep's distinct paths grouped into candidates (:func:`group_candidates`), each
    built by :func:`candidate_of`."""
    groups = group_candidates(
        sweep,
        GridXY(terrain.rows, terrain.resolution_m),
        similarity_m=similarity_m,
        max_candidates=spec.max_candidates,
    )
    spacing = spec.resample_spacing_m or min(0.5 * terrain.resolution_m, 0.1)
    return [
        candidate_of(terrain, sweep, grp, spacing, path_cost=path_cost, terrain_index=terrain_index)
        for grp in groups
    ]


def candidate_of(
    terrain: Terrain,
    sweep: SweepResult,
    group: CandidateGroup,
    spacing_m: float,
    *,
    path_cost: Callable[[NDArray[np.int64], NDArray[np.float64]], float],
    terrain_index: Callable[[NDArray[np.int64]], dict[str, float]],
) -> Candidate:
    """The candidate of a group: its representative's path, smoothed, its weight ranges
    (Table 1), its Eq. (4) cost at its middle sweep point by ``path_cost`` and its static
    indices by ``terrain_index`` (the whole map's graph, or the coarse-to-fine corridor)."""
    rep = group.representative
    nodes = rep.nodes
    points = list(group.point_indices)
    weights = [sweep.spec.weights(float(sweep.w_l_values[i])) for i in points]
    ranges = {
        "w_b": weights[0].w_b,
        "w_l_min": min(w.w_l for w in weights),
        "w_l_max": max(w.w_l for w in weights),
        "w_roll_min": min(w.w_roll for w in weights),
        "w_roll_max": max(w.w_roll for w in weights),
        "w_pitch_min": min(w.w_pitch for w in weights),
        "w_pitch_max": max(w.w_pitch for w in weights),
    }
    ranges = {k: round(v, 12) for k, v in ranges.items()}
    own = list(rep.point_indices)
    mid = own[len(own) // 2]
    w_mid = sweep.spec.weights(float(sweep.w_l_values[mid]))
    x, y = terrain.node_xy_m(nodes[:, 0], nodes[:, 1])
    z = terrain.elevation_m[nodes[:, 0], nodes[:, 1]]
    return Candidate(
        label=group.label,
        path_ids=tuple(sorted(p.path_id for p in group.members)),
        representative_path_id=rep.path_id,
        weights=ranges,
        nodes=nodes,
        path_xyz_m=np.column_stack([x, y, z]).astype(np.float64),
        # rounded as the JSON holds it, so that a run from the JSON (the service) is this run
        smoothed_xyz_m=np.round(smoothed_path_xyz(terrain, nodes, spacing_m), 6),
        length_m=path_length_m(terrain, nodes),
        planning_cost=path_cost(nodes, w_mid.vector()),
        planning_cost_w_l=w_mid.w_l,
        terrain_index=terrain_index(nodes),
    )


def _terrain_index(graph: PlanningGraph, nodes: NDArray[np.int64]) -> dict[str, float]:
    """Static (planning-time) indices along the path: Eqs. (1)–(2) at each edge."""
    f = graph.features
    step = nodes[1:] - nodes[:-1]
    o = _HEADING_LUT[step[:, 0] + 1, step[:, 1] + 1] % 4
    r, c = nodes[:-1, 0], nodes[:-1, 1]
    rough = f.roughness_m[o, r, c].astype(np.float64)
    return {
        "max_roughness_m": float(rough.max()),
        "mean_roughness_m": float(rough.mean()),
        "max_roll_deg": float(np.degrees(f.roll_rad[o, r, c].max())),
        "max_pitch_deg": float(np.degrees(f.pitch_rad[o, r, c].max())),
    }


def _explain_no_path(
    graph: PlanningGraph, start: int, goal: int, soil_note: str = ""
) -> dict[str, Any]:
    reach = reachable_from(graph, start)
    n_reach = int(reach.sum())
    traversable_cells = int(np.count_nonzero(graph.features.open_bits))
    return {
        "reason": (
            f"no path exists: the goal lies in a part of the map cut off from the start by "
            f"blocked ground (slopes over the rover's "
            f"{graph.features.max_inclination_rad * 180 / math.pi:g}° limit or nodata"
            f"{soil_note}). From the "
            f"start the rover can reach {n_reach} of the map's {graph.n_nodes} cells."
        ),
        "start_region_cells": n_reach,
        "traversable_cells": traversable_cells,
        "start_region_bbox_rc": _bbox(reach),
    }


def _bbox(mask: NDArray[np.bool_]) -> list[int]:
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    return [int(rows[0]), int(cols[0]), int(rows[-1]), int(cols[-1])]
