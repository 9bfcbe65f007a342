"""``roverpath submit``: upload a DEM, plan on it through the HTTP API, wait, download results.

For mission-operations scripts: the same steps as the Python client (:mod:`roverpath.client`),
with a progress bar on stderr and the result as a table or JSON on stdout.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

from roverpath.cli.common import (
    EXIT_NO_PATH,
    add_api_options,
    add_endpoint_options,
    add_rover_soil_options,
    add_window_arguments,
    inclination_arg,
    refuse_window_without_dem,
    rover_request,
    soil_request,
    table,
    write_json,
)
from roverpath.client import ApiError, PlanRecord, PlanTimeoutError, RoverpathClient
from roverpath.errors import InputError
from roverpath.terrain.fractal import DEFAULT_DEMO_GOAL_M, DEFAULT_DEMO_START_M

BAR_WIDTH = 30


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "submit",
        help="plan through the HTTP API (upload, plan, wait, download)",
        description="Upload a DEM (or use a stored terrain, or the default demo terrain), "
        "submit a plan, follow it with a progress bar and print or save the result.",
    )
    add_api_options(p)
    source = p.add_mutually_exclusive_group()
    source.add_argument("--dem", help="DEM file to upload")
    source.add_argument("--terrain-id", help="a terrain already on the server")
    p.add_argument("--resolution-m", type=float, help="cell size, for files without one")
    p.add_argument("--z-scale-m", type=float, help="metres per grey level (PNG height maps)")
    add_window_arguments(p)
    add_endpoint_options(p)
    add_rover_soil_options(p, default_rover=None)
    p.add_argument("--max-candidates", type=int, help="candidate cap (6)")
    p.add_argument(
        "--max-inclination-deg",
        type=inclination_arg,
        help="roll/pitch threshold in degrees, or auto (the rover's: 15 for the default)",
    )
    p.add_argument("--w-l-step", type=float, help="sweep step of W_L (0.01)")
    p.add_argument("--no-wait", action="store_true", help="print the plan id and return")
    p.add_argument("--timeout-s", type=float, default=600.0, help="give up waiting after (600)")
    p.add_argument("--out", help="write the finished plan as JSON to this file")
    p.add_argument(
        "--trajectories", help="directory to write each simulated candidate's CSV time series"
    )
    p.add_argument("--json", action="store_true", help="print the finished plan as JSON")
    p.set_defaults(func=run_submit)


def run_submit(args: argparse.Namespace) -> int:
    return with_api(args, _submit)


def with_api(args: argparse.Namespace, command: Callable[[RoverpathClient, Any], int]) -> int:
    """Run ``command(api, args)`` against ``--api``: an API refusal (4xx) is bad input (its
    sentence, exit 2); the API failing, unreachable, or a wait that timed out exit 1."""
    try:
        with RoverpathClient(args.api, api_key=args.api_key) as api:
            return command(api, args)
    except ApiError as exc:
        if exc.is_client_error:
            raise InputError(str(exc)) from None
        print(f"roverpath: the API failed ({exc.status}): {exc}", file=sys.stderr)
        return 1
    except httpx.TransportError as exc:
        print(
            f"roverpath: cannot reach the API at {args.api} ({exc}); start it with "
            "`make run` or `roverpath serve`, or pass --api URL.",
            file=sys.stderr,
        )
        return 1
    except PlanTimeoutError as exc:
        print(f"roverpath: {exc}", file=sys.stderr)
        return 1


def exit_status(done: PlanRecord) -> int:
    """A finished plan as an exit status, with the reason on stderr when it is not 0: 0
    succeeded with candidates, 3 succeeded but no path exists, 2 refused for its input (a
    4xx problem), 1 failed otherwise or cancelled."""
    if done["status"] == "succeeded":
        no_path = (done.get("result") or {}).get("no_path")
        if no_path:
            print(f"roverpath: {no_path['reason']}", file=sys.stderr)
            return EXIT_NO_PATH
        return 0
    error = done.get("error") or {}
    reason = error.get("detail") or done["progress"]["message"]
    print(f"roverpath: plan {done['status']}: {reason}", file=sys.stderr)
    return 2 if 400 <= int(error.get("status") or 500) < 500 else 1


#: The start/goal options, by the request field each gives.
_ENDPOINT_OPTIONS = {
    "start_m": "start",
    "goal_m": "goal",
    "start_map": "start_map",
    "goal_map": "goal_map",
    "start_lonlat": "start_lonlat",
    "goal_lonlat": "goal_lonlat",
}

_NEED_ENDPOINTS = (
    "give --start X,Y and --goal X,Y in metres (DEM frame), --start-map and --goal-map in "
    "the DEM's coordinate reference system, or --start-lonlat and --goal-lonlat"
)


def _endpoints(args: argparse.Namespace) -> dict[str, tuple[float, float]]:
    """The start/goal options given, as request fields (the API checks that they are one
    pair of one frame, and refuses map/lonlat on a terrain without a CRS)."""
    return {
        field: value
        for field, option in _ENDPOINT_OPTIONS.items()
        if (value := getattr(args, option)) is not None
    }


def _submit(api: RoverpathClient, args: argparse.Namespace) -> int:
    rover, soil = rover_request(args), soil_request(args)  # refused before any upload
    endpoints = _endpoints(args)
    if args.dem:
        if not Path(args.dem).is_file():
            raise InputError(f"there is no DEM file at {args.dem!r}.")
        terrain = api.upload_terrain(
            args.dem,
            resolution_m=args.resolution_m,
            z_scale_m=args.z_scale_m,
            bbox=args.bbox,
            resample_m=args.resample_m,
        )
        if not endpoints:
            raise InputError(
                f"uploaded terrain {terrain['id']}; now {_NEED_ENDPOINTS} "
                f"(with --terrain-id {terrain['id']} to reuse it)."
            )
    elif args.terrain_id:
        refuse_window_without_dem(args)
        terrain = api.get_terrain(args.terrain_id)
        if not endpoints:
            raise InputError(f"with --terrain-id, {_NEED_ENDPOINTS}.")
    else:
        refuse_window_without_dem(args)
        terrain = api.fractal_terrain(demo=True)
        if not endpoints or set(endpoints) <= {"start_m", "goal_m"}:
            endpoints = {
                "start_m": args.start or DEFAULT_DEMO_START_M,
                "goal_m": args.goal or DEFAULT_DEMO_GOAL_M,
            }
    print(
        f"terrain {terrain['id']}: {terrain['rows']}×{terrain['cols']} cells of "
        f"{terrain['resolution_m']:g} m",
        file=sys.stderr,
    )
    planner = {
        k: v
        for k, v in (
            ("max_candidates", args.max_candidates),
            ("w_l_step", args.w_l_step),
            ("max_inclination_deg", args.max_inclination_deg),
        )
        if v is not None
    }
    plan = api.submit_plan(
        terrain["id"],
        endpoints.get("start_m"),
        endpoints.get("goal_m"),
        start_map=endpoints.get("start_map"),
        goal_map=endpoints.get("goal_map"),
        start_lonlat=endpoints.get("start_lonlat"),
        goal_lonlat=endpoints.get("goal_lonlat"),
        rover=rover,
        soil=soil,
        planner=planner or None,
    )
    print(
        f"plan {plan['id']} queued: {args.api.rstrip('/')}/api/v1/plans/{plan['id']}",
        file=sys.stderr,
    )
    if args.no_wait:
        print(plan["id"])
        return 0
    bar = ProgressBar(sys.stderr)
    done = api.wait(plan["id"], timeout_s=args.timeout_s, on_progress=bar.update)
    bar.finish()
    if args.trajectories and done["result"] is not None:
        _save_trajectories(api, done, Path(args.trajectories))
    write_json(done, args.out, to_stdout=args.json)
    if not args.json:
        print(format_result(done))
    return exit_status(done)


def _save_trajectories(api: RoverpathClient, plan: PlanRecord, directory: Path) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    for candidate in (plan["result"] or {}).get("candidates", []):
        label = candidate["label"]
        try:
            text = api.trajectory_csv(plan["id"], label)
        except ApiError as exc:
            print(f"roverpath: candidate {label}: {exc}", file=sys.stderr)
            continue
        target = directory / f"{plan['id']}-{label}.csv"
        target.write_text(text)
        print(f"wrote {target}", file=sys.stderr)


class ProgressBar:
    """One line redrawn in place on a terminal; one line per change otherwise."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream
        self.tty = bool(getattr(stream, "isatty", lambda: False)())

    def update(self, plan: PlanRecord) -> None:
        progress = plan["progress"]
        fraction = min(max(float(progress["fraction"]), 0.0), 1.0)
        filled = round(fraction * BAR_WIDTH)
        candidates = " ".join(f"{k}:{v}" for k, v in progress["candidates"].items())
        line = (
            f"[{'#' * filled}{'.' * (BAR_WIDTH - filled)}] {fraction * 100:3.0f}% "
            f"{progress['stage']:<10} {candidates}"
        )
        if self.tty:
            self.stream.write("\r" + line[:120].ljust(120))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def finish(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def format_result(plan: PlanRecord) -> str:
    result = plan["result"]
    if result is None:
        return f"plan {plan['id']}: {plan['status']}"
    rows = []
    recommended = result.get("recommended")
    for c in result.get("candidates", []):
        sim = c.get("simulation") or {}
        energy = sim.get("energy_wh")
        rows.append(
            [
                ("* " if c["label"] == recommended else "  ") + f"Path {c['label']}",
                f"{c['weights']['w_l_min']:.2f}–{c['weights']['w_l_max']:.2f}",
                f"{c['length_m']:.2f}",
                str(sim.get("status", "?")),
                "—" if energy is None else f"{energy:.3f}",
            ]
        )
    lines = [
        f"plan {plan['id']}: {plan['status']}",
        table(["path", "W_L", "length m", "simulation", "energy Wh"], rows),
        f"recommended: {recommended or 'none'} — {result.get('recommendation') or ''}",
    ]
    return "\n".join(lines)
