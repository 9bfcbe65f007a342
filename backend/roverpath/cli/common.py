"""Helpers shared by the sub-commands: argument types, JSON output, tables."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Any, TextIO

from roverpath.errors import InputError
from roverpath.rover import BODY_GRAVITY_M_S2, ROVER_PRESETS, Rover, rover_preset
from roverpath.terramechanics.soil import SoilParams, soil_preset

#: Exit status of a plan that found no path from start to goal (its result is still written;
#: 2 is bad input, 1 a failure).
EXIT_NO_PATH = 3


def inclination_arg(text: str) -> float | str:
    """``--max-inclination-deg``: degrees, or ``auto`` (docs/planning.md)."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a number of degrees or auto, got {text!r}"
        ) from None
    if not (math.isfinite(value) and 0 < value < 90):
        raise argparse.ArgumentTypeError(f"must lie between 0 and 90 degrees, got {text!r}")
    return value


def point_m(text: str) -> tuple[float, float]:
    """``X,Y`` in metres."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = float(parts[0]), float(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected X,Y in metres such as 1.0,2.5, got {text!r}"
        ) from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"expected finite coordinates, got {text!r}")
    return (x, y)


def point_map(text: str) -> tuple[float, float]:
    """``X,Y`` in the DEM's coordinate reference system."""
    return _pair(text, "X,Y in the DEM's coordinate reference system such as 500010,4000020")


def point_lonlat(text: str) -> tuple[float, float]:
    """``LON,LAT`` in degrees."""
    return _pair(text, "LON,LAT in degrees such as 15.0,36.1")


def _pair(text: str, expected: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        a, b = float(parts[0]), float(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise argparse.ArgumentTypeError(f"expected finite coordinates, got {text!r}")
    return (a, b)


def add_api_options(p: argparse.ArgumentParser) -> None:
    """``--api`` and ``--api-key`` of the commands that talk to the HTTP API."""
    p.add_argument(
        "--api",
        default=os.environ.get("ROVERPATH_API_URL", "http://127.0.0.1:8000"),
        help="API base URL (ROVERPATH_API_URL, default http://127.0.0.1:8000)",
    )
    p.add_argument(
        "--api-key",
        default=os.environ.get("ROVERPATH_API_KEY"),
        help="API key (ROVERPATH_API_KEY)",
    )


def add_endpoint_options(p: argparse.ArgumentParser) -> None:
    """Start and goal in each frame: ``--start/--goal`` (DEM frame, metres),
    ``--start-map/--goal-map`` (the DEM's CRS), ``--start-lonlat/--goal-lonlat`` (degrees on the
    DEM's body); a command takes exactly one pair."""
    for end in ("start", "goal"):
        p.add_argument(
            f"--{end}",
            type=point_m,
            help=f"{end} X,Y in metres, DEM frame (negative: --{end}=-3,1)",
        )
    for end in ("start", "goal"):
        p.add_argument(
            f"--{end}-map",
            type=point_map,
            help=f"{end} X,Y in the DEM's coordinate reference system",
        )
    for end in ("start", "goal"):
        p.add_argument(
            f"--{end}-lonlat",
            type=point_lonlat,
            help=f"{end} LON,LAT in degrees on the DEM's body (its CRS's geographic CRS)",
        )


def bbox_arg(text: str) -> tuple[float, float, float, float]:
    """``XMIN,YMIN,XMAX,YMAX`` (for negative numbers write ``--bbox=-10,-10,10,10``). Only the
    syntax is checked here; the reader refuses a non-finite, inverted or outside bbox with one
    sentence of its own."""
    parts = text.split(",")
    try:
        if len(parts) != 4:
            raise ValueError
        xmin, ymin, xmax, ymax = (float(part) for part in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected XMIN,YMIN,XMAX,YMAX (four numbers: xmin,ymin,xmax,ymax), got {text!r}"
        ) from None
    return (xmin, ymin, xmax, ymax)


def add_window_arguments(parser: argparse.ArgumentParser) -> None:
    """``--bbox`` and ``--resample-m``, on every command that reads or uploads a ``--dem``."""
    parser.add_argument(
        "--bbox",
        type=bbox_arg,
        metavar="XMIN,YMIN,XMAX,YMAX",
        help="read only the cells whose centres lie in this box: map coordinates of the DEM's "
        "CRS, or DEM-frame metres for a DEM without one (negative: --bbox=-10,-10,10,10)",
    )
    parser.add_argument(
        "--resample-m",
        type=float,
        metavar="D",
        help="average to this coarser cell size on read (nodata cells left out of each mean)",
    )


def refuse_window_without_dem(args: argparse.Namespace) -> None:
    """``--bbox`` / ``--resample-m`` choose what is read of a ``--dem``; without one, refuse."""
    given = [
        option
        for option, value in (("--bbox", args.bbox), ("--resample-m", args.resample_m))
        if value is not None
    ]
    if given:
        raise InputError(
            f"{' and '.join(given)} choose{'s' if len(given) == 1 else ''} what is read of a "
            "DEM file, so give the file with --dem.",
            field="bbox" if args.bbox is not None else "resample_m",
        )


def add_simulation_arguments(p: argparse.ArgumentParser) -> None:
    """The simulation's options: time step, driving speed, wheel model."""
    p.add_argument("--dt-s", type=float, default=None, help="simulation time step (0.005 s)")
    p.add_argument("--speed-m-s", type=float, default=None, help="driving speed (0.06 m/s)")
    p.add_argument(
        "--wheel-model",
        choices=("table", "direct"),
        default=None,
        help="wheel-soil forces from a table of the model's values (table, the default) or "
        "from the model at every evaluation (direct, the reference: about 2x the CPU time)",
    )


def simulation_options(args: argparse.Namespace) -> dict[str, Any]:
    """The options of :func:`add_simulation_arguments` that were given, by their
    ``simulation`` names (``roverpath.pipeline.SIMULATION_OPTIONS``)."""
    given = {"dt_s": args.dt_s, "speed_m_s": args.speed_m_s, "wheel_model": args.wheel_model}
    return {k: v for k, v in given.items() if v is not None}


def write_json(payload: Any, out: str | None, *, to_stdout: bool) -> None:
    text = json.dumps(payload, indent=2, allow_nan=False)
    if out:
        try:
            Path(out).write_text(text + "\n")
        except OSError as exc:
            raise InputError(f"cannot write {out}: {exc.strerror}.", field="out") from None
    if to_stdout:
        sys.stdout.write(text + "\n")


def table(headers: list[str], rows: list[list[str]]) -> str:
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)
    ]
    line = "  ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True))
    body = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join([line, "  ".join("-" * w for w in widths), *body])


# --- rover and soil descriptions ----------------------------------------------------------------
def read_json_object(path: str, option: str) -> dict[str, Any]:
    """The JSON object in the file ``path`` given to ``option``; InputError naming both."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise InputError(f"cannot read {option} {path!r} ({exc.strerror or exc}).") from None
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(
            f"{option} {path!r} is not valid JSON ({exc.msg} at line {exc.lineno}, column "
            f"{exc.colno})."
        ) from None
    if not isinstance(value, dict):
        raise InputError(
            f"{option} {path!r} must hold a JSON object (the fields of GET /api/v1/presets), "
            f"not a {type(value).__name__}."
        )
    return value


def add_rover_soil_options(p: argparse.ArgumentParser, *, default_rover: str | None) -> None:
    """``--rover``/``--rover-file``, ``--body``, ``--soil``/``--soil-file`` (docs/dynamics.md)."""
    rover = p.add_mutually_exclusive_group()
    rover.add_argument(
        "--rover",
        default=default_rover,
        help=f"rover preset, one of {', '.join(sorted(ROVER_PRESETS))} (default: default)",
    )
    rover.add_argument(
        "--rover-file",
        metavar="FILE",
        help="a JSON rover object (the fields of a rover of GET /api/v1/presets; missing ones "
        "take the default rover's)",
    )
    p.add_argument(
        "--body",
        choices=tuple(BODY_GRAVITY_M_S2),
        help="put the preset or file rover on this body (its gravity: "
        + ", ".join(f"{k} {v:g} m/s²" for k, v in BODY_GRAVITY_M_S2.items())
        + ")",
    )
    soil = p.add_mutually_exclusive_group()
    soil.add_argument("--soil", help="soil preset (default: lunar-regolith-simulant)")
    soil.add_argument(
        "--soil-file",
        metavar="FILE",
        help="a JSON soil object (the fields of a soil of GET /api/v1/presets)",
    )


def rover_request(args: argparse.Namespace) -> str | dict[str, Any] | None:
    """The request's ``rover`` from ``--rover``/``--rover-file``/``--body``: a preset name, or
    an object (the file's, or the preset's with ``--body``); checked here (InputError naming
    the option and field)."""
    if args.rover_file is not None:
        given = read_json_object(args.rover_file, "--rover-file")
        if args.body is not None:
            given = {k: v for k, v in given.items() if k not in ("gravity_m_s2", "body")}
            given["body"] = args.body
        _check(lambda: Rover.from_dict(given), "--rover-file")
        return given
    if args.body is not None:
        return rover_preset(args.rover or "default").on_body(args.body).to_dict()
    if args.rover is not None:
        rover_preset(args.rover)
    return args.rover


def soil_request(args: argparse.Namespace) -> str | dict[str, Any] | None:
    """The request's ``soil`` from ``--soil``/``--soil-file`` (None: the default)."""
    if getattr(args, "soil_file", None) is not None:
        given = read_json_object(args.soil_file, "--soil-file")
        _check(lambda: SoilParams.from_dict(given), "--soil-file")
        return given
    if args.soil is not None:
        soil_preset(args.soil)
    return args.soil


def _check(build: Any, option: str) -> None:
    try:
        build()
    except InputError as exc:
        where = f" ({exc.field})" if exc.field and exc.field not in str(exc) else ""
        raise InputError(f"{option}{where}: {exc}", field=exc.field) from None


class ProgressBar:
    """``[#####-----]  12/40 runs  what`` on one line of ``stream``, redrawn in place (a
    carriage return, no cursor codes), ended with a newline once ``done`` reaches ``total``."""

    WIDTH = 30

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.ended = False

    def __call__(self, done: int, total: int, what: str) -> None:
        if self.ended or total <= 0:
            return
        filled = round(self.WIDTH * done / total)
        bar = "#" * filled + "-" * (self.WIDTH - filled)
        line = f"[{bar}] {done:>{len(str(total))}}/{total} runs  {what}"
        self.stream.write("\r" + line[:100].ljust(100))
        if done >= total:
            self.stream.write("\n")
            self.ended = True
        self.stream.flush()


def progress_bar(stream: TextIO, wanted: bool | None) -> ProgressBar | None:
    """A :class:`ProgressBar` on ``stream`` when ``wanted`` (None: when it is a terminal)."""
    show = wanted if wanted is not None else stream.isatty()
    return ProgressBar(stream) if show else None
