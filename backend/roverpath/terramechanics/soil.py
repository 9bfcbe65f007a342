"""Soil parameters for the wheel–soil contact model, and the soil presets.

A soil is a frozen :class:`SoilParams`: Mohr–Coulomb strength (cohesion, friction angle), a
pressure–sinkage law, the shear deformation moduli, the coefficients of the maximum-stress angle
θm and the rebound ratio λ. Two pressure–sinkage laws are supported and they are *not*
interchangeable, because they scale differently with the wheel width b:

* Bekker, σ = (kc/b + kφ) zⁿ with kc in N/m^(n+1) and kφ in N/m^(n+2)
  (Bekker 1969; Wong 2008, Eq. 2.47), the form Ishigami et al. 2007 use;
* Reece, σ = (c k′c + γ b k′φ) (z/b)ⁿ with dimensionless k′c, k′φ, the cohesion c and the soil
  unit weight γ = ρ g (Reece 1965; Wong 2008, Eq. 2.50).

Both reduce to σ = k_eq zⁿ for a given wheel width and gravity; :meth:`SoilParams.modulus` returns
k_eq. :meth:`ReecePressureSinkage.from_bekker` converts Bekker moduli to the Reece form that gives
the same stress *for one width only*.

References:
    G. Ishigami, A. Miwa, K. Nagatani, K. Yoshida, "Terramechanics-Based Model for Steering
    Maneuver of Planetary Exploration Rovers on Loose Soil", J. Field Robotics 24(3), 233–250,
    2007 ("Ishigami 2007").
    J. Y. Wong, *Theory of Ground Vehicles*, 4th ed., Wiley, 2008 ("Wong 2008").
    G. Heiken, D. Vaniman, B. French (eds.), *Lunar Sourcebook*, Cambridge University Press,
    1991, ch. 9 (W. D. Carrier III, G. R. Olhoeft, W. Mendell, "Physical properties of the lunar
    surface") ("Lunar Sourcebook").
    L. Ding et al., "Interaction mechanics model for rigid driving wheels of planetary rovers
    moving on sandy terrain with consideration of multiple physical effects", J. Field Robotics
    32(6), 2015 ("Ding 2015").
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal

from roverpath.errors import InputError

PressureSinkageForm = Literal["bekker", "reece"]


def _require_finite(
    name: str,
    value: float,
    *,
    positive: bool = False,
    low: float | None = None,
    high: float | None = None,
) -> None:
    if not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"soil {name} must be a finite number, got {value!r}.", field=name)
    if positive and value <= 0:
        raise InputError(f"soil {name} must be positive, got {value!r}.", field=name)
    if low is not None and value < low:
        raise InputError(f"soil {name} must be at least {low}, got {value!r}.", field=name)
    if high is not None and value > high:
        raise InputError(f"soil {name} must be at most {high}, got {value!r}.", field=name)


@dataclass(frozen=True)
class BekkerPressureSinkage:
    """Bekker's law σ = (kc/b + kφ) zⁿ (Wong 2008, Eq. 2.47; Eq. (3) of Ishigami 2007).

    ``kc_n_per_m_np1`` is kc in N/m^(n+1), ``kphi_n_per_m_np2`` is kφ in N/m^(n+2).
    """

    kc_n_per_m_np1: float
    kphi_n_per_m_np2: float

    form: PressureSinkageForm = field(default="bekker", init=False)

    def __post_init__(self) -> None:
        _require_finite("kc_n_per_m_np1", self.kc_n_per_m_np1, low=0.0)
        _require_finite("kphi_n_per_m_np2", self.kphi_n_per_m_np2, low=0.0)

    def modulus(
        self, width_m: float, exponent_n: float, cohesion_pa: float, unit_weight_n_m3: float
    ) -> float:
        """k_eq in N/m^(n+2) such that σ = k_eq zⁿ for a wheel of width ``width_m``."""
        return self.kc_n_per_m_np1 / width_m + self.kphi_n_per_m_np2


@dataclass(frozen=True)
class ReecePressureSinkage:
    """Reece's law σ = (c k′c + γ b k′φ)(z/b)ⁿ (Wong 2008, Eq. 2.50); k′c, k′φ dimensionless."""

    kc_prime: float
    kphi_prime: float

    form: PressureSinkageForm = field(default="reece", init=False)

    def __post_init__(self) -> None:
        _require_finite("kc_prime", self.kc_prime, low=0.0)
        _require_finite("kphi_prime", self.kphi_prime, low=0.0)

    def modulus(
        self, width_m: float, exponent_n: float, cohesion_pa: float, unit_weight_n_m3: float
    ) -> float:
        """k_eq in N/m^(n+2) such that σ = k_eq zⁿ for a wheel of width ``width_m``."""
        return (
            cohesion_pa * self.kc_prime + unit_weight_n_m3 * width_m * self.kphi_prime
        ) / width_m**exponent_n

    @classmethod
    def from_bekker(
        cls,
        bekker: BekkerPressureSinkage,
        *,
        width_m: float,
        exponent_n: float,
        cohesion_pa: float,
        unit_weight_n_m3: float,
    ) -> ReecePressureSinkage:
        """The Reece moduli that reproduce ``bekker`` term by term at one wheel width.

        Equating c k′c / bⁿ = kc / b and γ b k′φ / bⁿ = kφ gives k′c = kc b^(n−1) / c and
        k′φ = kφ b^(n−1) / γ. At any other width the two laws differ (unless n = 1).
        """
        if cohesion_pa <= 0:
            raise InputError("a Reece conversion needs a positive cohesion (k′c multiplies c).")
        scale = width_m ** (exponent_n - 1.0)
        return cls(
            kc_prime=bekker.kc_n_per_m_np1 * scale / cohesion_pa,
            kphi_prime=bekker.kphi_n_per_m_np2 * scale / unit_weight_n_m3,
        )


PressureSinkage = BekkerPressureSinkage | ReecePressureSinkage


@dataclass(frozen=True)
class SoilParams:
    """One soil for the model of Ishigami 2007.

    Attributes:
        name: preset key or a user label.
        cohesion_pa: c in Pa (Mohr–Coulomb, Eq. (5) of Ishigami 2007).
        friction_angle_deg: φ in degrees.
        sinkage_exponent_n: n of the pressure–sinkage law (dimensionless).
        pressure_sinkage: the law and its moduli (:class:`BekkerPressureSinkage` or
            :class:`ReecePressureSinkage`).
        bulk_density_kg_m3: ρ; the unit weight is γ = ρ g with the model's gravity.
        shear_modulus_x_m, shear_modulus_x_per_rad_m: kx = kx0 + kx1·|β| in m (Ishigami 2007
            fit kx = 0.043β + 0.036); ``shear_modulus_y_*`` likewise for ky.
        theta_m_a0, theta_m_a1: θm = (a0 + a1 s) θf (Eq. (2) of Ishigami 2007).
        rebound_ratio: λ in [0, 1]; the exit angle is θr = −acos(1 − λh/r), so λ = 0 means no
            rebound (rut as deep as the sinkage, contact ends below the axle) and λ = 1 a
            symmetric contact (the soil springs back to its original surface).
        source: where each number came from.
    """

    name: str
    cohesion_pa: float
    friction_angle_deg: float
    sinkage_exponent_n: float
    pressure_sinkage: PressureSinkage
    bulk_density_kg_m3: float
    shear_modulus_x_m: float
    shear_modulus_y_m: float
    shear_modulus_x_per_rad_m: float = 0.0
    shear_modulus_y_per_rad_m: float = 0.0
    theta_m_a0: float = 0.40
    theta_m_a1: float = 0.15
    rebound_ratio: float = 0.0
    source: str = field(default="user supplied", compare=False)

    def __post_init__(self) -> None:
        _require_finite("cohesion_pa", self.cohesion_pa, low=0.0)
        _require_finite("friction_angle_deg", self.friction_angle_deg, low=0.0, high=60.0)
        _require_finite("sinkage_exponent_n", self.sinkage_exponent_n, positive=True, high=3.0)
        _require_finite("bulk_density_kg_m3", self.bulk_density_kg_m3, positive=True)
        _require_finite("shear_modulus_x_m", self.shear_modulus_x_m, positive=True)
        _require_finite("shear_modulus_y_m", self.shear_modulus_y_m, positive=True)
        _require_finite("shear_modulus_x_per_rad_m", self.shear_modulus_x_per_rad_m, low=0.0)
        _require_finite("shear_modulus_y_per_rad_m", self.shear_modulus_y_per_rad_m, low=0.0)
        _require_finite("theta_m_a0", self.theta_m_a0, low=0.0, high=1.0)
        _require_finite("theta_m_a1", self.theta_m_a1, low=-1.0, high=1.0)
        _require_finite("rebound_ratio", self.rebound_ratio, low=0.0, high=1.0)

    @property
    def friction_angle_rad(self) -> float:
        return math.radians(self.friction_angle_deg)

    @property
    def pressure_sinkage_form(self) -> PressureSinkageForm:
        return self.pressure_sinkage.form

    def unit_weight_n_m3(self, gravity_m_s2: float) -> float:
        """γ = ρ g in N/m³."""
        return self.bulk_density_kg_m3 * gravity_m_s2

    def modulus(self, width_m: float, gravity_m_s2: float) -> float:
        """k_eq in N/m^(n+2) with σ = k_eq zⁿ under a wheel of width ``width_m``."""
        return self.pressure_sinkage.modulus(
            width_m,
            self.sinkage_exponent_n,
            self.cohesion_pa,
            self.unit_weight_n_m3(gravity_m_s2),
        )

    def with_overrides(self, **changes: Any) -> SoilParams:
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description (GET /api/v1/presets), source included."""
        ps = self.pressure_sinkage
        law: dict[str, Any] = {"form": ps.form}
        if isinstance(ps, BekkerPressureSinkage):
            law["kc_n_per_m_np1"] = ps.kc_n_per_m_np1
            law["kphi_n_per_m_np2"] = ps.kphi_n_per_m_np2
        else:
            law["kc_prime"] = ps.kc_prime
            law["kphi_prime"] = ps.kphi_prime
        return {
            "name": self.name,
            "cohesion_pa": self.cohesion_pa,
            "friction_angle_deg": self.friction_angle_deg,
            "sinkage_exponent_n": self.sinkage_exponent_n,
            "pressure_sinkage": law,
            "bulk_density_kg_m3": self.bulk_density_kg_m3,
            "shear_modulus_x_m": self.shear_modulus_x_m,
            "shear_modulus_x_per_rad_m": self.shear_modulus_x_per_rad_m,
            "shear_modulus_y_m": self.shear_modulus_y_m,
            "shear_modulus_y_per_rad_m": self.shear_modulus_y_per_rad_m,
            "theta_m_a0": self.theta_m_a0,
            "theta_m_a1": self.theta_m_a1,
            "rebound_ratio": self.rebound_ratio,
            "source": self.source,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, field_prefix: str = "soil") -> SoilParams:
        """The soil an object describes: the fields of :meth:`to_dict` (``source`` optional).

        The inverse of :meth:`to_dict`, for a request's ``soil`` object and a soil file
        (``--soil-file``). Every field is required except ``name`` (``"user soil"``),
        ``source``, the per-radian shear moduli (0), ``theta_m_a0``/``theta_m_a1`` (Ishigami
        2007's 0.40, 0.15) and ``rebound_ratio`` (:data:`DEFAULT_REBOUND_RATIO`). An unknown,
        missing or out-of-range field is an :class:`InputError` naming it.
        """
        if not isinstance(d, Mapping):
            raise InputError(
                f"{field_prefix} must be a preset name or an object, got {type(d).__name__}.",
                field=field_prefix,
            )
        known = {
            "name",
            "cohesion_pa",
            "friction_angle_deg",
            "sinkage_exponent_n",
            "pressure_sinkage",
            "bulk_density_kg_m3",
            "shear_modulus_x_m",
            "shear_modulus_x_per_rad_m",
            "shear_modulus_y_m",
            "shear_modulus_y_per_rad_m",
            "theta_m_a0",
            "theta_m_a1",
            "rebound_ratio",
            "source",
        }
        unknown = sorted(set(d) - known)
        if unknown:
            raise InputError(
                f"unknown {field_prefix} field(s) {', '.join(unknown)}; known: "
                f"{', '.join(sorted(known))}.",
                field=f"{field_prefix}.{unknown[0]}",
            )
        required = (
            "cohesion_pa",
            "friction_angle_deg",
            "sinkage_exponent_n",
            "pressure_sinkage",
            "bulk_density_kg_m3",
            "shear_modulus_x_m",
            "shear_modulus_y_m",
        )
        missing = [k for k in required if k not in d]
        if missing:
            raise InputError(
                f"{field_prefix} needs {', '.join(missing)} (see GET /api/v1/presets for "
                "complete soils).",
                field=f"{field_prefix}.{missing[0]}",
            )
        law = d["pressure_sinkage"]
        if not isinstance(law, Mapping) or law.get("form") not in ("bekker", "reece"):
            raise InputError(
                f"{field_prefix}.pressure_sinkage must be an object with form 'bekker' "
                "(kc_n_per_m_np1, kphi_n_per_m_np2) or 'reece' (kc_prime, kphi_prime).",
                field=f"{field_prefix}.pressure_sinkage",
            )
        keys = (
            ("kc_n_per_m_np1", "kphi_n_per_m_np2")
            if law["form"] == "bekker"
            else (
                "kc_prime",
                "kphi_prime",
            )
        )
        extra = sorted(set(law) - {"form", *keys})
        absent = [k for k in keys if k not in law]
        if extra or absent:
            raise InputError(
                f"{field_prefix}.pressure_sinkage of form {law['form']!r} takes exactly "
                f"{', '.join(keys)}"
                + (f"; unknown: {', '.join(extra)}" if extra else "")
                + (f"; missing: {', '.join(absent)}" if absent else "")
                + ".",
                field=f"{field_prefix}.pressure_sinkage",
            )
        for k in keys:
            _require_finite(f"pressure_sinkage.{k}", law[k], low=0.0)
        ps: PressureSinkage = (
            BekkerPressureSinkage(float(law[keys[0]]), float(law[keys[1]]))
            if law["form"] == "bekker"
            else ReecePressureSinkage(float(law[keys[0]]), float(law[keys[1]]))
        )
        numbers = {k: v for k, v in d.items() if k not in ("name", "source", "pressure_sinkage")}
        for k, v in numbers.items():
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise InputError(
                    f"{field_prefix}.{k} must be a number, got {v!r}.", field=f"{field_prefix}.{k}"
                )
        name = d.get("name", "user soil")
        if not isinstance(name, str) or not 0 < len(name) <= 200:
            raise InputError(
                f"{field_prefix}.name must be a string of 1..200 characters.",
                field=f"{field_prefix}.name",
            )
        source = d.get("source", "user supplied")
        if not isinstance(source, str) or len(source) > 4000:
            raise InputError(
                f"{field_prefix}.source must be a string of at most 4000 characters.",
                field=f"{field_prefix}.source",
            )
        try:
            return cls(
                name=name,
                pressure_sinkage=ps,
                source=source,
                rebound_ratio=float(d.get("rebound_ratio", DEFAULT_REBOUND_RATIO)),
                **{k: float(v) for k, v in numbers.items() if k != "rebound_ratio"},
            )
        except InputError as exc:
            where = f"{field_prefix}.{exc.field}" if exc.field else field_prefix
            raise InputError(str(exc), field=where) from None


# --- Presets -------------------------------------------------------------------------------
# Rebound ratio λ: none of the sources gives one. λ = 0 (no rebound, contact ending at the bottom
# dead centre, Wong 2008's rigid wheel on a plastic soil) makes the contact all front: its
# compaction resistance then outweighs traction until s ≈ 0.6 for the paper's wheel on the
# default soil, where single-wheel tests on loose lunar simulants show the drawbar pull crossing
# zero at small slip (≈ 0.1) and levelling off near 0.3–0.4 W. λ = 0.3 (a rear contact reaching
# 30 % of the sinkage) puts the default wheel's zero crossing at s ≈ 0.12 and DP/W ≈ 0.30 at
# s = 0.9. It is a calibration of the curve's shape, not a measurement; set it per soil where
# exit-angle measurements exist.
DEFAULT_REBOUND_RATIO = 0.3

# θm coefficients: a0 = 0.40, a1 = 0.15 are Ishigami 2007's fit for their lunar regolith
# simulant; for the other two soils they are our assumption (no published fit for them).

ISHIGAMI_2007_SIMULANT = SoilParams(
    name="lunar-regolith-simulant",
    cohesion_pa=0.8e3,
    friction_angle_deg=37.2,
    sinkage_exponent_n=1.0,
    pressure_sinkage=BekkerPressureSinkage(kc_n_per_m_np1=1.37e3, kphi_n_per_m_np2=8.14e5),
    bulk_density_kg_m3=1.6e3,
    shear_modulus_x_m=0.036,
    shear_modulus_x_per_rad_m=0.043,
    shear_modulus_y_m=0.013,
    shear_modulus_y_per_rad_m=0.020,
    theta_m_a0=0.40,
    theta_m_a1=0.15,
    rebound_ratio=DEFAULT_REBOUND_RATIO,
    source=(
        "Ishigami 2007 (J. Field Robotics 24(3)), table of soil parameters for the lunar "
        "regolith simulant: c = 0.8 kPa, phi = 37.2 deg, kc = 1.37e3, kphi = 8.14e5, n = 1.0, "
        "rho = 1.6e3 kg/m^3, a0 = 0.40, a1 = 0.15, kx = 0.043*beta + 0.036 m, "
        "ky = 0.020*beta + 0.013 m (as quoted in the project's specification; the journal "
        "table was not available offline to re-check). Rebound ratio 0.3: roverpath calibration "
        "(see DEFAULT_REBOUND_RATIO in roverpath.terramechanics.soil)."
    ),
)

APOLLO_LUNAR_SOIL = SoilParams(
    name="apollo-lunar-soil",
    cohesion_pa=170.0,
    friction_angle_deg=35.0,
    sinkage_exponent_n=1.0,
    pressure_sinkage=BekkerPressureSinkage(kc_n_per_m_np1=1.4e3, kphi_n_per_m_np2=8.2e5),
    bulk_density_kg_m3=1.5e3,
    shear_modulus_x_m=0.018,
    shear_modulus_y_m=0.018,
    theta_m_a0=0.40,
    theta_m_a1=0.15,
    rebound_ratio=DEFAULT_REBOUND_RATIO,
    source=(
        "Lunar Sourcebook (1991) ch. 9, recommended lunar-soil trafficability values derived "
        "from Apollo/Lunokhod data: n = 1, kc = 1.4 kN/m^2, kphi = 820 kN/m^3, c = 0.17 kPa, "
        "phi = 35 deg, K = 1.8 cm; used in this form by Ding et al. 2015 (J. Field Robotics "
        "32(6)). Bulk density 1.5 g/cm^3: Lunar Sourcebook, top 15 cm of regolith. K used for "
        "both kx and ky; a0, a1 from Ishigami 2007 and rebound ratio 0.3: roverpath assumptions."
    ),
)

DRY_SAND = SoilParams(
    name="dry-sand",
    cohesion_pa=1.04e3,
    friction_angle_deg=28.0,
    sinkage_exponent_n=1.1,
    pressure_sinkage=BekkerPressureSinkage(kc_n_per_m_np1=0.99e3, kphi_n_per_m_np2=1528.43e3),
    bulk_density_kg_m3=1.6e3,
    shear_modulus_x_m=0.025,
    shear_modulus_y_m=0.025,
    theta_m_a0=0.40,
    theta_m_a1=0.15,
    rebound_ratio=DEFAULT_REBOUND_RATIO,
    source=(
        "Wong 2008 (Theory of Ground Vehicles, 4th ed.), table of terrain values, dry sand "
        "(Land Locomotion Laboratory): n = 1.1, kc = 0.99 kN/m^(n+1), kphi = 1528.43 "
        "kN/m^(n+2), c = 1.04 kPa, phi = 28 deg. K = 2.5 cm (loose sand, upper end of the range "
        "Wong quotes for sand), rho = 1.6 g/cm^3, a0, a1 from Ishigami 2007 and rebound ratio "
        "0.3: roverpath assumptions."
    ),
)

LETE_SAND = SoilParams(
    name="lete-sand",
    cohesion_pa=1.3e3,
    friction_angle_deg=31.1,
    sinkage_exponent_n=0.79,
    pressure_sinkage=BekkerPressureSinkage(kc_n_per_m_np1=102e3, kphi_n_per_m_np2=5301e3),
    bulk_density_kg_m3=1.6e3,
    shear_modulus_x_m=0.01,
    shear_modulus_y_m=0.01,
    theta_m_a0=0.40,
    theta_m_a1=0.15,
    rebound_ratio=DEFAULT_REBOUND_RATIO,
    source=(
        "Wong 2008 (Theory of Ground Vehicles, 4th ed.), table of terrain values, LETE sand: "
        "n = 0.79, kc = 102 kN/m^(n+1), kphi = 5301 kN/m^(n+2), c = 1.3 kPa, phi = 31.1 deg. "
        "A firm, dense sand: the paper's wheel sinks about 2 mm under its static load. "
        "K = 1.0 cm for kx and ky (the firm end of the range Wong quotes for sand), "
        "rho = 1.6 g/cm^3, a0, a1 from Ishigami 2007 and rebound ratio 0.3: roverpath "
        "assumptions."
    ),
)

DEFAULT_SOIL_NAME = ISHIGAMI_2007_SIMULANT.name

SOIL_PRESETS: dict[str, SoilParams] = {
    s.name: s for s in (ISHIGAMI_2007_SIMULANT, APOLLO_LUNAR_SOIL, DRY_SAND, LETE_SAND)
}


def resolve_soil(value: str | Mapping[str, Any] | SoilParams | None) -> SoilParams:
    """A request's ``soil``: a preset name, a soil object (:meth:`SoilParams.from_dict`), a
    :class:`SoilParams`, or None for the default preset."""
    if value is None:
        return SOIL_PRESETS[DEFAULT_SOIL_NAME]
    if isinstance(value, SoilParams):
        return value
    if isinstance(value, str):
        return soil_preset(value)
    return SoilParams.from_dict(value)


def soil_preset(name: str) -> SoilParams:
    """The preset called ``name`` (see :data:`SOIL_PRESETS`); InputError if there is none."""
    try:
        return SOIL_PRESETS[name]
    except (KeyError, TypeError):
        known = ", ".join(sorted(SOIL_PRESETS))
        raise InputError(f"unknown soil {name!r}; known soils: {known}.", field="soil") from None
