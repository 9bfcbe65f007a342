"""``roverpath wheel``: one wheel in steady state on a soil preset.

Solves the sinkage at which the soil carries the load (Fz = W) for the given slip ratio and slip
angle on a soil preset (``--soil``) or a soil file (``--soil-file``, e.g. ``roverpath calibrate``'s
output), with the direct model of :mod:`roverpath.terramechanics.contact`, and prints the contact
angles and forces (docs/terramechanics.md).
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from roverpath.cli.calibrate import load_soil_file
from roverpath.errors import InputError
from roverpath.rover import STANDARD_GRAVITY_M_S2
from roverpath.terramechanics import (
    DEFAULT_SOIL_NAME,
    SOIL_PRESETS,
    ContactModel,
    WheelParams,
    soil_preset,
    solve_sinkage,
)

_OUTPUT_KEYS = (
    ("sinkage_m", "m"),
    ("theta_f_rad", "rad"),
    ("theta_r_rad", "rad"),
    ("theta_m_rad", "rad"),
    ("fx_n", "N"),
    ("fy_n", "N"),
    ("fz_n", "N"),
    ("torque_nm", "N·m"),
)


def add_parser(subparsers: Any) -> None:
    default_wheel = WheelParams()
    parser = subparsers.add_parser(
        "wheel",
        help="solve one wheel in steady state (sinkage from Fz = load) and print its forces",
        description=(
            "Solve one wheel in steady state: the sinkage at which the soil carries the load, "
            "then drawbar pull Fx, side force Fy, vertical force Fz and the motor torque. "
            "Frame: x forward, y left, z up; Fy opposes the side slip."
        ),
    )
    soil = parser.add_mutually_exclusive_group()
    soil.add_argument(
        "--soil",
        default=None,
        help=f"soil preset, one of {', '.join(sorted(SOIL_PRESETS))} (default {DEFAULT_SOIL_NAME})",
    )
    soil.add_argument(
        "--soil-file",
        help="soil from a JSON file in the SoilParams.to_dict format (e.g. roverpath calibrate's "
        "output)",
    )
    parser.add_argument("--load-n", type=float, default=64.68, help="wheel load W in N (64.68)")
    parser.add_argument(
        "--slip", type=float, default=0.0, help="slip ratio in [-1, 1], negative braking (0)"
    )
    parser.add_argument(
        "--slip-angle-deg", type=float, default=0.0, help="slip angle in degrees, |β| ≤ 90 (0)"
    )
    parser.add_argument(
        "--radius-m", type=float, default=default_wheel.wheel_radius_m, help="wheel radius (0.09)"
    )
    parser.add_argument(
        "--width-m", type=float, default=default_wheel.wheel_width_m, help="wheel width (0.11)"
    )
    parser.add_argument(
        "--gravity-m-s2",
        type=float,
        default=STANDARD_GRAVITY_M_S2,
        help="gravity for the soil unit weight (Earth 9.80665; Moon 1.62)",
    )
    parser.add_argument(
        "--reverse", action="store_true", help="the wheel travels backwards (direction -1)"
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.set_defaults(func=run)


def solve(args: argparse.Namespace) -> dict[str, Any]:
    """The JSON document ``roverpath wheel --json`` prints."""
    for name in ("load_n", "slip", "slip_angle_deg", "radius_m", "width_m", "gravity_m_s2"):
        value = getattr(args, name)
        if not math.isfinite(value):
            raise InputError(f"--{name.replace('_', '-')} must be a finite number, got {value}.")
    if not -1.0 <= args.slip <= 1.0:
        raise InputError(f"--slip must lie in [-1, 1], got {args.slip}.", field="slip")
    if not -90.0 <= args.slip_angle_deg <= 90.0:
        raise InputError(
            f"--slip-angle-deg must lie in [-90, 90], got {args.slip_angle_deg}.",
            field="slip_angle_deg",
        )
    soil = (
        load_soil_file(args.soil_file)
        if getattr(args, "soil_file", None)
        else soil_preset(args.soil or DEFAULT_SOIL_NAME)
    )
    model = ContactModel(
        soil=soil,
        wheel=WheelParams(wheel_radius_m=args.radius_m, wheel_width_m=args.width_m),
        gravity_m_s2=args.gravity_m_s2,
    )
    direction = -1.0 if args.reverse else 1.0
    state = solve_sinkage(
        model, args.load_n, args.slip, math.radians(args.slip_angle_deg), direction=direction
    )
    out: dict[str, Any] = {key: getattr(state, key) for key, _ in _OUTPUT_KEYS}
    out["input"] = {
        "soil": model.soil.name,
        **({"soil_file": str(args.soil_file)} if getattr(args, "soil_file", None) else {}),
        "load_n": args.load_n,
        "slip_ratio": args.slip,
        "slip_angle_deg": args.slip_angle_deg,
        "direction": direction,
        "gravity_m_s2": args.gravity_m_s2,
        **model.wheel.to_dict(),
    }
    return out


def run(args: argparse.Namespace) -> int:
    result = solve(args)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    inp = result["input"]
    print(
        f"wheel r = {inp['wheel_radius_m']:g} m, b = {inp['wheel_width_m']:g} m on "
        f"{inp['soil']}, load {inp['load_n']:g} N, slip {inp['slip_ratio']:g}, "
        f"slip angle {inp['slip_angle_deg']:g} deg" + (" (reverse)" if inp["direction"] < 0 else "")
    )
    for key, unit in _OUTPUT_KEYS:
        print(f"  {key:<12} {result[key]:>12.6g} {unit}")
    return 0
