"""``roverpath calibrate``: fit soil parameters to single-wheel test-bed data.

Reads a CSV of wheel tests (columns ``slip, load_n, drawbar_pull_n``; optional
``slip_angle_deg, sinkage_m, torque_nm, side_force_n``), fits the soil of
:func:`roverpath.terramechanics.calibrate.fit_soil` starting from a soil preset (or a soil
file), prints the residual of each channel, each parameter with its standard error and the
parameters the data cannot identify, and writes the fitted soil as JSON
(:meth:`SoilParams.to_dict`), which ``roverpath wheel --soil-file`` reads. docs/terramechanics.md
has a worked example. Bad data: one sentence on stderr, exit 2, no file written.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

from roverpath.errors import InputError
from roverpath.rover import STANDARD_GRAVITY_M_S2
from roverpath.terramechanics import DEFAULT_SOIL_NAME, SOIL_PRESETS, WheelParams, soil_preset
from roverpath.terramechanics.calibrate import (
    CHANNELS,
    DEFAULT_FREE,
    FIT_PARAMETERS,
    CalibrationResult,
    fit_soil,
    read_wheel_csv,
)
from roverpath.terramechanics.soil import SoilParams


def _noise(text: str) -> tuple[str, float]:
    name, _, value = text.partition("=")
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected CHANNEL=SIGMA such as drawbar_pull_n=0.3, got {text!r}"
        ) from None
    if name not in CHANNELS:
        raise argparse.ArgumentTypeError(
            f"unknown channel {name!r}; channels: {', '.join(CHANNELS)}"
        )
    return name, v


def add_parser(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "calibrate",
        help="fit soil parameters to single-wheel test data and write a soil file",
        description=(
            "Fit kc, kφ, n, c, φ, kx, ky, λ, a0, a1 of the Ishigami 2007 wheel model to "
            "single-wheel test-bed data by bounded least squares; print residuals, estimates "
            "with standard errors and the parameters the data cannot identify (held at the "
            "start soil's values); write the fitted soil as JSON for --soil-file."
        ),
    )
    parser.add_argument(
        "--wheel-data",
        required=True,
        help="CSV with columns slip, load_n, drawbar_pull_n (optional: slip_angle_deg, "
        "sinkage_m, torque_nm, side_force_n; side force along the wheel's +y, left)",
    )
    parser.add_argument("--radius-m", type=float, required=True, help="tested wheel radius (m)")
    parser.add_argument("--width-m", type=float, required=True, help="tested wheel width (m)")
    start = parser.add_mutually_exclusive_group()
    start.add_argument(
        "--soil",
        default=None,
        help=f"start soil preset, one of {', '.join(sorted(SOIL_PRESETS))} "
        f"(default {DEFAULT_SOIL_NAME})",
    )
    start.add_argument("--soil-file", help="start soil from a JSON file (SoilParams.to_dict)")
    parser.add_argument("--out", required=True, help="where to write the fitted soil (JSON)")
    parser.add_argument(
        "--free",
        help=f"comma-separated parameters to fit (default all: {', '.join(DEFAULT_FREE)})",
    )
    parser.add_argument(
        "--noise",
        type=_noise,
        action="append",
        default=[],
        metavar="CHANNEL=SIGMA",
        help="known noise level of a channel in its unit (repeatable); others are estimated",
    )
    parser.add_argument("--name", help="name of the fitted soil (default <start>-calibrated)")
    parser.add_argument(
        "--gravity-m-s2",
        type=float,
        default=STANDARD_GRAVITY_M_S2,
        help="gravity at the test bed (9.80665)",
    )
    parser.add_argument("--json", action="store_true", help="print the fit report as JSON")
    parser.set_defaults(func=run)


def load_soil_file(path: str) -> SoilParams:
    """The soil a JSON file describes (:meth:`SoilParams.from_dict`); InputError if it cannot."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"soil file {path!r} does not exist.") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read soil file {path!r}: {exc}.") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"soil file {path!r} is not JSON: {exc}.") from None
    return SoilParams.from_dict(doc, field_prefix="soil file")


def calibrate(args: argparse.Namespace) -> CalibrationResult:
    for name in ("radius_m", "width_m", "gravity_m_s2"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"--{name.replace('_', '-')} must be a positive number, got {value}.")
    wheel = WheelParams(wheel_radius_m=args.radius_m, wheel_width_m=args.width_m)
    start = (
        load_soil_file(args.soil_file)
        if args.soil_file
        else soil_preset(args.soil or DEFAULT_SOIL_NAME)
    )
    free = tuple(f.strip() for f in args.free.split(",")) if args.free else DEFAULT_FREE
    unknown = [f for f in free if f not in FIT_PARAMETERS]
    if unknown:
        raise InputError(
            f"--free names unknown parameter(s) {', '.join(unknown)}; known: "
            f"{', '.join(FIT_PARAMETERS)}."
        )
    data = read_wheel_csv(args.wheel_data)
    return fit_soil(
        data,
        wheel,
        start,
        free=free,
        gravity_m_s2=args.gravity_m_s2,
        noise=dict(args.noise),
        name=args.name,
    )


def _write_atomically(path: str, doc: dict[str, Any]) -> None:
    target = Path(path)
    if target.is_dir():
        raise InputError(f"--out {path!r} is a directory; name a file.")
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"--out {path!r}: the folder {str(folder)!r} does not exist.")
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".calibrate-", suffix=".json")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(doc, fh, indent=2)
            fh.write("\n")
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def report(result: CalibrationResult) -> str:
    """The text report: residuals per channel, estimates with standard errors, held ones."""
    lines = [
        f"fitted {result.rows} rows of {result.data_source} "
        f"(wheel r = {result.wheel.wheel_radius_m:g} m, b = {result.wheel.wheel_width_m:g} m), "
        f"start soil {result.start_soil.name}; {result.message}",
        "residuals (RMS, and the noise level σ each channel was weighted by):",
    ]
    for r in result.residuals:
        lines.append(
            f"  {r.channel:<15} {r.rms:>11.4g} {r.unit:<4} σ {r.sigma:.4g}  ({r.rows} rows)"
        )
    lines.append("parameters (± 1 standard error):")
    for e in result.estimates:
        if e.std_error is None:
            lines.append(f"  {e.name:<19} {e.value:>11.5g} {e.unit:<10} held (start value)")
        else:
            lines.append(
                f"  {e.name:<19} {e.value:>11.5g} {e.unit:<10} ± {e.std_error:.3g} "
                f"(start {e.start:.5g})"
            )
    if result.held:
        lines.append("not identified by these data (held at the start soil's values):")
        for k, why in result.held.items():
            lines.append(f"  {k}: {why}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    result = calibrate(args)
    _write_atomically(args.out, result.soil.to_dict())
    if args.json:
        print(json.dumps({**result.to_dict(), "out": str(args.out)}, indent=2))
    else:
        print(report(result))
        print(f"wrote {args.out}")
    return 0
