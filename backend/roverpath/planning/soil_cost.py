"""What a soil costs the planner: the flat-ground effort factor of each soil preset.

The criteria function of Eq. (4) knows nothing of soil: its length term L/N_L stands for the
effort of driving an edge. With a soil map the planner replaces L by an *effort-equivalent
length* f·L, where f is the footprint-mean of a per-soil factor (docs/planning.md, "Spatially
varying soil"). The factor of a soil is its flat-ground energy per metre relative to the default
soil's:

1. steady state of one wheel under the static load W = m g / 4 at slip s and zero slip angle:
   the sinkage where Fz = W (:func:`roverpath.terramechanics.solve_sinkage`, the direct model);
2. the self-propelled slip s* where the drawbar pull Fx(s*) = 0 (on flat ground the wheels pull
   nothing but themselves), by Brent's method on s ∈ [0, 0.99];
3. at s* each wheel needs torque T and turns at ω = v / (r (1 − s*)) for ground speed v; the
   electrical power is that of the rover's drive motors (the simulation's motor model,
   :func:`roverpath.dynamics.kernel.motor_power_w`) for four wheels, plus the idle power of the
   eight motors' electronics; energy per metre e = P / v;
4. f = e(soil) / e(default soil).

Electrical rather than mechanical energy, because the recommendation judges electrical energy:
the idle power costs the same per metre on any soil, so firm ground saves less than the wheel
alone suggests (LETE sand: 0.26 of the default soil's wheel work, 0.50 of its energy), and a
mechanical factor would send the planner on detours over firm soil that cost more than they save.

A soil is impassable, and the planner blocks its cells, when its wheel cannot carry the static
load before sinking to the axle, or when no slip below 0.99 gives the drawbar pull to roll on
flat ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

from scipy.optimize import brentq

from roverpath.dynamics import kernel as kn
from roverpath.dynamics.params import K_DRIVE_MOTOR, K_STEER_MOTOR, M_IDLE, DynamicsParams
from roverpath.errors import InputError
from roverpath.rover import Rover
from roverpath.terramechanics import (
    DEFAULT_SOIL_NAME,
    ContactModel,
    WheelParams,
    soil_preset,
    solve_sinkage,
)
from roverpath.terramechanics.steady_state import _XTOL_FRACTION

#: Largest slip searched for the self-propelled point.
MAX_SELF_PROPELLED_SLIP = 0.99


@dataclass(frozen=True)
class SoilCost:
    """One soil's flat-ground steady state for one rover, and its effort factor.

    Attributes:
        soil: preset name.
        passable: False when the rover cannot drive on flat ground of this soil.
        reason: why not (a sentence), or None.
        self_propelled_slip: s* with zero drawbar pull.
        sinkage_m: the wheel's sinkage at s*.
        wheel_torque_nm: drive torque of one wheel at s*.
        wheel_work_j_per_m: mechanical work of the four wheels per metre, 4 T / (r (1 − s*)).
        energy_j_per_m: electrical energy per metre (drive motors and idle), e of the docstring.
        factor: e / e(default soil); ``math.inf`` when impassable.
    """

    soil: str
    passable: bool
    reason: str | None
    self_propelled_slip: float
    sinkage_m: float
    wheel_torque_nm: float
    wheel_work_j_per_m: float
    energy_j_per_m: float
    factor: float

    def to_dict(self) -> dict[str, Any]:
        finite = self.passable
        return {
            "soil": self.soil,
            "passable": self.passable,
            "reason": self.reason,
            "self_propelled_slip": round(self.self_propelled_slip, 6) if finite else None,
            "sinkage_m": round(self.sinkage_m, 6) if finite else None,
            "wheel_torque_nm": round(self.wheel_torque_nm, 6) if finite else None,
            "wheel_work_j_per_m": round(self.wheel_work_j_per_m, 6) if finite else None,
            "energy_j_per_m": round(self.energy_j_per_m, 6) if finite else None,
            "factor": round(self.factor, 6) if finite else None,
        }


def _flat_ground(soil_name: str, params: DynamicsParams) -> SoilCost:
    """The steady state of the module docstring, with ``factor`` left at 1."""
    rover = params.rover
    soil = soil_preset(soil_name)
    model = ContactModel(
        soil=soil, wheel=WheelParams.from_rover(rover), gravity_m_s2=params.body.gravity_m_s2
    )
    load = rover.mass_kg * params.body.gravity_m_s2 / 4.0

    def impassable(reason: str) -> SoilCost:
        nan = math.nan
        return SoilCost(soil_name, False, reason, nan, nan, nan, nan, nan, math.inf)

    try:
        solve_sinkage(model, load, 0.0, 0.0)
        top = solve_sinkage(model, load, MAX_SELF_PROPELLED_SLIP, 0.0)
    except InputError:
        return impassable(
            f"soil {soil_name!r} cannot carry the rover's static wheel load of {load:.4g} N "
            "before the wheels sink to their axles"
        )
    if top.fx_n <= 0.0:
        return impassable(
            f"on soil {soil_name!r} the wheels cannot develop the traction to roll on flat "
            f"ground (drawbar pull {top.fx_n:.3g} N at slip {MAX_SELF_PROPELLED_SLIP})"
        )
    slip = float(
        brentq(
            lambda s: solve_sinkage(model, load, s, 0.0).fx_n,
            0.0,
            MAX_SELF_PROPELLED_SLIP,
            xtol=_XTOL_FRACTION,
        )
    )
    state = solve_sinkage(model, load, slip, 0.0)
    r = rover.wheel_radius_m
    v = params.follower.speed_m_s
    omega = v / (r * (1.0 - slip))
    k = params.pack()
    drive_w = 4.0 * float(kn.motor_power_w.py_func(k, K_DRIVE_MOTOR, state.torque_nm, omega))
    idle_w = 4.0 * (k[K_DRIVE_MOTOR + M_IDLE] + k[K_STEER_MOTOR + M_IDLE])
    return SoilCost(
        soil=soil_name,
        passable=True,
        reason=None,
        self_propelled_slip=slip,
        sinkage_m=float(state.sinkage_m),
        wheel_torque_nm=float(state.torque_nm),
        wheel_work_j_per_m=4.0 * float(state.torque_nm) * omega / v,
        energy_j_per_m=(drive_w + idle_w) / v,
        factor=1.0,
    )


@lru_cache(maxsize=64)
def _flat_ground_cached(soil_name: str, params: DynamicsParams) -> SoilCost:
    return _flat_ground(soil_name, params)


def soil_costs(
    soil_names: tuple[str, ...] | list[str],
    rover: Rover | None = None,
    params: DynamicsParams | None = None,
) -> dict[str, SoilCost]:
    """The :class:`SoilCost` of each named soil for ``rover`` driven by ``params`` (default
    drive train and speed), factors relative to the default soil (module docstring)."""
    params = params or DynamicsParams()
    if rover is not None:
        params = replace(params, rover=rover)
    names = list(dict.fromkeys(soil_names))
    costs = {name: _flat_ground_cached(name, params) for name in names}
    reference = _flat_ground_cached(DEFAULT_SOIL_NAME, params)
    if not reference.passable:
        # a rover too heavy for the default soil: any positive reference will do, the
        # planner's normalisation by the map maximum cancels it (docs/planning.md)
        passable = [c for c in costs.values() if c.passable]
        if not passable:
            return costs
        reference = min(passable, key=lambda c: c.energy_j_per_m)
    return {
        name: replace(c, factor=c.energy_j_per_m / reference.energy_j_per_m) if c.passable else c
        for name, c in costs.items()
    }
