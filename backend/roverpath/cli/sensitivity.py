"""``roverpath sensitivity``: which uncertain parameters decide the energy ranking, in-process.

Plans the candidates once (the options of ``roverpath plan``), drives each candidate on its
nominal soil and on every row of a Sobol' or Morris design over the uncertain soil and model
parameters (:mod:`roverpath.evaluation.sensitivity`), and prints, per output (each candidate's
energy and the energy gap between the two best), every parameter's indices, largest total
order first, and the parameters that decide the ranking.

Exit codes: 0 with an analysis, 2 for a bad input (the sentence on stderr), 3 when the map has
no path from start to goal.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from roverpath.cli.common import (
    EXIT_NO_PATH,
    add_endpoint_options,
    add_simulation_arguments,
    add_window_arguments,
    simulation_options,
    table,
    write_json,
)
from roverpath.cli.plan import (
    CLI_MAX_CELLS,
    _demo_terrain,
    _endpoints_m,
    add_planner_arguments,
)
from roverpath.errors import InputError
from roverpath.evaluation.sensitivity import METHODS, SensitivitySpec
from roverpath.pipeline.inputs import simulation_params
from roverpath.pipeline.result import planning_document
from roverpath.pipeline.sensitivity import run_sensitivity
from roverpath.planning import PlannerSpec, SweepSpec
from roverpath.rover import rover_preset
from roverpath.terrain.io import read_dem
from roverpath.terramechanics import soil_preset

#: Default Sobol' base samples: N (D + 2) = 1024 runs per candidate for the 14 parameters.
DEFAULT_SAMPLES = 64


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "sensitivity",
        help="which uncertain soil/model parameters decide the energy ranking (Sobol'/Morris)",
        description="Plan the candidates once, drive each on every row of a Sobol' or Morris "
        "design over the uncertain parameters, and print their sensitivity indices for each "
        "candidate's energy and for the energy gap between the two best. Without --dem, on "
        "the default demo terrain from its default start to its default goal.",
    )
    p.add_argument("--dem", help="DEM file (GeoTIFF, .npy, .asc, .csv, .png, PDS3/PDS4/ISIS3)")
    p.add_argument("--resolution-m", type=float, help="cell size, for files without one")
    p.add_argument("--z-scale-m", type=float, help="metres per grey level (PNG height maps)")
    add_window_arguments(p)
    add_endpoint_options(p)
    p.add_argument("--rover", default="default", help="rover preset (default: default)")
    p.add_argument("--soil", help="soil preset: the nominal soil the design varies around")
    add_planner_arguments(p)
    add_simulation_arguments(p)
    p.add_argument(
        "--samples",
        type=int,
        default=DEFAULT_SAMPLES,
        help=f"Sobol' base samples N (a power of two; N (D + 2) runs per candidate) or Morris "
        f"trajectories (N (D + 1) runs) (default {DEFAULT_SAMPLES})",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the design and bootstrap (0)")
    p.add_argument(
        "--method",
        choices=METHODS,
        default="auto",
        help="sobol, morris, or auto: Sobol' from 16 samples on, Morris below (default auto)",
    )
    p.add_argument(
        "--params",
        help="comma-separated parameters to vary (default: every one with a default interval)",
    )
    p.add_argument(
        "--processes",
        type=int,
        default=1,
        help="worker processes driving the design rows (default 1)",
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--out", help="also write the JSON result to this file")
    p.set_defaults(func=run_sensitivity_command)


def _spec(args: argparse.Namespace) -> SensitivitySpec:
    params = None
    if args.params is not None:
        params = tuple(p.strip() for p in args.params.split(",") if p.strip())
        if not params:
            raise InputError("--params names no parameter.", field="params")
    try:
        return SensitivitySpec(
            samples=args.samples, seed=args.seed, method=args.method, parameters=params
        )
    except InputError as exc:
        option = {
            "sensitivity.samples": "--samples",
            "sensitivity.seed": "--seed",
            "sensitivity.method": "--method",
            "sensitivity.parameters": "--params",
        }.get(exc.field or "")
        if option:
            exc.args = (f"{option}: {exc}",)
        raise


def run_sensitivity_command(args: argparse.Namespace) -> int:
    spec = _spec(args)  # a bad design is refused before anything is read or planned
    if args.processes < 1:
        raise InputError(f"--processes must be ≥ 1, got {args.processes}.", field="processes")
    if args.soil is not None:
        soil_preset(args.soil)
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
    rover = rover_preset(args.rover)
    if args.max_inclination_deg is not None:
        rover = rover.with_overrides(max_inclination_deg=args.max_inclination_deg)
    planner = PlannerSpec(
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
    # the same dynamics as `roverpath plan` for this rover (inertias, drive, spin inertia)
    params = simulation_params(rover, simulation_options(args))
    t0 = time.perf_counter()
    result = run_sensitivity(
        terrain,
        start,
        goal,
        spec,
        rover,
        planner,
        soil=args.soil,
        params=params,
        processes=args.processes,
    )
    wall_s = time.perf_counter() - t0
    block = {**result.sensitivity, "wall_s": round(wall_s, 3)}
    payload = {
        **planning_document(result.planning),
        "nominal": result.nominal,
        "sensitivity": block,
        # every design run (status, energy_wh, elapsed_s), in design order: the analysis can
        # be redone from these and the design, which the spec rebuilds
        "runs": result.runs,
    }
    write_json(payload, args.out, to_stdout=args.json)
    if not args.json:
        print(format_sensitivity(block, result.nominal))
    if result.planning.no_path is not None:
        print(f"roverpath: {result.planning.no_path['reason']}", file=sys.stderr)
        return EXIT_NO_PATH
    return 0


def _f(v: Any, fmt: str = ".3f") -> str:
    return "–" if v is None else format(v, fmt)


def format_output(out: dict[str, Any]) -> str:
    """One output's indices, largest total order (Morris: μ*) first."""
    if out["output"] == "energy_wh":
        title = f"energy of Path {out['candidate']} (Wh)"
    else:
        title = (
            f"energy gap Path {out['second']} − Path {out['best']} (Wh); ranking swapped in "
            f"{out['ranking_swaps']} runs"
        )
    title += (
        f": {out['samples_used']} {'blocks' if out['method'] == 'sobol' else 'trajectories'}"
        f" used, {out['excluded_groups']} excluded ({out['excluded_runs']} runs did not reach)"
    )
    if not out["indices"]:
        return f"{title}\n  no indices: {out.get('reason', '')}"
    idx = out["indices"]
    if out["method"] == "sobol":
        head = ["parameter", "S1", "± 95%", "ST", "± 95%"]
        rows = [
            [n, _f(idx[n]["S1"]), _f(idx[n]["S1_conf"]), _f(idx[n]["ST"]), _f(idx[n]["ST_conf"])]
            for n in out["ranking"]
        ]
    else:
        head = ["parameter", "μ* Wh", "± 95%", "σ Wh", "μ Wh"]
        rows = [
            [
                n,
                _f(idx[n]["mu_star"], ".4f"),
                _f(idx[n]["mu_star_conf"], ".4f"),
                _f(idx[n]["sigma"], ".4f"),
                _f(idx[n]["mu"], ".4f"),
            ]
            for n in out["ranking"]
        ]
    return f"{title}\n{table(head, rows)}"


def format_sensitivity(block: dict[str, Any], nominal: dict[str, dict[str, Any]]) -> str:
    method = block["resolved_method"]
    lines = [
        f"Sensitivity ({method}, {block['samples']} samples, seed {block['seed']}): "
        f"{block['runs_per_candidate']} runs per candidate × {len(nominal)} candidates, "
        f"{block.get('wall_s', 0):.1f} s",
        "nominal: "
        + ", ".join(f"{k} {v['status']} {_f(v.get('energy_wh'))} Wh" for k, v in nominal.items()),
        "intervals (uniform): "
        + ", ".join(f"{p['name']} {p['low']:g}–{p['high']:g}" for p in block["parameters"]),
    ]
    if block["held_fixed"]:
        lines.append("held fixed (zero-width interval): " + ", ".join(block["held_fixed"]))
    for out in block["outputs"]:
        lines += ["", format_output(out)]
    lines.append("")
    if block["deciding"]:
        lines.append("deciding the ranking: " + ", ".join(block["deciding"]))
    else:
        lines.append("no ranking to decide: fewer than two candidates reached nominally")
    return "\n".join(lines)
