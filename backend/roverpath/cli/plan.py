"""``roverpath plan``: plan → simulate → evaluate in-process, no Redis needed.

Without ``--plan-only`` it runs :func:`roverpath.pipeline.run.run_pipeline` and prints Table 1 (the
candidates) and Table 2 (their dynamic mobility index) of the paper and the recommendation.

Exit codes: 0 with candidates, 2 for a bad input (the sentence on stderr), 3 when the map has no
path from start to goal (the result is still written; its ``no_path.reason`` on stderr).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from functools import partial
from pathlib import Path
from typing import Any

from roverpath.cli.common import (
    EXIT_NO_PATH,
    add_endpoint_options,
    add_rover_soil_options,
    add_simulation_arguments,
    add_window_arguments,
    inclination_arg,
    progress_bar,
    refuse_window_without_dem,
    rover_request,
    simulation_options,
    soil_request,
    table,
    write_json,
)
from roverpath.errors import InputError
from roverpath.evaluation.result import add_comparisons
from roverpath.evaluation.uncertainty import (
    DEFAULT_ENERGY_PERCENTILE,
    DEFAULT_MIN_SUCCESS_PROBABILITY,
    UncertaintySpec,
)
from roverpath.exports import (
    paths_geojson,
    trajectory_csv,
    waypoints,
    waypoints_csv,
    with_map_columns,
)
from roverpath.pipeline import (
    PipelineResult,
    evaluate_operator_path,
    monte_carlo_candidate,
    run_pipeline,
)
from roverpath.pipeline.inputs import (
    AUTO,
    PLANNER_OPTIONS,
    dem_frame_request,
    endpoint_fields,
    max_inclination_dict,
    resolve_max_inclination,
    simulation_params,
)
from roverpath.pipeline.result import operator_path_entry, planning_document
from roverpath.planning import PlannerSpec, PlanningResult, SweepSpec, plan_candidates
from roverpath.planning.operator_path import read_waypoints
from roverpath.rover import Rover, resolve_rover
from roverpath.terrain.fractal import (
    DEFAULT_DEMO_GOAL_M,
    DEFAULT_DEMO_START_M,
    default_demo_terrain,
)
from roverpath.terrain.frames import map_xy_of_dem
from roverpath.terrain.io import read_dem
from roverpath.terrain.model import Terrain
from roverpath.terrain.soil_map import SoilMap, parse_legend, read_soil_map
from roverpath.terramechanics.soil import SoilParams, resolve_soil

#: The largest DEM ``roverpath plan`` reads: 8192² cells, planned coarse-to-fine beyond 4096²
#: (``--planner-mode auto``, docs/planning.md "Planning at scale").
CLI_MAX_CELLS = 8192 * 8192

#: The planner options ``roverpath plan`` takes (``--w-b`` …), their defaults and help from
#: :data:`roverpath.pipeline.inputs.PLANNER_OPTIONS`, the API schema's too.
PLANNER_ARGS: dict[str, Any] = {
    "max_inclination_deg": inclination_arg,
    "w_b": float,
    "w_l_min": float,
    "w_l_max": float,
    "w_l_step": float,
    "inclination_total": float,
    "roll_share": float,
    "max_candidates": int,
    "similarity_m": float,
}


def add_planner_arguments(p: argparse.ArgumentParser) -> None:
    """The planner's options (``--w-b``, …, ``--planner-mode``), as ``plan`` and
    ``sensitivity`` take them."""
    for name, kind in PLANNER_ARGS.items():
        option = PLANNER_OPTIONS[name]
        p.add_argument(
            "--" + name.replace("_", "-"),
            type=kind,
            default=option.default,
            help=option.described(),
        )
    p.add_argument(
        "--planner-mode",
        choices=("exact", "hierarchical", "auto"),
        default="auto",
        help="exact full-resolution sweep, coarse-to-fine, or by map size (default: auto)",
    )


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "plan",
        help="plan candidate paths on a DEM, simulate and evaluate them",
        description="Plan candidate paths (paper §2) on a DEM; without --dem, on the default "
        "paper-like demo terrain from its default start to its default goal.",
    )
    p.add_argument("--dem", help="DEM file (GeoTIFF, .npy, .asc, .csv, .png, PDS3/PDS4/ISIS3)")
    p.add_argument("--resolution-m", type=float, help="cell size, for files without one")
    p.add_argument("--z-scale-m", type=float, help="metres per grey level (PNG height maps)")
    add_window_arguments(p)
    add_endpoint_options(p)
    add_rover_soil_options(p, default_rover="default")
    p.add_argument(
        "--soil-map",
        help="soil-class raster beside the DEM, same grid (.npy, GeoTIFF, CSV, 8-bit PNG)",
    )
    p.add_argument(
        "--soil-legend",
        help="class id to soil preset for --soil-map, e.g. '0=lete-sand,1=dry-sand'",
    )
    add_planner_arguments(p)
    p.add_argument("--plan-only", action="store_true", help="stop after the candidate paths")
    add_simulation_arguments(p)
    p.add_argument(
        "--samples",
        type=int,
        help="Monte Carlo: drive each candidate (and --path) on N draws of the soil around "
        "--soil and of the model's uncertain parameters; prints P(least E) and the stability",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the draws (0)")
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="a progress bar on stderr while the runs go (default: when stderr is a terminal)",
    )
    p.add_argument(
        "--min-success",
        type=float,
        default=DEFAULT_MIN_SUCCESS_PROBABILITY,
        help="risk-aware rule: least success probability of an eligible candidate "
        f"({DEFAULT_MIN_SUCCESS_PROBABILITY:g})",
    )
    p.add_argument(
        "--energy-percentile",
        type=int,
        default=DEFAULT_ENERGY_PERCENTILE,
        help=f"risk-aware rule: energy percentile compared ({DEFAULT_ENERGY_PERCENTILE})",
    )
    p.add_argument(
        "--path",
        action="append",
        default=[],
        metavar="FILE",
        help="also evaluate an operator path (CSV x_m,y_m or GeoJSON LineString); repeatable",
    )
    p.add_argument(
        "--export",
        metavar="DIR",
        help="write trajectory CSVs, waypoint CSVs and (georeferenced DEMs) paths.geojson here",
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--out", help="also write the JSON result to this file")
    p.set_defaults(func=run_plan)


def _demo_terrain(args: argparse.Namespace) -> Terrain:
    refuse_window_without_dem(args)
    return default_demo_terrain()


def run_plan(args: argparse.Namespace) -> int:
    # rover and soil first: a bad preset or file is refused before the DEM is read
    rover = resolve_rover(rover_request(args))
    soil = resolve_soil(soil_request(args))
    # an auto threshold on a soil map follows the map's soils: derived once it is read
    auto_on_map = args.soil_map is not None and args.max_inclination_deg == AUTO
    climb = None
    if not auto_on_map:
        rover, climb = resolve_max_inclination(rover, soil, args.max_inclination_deg)
    terrain = (
        read_dem(
            args.dem,
            resolution_m=args.resolution_m,
            z_scale_m=args.z_scale_m,
            bbox=args.bbox,
            resample_m=args.resample_m,
            max_cells=CLI_MAX_CELLS,
        )
        if args.dem
        else _demo_terrain(args)
    )
    start, goal = _endpoints_m(args, terrain)
    soil_map = _soil_map(args, terrain)
    if auto_on_map and soil_map is not None:
        rover, climb = resolve_max_inclination(
            rover, soil, AUTO, soils_in_use=soil_map.soils_in_use
        )
    max_inclination = max_inclination_dict(rover, climb)
    spec = PlannerSpec(
        sweep=SweepSpec(
            w_b=args.w_b,
            w_l_min=args.w_l_min,
            w_l_max=args.w_l_max,
            w_l_step=args.w_l_step,
            inclination_total=args.inclination_total,
            roll_share=args.roll_share,
        ),
        similarity_m=args.similarity_m,
        max_candidates=args.max_candidates,
        mode=args.planner_mode,
    )
    if not args.plan_only:
        return _run_full(args, terrain, start, goal, rover, spec, soil, soil_map, max_inclination)
    result = plan_candidates(terrain, start, goal, rover, spec, soil_map=soil_map)
    payload = planning_document(result, max_inclination)
    write_json(payload, args.out, to_stdout=args.json)
    if not args.json:
        print(format_plan(result))
    if result.no_path is not None:
        print(f"roverpath: {result.no_path['reason']}", file=sys.stderr)
        return EXIT_NO_PATH
    return 0


#: The start/goal options of each frame, by the request field each gives.
_ENDPOINT_OPTIONS = {
    "start_m": "--start",
    "goal_m": "--goal",
    "start_map": "--start-map",
    "goal_map": "--goal-map",
    "start_lonlat": "--start-lonlat",
    "goal_lonlat": "--goal-lonlat",
}

_ENDPOINT_FIELD = re.compile(r"\b(?:start|goal)_(?:m|map|lonlat)\b")


def _endpoints_m(
    args: argparse.Namespace, terrain: Terrain
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Start and goal in the DEM frame from exactly one pair of options (the demo terrain
    has defaults): converted as the service converts a request's."""
    request: dict[str, Any] = {
        "start_m": args.start,
        "goal_m": args.goal,
        "start_map": args.start_map,
        "goal_map": args.goal_map,
        "start_lonlat": args.start_lonlat,
        "goal_lonlat": args.goal_lonlat,
    }
    if not args.dem and set(endpoint_fields(request)) <= {"start_m", "goal_m"}:
        request["start_m"] = args.start or DEFAULT_DEMO_START_M
        request["goal_m"] = args.goal or DEFAULT_DEMO_GOAL_M
    given = endpoint_fields(request)
    if not given:
        raise InputError(
            "with --dem, give --start X,Y and --goal X,Y in metres, --start-map and --goal-map "
            "in the DEM's coordinate reference system, or --start-lonlat and --goal-lonlat."
        )
    try:
        converted = dem_frame_request(request, terrain)
    except InputError as exc:
        # the options, not the request fields, in the sentence
        exc.args = (_ENDPOINT_FIELD.sub(lambda m: _ENDPOINT_OPTIONS[m.group(0)], str(exc)),)
        raise
    start, goal = converted["start_m"], converted["goal_m"]
    return (float(start[0]), float(start[1])), (float(goal[0]), float(goal[1]))


def _run_full(
    args: argparse.Namespace,
    terrain: Terrain,
    start: tuple[float, float],
    goal: tuple[float, float],
    rover: Rover,
    spec: PlannerSpec,
    soil: SoilParams,
    soil_map: SoilMap | None = None,
    max_inclination: dict[str, Any] | None = None,
) -> int:
    params = simulation_params(rover, simulation_options(args))
    uncertainty = None
    if args.samples is not None:
        uncertainty = UncertaintySpec(
            samples=args.samples,
            seed=args.seed,
            min_success_probability=args.min_success,
            energy_percentile=args.energy_percentile,
        )
    operator = [
        (Path(f).stem, Path(f).name, read_waypoints(_read_path_file(f), f, terrain))
        for f in args.path
    ]
    result = run_pipeline(
        terrain,
        start,
        goal,
        rover,
        spec,
        soil=soil,
        params=params,
        soil_map=soil_map,
        uncertainty=uncertainty,
        max_inclination=max_inclination,
        progress=progress_bar(sys.stderr, args.progress),
    )
    payload = result.to_dict()
    operator_paths = []
    operator_trajectories: dict[str, dict[str, list[float]]] = {}
    operator_samples: dict[str, list[dict[str, Any]]] = {}
    options = {
        "dt_s": params.sim.dt_s,
        "speed_m_s": params.follower.speed_m_s,
        "wheel_model": params.contact.wheel_model,
    }
    taken = {str(c["label"]) for c in payload["candidates"]}
    map_origin_m = terrain.origin_m if terrain.crs_wkt else None
    for name, filename, pts in operator:
        if name in taken:
            raise InputError(
                f"the operator path {name!r} (its file's name) is already a candidate's or "
                "another path's label; rename the file.",
                field="path",
            )
        taken.add(name)
        evaluated = evaluate_operator_path(terrain, pts, rover, soil, options, soil_map=soil_map)
        trajectory = evaluated["simulation"].pop("trajectory")
        # the service's shape (roverpath.pipeline.result.operator_path_entry), named as an
        # uploaded path file is named there
        operator_paths.append(
            operator_path_entry(name, evaluated, name=filename, map_origin_m=map_origin_m)
        )
        operator_trajectories[name] = trajectory
        if uncertainty is not None:  # the candidates' draws, so the samples compare
            operator_samples[name] = monte_carlo_candidate(
                terrain,
                evaluated,
                rover,
                soil,
                options,
                uncertainty.to_dict(),
                range(uncertainty.samples),
                soil_map=soil_map,
            )
    if operator_paths:
        payload["operator_paths"] = operator_paths
        # they join the Pareto view and, with samples, compete for the least energy per draw
        samples = {**(result.samples or {}), **operator_samples} if uncertainty else None
        add_comparisons(payload, samples, uncertainty, soil=soil)
    if args.export:
        written = export_result(payload, result, operator_trajectories, terrain, Path(args.export))
        print(f"roverpath: wrote {len(written)} files to {args.export}", file=sys.stderr)
    write_json(payload, args.out, to_stdout=args.json)
    if not args.json:
        print(format_plan(result.planning))
        print()
        print(format_table2(result))
        if uncertainty is not None:
            print()
            print(format_uncertainty(payload))
        print()
        print(format_pareto(payload))
        for op in operator_paths:
            sim = op["simulation"]
            print(
                f"operator path {op['label']}: {sim['status']}, {op['length_m']:.2f} m, "
                f"{sim['energy_wh']:.3f} Wh, {sim['elapsed_s']:.1f} s, roll "
                f"{sim['max_roll_deg']:.1f}°, pitch {sim['max_pitch_deg']:.1f}°, slip "
                f"{sim['max_slip_ratio']:.2f}"
            )
    if result.planning.no_path is not None:
        print(f"roverpath: {result.planning.no_path['reason']}", file=sys.stderr)
        return EXIT_NO_PATH
    return 0


def _read_path_file(name: str) -> bytes:
    try:
        return Path(name).read_bytes()
    except OSError as exc:
        raise InputError(
            f"cannot read the path file {name!r} ({exc.strerror or exc}).", field="path"
        ) from None


def export_result(
    payload: dict[str, Any],
    result: PipelineResult,
    operator_trajectories: dict[str, dict[str, list[float]]],
    terrain: Terrain,
    out_dir: Path,
) -> list[Path]:
    """Trajectory and waypoint CSVs per path, and paths.geojson for a georeferenced DEM."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    speed = result.params.follower.speed_m_s
    paths = [*payload["candidates"], *payload.get("operator_paths", [])]
    to_map = partial(map_xy_of_dem, terrain) if terrain.crs_wkt else None
    trajectories = {k: r.series_dict() for k, r in result.runs.items()} | operator_trajectories
    for path in paths:
        label = path["label"]
        if label in trajectories:
            f = out_dir / f"trajectory-{label}.csv"
            f.write_text(trajectory_csv(with_map_columns(trajectories[label], to_map)))
            written.append(f)
        f = out_dir / f"waypoints-{label}.csv"
        f.write_text(waypoints_csv(waypoints(path["smoothed_xyz"], speed, to_map=to_map)))
        written.append(f)
    if terrain.crs_wkt:
        f = out_dir / "paths.geojson"
        doc = paths_geojson(
            paths,
            to_map=partial(map_xy_of_dem, terrain),
            crs_wkt=terrain.crs_wkt,
            recommended=payload.get("recommended"),
        )
        f.write_text(json.dumps(doc))
        written.append(f)
    return written


def format_uncertainty(payload: dict[str, Any]) -> str:
    """Per candidate: success probability and the energy / time distributions."""
    u = payload["uncertainty"]
    q = f"p{u['energy_percentile']}"
    stats = ["mean", "std", "p10", "p50", "p90"] + ([q] if q not in ("p10", "p50", "p90") else [])
    rows = []
    paths = [(f"Path {c['label']}", c) for c in payload["candidates"]]
    paths += [(f"operator {p['label']}", p) for p in payload.get("operator_paths", [])]
    for name, c in paths:
        b = c.get("uncertainty") or {}
        e, t = b.get("energy_wh") or {}, b.get("elapsed_s") or {}
        rows.append(
            [
                name,
                f"{b.get('success_probability', 0):.0%}",
                f"{b['p_least_energy']:.0%}" if "p_least_energy" in b else "–",
                *(f"{e[k]:.3f}" if k in e else "–" for k in stats),
                f"{t['p50']:.1f}" if "p50" in t else "–",
            ]
        )
    head = ["path", "P(reach)", "P(least E)", *(f"E {k}" for k in stats), "t p50 s"]
    stability = u.get("recommendation_stability")
    stability_line = (
        f"recommendation stability: {stability:.0%} — {u['recommendation_stability_explanation']}"
        if stability is not None
        else f"recommendation stability: none — {u.get('recommendation_stability_explanation')}"
    )
    return "\n".join(
        [
            f"Uncertainty: {u['samples']} draws of the soil ({u['distribution']['soil']}) and "
            f"the model parameters, seed {u['seed']} (energies in Wh over the runs that "
            "reached; P(least E): share of draws in which the path used the least energy)",
            table(head, rows),
            stability_line,
            f"risk-aware: {u['recommended'] or 'none'} — {u['recommendation']}",
        ]
    )


def format_pareto(payload: dict[str, Any]) -> str:
    p = payload.get("pareto") or {}
    ops = set(p.get("operator_paths") or [])
    front = ", ".join(f"{k} (operator)" if k in ops else k for k in p.get("front", [])) or "none"
    dominated = "; ".join(
        f"{k} by {', '.join(v)}" for k, v in (p.get("dominated_by") or {}).items() if v
    )
    text = f"Pareto set ({', '.join(p.get('objectives', []))}, all minimised): {front}"
    if dominated:
        text += f"; dominated: {dominated}"
    return text


def _soil_map(args: argparse.Namespace, terrain: Terrain) -> SoilMap | None:
    """The --soil-map raster with its --soil-legend, or None; both or neither."""
    if args.soil_map is None and args.soil_legend is None:
        return None
    if args.soil_map is None or args.soil_legend is None:
        raise InputError(
            "--soil-map and --soil-legend go together: give the class raster and the legend "
            "mapping its class ids to soil presets, e.g. --soil-legend '0=lete-sand,1=dry-sand'."
        )
    return read_soil_map(args.soil_map, None, terrain, parse_legend(args.soil_legend))


def format_table2(result: PipelineResult) -> str:
    """The paper's Table 2 (dynamic mobility index) for the candidates, and the recommendation."""
    labels = list(result.indices)
    if not labels:
        return "no candidates to simulate"
    idx = result.indices
    rows = [
        ["Roll angle (abs.) (deg)", *(f"{idx[k].max_roll_deg:.2f}" for k in labels)],
        ["Pitch angle (abs.) (deg)", *(f"{idx[k].max_pitch_deg:.2f}" for k in labels)],
        ["Slip ratio (-)", *(f"{idx[k].max_slip_ratio:.2f}" for k in labels)],
        ["Slip angle (abs.) (deg)", *(f"{idx[k].max_slip_angle_deg:.2f}" for k in labels)],
        ["Elapsed time (sec)", *(f"{idx[k].elapsed_s:.1f}" for k in labels)],
        ["Energy consumed (Wh)", *(f"{idx[k].energy_wh:.3f}" for k in labels)],
        ["Mean power (W)", *(f"{idx[k].mean_power_w:.1f}" for k in labels)],
        ["Length travelled (m)", *(f"{idx[k].length_travelled_m:.2f}" for k in labels)],
        ["Outcome", *(idx[k].status for k in labels)],
    ]
    events = [
        f"  {k}: {r.status} at t = {r.event['t_s']:.1f} s, ({r.event['x_m']:.2f}, "
        f"{r.event['y_m']:.2f}) m, {r.event['progress_m']:.2f} of "
        f"{r.event['path_length_m']:.2f} m along the path; {r.event['detail']}"
        for k, r in result.runs.items()
    ]
    return "\n".join(
        [
            f"Dynamic mobility index ({_soil_words(result)}, dt {result.params.sim.dt_s:g} s)",
            table(["Mobility index", *(f"Path {k}" for k in labels)], rows),
            "outcomes:",
            *events,
            f"recommended: {result.recommendation.label or 'none'} — "
            f"{result.recommendation.explanation}",
        ]
    )


def _soil_words(result: PipelineResult) -> str:
    if result.soil_map is None:
        return f"soil {result.soil_name}"
    return "soil map: " + ", ".join(
        f"{c}={name}" for c, name in sorted(result.soil_map.legend.items())
    )


def format_plan(result: PlanningResult) -> str:
    """The paper's Table 1 for the candidates, with lengths and the static indices."""
    sweep = result.sweep
    lines = [
        f"terrain {result.terrain.rows}×{result.terrain.cols} cells of "
        f"{result.terrain.resolution_m:g} m; start {list(result.start.node)} → goal "
        f"{list(result.goal.node)}",
    ]
    if sweep is None:
        lines.append(str(result.no_path["reason"] if result.no_path else "no path"))
        return "\n".join(lines)
    lines.append(
        f"sweep: {sweep.spec.n_points} weight sets, {len(sweep.paths)} distinct paths, "
        f"{sweep.dijkstra_runs} searches; {len(result.candidates)} candidates"
    )
    rows = []
    for c in result.candidates:
        w = c.weights
        rows.append(
            [
                f"Path {c.label}",
                f"{w['w_b']:.2f}",
                f"{w['w_l_min']:.2f}–{w['w_l_max']:.2f}",
                f"{w['w_roll_min']:.3f}–{w['w_roll_max']:.3f}",
                f"{w['w_pitch_min']:.3f}–{w['w_pitch_max']:.3f}",
                f"{c.length_m:.2f}",
                f"{c.terrain_index['max_roll_deg']:.1f}",
                f"{c.terrain_index['max_pitch_deg']:.1f}",
            ]
        )
    lines.append(
        table(
            ["path", "W_B", "W_L", "W_roll", "W_pitch", "length m", "roll° max", "pitch° max"],
            rows,
        )
    )
    return "\n".join(lines)
