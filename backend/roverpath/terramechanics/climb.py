"""The steepest slope a rover climbs in steady state at a stated slip: ``max_inclination auto``.

On a uniform slope θ each of the four wheels carries W cos θ normal to the slope (equal load
share, W = m g / 4 with the rover's gravity) and must supply W sin θ of drawbar pull along it to
climb at constant speed. The steady-state wheel of :func:`~.steady_state.solve_sinkage` on the
rover's wheel, with the rover's gravity in the soil's unit weight γ = ρ g, gives the drawbar
pull Fx(s; W cos θ) at slip s. The climbing slip s(θ) is where Fx(s; W cos θ) = W sin θ; it
rises with θ, so the slope at which it reaches the limit s* solves

    Fx(s*; W cos θ) − W sin θ = 0,

whose left side falls monotonically with θ (less load, less pull; more slope component): one
root, bracketed on (0, θ_stab] and found with Brent's method (scipy.optimize.brentq). θ_stab is
the smaller of the static stability angles atan((track/2)/h_com) (roll) and
atan((wheelbase/2)/h_com) (pitch), the planner's threshold applying to both; where the wheel
still climbs at θ_stab the threshold is θ_stab.

:data:`DEFAULT_SLIP_LIMIT` is 0.6: docs/planning.md ("max_inclination_deg auto") says why.

Reference: G. Ishigami, A. Miwa, K. Nagatani, K. Yoshida, "Terramechanics-Based Model for
Steering Maneuver of Planetary Exploration Rovers on Loose Soil", J. Field Robotics 24(3),
233–250, 2007 (the wheel model).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

from scipy.optimize import brentq

from roverpath.errors import InputError
from roverpath.rover import Rover

from .contact import ContactModel
from .soil import SoilParams
from .steady_state import solve_sinkage
from .wheel import WheelParams

#: The climbing slip at which a slope is too steep for the planner (docs/planning.md).
DEFAULT_SLIP_LIMIT = 0.6
#: Slope tolerance of the root, degrees.
_XTOL_DEG = 1e-6


@dataclass(frozen=True)
class ClimbLimit:
    """The planner threshold ``auto`` gives, and how it was derived (all angles in degrees).

    ``climb_slope_deg`` is the slope where the climbing slip reaches ``slip_limit`` (None when
    the wheel still climbs at the stability limit); ``max_inclination_deg`` is the smaller of it
    and ``stability_limit_deg``; ``limited_by`` says which.
    """

    max_inclination_deg: float
    climb_slope_deg: float | None
    stability_limit_deg: float
    roll_stability_deg: float
    pitch_stability_deg: float
    slip_limit: float
    wheel_load_n: float
    gravity_m_s2: float
    soil: str
    limited_by: str
    #: on a soil map: each soil some cell uses → its own limit (``soil`` is the lowest's)
    soils: dict[str, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "mode": "auto",
            "max_inclination_deg": self.max_inclination_deg,
            "limited_by": self.limited_by,
            "climb_slope_deg": self.climb_slope_deg,
            "slip_limit": self.slip_limit,
            "stability_limit_deg": self.stability_limit_deg,
            "roll_stability_deg": self.roll_stability_deg,
            "pitch_stability_deg": self.pitch_stability_deg,
            "wheel_load_n": self.wheel_load_n,
            "gravity_m_s2": self.gravity_m_s2,
            "soil": self.soil,
            "rule": "slope where the steady-state climbing slip of the rover's wheel, at a "
            "quarter of its weight, reaches slip_limit on the soil (brentq), capped by the "
            "static stability angles atan((track/2)/h_com), atan((wheelbase/2)/h_com)",
        }
        if self.soils is not None:
            out["soils"] = dict(self.soils)
            out["rule"] = (
                f"{out['rule']}; on a soil map, for each soil some cell uses, the lowest "
                "(the weakest soil present) applying everywhere"
            )
        return out


def static_stability_deg(rover: Rover) -> tuple[float, float]:
    """(roll, pitch) static stability angles of the rover's geometry, degrees."""
    h = rover.com_height_m
    return (
        math.degrees(math.atan2(0.5 * rover.track_m, h)),
        math.degrees(math.atan2(0.5 * rover.wheelbase_m, h)),
    )


def climbing_pull_margin_n(
    model: ContactModel, wheel_load_n: float, slope_deg: float, slip: float
) -> float:
    """Fx(slip; W cos θ) − W sin θ in N: what the wheel pulls beyond what the slope takes."""
    theta = math.radians(slope_deg)
    state = solve_sinkage(model, wheel_load_n * math.cos(theta), slip, 0.0)
    return state.fx_n - wheel_load_n * math.sin(theta)


def climb_limit(
    rover: Rover, soil: SoilParams, slip_limit: float = DEFAULT_SLIP_LIMIT
) -> ClimbLimit:
    """The ``auto`` roll/pitch threshold of ``rover`` on ``soil`` (module docstring).

    Raises InputError when even flat ground needs more than ``slip_limit`` (the rover cannot
    drive there at that slip) or the soil cannot carry the wheel load.
    """
    if not 0.0 < slip_limit < 1.0:
        raise InputError(f"the slip limit must lie in (0, 1), got {slip_limit!r}.")
    model = ContactModel(
        soil=soil, wheel=WheelParams.from_rover(rover), gravity_m_s2=rover.gravity_m_s2
    )
    w = rover.static_wheel_load_n
    roll, pitch = static_stability_deg(rover)
    cap = min(roll, pitch)

    def margin(slope_deg: float) -> float:
        return climbing_pull_margin_n(model, w, slope_deg, slip_limit)

    if margin(0.0) <= 0.0:
        raise InputError(
            f"on soil {soil.name!r} the rover's wheels (r = {rover.wheel_radius_m:g} m, b = "
            f"{rover.wheel_width_m:g} m, {w:.4g} N each) do not pull even on flat ground at slip "
            f"{slip_limit:g}, so no slope threshold can be derived; give "
            "planner.max_inclination_deg as a number of degrees.",
            field="planner.max_inclination_deg",
        )
    common = dict(
        stability_limit_deg=cap,
        roll_stability_deg=roll,
        pitch_stability_deg=pitch,
        slip_limit=slip_limit,
        wheel_load_n=w,
        gravity_m_s2=rover.gravity_m_s2,
        soil=soil.name,
    )
    if margin(cap) >= 0.0:
        return ClimbLimit(cap, None, limited_by="static stability", **common)  # type: ignore[arg-type]
    slope = float(brentq(margin, 0.0, cap, xtol=_XTOL_DEG))
    return ClimbLimit(slope, slope, limited_by="climbing slip", **common)  # type: ignore[arg-type]


def climb_limit_on_soils(
    rover: Rover, soils: Sequence[SoilParams], slip_limit: float = DEFAULT_SLIP_LIMIT
) -> ClimbLimit:
    """The ``auto`` threshold of ``rover`` on a map of several ``soils`` (those its cells
    use): one threshold applies to the whole map, so the lowest of the soils' own limits
    (:func:`climb_limit`), the weakest soil's, with every soil's limit in ``soils``.

    Raises InputError for no soils, and as :func:`climb_limit` does for a soil the wheel
    cannot drive on at ``slip_limit`` (naming that soil).
    """
    if not soils:
        raise InputError("a climb limit over a soil map needs at least one soil.")
    limits = [climb_limit(rover, soil, slip_limit) for soil in soils]
    weakest = min(limits, key=lambda c: (c.max_inclination_deg, c.soil))
    return replace(weakest, soils={c.soil: c.max_inclination_deg for c in limits})
