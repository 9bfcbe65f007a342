"""Rover parameters shared by planning (footprint, contact points) and dynamics.

The default rover is the 4-wheeled rover of the paper, as the project fixes it
(docs/dynamics.md): wheel radius 0.09 m, width 0.11 m, 64.68 N static load per wheel on Earth
gravity (26.37 kg in all). The paper gives no wheelbase, track or centre-of-mass height; the
values below are our assumption for a rover of that size (docs/planning.md lists them).

A :class:`Rover` describes the whole vehicle a request may give (docs/dynamics.md, "Describing a
rover"): geometry and mass, the chassis' principal inertias, the drive motors, the steering and
the gravity of the body it drives on. :meth:`Rover.from_dict` reads a request's ``rover`` object
or a ``--rover-file`` (every field optional, missing ones take the default rover's value) and
:meth:`Rover.to_dict` writes the same object back; :data:`ROVER_PRESETS` holds the named rovers.

Frames: the body frame has x forward, y to the left, z up; wheel positions are given in it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

from roverpath.errors import InputError

#: Standard acceleration of gravity (the conventional value adopted by the 3rd CGPM, 1901).
STANDARD_GRAVITY_M_S2 = 9.80665

#: Surface gravity of the bodies a rover may be put on, in m/s²: Earth's standard gravity, and
#: the Moon's 1.62 and Mars's 3.71 as NASA's planetary fact sheets (NSSDCA) give them.
BODY_GRAVITY_M_S2: dict[str, float] = {
    "earth": STANDARD_GRAVITY_M_S2,
    "moon": 1.62,
    "mars": 3.71,
}

#: Principal inertias (xx, yy, zz) of the default rover's chassis, kg·m² (a 22 kg box
#: 0.5 × 0.4 × 0.15 m plus four 1.1 kg wheels at the hubs, rounded; docs/dynamics.md).
DEFAULT_INERTIA_KG_M2 = (0.6, 0.8, 1.2)

#: Spin inertia of each of the default rover's wheels about its axle, the rotor's reflected through
#: the gear included, kg·m² (docs/dynamics.md).
DEFAULT_SPIN_INERTIA_KG_M2 = 0.015

#: Bounds of every number of a rover: field → (low, high); the low bound is exclusive for the
#: fields in :data:`EXCLUSIVE_LOW`, the high bound always inclusive. Wide enough for a 1 kg
#: micro-rover to a 10 t vehicle; a value outside is a typo or a unit slip (mm for m, g for kg).
RANGES: dict[str, tuple[float, float]] = {
    "wheel_radius_m": (0.01, 2.0),
    "wheel_width_m": (0.005, 2.0),
    "wheelbase_m": (0.05, 20.0),
    "track_m": (0.05, 20.0),
    "mass_kg": (0.1, 10_000.0),
    "com_height_m": (0.0, 10.0),
    "max_inclination_deg": (0.0, 89.0),
    "gravity_m_s2": (0.01, 30.0),
    "inertia_kg_m2": (0.0, 1e6),
    "drive.torque_constant_nm_a": (1e-4, 10.0),
    "drive.winding_resistance_ohm": (1e-3, 1000.0),
    "drive.gear_ratio": (1.0, 10_000.0),
    "drive.gear_efficiency": (0.0, 1.0),
    "drive.torque_limit_nm": (0.0, 1e5),
    "drive.idle_power_w": (0.0, 1e4),
    "drive.spin_inertia_kg_m2": (0.0, 100.0),
    "steering.rate_limit_deg_s": (0.0, 360.0),
    "steering.angle_limit_deg": (0.0, 90.0),
}
EXCLUSIVE_LOW = frozenset(
    {
        "com_height_m",
        "max_inclination_deg",
        "inertia_kg_m2",
        "drive.gear_efficiency",
        "drive.torque_limit_nm",
        "drive.spin_inertia_kg_m2",
        "steering.rate_limit_deg_s",
        "steering.angle_limit_deg",
    }
)

#: What a rover object carries besides its own fields when it is echoed (ignored when read).
DERIVED_FIELDS = ("footprint_length_m", "footprint_width_m", "static_wheel_load_n")


def _check_number(name: str, value: Any) -> float:
    """``value`` as a float within :data:`RANGES` [``name``]; InputError naming ``name``."""
    low, high = RANGES[name]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"rover {name} must be a finite number, got {value!r}.", field=name)
    ok_low = value > low if name in EXCLUSIVE_LOW else value >= low
    if not (ok_low and value <= high):
        bound = ">" if name in EXCLUSIVE_LOW else "≥"
        raise InputError(
            f"rover {name} must be {bound} {low:g} and ≤ {high:g}, got {value!r}.", field=name
        )
    return float(value)


@dataclass(frozen=True)
class DriveSpec:
    """The drive motor and gearhead of each wheel (the same on all four).

    A brushed DC motor: torque constant k_t (N·m/A, equal to the back-EMF constant in V·s/rad),
    winding resistance R, gear ratio N and efficiency η, the joint torque limit of the wheel's
    rate controller, and the power its driver electronics draw whenever the rover runs
    (:class:`roverpath.dynamics.params.MotorParams` has the electrical model).
    ``spin_inertia_kg_m2`` is each wheel's inertia about its axle with the rotor's reflected
    through the gear; None: the default rover's 0.015 kg·m² scaled by the rule of
    :attr:`Rover.spin_inertia_kg_m2`.
    """

    torque_constant_nm_a: float = 0.0234
    winding_resistance_ohm: float = 2.3
    gear_ratio: float = 120.0
    gear_efficiency: float = 0.6
    torque_limit_nm: float = 6.0
    idle_power_w: float = 1.0
    spin_inertia_kg_m2: float | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            if getattr(self, f.name) is not None:
                _check_number(f"drive.{f.name}", getattr(self, f.name))


@dataclass(frozen=True)
class SteeringSpec:
    """Each wheel's steering joint: the largest steering rate and angle, in degrees."""

    rate_limit_deg_s: float = 20.0
    angle_limit_deg: float = 60.0

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_number(f"steering.{f.name}", getattr(self, f.name))


@dataclass(frozen=True)
class Rover:
    """Geometry, mass, inertia, drives, steering and gravity of a 4-wheeled rover.

    Lengths in metres. ``max_inclination_deg`` is the planner's roll/pitch threshold of Eq. (4):
    an edge whose roll or pitch index exceeds it is blocked. ``inertia_kg_m2`` is the chassis'
    principal inertias (xx, yy, zz) about the centre of mass, or None for the default rover's
    scaled to this one by :meth:`principal_inertia_kg_m2`'s rule. ``gravity_m_s2`` is the surface
    gravity the rover drives in (static wheel load, soil unit weight γ = ρ g, the chassis'
    weight); ``body`` names it when it is one of :data:`BODY_GRAVITY_M_S2` (None for another
    gravity).
    """

    name: str = "default"
    wheel_radius_m: float = 0.09
    wheel_width_m: float = 0.11
    wheelbase_m: float = 0.50
    track_m: float = 0.46
    mass_kg: float = 4 * 64.68 / STANDARD_GRAVITY_M_S2
    com_height_m: float = 0.20
    max_inclination_deg: float = 15.0
    inertia_kg_m2: tuple[float, float, float] | None = None
    drive: DriveSpec = field(default_factory=DriveSpec)
    steering: SteeringSpec = field(default_factory=SteeringSpec)
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2
    body: str | None = "earth"
    source: str = field(
        default=(
            "Wheel radius, width and load: Ishigami (the paper); wheelbase, track "
            "and centre-of-mass height: roverpath assumption for a rover of that size."
        ),
        compare=False,
    )

    def __post_init__(self) -> None:
        for name in (
            "wheel_radius_m",
            "wheel_width_m",
            "wheelbase_m",
            "track_m",
            "mass_kg",
            "com_height_m",
            "max_inclination_deg",
            "gravity_m_s2",
        ):
            _check_number(name, getattr(self, name))
        if self.inertia_kg_m2 is not None:
            _check_inertia(self.inertia_kg_m2)
        if self.body is not None:
            expected = BODY_GRAVITY_M_S2.get(self.body)
            if expected is None:
                known = ", ".join(BODY_GRAVITY_M_S2)
                raise InputError(
                    f"rover body must be one of {known}, got {self.body!r}.", field="body"
                )
            if expected != self.gravity_m_s2:
                raise InputError(
                    f"rover body {self.body!r} has gravity {expected:g} m/s², not "
                    f"{self.gravity_m_s2:g}; give the body or the gravity, not both.",
                    field="gravity_m_s2",
                )

    @property
    def footprint_length_m(self) -> float:
        """Long side of the projection region R_ij: wheelbase + wheel diameter."""
        return self.wheelbase_m + 2.0 * self.wheel_radius_m

    @property
    def footprint_width_m(self) -> float:
        """Short side of R_ij: track + wheel width."""
        return self.track_m + self.wheel_width_m

    @property
    def static_wheel_load_n(self) -> float:
        """A quarter of the rover's weight on flat ground, m·g/4, with this rover's gravity."""
        return self.mass_kg * self.gravity_m_s2 / 4.0

    @property
    def principal_inertia_kg_m2(self) -> tuple[float, float, float]:
        """(I_xx, I_yy, I_zz) in kg·m²: the given ones, or the default rover's scaled.

        Scaling rule (docs/dynamics.md): a chassis of the same shape and mass distribution as
        the default rover's, stretched to this one's track and wheelbase: I_xx ∝ m·track²,
        I_yy ∝ m·wheelbase², I_zz ∝ m·(wheelbase² + track²), each times the default's
        :data:`DEFAULT_INERTIA_KG_M2` over the same product of the default rover. The default
        rover gets exactly (0.6, 0.8, 1.2); the three always satisfy the triangle inequalities
        of principal inertias.
        """
        if self.inertia_kg_m2 is not None:
            return self.inertia_kg_m2
        d = _DEFAULT_GEOMETRY
        m = self.mass_kg / d.mass_kg
        t2, w2 = self.track_m**2, self.wheelbase_m**2
        xx0, yy0, zz0 = DEFAULT_INERTIA_KG_M2
        return (
            xx0 * m * (t2 / d.track_m**2),
            yy0 * m * (w2 / d.wheelbase_m**2),
            zz0 * m * ((w2 + t2) / (d.wheelbase_m**2 + d.track_m**2)),
        )

    @property
    def spin_inertia_kg_m2(self) -> float:
        """Each wheel's spin inertia (axle, rotor reflected), kg·m²: the given one, or the
        default rover's :data:`DEFAULT_SPIN_INERTIA_KG_M2` scaled as a wheel of mass ∝ the
        rover's and radius r: J = J₀·(m/m₀)·(r/r₀)² (docs/dynamics.md)."""
        if self.drive.spin_inertia_kg_m2 is not None:
            return self.drive.spin_inertia_kg_m2
        d = _DEFAULT_GEOMETRY
        return (
            DEFAULT_SPIN_INERTIA_KG_M2
            * (self.mass_kg / d.mass_kg)
            * (self.wheel_radius_m / d.wheel_radius_m) ** 2
        )

    def with_overrides(self, **changes: Any) -> Rover:
        return replace(self, **changes)

    def on_body(self, body: str) -> Rover:
        """This rover on ``body`` (earth, moon or mars), with that body's gravity."""
        if body not in BODY_GRAVITY_M_S2:
            known = ", ".join(BODY_GRAVITY_M_S2)
            raise InputError(f"body must be one of {known}, got {body!r}.", field="body")
        return replace(self, body=body, gravity_m_s2=BODY_GRAVITY_M_S2[body])

    def to_dict(self) -> dict[str, Any]:
        """The rover as a request's ``rover`` object gives it (inertias resolved), with its
        derived footprint and static wheel load (:data:`DERIVED_FIELDS`) beside."""
        xx, yy, zz = self.principal_inertia_kg_m2
        return {
            "name": self.name,
            "wheel_radius_m": self.wheel_radius_m,
            "wheel_width_m": self.wheel_width_m,
            "wheelbase_m": self.wheelbase_m,
            "track_m": self.track_m,
            "mass_kg": self.mass_kg,
            "com_height_m": self.com_height_m,
            "max_inclination_deg": self.max_inclination_deg,
            "inertia_kg_m2": {"xx": xx, "yy": yy, "zz": zz},
            "inertia_given": self.inertia_kg_m2 is not None,
            "drive": {
                **{f.name: getattr(self.drive, f.name) for f in fields(self.drive)},
                "spin_inertia_kg_m2": self.spin_inertia_kg_m2,
            },
            "spin_inertia_given": self.drive.spin_inertia_kg_m2 is not None,
            "steering": {f.name: getattr(self.steering, f.name) for f in fields(self.steering)},
            "gravity_m_s2": self.gravity_m_s2,
            "body": self.body,
            "source": self.source,
            "footprint_length_m": self.footprint_length_m,
            "footprint_width_m": self.footprint_width_m,
            "static_wheel_load_n": self.static_wheel_load_n,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, field_prefix: str = "rover") -> Rover:
        """The rover an object describes; every field optional (the default rover's value).

        Fields: those of :meth:`to_dict`. ``gravity_m_s2`` or ``body`` (earth, moon, mars), one
        of the two (both only when they agree, as an echoed rover has them; neither: Earth).
        ``inertia_kg_m2`` is ``{"xx", "yy", "zz"}`` (all three; absent: scaled from the default
        rover, :meth:`principal_inertia_kg_m2`); ``inertia_given`` false, as an echo of a
        scaled rover says, reads the inertias as scaled again. The derived fields
        (:data:`DERIVED_FIELDS`) are ignored. An unknown field, a wrong type or a value out of
        its range (:data:`RANGES`) is an :class:`InputError` naming ``rover.<field>``.
        """
        if not isinstance(d, Mapping):
            raise InputError(
                f"{field_prefix} must be a preset name or an object, got {type(d).__name__}.",
                field=field_prefix,
            )
        try:
            return _rover_of(d)
        except InputError as exc:
            where = f"{field_prefix}.{exc.field}" if exc.field else field_prefix
            text = str(exc)
            if text.startswith("rover "):
                text = f"{field_prefix}.{text[len('rover ') :]}"
            raise InputError(text, field=where) from None


_SCALARS = (
    "wheel_radius_m",
    "wheel_width_m",
    "wheelbase_m",
    "track_m",
    "mass_kg",
    "com_height_m",
    "max_inclination_deg",
)
_KNOWN = frozenset(
    {
        "name",
        *_SCALARS,
        "inertia_kg_m2",
        "inertia_given",
        "spin_inertia_given",
        "drive",
        "steering",
        "gravity_m_s2",
        "body",
        "source",
        *DERIVED_FIELDS,
    }
)


def _check_inertia(value: Any) -> tuple[float, float, float]:
    try:
        xx, yy, zz = (_check_number("inertia_kg_m2", v) for v in value)
    except (TypeError, ValueError):
        raise InputError(
            f"rover inertia_kg_m2 must be three numbers xx, yy, zz, got {value!r}.",
            field="inertia_kg_m2",
        ) from None
    if xx + yy < zz or yy + zz < xx or zz + xx < yy:
        raise InputError(
            f"rover inertia_kg_m2 {xx:g}, {yy:g}, {zz:g} are not the principal inertias of a "
            "rigid body: each must be at most the sum of the other two.",
            field="inertia_kg_m2",
        )
    return (xx, yy, zz)


def _group(d: Mapping[str, Any], key: str, kind: type[Any]) -> Any:
    value = d.get(key)
    if value is None:
        return kind()
    if not isinstance(value, Mapping):
        raise InputError(f"rover {key} must be an object, got {value!r}.", field=key)
    names = [f.name for f in fields(kind)]
    unknown = sorted(set(value) - set(names))
    if unknown:
        raise InputError(
            f"unknown field(s) {', '.join(f'rover.{key}.{u}' for u in unknown)}; known: "
            f"{', '.join(names)}.",
            field=f"{key}.{unknown[0]}",
        )
    return kind(**{k: _check_number(f"{key}.{k}", v) for k, v in value.items()})


def _rover_of(d: Mapping[str, Any]) -> Rover:
    unknown = sorted(set(d) - _KNOWN)
    if unknown:
        raise InputError(
            f"unknown field(s) {', '.join(f'rover.{u}' for u in unknown)}; known: "
            f"{', '.join(sorted(_KNOWN - set(DERIVED_FIELDS)))}.",
            field=unknown[0],
        )
    changes: dict[str, Any] = {k: _check_number(k, d[k]) for k in _SCALARS if k in d}
    name = d.get("name", "user rover")
    if not isinstance(name, str) or not 0 < len(name) <= 64:
        raise InputError("rover name must be a string of 1..64 characters.", field="name")
    source = d.get("source", "user supplied")
    if not isinstance(source, str) or len(source) > 4000:
        raise InputError(
            "rover source must be a string of at most 4000 characters.", field="source"
        )
    inertia = d.get("inertia_kg_m2")
    if inertia is not None and d.get("inertia_given", True) is not False:
        if not isinstance(inertia, Mapping) or set(inertia) != {"xx", "yy", "zz"}:
            raise InputError(
                "rover inertia_kg_m2 must be an object with xx, yy and zz (kg·m²).",
                field="inertia_kg_m2",
            )
        changes["inertia_kg_m2"] = _check_inertia((inertia["xx"], inertia["yy"], inertia["zz"]))
    drive = d.get("drive")
    if isinstance(drive, Mapping) and d.get("spin_inertia_given", True) is False:
        drive = {k: v for k, v in drive.items() if k != "spin_inertia_kg_m2"}  # an echo: scaled
    changes["drive"] = _group({"drive": drive}, "drive", DriveSpec)
    changes["steering"] = _group(d, "steering", SteeringSpec)
    body, gravity = d.get("body"), d.get("gravity_m_s2")
    if body is not None and body not in BODY_GRAVITY_M_S2:
        raise InputError(
            f"rover body must be one of {', '.join(BODY_GRAVITY_M_S2)}, got {body!r}.",
            field="body",
        )
    if gravity is not None:
        changes["gravity_m_s2"] = _check_number("gravity_m_s2", gravity)
        if body is not None and BODY_GRAVITY_M_S2[body] != changes["gravity_m_s2"]:
            raise InputError(
                f"rover body {body!r} has gravity {BODY_GRAVITY_M_S2[body]:g} m/s², not "
                f"{changes['gravity_m_s2']:g}: give body or gravity_m_s2, not both.",
                field="gravity_m_s2",
            )
        changes["body"] = body
    else:
        body = body or "earth"
        changes["body"], changes["gravity_m_s2"] = body, BODY_GRAVITY_M_S2[body]
    return Rover(name=name, source=source, **changes)


_DEFAULT_GEOMETRY = Rover()

ROVER_PRESETS: dict[str, Rover] = {
    r.name: r
    for r in (
        _DEFAULT_GEOMETRY,
        replace(
            _DEFAULT_GEOMETRY,
            name="default-moon",
            gravity_m_s2=BODY_GRAVITY_M_S2["moon"],
            body="moon",
            source=(
                "The default rover (Ishigami, the paper; wheelbase, track and centre-of-mass "
                "height roverpath assumption) on the Moon, g = 1.62 m/s² (NASA Moon fact sheet). "
                "The same 26.37 kg, so its static wheel load is 10.68 N."
            ),
        ),
        Rover(
            name="micro-lunar-10kg",
            wheel_radius_m=0.06,
            wheel_width_m=0.05,
            wheelbase_m=0.36,
            track_m=0.36,
            mass_kg=10.0,
            com_height_m=0.15,
            max_inclination_deg=15.0,
            drive=DriveSpec(
                torque_constant_nm_a=0.0234,
                winding_resistance_ohm=2.3,
                gear_ratio=120.0,
                gear_efficiency=0.6,
                torque_limit_nm=1.5,
                idle_power_w=0.5,
            ),
            steering=SteeringSpec(rate_limit_deg_s=20.0, angle_limit_deg=60.0),
            gravity_m_s2=BODY_GRAVITY_M_S2["moon"],
            body="moon",
            source=(
                "A lunar micro-rover of the class of the UAE's Rashid rover (MBRSC), of which "
                "the published figures used are: about 10 kg, four wheels, the Moon. Wheel "
                "radius 0.06 m, width 0.05 m, wheelbase and track 0.36 m, centre-of-mass height "
                "0.15 m, the drive motor of the default rover with a 1.5 N·m torque limit and "
                "0.5 W idle power, the default steering, the chassis and wheel spin inertias "
                "scaled from the default rover: roverpath assumption, not Rashid's design values."
            ),
        ),
        Rover(
            name="k10-class-100kg",
            wheel_radius_m=0.15,
            wheel_width_m=0.12,
            wheelbase_m=0.80,
            track_m=0.70,
            mass_kg=100.0,
            com_height_m=0.35,
            max_inclination_deg=15.0,
            drive=DriveSpec(
                torque_constant_nm_a=0.06,
                winding_resistance_ohm=0.6,
                gear_ratio=100.0,
                gear_efficiency=0.7,
                torque_limit_nm=30.0,
                idle_power_w=5.0,
            ),
            steering=SteeringSpec(rate_limit_deg_s=30.0, angle_limit_deg=60.0),
            source=(
                "A field rover of the class of NASA Ames' K10, of which the published figures "
                "used are: about 100 kg, four-wheel drive and four-wheel steering, tested on "
                "Earth. Wheel radius 0.15 m, width 0.12 m, wheelbase 0.80 m, track 0.70 m, "
                "centre-of-mass height 0.35 m, the motors (k_t 0.06 N·m/A, 0.6 Ω, 100:1 at "
                "70 %, 30 N·m limit, 5 W idle), a 30 °/s steering rate and the chassis and wheel "
                "spin inertias scaled from the default rover: roverpath assumption, not "
                "K10's design values."
            ),
        ),
    )
}


def rover_preset(name: str) -> Rover:
    try:
        return ROVER_PRESETS[name]
    except (KeyError, TypeError):
        known = ", ".join(sorted(ROVER_PRESETS))
        raise InputError(f"unknown rover {name!r}; known rovers: {known}.", field="rover") from None


def resolve_rover(value: str | Mapping[str, Any] | Rover | None) -> Rover:
    """A request's ``rover``: a preset name, a rover object (:meth:`Rover.from_dict`), a
    :class:`Rover`, or None for the default rover."""
    if value is None:
        return ROVER_PRESETS["default"]
    if isinstance(value, Rover):
        return value
    if isinstance(value, str):
        return rover_preset(value)
    return Rover.from_dict(value)
