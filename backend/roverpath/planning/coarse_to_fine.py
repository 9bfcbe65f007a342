"""``planner.mode = hierarchical``: the coarse sweep, the corridor, the full-resolution sweep.

The mechanics (block averaging, corridor tiles, corridor features) are in
:mod:`roverpath.planning.hierarchical`; this module runs them in order and builds the same
:class:`~roverpath.planning.planner.PlanningResult` as the exact planner, with the facts of the
run under ``planner`` (``mode``, ``coarse_factor``, the corridor's size, widenings, fallbacks):

1. the exact sweep on the coarse level (the DEM block-averaged; a soil map by its costliest
   class per block);
2. one corridor around **every** distinct path of the coarse sweep (around the coarse
   candidates' paths only where that would exceed :data:`CORRIDOR_MAX_CELLS`);
3. on maps of at most :data:`FULL_SWEEP_CELLS`, the whole weight sweep again at full
   resolution inside the corridor (larger maps: each coarse candidate refined at its own
   weights only), with Eq. (4)'s N_* of the whole map where that is affordable
   (:data:`MAP_NORMALISATION_CELLS`), and the same candidate grouping as the exact planner.
   Where the corridor holds each weight's exact optimum, the sweep's paths, and so the
   candidates, are the exact planner's;
4. a corridor without a path, or with a sweep path running along its edge (where the corridor
   may be what keeps it from a cheaper route), is widened: its radius doubled and the tiles
   around those paths added, up to :data:`~roverpath.planning.hierarchical.MAX_WIDENINGS`
   times.

Where the coarse level cannot plan (its start or goal block is blocked or nodata, or it finds
no connection) or the widest corridor holds no path, the map is planned exactly when it is
small enough (:data:`EXACT_FALLBACK_CELLS`), and otherwise the result has no candidates and a
``no_path`` reason saying what failed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from roverpath.errors import PlacementError
from roverpath.planning import hierarchical as h
from roverpath.planning.features import HEADINGS
from roverpath.planning.planner import (
    SOIL_NOTE,
    Candidate,
    Endpoint,
    PlannerSpec,
    PlanningResult,
    cell_of_point,
    path_length_m,
    plan_candidates,
    sweep_candidates,
)
from roverpath.planning.smoothing import smoothed_path_xyz
from roverpath.planning.soil_cost import SoilCost, soil_costs
from roverpath.planning.sweep import SweepResult, parametric_sweep
from roverpath.rover import Rover
from roverpath.terrain.model import Terrain
from roverpath.terrain.soil_map import SoilMap

if TYPE_CHECKING:
    from roverpath.dynamics.params import DynamicsParams

#: Maps up to this many cells fall back to the exact planner when coarse-to-fine fails: its
#: memory fits (docs/planning.md, "Planning at scale"), its time is minutes at worst.
EXACT_FALLBACK_CELLS = 4096 * 4096
#: Maps up to this many cells are normalised by the whole map's N_* (Eq. 4), as the exact
#: planner is: one pass of the features over the map, stripe by stripe (memory of a few
#: stripes; about the exact planner's feature time). Larger maps take the corridor's maxima,
#: which makes the effective weights differ slightly from the exact planner's.
MAP_NORMALISATION_CELLS = 2048 * 2048
#: Maps of more cells than this skip the full-resolution sweep: each coarse candidate is refined
#: at its own weights only (:func:`_refined_candidates`), as before the sweep in the corridor
#: was built; on 8192² the sweep in the corridor took several times the 60 s bar
#: (docs/planning.md, "Figures").
FULL_SWEEP_CELLS = 4096 * 4096
#: A corridor around every coarse path of more cells than this is drawn around the coarse
#: candidates' paths instead: the full-resolution sweep costs about 200 bytes a corridor cell
#: (docs/planning.md, "Planning at scale"), so this bounds it to about 1.6 GiB.
CORRIDOR_MAX_CELLS = 8 * 2**20


def _endpoint(terrain: Terrain, xy_m: tuple[float, float], which: str) -> Endpoint:
    row, col = cell_of_point(terrain, xy_m, which)
    px, py = terrain.node_xy_m(row, col)
    z = float(terrain.elevation_m[row, col])
    x, y = (float(v) for v in xy_m)
    return Endpoint(requested_m=(x, y), node=(row, col), xyz_m=(float(px), float(py), z))


def _check_usable(corridor: h.Corridor, end: Endpoint, which: str, soil_note: str) -> None:
    """The exact planner's refusal of a start or goal the rover cannot use, on the corridor."""
    lat = corridor.lattice
    row, col = end.node
    node = corridor.node(end.node)
    usable = node >= 0 and lat.open_bits[node] != 0
    if usable and which == "goal":
        inbound = 0
        for k, (dr, dc) in enumerate(HEADINGS):
            if 0 <= row - dr < lat.rows and 0 <= col - dc < lat.cols:
                u = corridor.node((row - dr, col - dc))
                inbound += (int(lat.open_bits[u]) >> k) & 1 if u >= 0 else 0
        usable = inbound > 0
    if not usable:
        verb = "leave" if which == "start" else "reach or stand on"
        x, y = end.requested_m
        raise PlacementError(
            f"the rover cannot {verb} the {which} cell [{row}, {col}] at ({x:g}, {y:g}) m: "
            f"every heading is blocked there (roll or pitch over "
            f"{math.degrees(corridor.max_inclination_rad):g}°, or the rover's footprint "
            f"reaches off the map or onto nodata{soil_note}). Choose a flatter spot nearby, at "
            "least half the rover's length from the map's edge.",
            field=f"{which}_m",
        )


def plan_hierarchical(
    terrain: Terrain,
    start_m: tuple[float, float],
    goal_m: tuple[float, float],
    rover: Rover,
    spec: PlannerSpec,
    *,
    soil_map: SoilMap | None = None,
    dynamics_params: DynamicsParams | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> PlanningResult:
    """Coarse sweep, corridor, full-resolution sweep in the corridor (module docstring).

    ``soil_map`` (the DEM's shape, checked by the caller) and ``dynamics_params`` as for
    :func:`~roverpath.planning.planner.plan_candidates`."""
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
    costs: dict[str, SoilCost] | None = None
    soil: h.SoilLayer | None = None
    soil_note = ""
    if soil_map is not None:
        costs = soil_costs(soil_map.soils_in_use, rover, dynamics_params)
        soil_note = SOIL_NOTE
        # one passable soil everywhere changes nothing (the exact planner's rule)
        if not (soil_map.is_uniform and costs[soil_map.soils_in_use[0]].passable):
            soil = h.soil_layer(soil_map, costs)

    def result(
        sweep: SweepResult | None, candidates: list, no_path: dict[str, Any] | None, **kw: Any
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
            normalisation=kw.get("normalisation", {}),
            similarity_m=spec.similarity_m or rover.footprint_width_m,
            soil_map=soil_map,
            soil_costs=costs,
            mode_info=info,
        )

    def fall_back(reason: str) -> PlanningResult:
        if small:
            exact = plan_candidates(
                terrain,
                start_m,
                goal_m,
                rover,
                replace(spec, mode="exact"),
                soil_map=soil_map,
                dynamics_params=dynamics_params,
                should_stop=should_stop,
            )
            return replace(exact, mode_info={"mode": "exact", "fallback": reason})
        info["fallback"] = None
        return result(None, [], {"reason": reason})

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
            soil_map=None if soil_map is None else h.block_soil(soil_map, factor, costs or {}),
            dynamics_params=dynamics_params,
            should_stop=should_stop,
        )
    except PlacementError as exc:
        return fall_back(f"the coarse level ({factor}× cells) cannot use the start or goal: {exc}")
    if coarse_plan.sweep is None or not coarse_plan.candidates:
        reason = (coarse_plan.no_path or {}).get("reason", "no path")
        return fall_back(f"the coarse level ({factor}× cells) finds no path: {reason}")
    info["coarse_paths"] = len(coarse_plan.sweep.paths)
    info["coarse_dijkstra_runs"] = coarse_plan.sweep.dijkstra_runs

    if terrain.rows * terrain.cols > FULL_SWEEP_CELLS:

        def check(corridor: h.Corridor) -> None:
            _check_usable(corridor, start, "start", soil_note)
            _check_usable(corridor, goal, "goal", soil_note)

        ends = (start.node, goal.node)
        found = _refined_candidates(
            terrain, rover, spec, coarse_plan, factor, soil, ends, check, info
        )
        info["normalisation_of"] = "corridor"
        if found is None:
            return fall_back(
                f"no candidate of the coarse level ({factor}× cells) has a full-resolution "
                f"path inside its corridor, even widened to {info['corridor_radius_cells']} "
                "cells: the coarse level saw a passage the full-resolution map does not have."
            )
        refined, fine_sweep, norm = found
        return result(fine_sweep, refined, None, normalisation=norm)
    normalisation = None
    if terrain.rows * terrain.cols <= MAP_NORMALISATION_CELLS:
        normalisation = h.map_normalisation(terrain, rover, soil)
    info["normalisation_of"] = "map" if normalisation is not None else "corridor"
    radius = h.corridor_radius_for(factor)
    # around every coarse path while that fits the cell budget, else the candidates' own
    coarse_paths = [p.nodes for p in coarse_plan.sweep.paths]
    info["corridor_around"] = "every coarse path"
    first = h.corridor_tiles(coarse_paths, factor, radius, terrain.shape)
    if int(first.sum()) * h.TILE * h.TILE > CORRIDOR_MAX_CELLS:
        coarse_paths = [c.nodes for c in coarse_plan.candidates]
        info["corridor_around"] = "the coarse candidates"
    extra = np.zeros(h.tile_grid_shape(terrain.shape), dtype=bool)  # tiles added by widening
    widened = 0
    while True:
        mask = h.corridor_tiles(coarse_paths, factor, radius, terrain.shape) | extra
        corridor = h.build_corridor(
            terrain, rover, mask, radius, soil=soil, normalisation=normalisation
        )
        _check_usable(corridor, start, "start", soil_note)
        _check_usable(corridor, goal, "goal", soil_note)
        sweep = parametric_sweep(
            corridor,
            spec.sweep,
            corridor.node(start.node),
            corridor.node(goal.node),
            should_stop=should_stop,
        )
        along_edge = (
            [p.nodes for p in sweep.paths if h.touches_edge(corridor, p.nodes)]
            if sweep is not None
            else []
        )
        if (sweep is not None and not along_edge) or widened >= h.MAX_WIDENINGS:
            break
        radius *= 2
        widened += 1
        if along_edge:
            extra |= h.corridor_tiles(along_edge, 1, radius, terrain.shape)
    info.update(
        corridor_radius_cells=radius,
        corridor_tiles=corridor.tiles,
        corridor_cells=corridor.cells,
        widened=widened,
        paths_along_corridor_edge=len(along_edge),
    )
    if sweep is None:
        return fall_back(
            f"the corridor around the coarse level's ({factor}× cells) paths holds no "
            f"full-resolution path, even widened to {radius} cells: the coarse level saw a "
            "passage the full-resolution map does not have."
        )
    similarity = spec.similarity_m if spec.similarity_m is not None else rover.footprint_width_m
    candidates = sweep_candidates(
        terrain,
        sweep,
        spec,
        similarity,
        path_cost=corridor.path_cost,
        terrain_index=corridor.terrain_index,
    )
    return result(sweep, candidates, None, normalisation=corridor.normalisation)


def _refined_candidates(
    terrain: Terrain,
    rover: Rover,
    spec: PlannerSpec,
    coarse_plan: PlanningResult,
    factor: int,
    soil: h.SoilLayer | None,
    ends: tuple[tuple[int, int], tuple[int, int]],
    check: Callable[[h.Corridor], None],
    info: dict[str, Any],
) -> tuple[list[Candidate], SweepResult, dict[str, float]] | None:
    """Maps over :data:`FULL_SWEEP_CELLS`: each coarse candidate refined at full resolution in
    a corridor around the coarse candidates, for its middle sweep point's weights only (one
    Dijkstra each, no sweep: the time bar of the largest maps). Its weight ranges and the
    result's sweep are the coarse level's; None when no candidate has a path in the widest
    corridor."""
    assert coarse_plan.sweep is not None
    radius = h.corridor_radius_for(factor)
    coarse_paths = [c.nodes for c in coarse_plan.candidates]
    widened = 0
    while True:
        mask = h.corridor_tiles(coarse_paths, factor, radius, terrain.shape)
        corridor = h.build_corridor(terrain, rover, mask, radius, soil=soil)
        check(corridor)
        refined = {}
        for cand in coarse_plan.candidates:
            w = spec.sweep.weights(cand.planning_cost_w_l).vector()
            found = h.refine(corridor, ends[0], ends[1], w)
            if found is not None:
                refined[cand.label] = found
        if len(refined) == len(coarse_plan.candidates) or widened >= h.MAX_WIDENINGS:
            break
        radius *= 2
        widened += 1
    info.update(
        corridor_around="the coarse candidates, refined one weight each",
        corridor_radius_cells=radius,
        corridor_tiles=corridor.tiles,
        corridor_cells=corridor.cells,
        widened=widened,
        dropped=[c.label for c in coarse_plan.candidates if c.label not in refined],
    )
    if not refined:
        return None
    spacing = spec.resample_spacing_m or min(0.5 * terrain.resolution_m, 0.1)
    candidates: list[Candidate] = []
    for cand in coarse_plan.candidates:
        if cand.label not in refined:
            continue
        _, nodes = refined[cand.label]
        x, y = terrain.node_xy_m(nodes[:, 0], nodes[:, 1])
        z = terrain.elevation_m[nodes[:, 0], nodes[:, 1]]
        candidates.append(
            replace(
                cand,
                nodes=nodes,
                path_xyz_m=np.column_stack([x, y, z]).astype(np.float64),
                smoothed_xyz_m=np.round(smoothed_path_xyz(terrain, nodes, spacing), 6),
                length_m=path_length_m(terrain, nodes),
                planning_cost=corridor.path_cost(
                    nodes, spec.sweep.weights(cand.planning_cost_w_l).vector()
                ),
                terrain_index=corridor.terrain_index(nodes),
            )
        )
    # the sweep's paths, in full-resolution cells (the centre cell of each coarse block)
    sweep = coarse_plan.sweep
    fine_sweep = replace(
        sweep,
        paths=[
            replace(p, nodes=h.coarse_to_fine_nodes(p.nodes, factor, terrain.shape))
            for p in sweep.paths
        ],
    )
    return candidates, fine_sweep, corridor.normalisation
