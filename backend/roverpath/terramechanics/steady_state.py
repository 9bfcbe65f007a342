"""Steady-state wheel: the sinkage at which the soil carries the wheel load, Fz(h) = W.

For a given slip ratio, slip angle and travel direction, Fz of Eq. (9) of Ishigami 2007 is
evaluated on a coarse grid of sinkages in (0, r] to find the first bracket where Fz − W changes
sign, and the root is then polished with Brent's method (scipy.optimize.brentq). Fz(0) = 0, so a
bracket exists whenever Fz somewhere reaches W before the axle; if even the deepest contact the
model admits (h = r, buried to the axle) cannot carry W, the load is too large for this wheel
on this soil and :class:`~roverpath.errors.InputError` says so.

Reference: G. Ishigami, A. Miwa, K. Nagatani, K. Yoshida, "Terramechanics-Based Model for
Steering Maneuver of Planetary Exploration Rovers on Loose Soil", J. Field Robotics 24(3),
233–250, 2007.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import brentq

from roverpath.errors import InputError

from .contact import ContactModel, WheelForces, vertical_force_n, wheel_forces

#: Grid points (geometric in h/r from 1e-4 to 1) used to bracket the root.
_BRACKET_POINTS = 24
#: Sinkage tolerance of the root, as a fraction of the wheel radius.
_XTOL_FRACTION = 1e-10


def solve_sinkage(
    model: ContactModel,
    load_n: float,
    slip_ratio: float,
    slip_angle_rad: float,
    *,
    direction: float = 1.0,
    forces: Callable[..., WheelForces] = wheel_forces,
) -> WheelForces:
    """The wheel state at the sinkage where Fz = ``load_n`` (N), by bracketing + Brent.

    Args:
        model: soil, wheel and gravity.
        load_n: vertical wheel load W in N (> 0).
        slip_ratio, slip_angle_rad, direction: as for
            :func:`roverpath.terramechanics.contact.wheel_forces`.
        forces: the force model to balance (the direct model by default).

    Returns:
        The :class:`WheelForces` at the equilibrium sinkage (``fz_n`` equals ``load_n`` to about
        1e-8 relative).

    Raises:
        InputError: a non-positive or non-finite load, bad slip input, or a load the soil cannot
            carry before the wheel sinks to its axle.
    """
    try:
        w = float(load_n)
    except (TypeError, ValueError):
        raise InputError(f"load_n must be a number, got {load_n!r}.", field="load_n") from None
    if not math.isfinite(w) or w <= 0:
        raise InputError(
            f"the wheel load must be a positive number of newtons, got {load_n!r}.",
            field="load_n",
        )
    r = model.wheel.wheel_radius_m

    def residual(h: float) -> float:
        if forces is wheel_forces:  # the same Fz, without the other forces (vertical_force_n)
            return vertical_force_n(model, h, slip_ratio, slip_angle_rad, direction=direction) - w
        return forces(model, h, slip_ratio, slip_angle_rad, direction=direction).fz_n - w

    grid = r * np.geomspace(1e-4, 1.0, _BRACKET_POINTS)
    lo, f_lo = 0.0, -w
    for h in grid:
        f_h = residual(float(h))
        if f_h >= 0.0:
            root = brentq(residual, lo, float(h), xtol=_XTOL_FRACTION * r, rtol=1e-12)
            return forces(model, float(root), slip_ratio, slip_angle_rad, direction=direction)
        lo, f_lo = float(h), f_h
    capacity = f_lo + w
    raise InputError(
        f"a load of {w:.4g} N cannot be carried: on soil {model.soil.name!r} this wheel "
        f"(r = {r:g} m, b = {model.wheel.wheel_width_m:g} m) supports at most {capacity:.4g} N "
        "before sinking to its axle at this slip; lower the load or use a larger or wider wheel.",
        field="load_n",
    )


def climbing_slip(
    model: ContactModel,
    weight_n: float,
    slope_rad: float,
    *,
    slip_angle_rad: float = 0.0,
    slip_grid_points: int = 41,
    forces: Callable[..., WheelForces] = wheel_forces,
) -> float:
    """The steady slip ratio s at which a wheel climbs a uniform slope at constant speed.

    A wheel carrying the weight share ``weight_n`` (N; its share of m g on level ground, in the
    gravity of ``model``) on a slope α rests on the soil with W cos α and must pull W sin α up
    the slope: the slip solves Fx(s; h(s)) = W sin α with the sinkage h(s) from
    Fz = W cos α (:func:`solve_sinkage`). Every wheel is assumed equally loaded and the
    rolling resistance of the other wheels is their own Fx, so the rover's slip is the single
    wheel's (the even-load estimate of docs/dynamics.md). The drawbar pull is evaluated on a
    grid of ``slip_grid_points`` slips in [0, 0.99] to bracket the first crossing, then Brent's
    method refines it.

    Returns:
        s in [0, 0.99]; 0.0 when the wheel already pulls enough at s = 0 (downhill or level
        with a positive free-rolling pull).

    Raises:
        InputError: a non-positive weight, |α| ≥ 90°, or a slope steeper than the soil can
            carry (the drawbar pull never reaches W sin α before s = 0.99).
    """
    w = float(weight_n)
    a = float(slope_rad)
    if not (math.isfinite(w) and w > 0):
        raise InputError(
            f"the wheel's weight must be a positive number of newtons, got {weight_n!r}."
        )
    if not (math.isfinite(a) and abs(a) < 0.5 * math.pi):
        raise InputError(
            f"the slope must lie strictly between -90° and 90°, got {slope_rad!r} rad."
        )
    normal, along = w * math.cos(a), w * math.sin(a)

    def excess(s: float) -> float:
        state = solve_sinkage(model, normal, s, slip_angle_rad, forces=forces)
        return state.fx_n - along

    grid = np.linspace(0.0, 0.99, max(int(slip_grid_points), 3))
    lo, f_lo = float(grid[0]), excess(float(grid[0]))
    if f_lo >= 0.0:
        return 0.0
    for s in grid[1:]:
        f_s = excess(float(s))
        if f_s >= 0.0:
            return float(brentq(excess, lo, float(s), xtol=1e-9, rtol=1e-12))
        lo, f_lo = float(s), f_s
    raise InputError(
        f"a {math.degrees(a):.3g}° climb is beyond this wheel on soil {model.soil.name!r}: its "
        f"drawbar pull stays {-f_lo:.3g} N short of W sin α = {along:.4g} N at slip 0.99.",
        field="slope_rad",
    )
