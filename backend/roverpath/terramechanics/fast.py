"""Compiled wheel–soil forces for the simulation's inner loop.

The same model as :mod:`roverpath.terramechanics.contact` (read its docstring for the equations
and the sign conventions), written as a numba-compiled scalar kernel that integrates each of
the two contact segments [θr, θm] and [θm, θf] with Gauss–Legendre quadrature (16 points each by
default) instead of composite Simpson with hundreds of steps. The tests and ``make bench`` hold
it to the direct model over the operating range.

Use it in three ways:

* ``fast.wheel_forces(fast_model, sinkage_m, slip_ratio, slip_angle_rad, direction)`` on scalars
  or numpy arrays (e.g. the rover's 4 wheels) returns ``(fx_n, fy_n, fz_n, torque_nm)``;
  NaN input raises :class:`~roverpath.errors.InputError`.
* From your own numba code, call :func:`wheel_forces_kernel` with ``fast_model.params``,
  ``fast_model.nodes`` and ``fast_model.weights`` (no validation there: clamp and check first).
* ``FastWheelModel(contact_model)`` packs the parameters once; build it once per soil and wheel.

The kernels are compiled on first call and cached on disk (``cache=True``).

Reference: G. Ishigami, A. Miwa, K. Nagatani, K. Yoshida, "Terramechanics-Based Model for
Steering Maneuver of Planetary Exploration Rovers on Loose Soil", J. Field Robotics 24(3),
233–250, 2007 (Eqs. (1)–(9) as in :mod:`roverpath.terramechanics.contact`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import overload

import numba
import numpy as np
import numpy.typing as npt

from roverpath.errors import InputError

from .contact import KINEMATIC_CAP, ContactModel

FloatArray = npt.NDArray[np.float64]
Forces = tuple[float, float, float, float]
ArrayForces = tuple[FloatArray, FloatArray, FloatArray, FloatArray]

# Layout of FastWheelModel.params (float64[17]).
P_RADIUS, P_WIDTH, P_MODULUS, P_EXPONENT, P_COHESION, P_TAN_PHI = 0, 1, 2, 3, 4, 5
P_KX0, P_KX1, P_KY0, P_KY1, P_A0, P_A1, P_REBOUND = 6, 7, 8, 9, 10, 11, 12
P_D1, P_D2, P_UNIT_WEIGHT, P_RAMP = 13, 14, 15, 16
N_PARAMS = 17


@dataclass(frozen=True, eq=False)
class FastWheelModel:
    """Packed parameters and quadrature of one :class:`ContactModel` for the compiled kernel.

    Attributes:
        contact: the model it packs.
        gauss_points: Gauss–Legendre points per contact segment.
        params: float64[17] in the ``P_*`` layout of this module.
        nodes, weights: Gauss–Legendre nodes and weights on [−1, 1], float64[gauss_points].
    """

    contact: ContactModel = field(default_factory=ContactModel)
    gauss_points: int = 16
    params: FloatArray = field(init=False, repr=False)
    nodes: FloatArray = field(init=False, repr=False)
    weights: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not 2 <= self.gauss_points <= 128:
            raise InputError(f"gauss_points must be 2..128, got {self.gauss_points!r}.")
        m = self.contact
        soil = m.soil
        d1, d2 = m.bulldozing_coefficients
        p = np.zeros(N_PARAMS)
        p[P_RADIUS] = m.wheel.wheel_radius_m
        p[P_WIDTH] = m.wheel.wheel_width_m
        p[P_MODULUS] = m.modulus
        p[P_EXPONENT] = soil.sinkage_exponent_n
        p[P_COHESION] = soil.cohesion_pa
        p[P_TAN_PHI] = math.tan(soil.friction_angle_rad)
        p[P_KX0] = soil.shear_modulus_x_m
        p[P_KX1] = soil.shear_modulus_x_per_rad_m
        p[P_KY0] = soil.shear_modulus_y_m
        p[P_KY1] = soil.shear_modulus_y_per_rad_m
        p[P_A0] = soil.theta_m_a0
        p[P_A1] = soil.theta_m_a1
        p[P_REBOUND] = soil.rebound_ratio
        p[P_D1] = d1
        p[P_D2] = d2
        p[P_UNIT_WEIGHT] = m.unit_weight_n_m3
        p[P_RAMP] = m.bulldozing_ramp_rad
        x, w = np.polynomial.legendre.leggauss(self.gauss_points)
        p.setflags(write=False)
        object.__setattr__(self, "params", p)
        object.__setattr__(self, "nodes", np.ascontiguousarray(x))
        object.__setattr__(self, "weights", np.ascontiguousarray(w))


@numba.njit(cache=True, error_model="numpy", inline="always")
def _point(
    p: FloatArray,
    theta: float,
    weight: float,
    sigma: float,
    kappa: float,
    tan_beta: float,
    kx: float,
    ky: float,
    side: float,
    tf: float,
) -> tuple[float, float, float, float]:
    """Weighted integrands (Fx, Fy, Fz, T parts without the r·b factors) at one node."""
    r = p[P_RADIUS]
    sin_t = math.sin(theta)
    cos_t = math.cos(theta)
    jx = r * ((tf - theta) - kappa * (math.sin(tf) - sin_t))
    jy = r * kappa * (tf - theta) * tan_beta
    strength = p[P_COHESION] + sigma * p[P_TAN_PHI]
    tau_x = (
        strength * (1.0 - math.exp(-abs(jx) / kx)) * (1.0 if jx > 0 else (-1.0 if jx < 0 else 0.0))
    )
    tau_y = (
        strength * (1.0 - math.exp(-abs(jy) / ky)) * (1.0 if jy > 0 else (-1.0 if jy < 0 else 0.0))
    )
    depth = max(r * (cos_t - math.cos(tf)), 0.0)
    rb = p[P_D1] * (p[P_COHESION] * depth + 0.5 * p[P_D2] * p[P_UNIT_WEIGHT] * depth * depth)
    rbw = r * p[P_WIDTH]
    fx = weight * rbw * (tau_x * cos_t - sigma * sin_t)
    fy = -weight * (rbw * tau_y + side * rb * (r - depth * cos_t))
    fz = weight * rbw * (tau_x * sin_t + sigma * cos_t)
    tq = weight * r * rbw * tau_x
    return fx, fy, fz, tq


@numba.njit(cache=True, error_model="numpy")
def wheel_forces_kernel(
    p: FloatArray,
    nodes: FloatArray,
    weights: FloatArray,
    sinkage_m: float,
    slip_ratio: float,
    slip_angle_rad: float,
    direction: float,
) -> Forces:
    """(fx_n, fy_n, fz_n, torque_nm) of one wheel; arguments as ``contact.wheel_forces``."""
    r = p[P_RADIUS]
    half_pi = 0.5 * math.pi
    s = min(max(slip_ratio, -1.0), 1.0)
    beta = min(max(slip_angle_rad, -half_pi), half_pi)
    d = -1.0 if direction < 0 else 1.0
    bt = d * beta
    h = min(sinkage_m, r)
    if not h > 0.0:
        return 0.0, 0.0, 0.0, 0.0
    tf = math.acos(1.0 - h / r)
    tr = -math.acos(1.0 - p[P_REBOUND] * h / r)
    tm = min(max((p[P_A0] + p[P_A1] * s) * tf, tr), tf)
    kappa = 1.0 - s if s >= 0.0 else min(1.0 / max(1.0 + s, 1.0 / KINEMATIC_CAP), KINEMATIC_CAP)
    tan_beta = max(min(math.tan(bt), KINEMATIC_CAP), -KINEMATIC_CAP)
    kx = p[P_KX0] + p[P_KX1] * abs(bt)
    ky = p[P_KY0] + p[P_KY1] * abs(bt)
    side = min(max(bt / p[P_RAMP], -1.0), 1.0)
    k_r = p[P_MODULUS] * r ** p[P_EXPONENT]
    n = p[P_EXPONENT]
    cf = math.cos(tf)
    fx = fy = fz = tq = 0.0
    # Rear segment [θr, θm]: σ from the mapped angle θf − (θ − θr)(θf − θm)/(θm − θr).
    if tm > tr:
        half = 0.5 * (tm - tr)
        mid = 0.5 * (tm + tr)
        for i in range(nodes.shape[0]):
            theta = mid + half * nodes[i]
            mapped = tf - (theta - tr) * (tf - tm) / (tm - tr)
            sigma = k_r * max(math.cos(mapped) - cf, 0.0) ** n
            a, b_, c, e = _point(
                p, theta, half * weights[i], sigma, kappa, tan_beta, kx, ky, side, tf
            )
            fx += a
            fy += b_
            fz += c
            tq += e
    # Front segment [θm, θf].
    if tf > tm:
        half = 0.5 * (tf - tm)
        mid = 0.5 * (tf + tm)
        for i in range(nodes.shape[0]):
            theta = mid + half * nodes[i]
            sigma = k_r * max(math.cos(theta) - cf, 0.0) ** n
            a, b_, c, e = _point(
                p, theta, half * weights[i], sigma, kappa, tan_beta, kx, ky, side, tf
            )
            fx += a
            fy += b_
            fz += c
            tq += e
    return d * fx, fy, fz, d * tq


@numba.njit(cache=True, error_model="numpy")
def _wheel_forces_many(
    p: FloatArray,
    nodes: FloatArray,
    weights: FloatArray,
    h: FloatArray,
    s: FloatArray,
    beta: FloatArray,
    d: FloatArray,
    out: FloatArray,
) -> bool:
    """Fill ``out[4, k]``; False (and nothing trusted) if any input is NaN or infinite."""
    for k in range(h.shape[0]):
        if not (
            np.isfinite(h[k]) and np.isfinite(s[k]) and np.isfinite(beta[k]) and np.isfinite(d[k])
        ):
            return False
        fx, fy, fz, tq = wheel_forces_kernel(p, nodes, weights, h[k], s[k], beta[k], d[k])
        out[0, k] = fx
        out[1, k] = fy
        out[2, k] = fz
        out[3, k] = tq
    return True


def _as_flat(*values: float | FloatArray) -> tuple[tuple[int, ...], list[FloatArray]]:
    """Broadcast to one shape and flatten to contiguous float64 (no copy when already so)."""
    arrays = [np.asarray(v, dtype=np.float64) for v in values]
    shape = arrays[0].shape
    if any(a.shape != shape for a in arrays):
        arrays = list(np.broadcast_arrays(*arrays))
        shape = arrays[0].shape
    return shape, [np.ascontiguousarray(a).reshape(-1) for a in arrays]


@overload
def wheel_forces(
    model: FastWheelModel,
    sinkage_m: float,
    slip_ratio: float,
    slip_angle_rad: float,
    direction: float = 1.0,
) -> Forces: ...


@overload
def wheel_forces(
    model: FastWheelModel,
    sinkage_m: FloatArray,
    slip_ratio: float | FloatArray,
    slip_angle_rad: float | FloatArray,
    direction: float | FloatArray = 1.0,
) -> ArrayForces: ...


@overload
def wheel_forces(
    model: FastWheelModel,
    sinkage_m: float | FloatArray,
    slip_ratio: float | FloatArray,
    slip_angle_rad: float | FloatArray,
    direction: float | FloatArray = 1.0,
) -> Forces | ArrayForces: ...


def wheel_forces(
    model: FastWheelModel,
    sinkage_m: float | FloatArray,
    slip_ratio: float | FloatArray,
    slip_angle_rad: float | FloatArray,
    direction: float | FloatArray = 1.0,
) -> Forces | ArrayForces:
    """Fx, Fy, Fz (N) and torque (N·m) for one wheel or an array of wheels.

    Arguments broadcast against each other (scalars or arrays of any one shape, e.g. (4,));
    units, ranges and conventions as :func:`roverpath.terramechanics.contact.wheel_forces`.
    Returns four floats when every argument is a scalar, else four arrays of the broadcast shape.

    Raises:
        InputError: any NaN or infinite argument.
    """
    if all(np.ndim(a) == 0 for a in (sinkage_m, slip_ratio, slip_angle_rad, direction)):
        h, s, b, d = float(sinkage_m), float(slip_ratio), float(slip_angle_rad), float(direction)
        if not (math.isfinite(h) and math.isfinite(s) and math.isfinite(b) and math.isfinite(d)):
            raise InputError(
                "wheel_forces needs finite sinkage_m, slip_ratio, slip_angle_rad and direction, "
                f"got {h!r}, {s!r}, {b!r}, {d!r}."
            )
        result: Forces = wheel_forces_kernel(model.params, model.nodes, model.weights, h, s, b, d)
        return result
    shape, (h_arr, s_arr, b_arr, d_arr) = _as_flat(sinkage_m, slip_ratio, slip_angle_rad, direction)
    out = np.empty((4, h_arr.shape[0]))
    if not _wheel_forces_many(
        model.params, model.nodes, model.weights, h_arr, s_arr, b_arr, d_arr, out
    ):
        raise InputError(
            "wheel_forces needs finite sinkage_m, slip_ratio, slip_angle_rad and direction; "
            "an array holds NaN or infinity."
        )
    return (
        out[0].reshape(shape),
        out[1].reshape(shape),
        out[2].reshape(shape),
        out[3].reshape(shape),
    )
