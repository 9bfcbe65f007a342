"""Direct wheel–soil contact model: stresses under a rigid wheel integrated over the contact.

This is the readable reference implementation (numpy over θ, composite Simpson's rule). The
compiled model in :mod:`roverpath.terramechanics.fast` is tested against it.

For a wheel of radius r and width b at sinkage h, slip ratio s and slip angle β, all evaluated in
the *travel frame* (x mirrored when the wheel moves backwards, see
:mod:`roverpath.terramechanics.kinematics`), with θ measured from the downward vertical through
the axle, positive towards the front (travel direction):

1. Contact angles: θf = acos(1 − h/r), θr = −acos(1 − λh/r), θm = (a0 + a1 s) θf
   (Eqs. (1)–(2) of Ishigami 2007). h is clamped to [0, r]: at h ≤ 0 there is no contact and
   every force is 0; past the axle (h ≥ r) the model does not apply and h = r is used.
2. Normal stress (Eq. (3) of Ishigami 2007, after Wong & Reece): with k_eq from the soil's
   pressure–sinkage law (σ = k_eq zⁿ),
   σ(θ) = k_eq rⁿ (cos θ − cos θf)ⁿ on θm ≤ θ ≤ θf,
   σ(θ) = k_eq rⁿ [cos(θf − (θ − θr)(θf − θm)/(θm − θr)) − cos θf]ⁿ on θr ≤ θ < θm,
   the bracket clamped at 0.
3. Shear displacement (Eq. (4) of Ishigami 2007; Wong 2008 §2.7): with κ = vx/(rω) the travel
   ratio, jx(θ) = r[θf − θ − κ(sin θf − sin θ)], jy(θ) = r κ (θf − θ) tan β.
   Driving (s ≥ 0): κ = 1 − s, the usual form (docs/terramechanics.md). Braking (s < 0,
   s = (rω − vx)/|vx|): κ = 1/(1 + s), which is what the same kinematics give (Wong 2008's
   skid form); (1 − s) there would describe a different wheel speed. κ is capped at 1e9, so a
   locked wheel (s = −1) has fully mobilised shear instead of an infinite displacement;
   |tan β| is capped likewise.
4. Shear stress (Janosi–Hanamoto with Mohr–Coulomb, Eq. (5) of Ishigami 2007):
   τx,y = (c + σ tan φ)(1 − exp(−|jx,y|/kx,y)) sign(jx,y), with kx = kx0 + kx1|β|,
   ky = ky0 + ky1|β| (Ishigami 2007: kx = 0.043β + 0.036 m, ky = 0.020β + 0.013 m; |β| keeps
   the moduli positive and mirror symmetric).
5. Bulldozing on the side face (Eq. (6) of Ishigami 2007, after Wong 2008):
   Rb(θ) = D1 (c h(θ) + D2 γ h(θ)²/2) in N/m, h(θ) = r(cos θ − cos θf), D1 = cot Xc + tan(Xc + φ),
   D2 = cot Xc + cot² Xc tan φ, Xc = π/4 − φ/2, γ = ρ g.
6. Forces (Eqs. (7)–(9) of the paper and of Ishigami 2007) and axle torque:
   Fx = rb ∫ (τx cos θ − σ sin θ) dθ,
   Fy = −∫ (rb τy + ρ(β) Rb (r − h(θ) cos θ)) dθ,
   Fz = rb ∫ (τx sin θ + σ cos θ) dθ,
   T = r² b ∫ τx dθ, all over [θr, θf].
   Our Fy is the force on the wheel along +y (left), so it opposes the lateral slip: negative
   for β > 0. ρ(β) = clip(β/β_ramp, −1, 1) switches the bulldozing term with the side the wheel
   slides towards; the paper's sign(β) would jump at β = 0, which a time-stepping simulation
   feels as chatter, so we ramp it over β_ramp = 1° (``bulldozing_ramp_rad``).

Frames and signs (see the package docstring): wheel frame x forward along the heading, y left,
z up (terrain normal). Fx > 0 is drawbar pull forward, Fz > 0 pushes the wheel up, torque is the
resisting torque about the axle (+y) that the motor must supply: positive when driving forward.
In reverse (direction −1) the model runs in the mirrored frame with β_travel = −β and Fx and T
change sign on the way back; Fy and Fz keep theirs.

References:
    G. Ishigami, A. Miwa, K. Nagatani, K. Yoshida, "Terramechanics-Based Model for Steering
    Maneuver of Planetary Exploration Rovers on Loose Soil", J. Field Robotics 24(3), 233–250,
    2007 ("Ishigami 2007"); equation numbers as in that article and the paper.
    J. Y. Wong, *Theory of Ground Vehicles*, 4th ed., Wiley, 2008 ("Wong 2008").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from roverpath.errors import InputError
from roverpath.rover import STANDARD_GRAVITY_M_S2

from .soil import ISHIGAMI_2007_SIMULANT, SoilParams
from .wheel import WheelParams

FloatArray = npt.NDArray[np.float64]

#: Cap on the travel ratio κ = vx/(rω) (locked wheel) and on |tan β| (pure side slide).
KINEMATIC_CAP = 1e9
#: The angle below which the slip angle is snapped to the edge of its range, π/2.
_HALF_PI = 0.5 * math.pi


@dataclass(frozen=True)
class ContactModel:
    """One soil under one wheel, with gravity and the integration settings.

    Attributes:
        soil: the soil parameters.
        wheel: the wheel geometry.
        gravity_m_s2: g, for the soil unit weight γ = ρ g (bulldozing, Reece moduli). Earth by
            default, as the paper's 64.68 N wheel load implies; 1.62 for the Moon.
        steps_per_segment: Simpson intervals on each of [θr, θm] and [θm, θf] (even).
        bulldozing_ramp_rad: slip angle over which the bulldozing term reaches full strength.
    """

    soil: SoilParams = ISHIGAMI_2007_SIMULANT
    wheel: WheelParams = field(default_factory=WheelParams)
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2
    steps_per_segment: int = 200
    bulldozing_ramp_rad: float = math.radians(1.0)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gravity_m_s2) and self.gravity_m_s2 > 0):
            raise InputError(f"gravity_m_s2 must be positive, got {self.gravity_m_s2!r}.")
        if self.steps_per_segment < 2 or self.steps_per_segment % 2:
            raise InputError(
                f"steps_per_segment must be an even integer ≥ 2, got {self.steps_per_segment!r}."
            )
        if not (math.isfinite(self.bulldozing_ramp_rad) and self.bulldozing_ramp_rad > 0):
            raise InputError("bulldozing_ramp_rad must be a small positive angle.")

    @property
    def modulus(self) -> float:
        """k_eq in N/m^(n+2), σ = k_eq zⁿ for this wheel width and gravity."""
        return self.soil.modulus(self.wheel.wheel_width_m, self.gravity_m_s2)

    @property
    def unit_weight_n_m3(self) -> float:
        return self.soil.unit_weight_n_m3(self.gravity_m_s2)

    @property
    def bulldozing_coefficients(self) -> tuple[float, float]:
        """(D1, D2) of Eq. (6) of Ishigami 2007, dimensionless."""
        phi = self.soil.friction_angle_rad
        xc = 0.25 * math.pi - 0.5 * phi
        cot_xc = 1.0 / math.tan(xc)
        return cot_xc + math.tan(xc + phi), cot_xc + cot_xc**2 * math.tan(phi)

    def with_overrides(self, **changes: Any) -> ContactModel:
        from dataclasses import replace

        return replace(self, **changes)


@dataclass(frozen=True)
class ContactAngles:
    """Entry θf, exit θr and maximum-stress θm angles in rad, for the sinkage actually used."""

    sinkage_m: float
    theta_f_rad: float
    theta_r_rad: float
    theta_m_rad: float


@dataclass(frozen=True)
class WheelForces:
    """Result of one wheel evaluation, in the wheel frame (x forward, y left, z up).

    ``sinkage_m`` is the sinkage the model used (clamped to [0, r]); the angles describe the
    contact in the travel frame.
    """

    fx_n: float
    fy_n: float
    fz_n: float
    torque_nm: float
    sinkage_m: float
    theta_f_rad: float
    theta_r_rad: float
    theta_m_rad: float
    slip_ratio: float
    slip_angle_rad: float
    direction: float

    def to_dict(self) -> dict[str, float]:
        return {
            "sinkage_m": self.sinkage_m,
            "theta_f_rad": self.theta_f_rad,
            "theta_r_rad": self.theta_r_rad,
            "theta_m_rad": self.theta_m_rad,
            "fx_n": self.fx_n,
            "fy_n": self.fy_n,
            "fz_n": self.fz_n,
            "torque_nm": self.torque_nm,
            "slip_ratio": self.slip_ratio,
            "slip_angle_rad": self.slip_angle_rad,
            "direction": self.direction,
        }


def _finite(name: str, value: float) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}.", field=name) from None
    if not math.isfinite(x):
        raise InputError(f"{name} must be a finite number, got {value!r}.", field=name)
    return x


def contact_angles(model: ContactModel, sinkage_m: float, slip_ratio: float) -> ContactAngles:
    """Eqs. (1)–(2) of Ishigami 2007; sinkage clamped to [0, r], θm clamped into [θr, θf]."""
    r = model.wheel.wheel_radius_m
    h = min(max(sinkage_m, 0.0), r)
    theta_f = math.acos(1.0 - h / r)
    theta_r = -math.acos(1.0 - model.soil.rebound_ratio * h / r)
    s = min(max(slip_ratio, -1.0), 1.0)
    theta_m = (model.soil.theta_m_a0 + model.soil.theta_m_a1 * s) * theta_f
    theta_m = min(max(theta_m, theta_r), theta_f)
    return ContactAngles(h, theta_f, theta_r, theta_m)


def normal_stress_pa(
    model: ContactModel, theta_rad: FloatArray, angles: ContactAngles
) -> FloatArray:
    """σ(θ) in Pa on the rim, Eq. (3) of Ishigami 2007; 0 outside [θr, θf]. Shape of θ."""
    theta = np.asarray(theta_rad, dtype=float)
    tf, tr, tm = angles.theta_f_rad, angles.theta_r_rad, angles.theta_m_rad
    r = model.wheel.wheel_radius_m
    n = model.soil.sinkage_exponent_n
    # The rear law maps [θr, θm] onto [θf, θm]; an empty rear segment needs no mapping.
    equivalent = tf - (theta - tr) * (tf - tm) / (tm - tr) if tm - tr > 0.0 else theta
    bracket = np.where(theta >= tm, np.cos(theta) - math.cos(tf), np.cos(equivalent) - math.cos(tf))
    bracket = np.where((theta >= tr) & (theta <= tf), np.maximum(bracket, 0.0), 0.0)
    result: FloatArray = model.modulus * (r * bracket) ** n
    return result


def travel_ratio(slip_ratio: float) -> float:
    """κ = vx/(rω) in the travel frame: 1 − s driving, 1/(1 + s) braking, capped at 1e9."""
    s = min(max(slip_ratio, -1.0), 1.0)
    if s >= 0.0:
        return 1.0 - s
    return min(1.0 / max(1.0 + s, 1.0 / KINEMATIC_CAP), KINEMATIC_CAP)


def shear_displacement_m(
    model: ContactModel,
    theta_rad: FloatArray,
    angles: ContactAngles,
    slip_ratio: float,
    slip_angle_rad: float,
) -> tuple[FloatArray, FloatArray]:
    """(jx, jy) in m at each θ, Eq. (4) of Ishigami 2007 with κ = vx/(rω) (module docstring)."""
    theta = np.asarray(theta_rad, dtype=float)
    r = model.wheel.wheel_radius_m
    tf = angles.theta_f_rad
    kappa = travel_ratio(slip_ratio)
    beta = min(max(slip_angle_rad, -_HALF_PI), _HALF_PI)
    tan_beta = max(min(math.tan(beta), KINEMATIC_CAP), -KINEMATIC_CAP)
    jx = r * ((tf - theta) - kappa * (math.sin(tf) - np.sin(theta)))
    jy = r * kappa * (tf - theta) * tan_beta
    return jx, jy


def shear_deformation_moduli_m(model: ContactModel, slip_angle_rad: float) -> tuple[float, float]:
    """(kx, ky) in m: k0 + k1·|β| (Ishigami 2007's fit uses β in rad)."""
    b = min(abs(slip_angle_rad), _HALF_PI)
    soil = model.soil
    return (
        soil.shear_modulus_x_m + soil.shear_modulus_x_per_rad_m * b,
        soil.shear_modulus_y_m + soil.shear_modulus_y_per_rad_m * b,
    )


def shear_stress_pa(
    model: ContactModel,
    theta_rad: FloatArray,
    angles: ContactAngles,
    slip_ratio: float,
    slip_angle_rad: float,
) -> tuple[FloatArray, FloatArray]:
    """(τx, τy) in Pa at each θ, Eq. (5) of Ishigami 2007."""
    sigma = normal_stress_pa(model, theta_rad, angles)
    jx, jy = shear_displacement_m(model, theta_rad, angles, slip_ratio, slip_angle_rad)
    kx, ky = shear_deformation_moduli_m(model, slip_angle_rad)
    theta = np.asarray(theta_rad, dtype=float)
    inside = (theta >= angles.theta_r_rad) & (theta <= angles.theta_f_rad)
    strength = np.where(
        inside, model.soil.cohesion_pa + sigma * math.tan(model.soil.friction_angle_rad), 0.0
    )
    tau_x = strength * (1.0 - np.exp(-np.abs(jx) / kx)) * np.sign(jx)
    tau_y = strength * (1.0 - np.exp(-np.abs(jy) / ky)) * np.sign(jy)
    return tau_x, tau_y


def bulldozing_resistance_n_per_m(
    model: ContactModel, theta_rad: FloatArray, angles: ContactAngles
) -> FloatArray:
    """Rb(θ) ≥ 0 in N/m on the side face, Eq. (6) of Ishigami 2007 (unsigned)."""
    theta = np.asarray(theta_rad, dtype=float)
    r = model.wheel.wheel_radius_m
    depth = np.maximum(r * (np.cos(theta) - math.cos(angles.theta_f_rad)), 0.0)
    d1, d2 = model.bulldozing_coefficients
    rb: FloatArray = d1 * (
        model.soil.cohesion_pa * depth + 0.5 * d2 * model.unit_weight_n_m3 * depth**2
    )
    return rb


def _simpson(a: float, b: float, steps: int) -> tuple[FloatArray, FloatArray]:
    """Nodes and weights of composite Simpson's rule with ``steps`` (even) intervals on [a, b]."""
    nodes = np.linspace(a, b, steps + 1)
    weights = np.ones(steps + 1)
    weights[1:-1:2] = 4.0
    weights[2:-1:2] = 2.0
    return nodes, weights * (b - a) / (3.0 * steps)


def contact_nodes(model: ContactModel, angles: ContactAngles) -> tuple[FloatArray, FloatArray]:
    """Quadrature nodes θ (rad) and weights over [θr, θm] ∪ [θm, θf], split at the kink θm."""
    steps = model.steps_per_segment
    rear = _simpson(angles.theta_r_rad, angles.theta_m_rad, steps)
    front = _simpson(angles.theta_m_rad, angles.theta_f_rad, steps)
    return np.concatenate([rear[0], front[0]]), np.concatenate([rear[1], front[1]])


def wheel_forces(
    model: ContactModel,
    sinkage_m: float,
    slip_ratio: float,
    slip_angle_rad: float,
    *,
    direction: float = 1.0,
) -> WheelForces:
    """Fx, Fy, Fz (N) and axle torque (N·m) of one wheel, Eqs. (7)–(9) of Ishigami 2007.

    Args:
        model: soil, wheel, gravity and quadrature.
        sinkage_m: h, depth of the lowest rim point below the undisturbed surface (m).
        slip_ratio: s in [−1, 1] (clamped), positive driving, negative braking, travel frame.
        slip_angle_rad: β = atan(vy/vx) in rad, clamped to [−π/2, π/2].
        direction: +1 travelling forward, −1 in reverse (its sign is used).

    Raises:
        InputError: a NaN or infinite argument.
    """
    h, s, beta, d = _wheel_inputs(sinkage_m, slip_ratio, slip_angle_rad, direction)
    beta_travel = d * beta

    angles = contact_angles(model, h, s)
    if angles.theta_f_rad <= 0.0:  # no contact
        return WheelForces(0.0, 0.0, 0.0, 0.0, angles.sinkage_m, 0.0, 0.0, 0.0, s, beta, d)

    r = model.wheel.wheel_radius_m
    b = model.wheel.wheel_width_m
    theta, weight, sigma, tau_x, tau_y = _rim_stresses(model, angles, s, beta_travel)
    rb = bulldozing_resistance_n_per_m(model, theta, angles)
    depth = np.maximum(r * (np.cos(theta) - math.cos(angles.theta_f_rad)), 0.0)
    side = min(max(beta_travel / model.bulldozing_ramp_rad, -1.0), 1.0)

    fx = r * b * float(weight @ (tau_x * np.cos(theta) - sigma * np.sin(theta)))
    fy = 0.0 - float(weight @ (r * b * tau_y + side * rb * (r - depth * np.cos(theta))))
    fz = _vertical(r, b, theta, weight, sigma, tau_x)
    torque = r * r * b * float(weight @ tau_x)
    return WheelForces(
        fx_n=d * fx,
        fy_n=fy,
        fz_n=fz,
        torque_nm=d * torque,
        sinkage_m=angles.sinkage_m,
        theta_f_rad=angles.theta_f_rad,
        theta_r_rad=angles.theta_r_rad,
        theta_m_rad=angles.theta_m_rad,
        slip_ratio=s,
        slip_angle_rad=beta,
        direction=d,
    )


def vertical_force_n(
    model: ContactModel,
    sinkage_m: float,
    slip_ratio: float,
    slip_angle_rad: float,
    *,
    direction: float = 1.0,
) -> float:
    """Fz (N) of :func:`wheel_forces` alone, by the same operations (the same value bit for
    bit, tests/terramechanics/test_contact.py), without the longitudinal and lateral forces,
    the torque and the bulldozing term: what :func:`~.steady_state.solve_sinkage` balances,
    at about half the cost of the whole wheel."""
    h, s, beta, d = _wheel_inputs(sinkage_m, slip_ratio, slip_angle_rad, direction)
    angles = contact_angles(model, h, s)
    if angles.theta_f_rad <= 0.0:  # no contact
        return 0.0
    theta, weight, sigma, tau_x, _ = _rim_stresses(model, angles, s, d * beta)
    return _vertical(
        model.wheel.wheel_radius_m, model.wheel.wheel_width_m, theta, weight, sigma, tau_x
    )


def _wheel_inputs(
    sinkage_m: float, slip_ratio: float, slip_angle_rad: float, direction: float
) -> tuple[float, float, float, float]:
    """(h, s, β, d) checked and clamped as :func:`wheel_forces` documents."""
    h = _finite("sinkage_m", sinkage_m)
    s = min(max(_finite("slip_ratio", slip_ratio), -1.0), 1.0)
    beta = min(max(_finite("slip_angle_rad", slip_angle_rad), -_HALF_PI), _HALF_PI)
    d = -1.0 if _finite("direction", direction) < 0 else 1.0
    return h, s, beta, d


def _rim_stresses(
    model: ContactModel, angles: ContactAngles, s: float, beta_travel: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """(θ, weights, σ, τx, τy) at the quadrature nodes of the contact patch."""
    theta, weight = contact_nodes(model, angles)
    sigma = normal_stress_pa(model, theta, angles)
    tau_x, tau_y = shear_stress_pa(model, theta, angles, s, beta_travel)
    return theta, weight, sigma, tau_x, tau_y


def _vertical(
    r: float, b: float, theta: FloatArray, weight: FloatArray, sigma: FloatArray, tau_x: FloatArray
) -> float:
    """Eq. (9): Fz from the rim stresses."""
    return r * b * float(weight @ (tau_x * np.sin(theta) + sigma * np.cos(theta)))
