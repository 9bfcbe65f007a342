"""The uncertain parameters of one run: the soil's and the rover model's own, by one name each.

The soil Monte Carlo (:mod:`roverpath.terramechanics.uncertainty`) and the sensitivity analysis
(:mod:`roverpath.evaluation.sensitivity`) both vary a run by a flat mapping ``name → value``.
This module says which names exist, what each one changes, the range a value must lie in, and
how a mapping is applied to a nominal (soil, dynamics) pair:

* the soil's parameters, under their :class:`~roverpath.terramechanics.soil.SoilParams` names
  (``kc`` and ``kphi`` stand for the moduli of either pressure–sinkage law), including the model
  coefficients that live on the soil: the rebound ratio λ and the θm coefficients a0, a1
  (Ishigami 2007, Eq. (2));
* the rover model's: ``drive_gear_efficiency`` (every drive joint's gearhead),
  ``idle_power_w`` (the sum over the eight motor drivers, 4 drive + 4 steering, applied by
  scaling each driver's idle power by the same factor) and ``com_height_m`` (the centre of
  mass above the wheel contact, which moves the hubs and the tip-over limits).

The order of :data:`PARAMETER_NAMES` is fixed: the soil names first, in the order the soil
draws have always used, then the model's. A draw takes one standard normal per name in this
order, so adding a parameter at the end never changes the draws of the others.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Literal

from roverpath.dynamics.params import DynamicsParams
from roverpath.errors import InputError
from roverpath.terramechanics.soil import SoilParams
from roverpath.terramechanics.uncertainty import (
    PARAMETER_RANGES as SOIL_PARAMETER_RANGES,
)
from roverpath.terramechanics.uncertainty import (
    _nominal_value as _soil_nominal_value,
)
from roverpath.terramechanics.uncertainty import (
    _with_values as _soil_with_values,
)

Target = Literal["soil", "model"]


@dataclass(frozen=True)
class UncertainParameter:
    """One name a draw may vary: what it changes, its unit and the range it is clipped to."""

    name: str
    target: Target
    unit: str
    low: float
    high: float
    description: str


_SOIL_UNITS = {
    "cohesion_pa": ("Pa", "soil cohesion c"),
    "friction_angle_deg": ("deg", "soil internal friction angle φ"),
    "sinkage_exponent_n": ("1", "sinkage exponent n of the pressure–sinkage law"),
    "kc": ("law's unit", "cohesive modulus (Bekker kc or Reece k′c)"),
    "kphi": ("law's unit", "frictional modulus (Bekker kφ or Reece k′φ)"),
    "bulk_density_kg_m3": ("kg/m^3", "soil bulk density ρ"),
    "shear_modulus_x_m": ("m", "longitudinal shear deformation modulus kx (at β = 0)"),
    "shear_modulus_y_m": ("m", "lateral shear deformation modulus ky (at β = 0)"),
    "theta_m_a0": ("1", "θm coefficient a0 (Ishigami 2007, Eq. (2))"),
    "theta_m_a1": ("1", "θm coefficient a1 (Ishigami 2007, Eq. (2))"),
    "rebound_ratio": ("1", "rebound ratio λ of the rear contact angle"),
}

#: Every name a draw or a sensitivity analysis may vary, in draw order.
PARAMETERS: dict[str, UncertainParameter] = {
    **{
        name: UncertainParameter(
            name, "soil", *_SOIL_UNITS[name][:1], low, high, _SOIL_UNITS[name][1]
        )
        for name, (low, high) in SOIL_PARAMETER_RANGES.items()
    },
    "drive_gear_efficiency": UncertainParameter(
        "drive_gear_efficiency", "model", "1", 0.05, 1.0, "drive gearhead efficiency η"
    ),
    "idle_power_w": UncertainParameter(
        "idle_power_w", "model", "W", 0.0, math.inf, "idle power of the 8 motor drivers, summed"
    ),
    "com_height_m": UncertainParameter(
        "com_height_m", "model", "m", 1e-3, math.inf, "centre-of-mass height above the contact"
    ),
}

PARAMETER_NAMES: tuple[str, ...] = tuple(PARAMETERS)
MODEL_PARAMETER_NAMES: tuple[str, ...] = tuple(
    n for n, p in PARAMETERS.items() if p.target == "model"
)


def _total_idle_w(params: DynamicsParams) -> float:
    return 4.0 * (params.drive.motor.idle_power_w + params.steering.motor.idle_power_w)


def nominal_value(name: str, soil: SoilParams, params: DynamicsParams) -> float:
    """The value ``name`` has in the nominal soil and dynamics."""
    require_known([name])
    if PARAMETERS[name].target == "soil":
        return _soil_nominal_value(soil, name)
    if name == "drive_gear_efficiency":
        return params.drive.motor.gear_efficiency
    if name == "idle_power_w":
        return _total_idle_w(params)
    return params.rover.com_height_m


def nominal_values(soil: SoilParams, params: DynamicsParams) -> dict[str, float]:
    """Every parameter's nominal value, in draw order."""
    return {name: nominal_value(name, soil, params) for name in PARAMETER_NAMES}


def require_known(names: object, *, field: str = "parameters") -> None:
    """InputError naming any name that is not a parameter."""
    unknown = sorted(str(n) for n in names if n not in PARAMETERS)  # type: ignore[attr-defined]
    if unknown:
        raise InputError(
            f"unknown parameter(s) {', '.join(unknown)}; known: {', '.join(PARAMETER_NAMES)}.",
            field=field,
        )


def clip(name: str, value: float) -> float:
    """``value`` clipped to the range of ``name``."""
    p = PARAMETERS[name]
    return min(max(float(value), p.low), p.high)


def apply_values(
    soil: SoilParams, params: DynamicsParams, values: Mapping[str, float]
) -> tuple[SoilParams, DynamicsParams]:
    """The nominal ``soil`` and ``params`` with ``values`` put in (each clipped to its range).

    Names absent from ``values`` keep their nominal value; an empty mapping returns the two
    inputs themselves, so a run with no change is the nominal run, bit for bit.
    """
    require_known(values)
    if not values:
        return soil, params
    soil_values = {k: clip(k, v) for k, v in values.items() if PARAMETERS[k].target == "soil"}
    new_soil = _soil_with_values(soil, soil_values) if soil_values else soil
    new_params = params
    if "drive_gear_efficiency" in values:
        motor = replace(
            new_params.drive.motor,
            gear_efficiency=clip("drive_gear_efficiency", values["drive_gear_efficiency"]),
        )
        new_params = replace(new_params, drive=replace(new_params.drive, motor=motor))
    if "idle_power_w" in values:
        total = _total_idle_w(new_params)
        wanted = clip("idle_power_w", values["idle_power_w"])
        if total > 0:
            f = wanted / total
            drive = replace(
                new_params.drive,
                motor=replace(
                    new_params.drive.motor, idle_power_w=new_params.drive.motor.idle_power_w * f
                ),
            )
            steer = replace(
                new_params.steering,
                motor=replace(
                    new_params.steering.motor,
                    idle_power_w=new_params.steering.motor.idle_power_w * f,
                ),
            )
        else:  # no idle power to scale: split the wanted total evenly over the 8 drivers
            drive = replace(
                new_params.drive, motor=replace(new_params.drive.motor, idle_power_w=wanted / 8.0)
            )
            steer = replace(
                new_params.steering,
                motor=replace(new_params.steering.motor, idle_power_w=wanted / 8.0),
            )
        new_params = replace(new_params, drive=drive, steering=steer)
    if "com_height_m" in values:
        rover = replace(new_params.rover, com_height_m=clip("com_height_m", values["com_height_m"]))
        new_params = replace(new_params, rover=rover)
    return new_soil, new_params
