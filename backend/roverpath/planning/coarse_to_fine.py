"""``planner.mode = hierarchical``: the coarse sweep, the corridor, the refined candidates.

The mechanics (block averaging, corridor tiles, the refinement search) are in
:mod:`roverpath.planning.hierarchical`; this module runs them in order and builds the same
:class:`~roverpath.planning.planner.PlanningResult` as the exact planner, with the facts of the
run under ``planner`` (``mode``, ``coarse_factor``, the corridor's size, widenings, fallbacks).

Where the coarse level cannot plan (its start or goal block is blocked or nodata, or it finds
no connection) or no candidate has a path inside the widest corridor, the map is planned
exactly when it is small enough (:data:`EXACT_FALLBACK_CELLS`),
and otherwise the result has no candidates and a ``no_path`` reason saying what failed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from roverpath.errors import PlacementError
from roverpath.planning import hierarchical as h
from roverpath.planning.features import HEADINGS
from roverpath.planning.graph import TIE_BREAK_LENGTH_WEIGHT
from roverpath.planning.planner import (
    Candidate,
    Endpoint,
    PlannerSpec,
    PlanningResult,
    cell_of_point,
    path_length_m,
    plan_candidates,
)
from roverpath.planning.smoothing import smoothed_path_xyz
from roverpath.planning.sweep import SweepPath, SweepResult
from roverpath.rover import Rover
from roverpath.terrain.model import Terrain

#: Maps up to this many cells fall back to the exact planner when coarse-to-fine fails: its
#: memory fits (docs/planning.md, "Planning at scale"), its time is minutes at worst.
EXACT_FALLBACK_CELLS = 4096 * 4096


def _endpoint(terrain: Terrain, xy_m: tuple[float, float], which: str) -> Endpoint:
    row, col = cell_of_point(terrain, xy_m, which)
    px, py = terrain.node_xy_m(row, col)
    z = float(terrain.elevation_m[row, col])
    x, y = (float(v) for v in xy_m)
    return Endpoint(requested_m=(x, y), node=(row, col), xyz_m=(float(px), float(py), z))


def _check_usable(corridor: h.Corridor, end: Endpoint, which: str) -> None:
    """The exact planner's refusal of a start or goal the rover cannot use, on the corridor."""
    lat = corridor.lattice
    row, col = end.node
    node = int(lat.node_of(np.array([row]), np.array([col]))[0])
    usable = node >= 0 and lat.open_bits[node] != 0
    if usable and which == "goal":
        inbound = 0
        for k, (dr, dc) in enumerate(HEADINGS):
            u = int(lat.node_of(np.array([row - dr]), np.array([col - dc]))[0])
            if 0 <= row - dr < lat.rows and 0 <= col - dc < lat.cols and u >= 0:
                inbound += (int(lat.open_bits[u]) >> k) & 1
        usable = inbound > 0
    if not usable:
        verb = "leave" if which == "start" else "reach or stand on"
        x, y = end.requested_m
        raise PlacementError(
            f"the rover cannot {verb} the {which} cell [{row}, {col}] at ({x:g}, {y:g}) m: "
            f"every heading is blocked there (roll or pitch over "
            f"{math.degrees(corridor.max_inclination_rad):g}°, or the rover's footprint "
            "reaches off the map or onto nodata). Choose a flatter spot nearby, at least "
            "half the rover's length from the map's edge.",
            field=f"{which}_m",
        )


def plan_hierarchical(
    terrain: Terrain,
    start_m: tuple[float, float],
    goal_m: tuple[float, float],
    rover: Rover,
    spec: PlannerSpec,
    *,
    should_stop: Callable[[], bool] | None = None,
) -> PlanningResult:
    """Coarse sweep, corridor, refinement (module docstring)."""
    start = _endpoint(terrain, start_m, "start")
    goal = _endpoint(terrain, goal_m, "goal")
    if start.node == goal.node:
        raise PlacementError(
            f"the start and goal snap to the same cell {list(start.node)}; put them at least "
            f"one cell ({terrain.resolution_m:g} m) apart.",
            field="goal_m",
        )
    factor = spec.coarse_factor or h.coarse_factor_for(terrain.shape)
    info: dict[str, Any] = {"mode": "hierarchical", "coarse_factor": factor}
    small = terrain.rows * terrain.cols <= EXACT_FALLBACK_CELLS

    def fall_back(reason: str) -> PlanningResult:
        if small:
            exact = plan_candidates(
                terrain,
                start_m,
                goal_m,
                rover,
                replace(spec, mode="exact"),
                should_stop=should_stop,
            )
            return replace(exact, mode_info={"mode": "exact", "fallback": reason})
        return PlanningResult(
            terrain=terrain,
            rover=rover,
            spec=spec,
            start=start,
            goal=goal,
            sweep=None,
            candidates=[],
            no_path={"reason": reason},
            normalisation={},
            similarity_m=spec.similarity_m or rover.footprint_width_m,
            mode_info={**info, "fallback": None},
        )

    if min(terrain.shape) // factor < h.MIN_COARSE_SIDE_CELLS:
        return fall_back(
            f"the map ({terrain.rows}×{terrain.cols} cells) is too small for a coarse level of "
            f"{factor}× cells (fewer than {h.MIN_COARSE_SIDE_CELLS} coarse cells a side)."
        )
    coarse = h.block_mean(terrain, factor)
    info["coarse_shape"] = list(coarse.shape)
    info["coarse_resolution_m"] = coarse.resolution_m

    def coarse_xy(node: tuple[int, int]) -> tuple[float, float]:
        r, c = h.coarse_node(node, factor)
        x, y = coarse.node_xy_m(r, c)
        return float(x), float(y)

    try:
        coarse_plan = plan_candidates(
            coarse,
            coarse_xy(start.node),
            coarse_xy(goal.node),
            rover,
            replace(spec, mode="exact"),
            should_stop=should_stop,
        )
    except PlacementError as exc:
        return fall_back(f"the coarse level ({factor}× cells) cannot use the start or goal: {exc}")
    if coarse_plan.sweep is None or not coarse_plan.candidates:
        reason = (coarse_plan.no_path or {}).get("reason", "no path")
        return fall_back(f"the coarse level ({factor}× cells) finds no path: {reason}")

    radius = h.corridor_radius_for(factor)
    coarse_paths = [c.nodes for c in coarse_plan.candidates]
    refined: dict[str, tuple[float, np.ndarray]] = {}
    widened = 0
    while True:
        mask = h.corridor_tiles(coarse_paths, factor, radius, terrain.shape)
        corridor = h.build_corridor(terrain, rover, mask, radius)
        _check_usable(corridor, start, "start")
        _check_usable(corridor, goal, "goal")
        refined = {}
        for cand in coarse_plan.candidates:
            w = spec.sweep.weights(cand.planning_cost_w_l).vector()
            found = h.refine(corridor, start.node, goal.node, w)
            if found is not None:
                refined[cand.label] = found
        if len(refined) == len(coarse_plan.candidates) or widened >= h.MAX_WIDENINGS:
            break
        radius *= 2
        widened += 1
    info.update(
        corridor_radius_cells=radius,
        corridor_tiles=corridor.tiles,
        corridor_cells=corridor.cells,
        widened=widened,
        dropped=[c.label for c in coarse_plan.candidates if c.label not in refined],
    )
    if not refined:
        return fall_back(
            f"no candidate of the coarse level ({factor}× cells) has a full-resolution path "
            f"inside its corridor, even widened to {radius} cells: the coarse level saw a "
            "passage the full-resolution map does not have."
        )

    spacing = spec.resample_spacing_m or min(0.5 * terrain.resolution_m, 0.1)
    candidates: list[Candidate] = []
    for cand in coarse_plan.candidates:
        if cand.label not in refined:
            continue
        _, nodes = refined[cand.label]
        w = spec.sweep.weights(cand.planning_cost_w_l).vector().copy()
        w[3] += TIE_BREAK_LENGTH_WEIGHT
        x, y = terrain.node_xy_m(nodes[:, 0], nodes[:, 1])
        z = terrain.elevation_m[nodes[:, 0], nodes[:, 1]]
        candidates.append(
            replace(
                cand,
                nodes=nodes,
                path_xyz_m=np.column_stack([x, y, z]).astype(np.float64),
                smoothed_xyz_m=np.round(smoothed_path_xyz(terrain, nodes, spacing), 6),
                length_m=path_length_m(terrain, nodes),
                planning_cost=float(h.path_sums(corridor, nodes) @ w),
                terrain_index=h.path_terrain_index(corridor, nodes),
            )
        )
    # the sweep's paths, in full-resolution cells (the centre cell of each coarse block)
    sweep = coarse_plan.sweep
    fine_sweep = SweepResult(
        spec=sweep.spec,
        w_l_values=sweep.w_l_values,
        point_path_ids=sweep.point_path_ids,
        paths=[
            SweepPath(
                path_id=p.path_id,
                nodes=h.coarse_to_fine_nodes(p.nodes, factor, terrain.shape),
                feature_sums=p.feature_sums,
                point_indices=p.point_indices,
            )
            for p in sweep.paths
        ],
        dijkstra_runs=sweep.dijkstra_runs,
        point_costs=sweep.point_costs,
    )
    return PlanningResult(
        terrain=terrain,
        rover=rover,
        spec=spec,
        start=start,
        goal=goal,
        sweep=fine_sweep,
        candidates=candidates,
        no_path=None,
        normalisation=corridor.normalisation,
        similarity_m=coarse_plan.similarity_m,
        mode_info=info,
    )
