"""One Monte Carlo draw of a run: the soil's and the rover model's uncertain parameters together.

The soil Monte Carlo (:mod:`roverpath.terramechanics.uncertainty`) draws the soil around its
preset. The model has uncertain parameters of its own, and a draw varies them too, by the
names of :mod:`roverpath.evaluation.model_parameters`. Default spreads and why (all are
roverpath's assumptions; docs/uncertainty.md lists them, every one can be set or held per
request through ``uncertainty.spreads``):

* ``rebound_ratio`` λ — normal, σ = 0.15 around the presets' 0.3: a calibration of the rear
  contact angle's curve shape with no measurement behind it, so a wide spread;
* ``theta_m_a0``, ``theta_m_a1`` — normal, σ = 0.05 each around 0.40 and 0.15: one fit
  (Ishigami 2007, Eq. (2)) for one lunar simulant, carried over to the other soils;
* ``shear_modulus_x_m``, ``shear_modulus_y_m`` — already soil spreads (lognormal 0.25);
* ``drive_gear_efficiency`` η — normal, σ = 0.08 around 0.6: small planetary gearheads
  range about 0.5–0.8 between makes, stages and loads (±2σ ≈ 0.44–0.76);
* ``idle_power_w`` — lognormal, σ(ln) = 0.30: the drivers' idle power is an assumption,
  chosen so that the demo's mean power lands near the paper's ≈ 20 W, not a datasheet value;
* ``com_height_m`` — normal, σ = 0.02 m around the default rover's 0.20 m: the centre of mass
  of the default rover is an assumption (±10 %).

The first three are fields of the soil and sit in the soil's
:data:`~roverpath.terramechanics.uncertainty.DEFAULT_SPREADS`; the last three are the
model's (:data:`MODEL_DEFAULT_SPREADS`).

Draw ``i`` of seed ``S`` takes one standard normal per name of
:data:`~roverpath.evaluation.model_parameters.PARAMETER_NAMES`, in that order, from
``numpy.random.default_rng([S, i])``. The soil names come first, so the soil of a draw is
exactly what :func:`~roverpath.terramechanics.uncertainty.sample_soil` draws (tests/
test_monte_carlo.py checks it) and the model's normals follow. With a soil map every class's
soil uses the same normals and the model values are one per draw, shared by the whole site.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from roverpath.dynamics.params import DynamicsParams
from roverpath.errors import InputError
from roverpath.terramechanics.soil import SoilParams
from roverpath.terramechanics.uncertainty import (
    DEFAULT_SPREADS,
    PARAMETER_RANGES,
    Distribution,
    SoilDistribution,
    Spread,
    distribution_from_dict,
    sample_soil,
)

from .model_parameters import (
    MODEL_PARAMETER_NAMES,
    PARAMETER_NAMES,
    apply_values,
    nominal_value,
)

#: roverpath's default spreads of the rover model's parameters (see the module docstring).
MODEL_DEFAULT_SPREADS: dict[str, Spread] = {
    "drive_gear_efficiency": Spread("normal", 0.08),
    "idle_power_w": Spread("lognormal", 0.30),
    "com_height_m": Spread("normal", 0.02),
}

#: Every default spread of a draw: the soil's, then the model's.
DEFAULT_RUN_SPREADS: dict[str, Spread] = {**DEFAULT_SPREADS, **MODEL_DEFAULT_SPREADS}


@dataclass(frozen=True)
class RunDistribution:
    """The soil's distribution and the spread of each model parameter (others held)."""

    soil: SoilDistribution
    model: Mapping[str, Spread] = field(default_factory=lambda: dict(MODEL_DEFAULT_SPREADS))

    @property
    def is_deterministic(self) -> bool:
        return self.soil.is_deterministic and all(s.std == 0 for s in self.model.values())

    def to_dict(self) -> dict[str, Any]:
        out = self.soil.to_dict()
        spreads = {**out["spreads"], **{k: v.to_dict() for k, v in self.model.items()}}
        out["spreads"] = {k: spreads[k] for k in PARAMETER_NAMES if k in spreads}
        return out


def run_distribution_from_dict(
    soil: str | SoilParams, spreads: Mapping[str, Any] | None
) -> RunDistribution:
    """The default distribution of ``soil`` and of the model, with the request's ``spreads``
    (soil or model names, ``{"distribution", "std"}``, ``None`` or ``{"std": 0}`` to hold one)
    replacing entries. An unknown name is an InputError naming it."""
    spreads = dict(spreads or {})
    unknown = sorted(str(k) for k in spreads if k not in PARAMETER_NAMES)
    if unknown:
        raise InputError(
            f"unknown soil or model parameter(s) {', '.join(unknown)} in uncertainty.spreads; "
            f"known: {', '.join(PARAMETER_NAMES)}.",
            field="uncertainty.spreads",
        )
    soil_part = {k: v for k, v in spreads.items() if k in PARAMETER_RANGES}
    model: dict[str, Spread] = dict(MODEL_DEFAULT_SPREADS)
    for name, value in spreads.items():
        if name not in MODEL_PARAMETER_NAMES:
            continue
        if value is None:
            model[name] = Spread(model[name].distribution, 0.0)
            continue
        if not isinstance(value, Mapping):
            raise InputError(
                f"the spread of {name} must be an object with 'distribution' and 'std', got "
                f"{value!r}.",
                field="uncertainty.spreads",
            )
        kind: Distribution = value.get("distribution") or model[name].distribution
        model[name] = Spread(kind, value.get("std", 0.0))
    return RunDistribution(distribution_from_dict(soil, soil_part), model)


@dataclass(frozen=True, eq=False)
class RunDraw:
    """One draw: the soil and dynamics to run, and the drawn model values (clipped)."""

    soil: SoilParams
    params: DynamicsParams
    model_values: dict[str, float]


def draw_normals(seed: int, index: int) -> np.ndarray:
    """The standard normals of draw ``index`` of ``seed``: one per name of PARAMETER_NAMES."""
    return np.random.default_rng([seed, index]).standard_normal(len(PARAMETER_NAMES))


def sample_run(dist: RunDistribution, params: DynamicsParams, seed: int, index: int) -> RunDraw:
    """Draw ``index`` of ``seed``: the soil of :func:`sample_soil` and the nominal ``params``
    with every spread model parameter drawn from its own normal (after the soil's)."""
    soil = sample_soil(dist.soil, seed, index)  # validates the seed; the first normals
    varied = {k: s for k, s in dist.model.items() if s.std > 0}
    if not varied:
        return RunDraw(soil, params, model_values(params, soil))
    z = dict(zip(PARAMETER_NAMES, draw_normals(seed, index), strict=True))
    values: dict[str, float] = {}
    for name, spread in varied.items():
        nominal = nominal_value(name, soil, params)
        zi = float(z[name])
        if spread.distribution == "lognormal":
            values[name] = nominal * math.exp(spread.std * zi)
        else:
            values[name] = nominal + spread.std * zi
    _, drawn = apply_values(soil, params, values)
    return RunDraw(soil, drawn, model_values(drawn, soil))


def model_values(params: DynamicsParams, soil: SoilParams) -> dict[str, float]:
    """The model parameters' values in ``params`` (what a sample records)."""
    return {name: round(nominal_value(name, soil, params), 6) for name in MODEL_PARAMETER_NAMES}
