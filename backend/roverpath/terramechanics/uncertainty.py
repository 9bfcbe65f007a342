"""Soil-parameter uncertainty: stated distributions around a preset, and seeded draws from them.

The paper closes with soil-parameter uncertainty as the next step: the terramechanics
parameters of a real site are known only roughly (from orbital thermal inertia, a few wheel
trenching experiments, analogue soils), and the spread of Bekker moduli measured on one soil
is large. A :class:`SoilDistribution` states, per parameter, how uncertain it is:

* ``lognormal`` with ``std`` the standard deviation of ln(value) — for the strictly positive
  moduli and strengths (cohesion, kc, kφ, shear moduli, density), whose scatter is
  multiplicative; the median is the preset's value, and ``std`` ≈ the coefficient of variation
  for small values (0.3 ≈ ±30 %);
* ``normal`` with ``std`` in the parameter's own unit — for the friction angle (°) and the
  sinkage exponent n, clipped to the range the model accepts.

Parameters are drawn independently (no published correlation for these soils); a draw with
every ``std`` = 0 is the preset itself, exactly, so a zero-variance Monte Carlo run *is* the
deterministic run.

Seeding: draw ``i`` of seed ``S`` comes from its own generator ``numpy.random.default_rng([S,
i])``, so a sample does not depend on how the samples are split over workers, and every
candidate path is driven on the same ``N`` soils (common random numbers: differences between
candidates are not blurred by different soil draws).

The default spreads (:data:`DEFAULT_SPREADS`) are roverpath's assumptions, not measurements:
they are of the size of the scatter reported for Bekker parameters in repeated bevameter tests
(tens of per cent on kc and kφ; Wong 2008, §2.4) and of a ±2° uncertainty on φ for a
characterised simulant. The soil also carries three of the model's own coefficients, which
are drawn here too: the θm coefficients a0, a1 (one published fit for one simulant: normal,
σ = 0.05 each) and the rebound ratio λ (a curve-shape calibration with no source: normal,
σ = 0.15). The rover model's parameters (gear efficiency, idle power, centre-of-mass height)
are drawn with the soil by :mod:`roverpath.evaluation.draws`. docs/uncertainty.md lists every
default; each can be changed per request.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any, Literal

import numpy as np

from roverpath.errors import InputError

from .soil import BekkerPressureSinkage, ReecePressureSinkage, SoilParams, soil_preset

Distribution = Literal["normal", "lognormal"]


@dataclass(frozen=True)
class Spread:
    """How one parameter varies: ``lognormal`` (``std`` of ln value) or ``normal`` (``std`` in
    the parameter's unit)."""

    distribution: Distribution
    std: float

    def __post_init__(self) -> None:
        if self.distribution not in ("normal", "lognormal"):
            raise InputError(
                f"a spread's distribution must be 'normal' or 'lognormal', got "
                f"{self.distribution!r}.",
                field="uncertainty.spreads",
            )
        if not isinstance(self.std, int | float) or not math.isfinite(self.std) or self.std < 0:
            raise InputError(
                f"a spread's std must be a finite number ≥ 0, got {self.std!r}.",
                field="uncertainty.spreads",
            )
        if self.distribution == "lognormal" and self.std > 2.0:
            raise InputError(
                f"a lognormal std (of ln value) above 2 spans more than a factor of 50 at one "
                f"sigma; got {self.std!r}. Use at most 2.",
                field="uncertainty.spreads",
            )

    def to_dict(self) -> dict[str, Any]:
        return {"distribution": self.distribution, "std": self.std}


#: Parameters that can vary, with the valid range each draw is clipped to (normal spreads).
#: ``kc`` and ``kphi`` stand for the pressure–sinkage moduli of either law (Bekker kc, kφ or
#: Reece k′c, k′φ).
PARAMETER_RANGES: dict[str, tuple[float, float]] = {
    "cohesion_pa": (0.0, math.inf),
    "friction_angle_deg": (0.0, 60.0),
    "sinkage_exponent_n": (0.1, 3.0),
    "kc": (0.0, math.inf),
    "kphi": (0.0, math.inf),
    "bulk_density_kg_m3": (1.0, math.inf),
    "shear_modulus_x_m": (1e-4, math.inf),
    "shear_modulus_y_m": (1e-4, math.inf),
    "theta_m_a0": (0.0, 1.0),
    "theta_m_a1": (-1.0, 1.0),
    "rebound_ratio": (0.0, 1.0),
}

#: roverpath's default uncertainty of every preset (assumptions; see the module docstring).
DEFAULT_SPREADS: dict[str, Spread] = {
    "cohesion_pa": Spread("lognormal", 0.30),
    "friction_angle_deg": Spread("normal", 2.0),
    "sinkage_exponent_n": Spread("normal", 0.05),
    "kc": Spread("lognormal", 0.30),
    "kphi": Spread("lognormal", 0.30),
    "bulk_density_kg_m3": Spread("lognormal", 0.03),
    "shear_modulus_x_m": Spread("lognormal", 0.25),
    "shear_modulus_y_m": Spread("lognormal", 0.25),
    # the model's own coefficients that live on the soil (roverpath.evaluation.draws says why)
    "theta_m_a0": Spread("normal", 0.05),
    "theta_m_a1": Spread("normal", 0.05),
    "rebound_ratio": Spread("normal", 0.15),
}


@dataclass(frozen=True)
class SoilDistribution:
    """A nominal soil and the spread of each varying parameter (others stay at the preset)."""

    nominal: SoilParams
    spreads: Mapping[str, Spread] = field(default_factory=lambda: dict(DEFAULT_SPREADS))

    def __post_init__(self) -> None:
        unknown = sorted(set(self.spreads) - set(PARAMETER_RANGES))
        if unknown:
            raise InputError(
                f"unknown soil parameter(s) {', '.join(unknown)} in the uncertainty spreads; "
                f"known: {', '.join(PARAMETER_RANGES)}.",
                field="uncertainty.spreads",
            )

    @property
    def is_deterministic(self) -> bool:
        return all(s.std == 0 for s in self.spreads.values())

    def to_dict(self) -> dict[str, Any]:
        return {
            "soil": self.nominal.name,
            "spreads": {k: v.to_dict() for k, v in sorted(self.spreads.items())},
            "independent": True,
        }


def default_distribution(soil: str | SoilParams) -> SoilDistribution:
    """The preset (or soil) with :data:`DEFAULT_SPREADS`."""
    nominal = soil_preset(soil) if isinstance(soil, str) else soil
    return SoilDistribution(nominal, dict(DEFAULT_SPREADS))


def distribution_from_dict(
    soil: str | SoilParams, spreads: Mapping[str, Any] | None
) -> SoilDistribution:
    """The default distribution of ``soil`` with the request's ``spreads`` replacing entries.

    ``spreads`` maps a parameter name to ``{"distribution": "normal"|"lognormal", "std": x}``,
    or to ``None`` / ``{"std": 0}`` to hold it fixed.
    """
    base = default_distribution(soil)
    merged: dict[str, Spread] = dict(base.spreads)
    for name, value in (spreads or {}).items():
        if value is None:
            merged[name] = Spread(merged.get(name, Spread("normal", 0.0)).distribution, 0.0)
            continue
        if not isinstance(value, Mapping):
            raise InputError(
                f"the spread of {name} must be an object with 'distribution' and 'std', got "
                f"{value!r}.",
                field="uncertainty.spreads",
            )
        default_kind: Distribution = merged[name].distribution if name in merged else "lognormal"
        merged[name] = Spread(value.get("distribution", default_kind), value.get("std", 0.0))
    return SoilDistribution(base.nominal, merged)


def _nominal_value(soil: SoilParams, name: str) -> float:
    ps = soil.pressure_sinkage
    if name == "kc":
        return ps.kc_n_per_m_np1 if isinstance(ps, BekkerPressureSinkage) else ps.kc_prime
    if name == "kphi":
        return ps.kphi_n_per_m_np2 if isinstance(ps, BekkerPressureSinkage) else ps.kphi_prime
    return float(getattr(soil, name))


def _with_values(soil: SoilParams, values: Mapping[str, float]) -> SoilParams:
    ps = soil.pressure_sinkage
    kc, kphi = values.get("kc"), values.get("kphi")
    if kc is not None or kphi is not None:
        if isinstance(ps, BekkerPressureSinkage):
            ps = BekkerPressureSinkage(
                kc_n_per_m_np1=ps.kc_n_per_m_np1 if kc is None else kc,
                kphi_n_per_m_np2=ps.kphi_n_per_m_np2 if kphi is None else kphi,
            )
        else:
            ps = ReecePressureSinkage(
                kc_prime=ps.kc_prime if kc is None else kc,
                kphi_prime=ps.kphi_prime if kphi is None else kphi,
            )
    names = {f.name for f in fields(SoilParams)}
    changes: dict[str, Any] = {k: v for k, v in values.items() if k in names}
    return replace(soil, pressure_sinkage=ps, **changes)


def sample_soil(dist: SoilDistribution, seed: int, index: int) -> SoilParams:
    """Draw ``index`` of ``seed``: the nominal soil with every spread parameter drawn once.

    Parameters are drawn in the fixed order of :data:`PARAMETER_RANGES` (a standard normal
    each, used or not), so adding a spread to one parameter does not change the draws of the
    others.
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"the seed must be an integer ≥ 0, got {seed!r}.", field="seed")
    if dist.is_deterministic:
        return dist.nominal
    rng = np.random.default_rng([seed, index])
    z = rng.standard_normal(len(PARAMETER_RANGES))
    values: dict[str, float] = {}
    for zi, (name, (low, high)) in zip(z, PARAMETER_RANGES.items(), strict=True):
        spread = dist.spreads.get(name)
        if spread is None or spread.std == 0:
            continue
        nominal = _nominal_value(dist.nominal, name)
        if spread.distribution == "lognormal":
            value = nominal * math.exp(spread.std * float(zi))
        else:
            value = nominal + spread.std * float(zi)
        values[name] = min(max(value, low), high)
    label = f"{dist.nominal.name} (sample {index} of seed {seed})"
    return replace(_with_values(dist.nominal, values), name=label)


def sample_soils(dist: SoilDistribution, seed: int, indices: range | list[int]) -> list[SoilParams]:
    """:func:`sample_soil` for each index."""
    return [sample_soil(dist, seed, i) for i in indices]


def varied_values(soil: SoilParams) -> dict[str, float]:
    """The values of the parameters a distribution can vary (what a sample records)."""
    return {name: round(_nominal_value(soil, name), 6) for name in PARAMETER_RANGES}
