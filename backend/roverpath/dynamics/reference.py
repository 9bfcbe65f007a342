"""The readable reference step: ``step(model, state, control) -> (state, wheels)``.

This is the model of docs/dynamics.md written stage by stage with numpy vectors and frozen
dataclasses; :func:`roverpath.dynamics.kernel.step_kernel` is the same step compiled, and the
tests hold the two together over a short run. At its end, the path follower's geometry
(:func:`nearest_on_path`, :func:`lookahead_point`) and the goal rule (:func:`goal_outcome`)
that the compiled run loop uses, held to their compiled twins by
tests/dynamics/test_goal_approach.py. Equation of motion (paper Eq. 6, with the wheel
joints split off): the chassis, one rigid body of mass m and inertia I (wheels lumped in),
obeys m·v̇ = m·g + Σ F_i and I·ω̇ + ω × I·ω = Σ (moments of F_i) − Σ τ_i·a_i, where F_i is the
soil's force on wheel i and τ_i its drive torque about its axle a_i (the motor's reaction on the
chassis); each wheel's spin obeys J·ω̇_i = τ_i − T_i with T_i the soil's resisting torque.

One step (dt):

1. attitude R_world_body from the quaternion;
2. steering servos: rate-limited position loop to the commanded angles;
3. wheel contact: terrain normal at the hub, lowest rim point, penetration along the normal,
   the soils under the contact point (one soil; or a soil map's four cells around it,
   their forces and tan φ blended with bilinear weights),
   velocities in the wheel's terrain frame, slip ratio and slip angle (regularised below
   ``low_speed_m_s``), terramechanics forces, normal damping, stiction fade, and the damping
   coefficients of the linearly implicit step (slip derivatives refreshed every
   ``jacobian_every`` steps);
4. drive joints: PI on the wheel rate, implicit in the new rate and linear in the hub's
   change of speed Δv_x along the wheel (ω' = ω + Δω₀ + κ_ω·Δv_x, τ = τ₀ + κ_τ·Δv_x),
   torque-limited;
5. chassis loads: gravity, the wheel forces (Fx at the new wheel rate and Fz at the hub, Fy at
   the contact point), the drive-torque reactions, the steering scrub reaction, the
   gyroscopic moment;
6. linearly implicit Euler with the wheels' spin eliminated: (M + dt·Σ c·g gᵀ +
   dt·Σ κ_τ·(0, a) g_xᵀ)·Δu = dt·(F, M), g = (e, r × e) for each damped direction e of each
   wheel, c_x in series with the wheel's spin; then each wheel's ω', τ and integrator from its
   Δv_x = g_xᵀΔu;
7. positions and attitude from the new velocities (symplectic Euler; quaternion exponential).

References: G. Ishigami, A. Miwa, K. Nagatani, K. Yoshida, "Terramechanics-Based Model for
Steering Maneuver of Planetary Exploration Rovers on Loose Soil", J. Field Robotics 24(3),
233–250, 2007 (the wheel model and Eq. 6 of the paper); the linearly implicit treatment of
contact damping follows the usual semi-implicit multibody practice (e.g. Hairer & Wanner,
*Solving ODEs II*, §IV.7, Rosenbrock-type W-methods with a frozen Jacobian).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from roverpath.terrain.model import Terrain
from roverpath.terrain.sampling import bilinear_elevation

from . import kernel as kn
from .params import DynamicsParams, FloatArray
from .rotations import matrix_from_quaternion, quaternion_multiply

WheelForceFn = Callable[[float, float, float, float], tuple[float, float, float, float]]


def _height(dem: FloatArray, d: float, x_m: float, y_m: float) -> float:
    return float(bilinear_elevation(dem, d, x_m, y_m))


_normal = kn.terrain_normal.py_func
_slip = kn.slip_regularised.py_func
_soil_class = kn.soil_class_at.py_func
_soil_mix = kn.soil_mix_at.py_func


@dataclass(frozen=True, eq=False)
class Model:
    """What a step needs besides the state: parameters, terrain and, per soil, the wheel–soil
    forces ``forces(sinkage_m, slip_ratio, slip_angle_rad, direction) -> (fx, fy, fz,
    torque)`` and tan φ (the steering scrub).

    One soil: ``forces`` and ``tan_phi`` are a function and a number. A soil map: they are
    sequences, one entry per soil, and ``soil_classes`` is the ``(rows, cols)``
    grid of indices into them on the DEM's cells
    (:meth:`roverpath.terrain.soil_map.SoilMap.table`).
    """

    params: DynamicsParams
    terrain: Terrain
    forces: WheelForceFn | Sequence[WheelForceFn]
    tan_phi: float | Sequence[float]
    soil_classes: npt.NDArray[np.uint8] | None = None

    def soil_at(self, x_m: float, y_m: float) -> int:
        """The soil index of the cell nearest to (x, y), clamped to the map (0: one soil)."""
        if self.soil_classes is None:
            return 0
        return int(_soil_class(self.soil_classes, self.terrain.resolution_m, x_m, y_m))

    def soil_mix(self, x_m: float, y_m: float) -> list[tuple[float, int]]:
        """(weight, soil index) of the soils under (x, y): the four cells around it, bilinear
        weights, equal soils summed (:func:`roverpath.dynamics.kernel.soil_mix_at`), in the
        kernel's order, zero weights dropped."""
        if self.soil_classes is None:
            return [(1.0, 0)]
        mix = _soil_mix(self.soil_classes, self.terrain.resolution_m, x_m, y_m)
        return [(w, c) for c, w in zip(mix[:4], mix[4:], strict=True) if w > 0.0]

    def blended(self, mix: list[tuple[float, int]]) -> tuple[WheelForceFn, float]:
        """(forces, tan φ) of the soils of ``mix``, each weighted by its share."""
        if self.soil_classes is None:
            assert callable(self.forces) and isinstance(self.tan_phi, float | int)
            return self.forces, float(self.tan_phi)
        assert not callable(self.forces) and not isinstance(self.tan_phi, float | int)
        fns, tan_phis = self.forces, self.tan_phi
        if mix[0][0] == 1.0:  # one soil (the kernel's shortcut, unweighted)
            c = mix[0][1]
            return fns[c], float(tan_phis[c])

        def forces(h: float, s: float, b: float, d: float) -> tuple[float, float, float, float]:
            w0, c0 = mix[0]
            fx, fy, fz, tq = (w0 * f for f in fns[c0](h, s, b, d))
            for w, c in mix[1:]:
                gx, gy, gz, gt = fns[c](h, s, b, d)
                fx, fy, fz, tq = fx + w * gx, fy + w * gy, fz + w * gz, tq + w * gt
            return fx, fy, fz, tq

        def weighted(values: Sequence[float]) -> float:
            acc = mix[0][0] * values[mix[0][1]]
            for w, c in mix[1:]:
                acc += w * values[c]
            return float(acc)

        return forces, weighted(tan_phis)


@dataclass(frozen=True, eq=False)
class State:
    p_world_m: FloatArray
    q_world_body: FloatArray
    v_world_m_s: FloatArray
    w_world_rad_s: FloatArray
    spin_rad_s: FloatArray
    drive_integral_nm: FloatArray
    steer_rad: FloatArray
    steer_rate_rad_s: FloatArray
    slip_jacobian: FloatArray  # (4, 3): ∂Fx/∂s, ∂Fy/∂β, ∂T/∂s
    t_s: float
    step: int

    @classmethod
    def from_vector(cls, x: FloatArray) -> State:
        return cls(
            p_world_m=x[kn.S_P : kn.S_P + 3].copy(),
            q_world_body=x[kn.S_Q : kn.S_Q + 4].copy(),
            v_world_m_s=x[kn.S_V : kn.S_V + 3].copy(),
            w_world_rad_s=x[kn.S_W : kn.S_W + 3].copy(),
            spin_rad_s=x[kn.S_SPIN : kn.S_SPIN + 4].copy(),
            drive_integral_nm=x[kn.S_INT : kn.S_INT + 4].copy(),
            steer_rad=x[kn.S_STEER : kn.S_STEER + 4].copy(),
            steer_rate_rad_s=x[kn.S_STEER_RATE : kn.S_STEER_RATE + 4].copy(),
            slip_jacobian=x[kn.S_JAC : kn.S_JAC + 12].reshape(4, 3).copy(),
            t_s=float(x[kn.S_TIME]),
            step=int(x[kn.S_STEP]),
        )

    def to_vector(self) -> FloatArray:
        x = np.zeros(kn.N_STATE)
        x[kn.S_P : kn.S_P + 3] = self.p_world_m
        x[kn.S_Q : kn.S_Q + 4] = self.q_world_body
        x[kn.S_V : kn.S_V + 3] = self.v_world_m_s
        x[kn.S_W : kn.S_W + 3] = self.w_world_rad_s
        x[kn.S_SPIN : kn.S_SPIN + 4] = self.spin_rad_s
        x[kn.S_INT : kn.S_INT + 4] = self.drive_integral_nm
        x[kn.S_STEER : kn.S_STEER + 4] = self.steer_rad
        x[kn.S_STEER_RATE : kn.S_STEER_RATE + 4] = self.steer_rate_rad_s
        x[kn.S_JAC : kn.S_JAC + 12] = self.slip_jacobian.reshape(-1)
        x[kn.S_TIME] = self.t_s
        x[kn.S_STEP] = self.step
        return x


@dataclass(frozen=True)
class Control:
    spin_cmd_rad_s: FloatArray
    steer_cmd_rad: FloatArray


@dataclass(frozen=True, eq=False)
class Wheel:
    """One wheel's contact in a step (world vectors)."""

    r_world_m: FloatArray  # hub − centre of mass
    contact_world_m: FloatArray
    x_w: FloatArray
    y_w: FloatArray
    n_w: FloatArray
    axle_w: FloatArray
    sinkage_m: float
    slip_ratio: float
    slip_angle_rad: float
    fx_n: float
    fy_n: float
    fz_n: float
    torque_nm: float
    damping_n_s_m: tuple[float, float, float]  # along x_w, y_w, n_w
    dtorque_dspin: float  # ∂T/∂ω
    dfx_dspin: float  # ∂Fx/∂ω (N·s/rad)
    dtorque_dvx: float  # ∂T/∂v_x (N·s)
    jacobian: tuple[float, float, float]
    tan_phi: float  # of the soil under the contact point (steering scrub)


def rotation(q: FloatArray) -> FloatArray:
    """R_world_body of the state's quaternion (:mod:`roverpath.dynamics.rotations`)."""
    return matrix_from_quaternion(q)


def steering_servo(p: DynamicsParams, x: State, u: Control) -> tuple[FloatArray, FloatArray]:
    s, dt = p.steering, p.sim.dt_s
    rate = np.clip(
        s.gain_1_s * (u.steer_cmd_rad - x.steer_rad), -s.rate_limit_rad_s, s.rate_limit_rad_s
    )
    angle = np.clip(x.steer_rad + dt * rate, -s.angle_limit_rad, s.angle_limit_rad)
    return angle, (angle - x.steer_rad) / dt


def wheel_contact(m: Model, x: State, R: FloatArray, i: int) -> Wheel:
    p = m.params
    c = p.contact
    r = p.rover.wheel_radius_m
    dem = m.terrain.elevation_m
    d = m.terrain.resolution_m
    r_w = R @ p.hub_positions_body_m[i]
    hub = x.p_world_m + r_w
    delta = x.steer_rad[i]
    heading = R @ np.array([math.cos(delta), math.sin(delta), 0.0])
    axle = R @ np.array([-math.sin(delta), math.cos(delta), 0.0])
    n = np.array(_normal(dem, d, hub[0], hub[1]))
    down = n - n.dot(axle) * axle
    contact = hub - r * down / np.linalg.norm(down)
    h = (_height(dem, d, contact[0], contact[1]) - contact[2]) * n[2]
    forces, tan_phi = m.blended(m.soil_mix(contact[0], contact[1]))
    v_hub = x.v_world_m_s + np.cross(x.w_world_rad_s, r_w)
    x_w = heading - heading.dot(n) * n
    x_w /= np.linalg.norm(x_w)
    y_w = np.cross(n, x_w)
    vx, vy, vn = v_hub.dot(x_w), v_hub.dot(y_w), v_hub.dot(n)
    j = x.slip_jacobian[i]
    jac = (float(j[0]), float(j[1]), float(j[2]))
    if not h > 0.0:
        return Wheel(r_w, contact, x_w, y_w, n, axle, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                     (0.0, 0.0, 0.0), 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), tan_phi)  # fmt: skip
    s, beta, direction, fade, ds_dw, ds_dvx, db_dvy = _slip(
        r * x.spin_rad_s[i], vx, vy, c.low_speed_m_s
    )
    fx, fy, fz, tq = forces(h, s, beta, direction)
    slow = min(abs(r * x.spin_rad_s[i]), abs(vx)) < kn.SLOW_FACTOR * c.low_speed_m_s
    if x.step % c.jacobian_every == 0 or slow:
        s2 = s + c.slip_step if s + c.slip_step <= 1.0 else s - c.slip_step
        fx2, _, _, tq2 = forces(h, s2, beta, direction)
        b2 = beta + c.slip_angle_step_rad
        b2 = b2 if b2 <= 0.5 * math.pi else beta - c.slip_angle_step_rad
        fy3 = forces(h, s, b2, direction)[1]
        jac = ((fx2 - fx) / (s2 - s), (fy3 - fy) / (b2 - beta), (tq2 - tq) / (s2 - s))
    wr = r * x.spin_rad_s[i]
    blend_dvx = blend_dw = blend_fx_dw = blend_tq_dvx = 0.0
    if wr * vx < 0.0:  # counter-rotation: blend the spinning and the travelling branch
        wa, wv = abs(wr), abs(vx)
        wb = wv / (wa + wv)
        da = math.copysign(1.0, wr)
        spin = (fx, fy, fz, tq)
        travel = forces(h, -1.0, -da * math.atan(vy / wv), -da)
        fx, fy, fz, tq = ((1.0 - wb) * a + wb * b for a, b in zip(spin, travel, strict=True))
        s = (1.0 - wb) * s - wb
        dwb = 1.0 / (wa + wv) ** 2
        blend_dvx = (travel[0] - spin[0]) * dwb * wa * math.copysign(1.0, vx)
        blend_dw = (travel[3] - spin[3]) * dwb * (-wv) * r * da
        blend_fx_dw = (travel[0] - spin[0]) * dwb * (-wv) * r * da
        blend_tq_dvx = (travel[3] - spin[3]) * dwb * wa * math.copysign(1.0, vx)
    stick = (1.0 - fade) * c.stiction_n_s_m
    fy_faded = fade * fy - stick * vy
    secant = -fy_faded * vy / (vy * vy + 1e-18) if fy_faded * vy < 0.0 else 0.0
    fz_total = fz - c.normal_damping_n_s_m * vn
    c_n = c.normal_damping_n_s_m if fz_total >= 0.0 else 0.0
    fx_net, tq_net = fade * fx - stick * vx, fade * tq
    c_x = max(0.0, -fade * (jac[0] * ds_dvx + blend_dvx)) + stick
    dfx_dspin = fade * (jac[0] * ds_dw * r + blend_fx_dw)
    dtorque_dspin = max(0.0, fade * (jac[2] * ds_dw * r + blend_dw))
    dtorque_dvx = fade * (jac[2] * ds_dvx + blend_tq_dvx)
    # longitudinal secants against the rim's slip velocity δ = rω − v_x where the slip is
    # saturated (clipped at ±1, or counter-rotating): there the pull and the torque act like
    # Coulomb friction (kernel.step_core says why)
    saturated = (ds_dw == 0.0 and ds_dvx == 0.0) or wr * vx < 0.0
    slip_v = wr - vx if saturated else 0.0
    sec_f = fx_net * slip_v / (slip_v * slip_v + 1e-18) if fx_net * slip_v > 0.0 else 0.0
    if sec_f > c_x:
        c_x = min(sec_f, kn.SECANT_CAP)
        dfx_dspin = r * c_x
    sec_t = tq_net * slip_v / (slip_v * slip_v + 1e-18) if tq_net * slip_v > 0.0 else 0.0
    if r * sec_t > dtorque_dspin:
        dtorque_dvx = -min(sec_t, r * kn.SECANT_CAP)
        dtorque_dspin = -r * dtorque_dvx
    return Wheel(
        r_world_m=r_w,
        contact_world_m=contact,
        x_w=x_w,
        y_w=y_w,
        n_w=n,
        axle_w=axle,
        sinkage_m=float(h),
        slip_ratio=s,
        slip_angle_rad=beta,
        fx_n=fx_net,
        fy_n=fade * fy - stick * vy,
        fz_n=max(fz_total, 0.0),
        torque_nm=tq_net,
        damping_n_s_m=(
            c_x,
            min(max(0.0, -fade * jac[1] * db_dvy, secant), kn.SECANT_CAP) + stick,
            c_n,
        ),
        dtorque_dspin=dtorque_dspin,
        dfx_dspin=dfx_dspin,
        dtorque_dvx=dtorque_dvx,
        jacobian=jac,
        tan_phi=tan_phi,
    )


@dataclass(frozen=True)
class Drive:
    """A drive joint's step before the chassis solve: with Δv_x the change of the hub's speed
    along x_w that the solve finds, the new rate is ω + Δω₀ + κ_ω·Δv_x and the torque
    τ₀ + κ_τ·Δv_x."""

    torque_nm: float  # τ₀
    d_spin_rad_s: float  # Δω₀
    integral_nm: float  # the PI integrator before this step's update (the brake's when parked)
    kappa_spin: float  # κ_ω = ∂ω'/∂v_x (rad/m)
    kappa_torque: float  # κ_τ = ∂τ/∂v_x (N·s)


def drive_joint(p: DynamicsParams, x: State, u: Control, w: Wheel, i: int) -> Drive:
    """J(ω' − ω)/dt = τ(ω') − T − ∂T/∂ω·(ω' − ω) − ∂T/∂v_x·Δv_x, τ = PI(ω'), solved for ω'
    as a function of the hub's Δv_x (the chassis solve closes the loop)."""
    d, dt = p.drive, p.sim.dt_s
    omega, integ = x.spin_rad_s[i], x.drive_integral_nm[i]
    err = u.spin_cmd_rad_s[i] - omega
    den = d.spin_inertia_kg_m2 / dt + d.kp_nm_s_rad + w.dtorque_dspin
    d_omega = (d.kp_nm_s_rad * err + integ - w.torque_nm) / den
    tau = d.kp_nm_s_rad * (err - d_omega) + integ
    kappa_w, kappa_t = -w.dtorque_dvx / den, d.kp_nm_s_rad * w.dtorque_dvx / den
    if abs(tau) > d.torque_limit_nm:  # clipped: the torque no longer depends on ω'
        tau = math.copysign(d.torque_limit_nm, tau)
        den = d.spin_inertia_kg_m2 / dt + w.dtorque_dspin
        d_omega = (tau - w.torque_nm) / den
        kappa_w, kappa_t = -w.dtorque_dvx / den, 0.0
    if u.spin_cmd_rad_s[i] == 0.0:  # parked: braked wheel; the integrator tracks the brake
        d_omega = -omega
        tau = w.torque_nm - d.spin_inertia_kg_m2 * omega / dt
        integ = float(np.clip(tau, -d.torque_limit_nm, d.torque_limit_nm))
        kappa_w = kappa_t = 0.0
    return Drive(tau, d_omega, integ, kappa_w, kappa_t)


def drive_after_solve(
    p: DynamicsParams, x: State, u: Control, w: Wheel, dr: Drive, du: FloatArray, i: int
) -> tuple[float, float, float]:
    """(torque, new rate, new integral) once the chassis' Δu = (Δv, Δω) is known."""
    d, dt = p.drive, p.sim.dt_s
    dvx = float(_g(w.r_world_m, w.x_w) @ du)
    omega_new = x.spin_rad_s[i] + dr.d_spin_rad_s + dr.kappa_spin * dvx
    tau = dr.torque_nm + dr.kappa_torque * dvx
    integ_new = dr.integral_nm + d.ki_nm_rad * (u.spin_cmd_rad_s[i] - omega_new) * dt
    return tau, omega_new, float(np.clip(integ_new, -d.torque_limit_nm, d.torque_limit_nm))


def _g(r_world_m: FloatArray, e: FloatArray) -> FloatArray:
    """The generalised direction (e, r × e) of a force along e at r from the centre of mass."""
    return np.concatenate([e, np.cross(r_world_m, e)])


def scrub_torque(m: Model, w: Wheel, steer_rate: float) -> float:
    s = m.params.steering
    return (
        w.tan_phi
        * w.fz_n
        * m.params.rover.wheel_width_m
        / 4.0
        * math.tanh(steer_rate / s.scrub_rate_rad_s)
    )


def chassis_loads(
    m: Model,
    x: State,
    R: FloatArray,
    wheels: list[Wheel],
    drives: list[Drive],
    scrubs: list[float],
) -> tuple[FloatArray, FloatArray]:
    """Generalised force (F, M) about the centre of mass and the implicit matrix M + dt·C.

    Each wheel's drawbar pull is taken at its new rate, Fx + ∂Fx/∂ω·(Δω₀ + κ_ω·Δv_x), and its
    drive torque's reaction at τ₀ + κ_τ·Δv_x: the Δv_x parts go into the matrix, so the wheel
    spin and the chassis are one implicit system (the x damping becomes the hub's in series
    with the wheel's, c_x − ∂Fx/∂ω·κ_ω, held ≥ 0)."""
    p = m.params
    dt = p.sim.dt_s
    gen = np.zeros(6)
    gen[2] = -p.rover.mass_kg * p.body.gravity_m_s2
    A = np.zeros((6, 6))
    for w, dr, scrub in zip(wheels, drives, scrubs, strict=True):
        fx = w.fx_n + w.dfx_dspin * dr.d_spin_rad_s
        f_hub = fx * w.x_w + w.fz_n * w.n_w
        f_lat = w.fy_n * w.y_w
        gen[:3] += f_hub + f_lat
        gen[3:] += (
            np.cross(w.r_world_m, f_hub)
            + np.cross(w.contact_world_m - x.p_world_m, f_lat)
            - dr.torque_nm * w.axle_w
            - scrub * w.n_w
        )
        c_x, c_y, c_n = w.damping_n_s_m
        c_x = max(0.0, c_x - w.dfx_dspin * dr.kappa_spin)
        for c, e in zip((c_x, c_y, c_n), (w.x_w, w.y_w, w.n_w), strict=True):
            g = _g(w.r_world_m, e)
            A += dt * c * np.outer(g, g)
        A[3:, :] += dt * dr.kappa_torque * np.outer(w.axle_w, _g(w.r_world_m, w.x_w))
    b = p.body
    I_world = R @ np.diag([b.inertia_xx_kg_m2, b.inertia_yy_kg_m2, b.inertia_zz_kg_m2]) @ R.T
    gen[3:] -= np.cross(x.w_world_rad_s, I_world @ x.w_world_rad_s)
    A[:3, :3] += p.rover.mass_kg * np.eye(3)
    A[3:, 3:] += I_world
    return gen, A


def integrate(p: DynamicsParams, x: State, du: FloatArray) -> tuple[FloatArray, ...]:
    dt = p.sim.dt_s
    v = x.v_world_m_s + du[:3]
    w = x.w_world_rad_s + du[3:]
    angle = float(np.linalg.norm(w)) * dt
    axis: FloatArray = w / np.linalg.norm(w) if angle > 0 else np.zeros(3)
    dq = np.concatenate([[math.cos(0.5 * angle)], math.sin(0.5 * angle) * axis])
    q = quaternion_multiply(dq, x.q_world_body)
    return x.p_world_m + dt * v, q / np.linalg.norm(q), v, w


def step(m: Model, x: State, u: Control) -> tuple[State, list[Wheel]]:
    """One step of length ``m.params.sim.dt_s``; returns the new state and the wheels' contact."""
    p = m.params
    R = rotation(x.q_world_body)
    steer, steer_rate = steering_servo(p, x, u)
    wheels = [wheel_contact(m, x, R, i) for i in range(4)]
    linear = [drive_joint(p, x, u, wheels[i], i) for i in range(4)]
    scrubs = [scrub_torque(m, wheels[i], steer_rate[i]) for i in range(4)]
    gen, A = chassis_loads(m, x, R, wheels, linear, scrubs)
    du: FloatArray = np.linalg.solve(A, p.sim.dt_s * gen).astype(np.float64)
    drives = [drive_after_solve(p, x, u, wheels[i], linear[i], du, i) for i in range(4)]
    pos, q, v, w = integrate(p, x, du)
    new = replace(
        x,
        p_world_m=pos,
        q_world_body=q,
        v_world_m_s=v,
        w_world_rad_s=w,
        spin_rad_s=np.array([dr[1] for dr in drives]),
        drive_integral_nm=np.array([dr[2] for dr in drives]),
        steer_rad=steer,
        steer_rate_rad_s=steer_rate,
        slip_jacobian=np.array([wh.jacobian for wh in wheels]),
        t_s=x.t_s + p.sim.dt_s,
        step=x.step + 1,
    )
    return new, wheels


# --- path follower and goal rule (the compiled run's :func:`kn.nearest_on_path`,
# :func:`kn.point_at` and :func:`kn.goal_outcome`) -------------------------------------------
def nearest_on_path(
    path_xy_m: FloatArray, cum_m: FloatArray, x_m: float, y_m: float, hint: int
) -> tuple[int, float, float]:
    """(segment, progress m, signed cross-track error m, + left) of the point nearest to
    (x, y) on the segments ``hint − 10 … hint + 30`` (the follower's search window).

    The first segment extends behind the start, so there progress is negative; the last one
    ends at the goal, so progress never exceeds the path's length and past the goal the
    cross-track error is the distance to the goal. The first segment of the window at the
    smallest distance wins; the sign is the side of that segment's direction.
    """
    n = len(path_xy_m)
    p = np.array([x_m, y_m])
    best: tuple[float, int, float] | None = None
    for j in range(max(0, hint - 10), min(n - 2, hint + 30) + 1):
        a, b = path_xy_m[j, :2], path_xy_m[j + 1, :2]
        seg = b - a
        ll = float(seg @ seg)
        t = 0.0 if ll == 0.0 else float((p - a) @ seg) / ll
        t = min(max(t, -1e9 if j == 0 else 0.0), 1.0)
        d2 = float(np.sum((a + t * seg - p) ** 2))
        if best is None or d2 < best[0]:
            best = (d2, j, t)
    assert best is not None
    d2, j, t = best
    seg = path_xy_m[j + 1, :2] - path_xy_m[j, :2]
    rel = p - path_xy_m[j, :2]
    left = seg[0] * rel[1] - seg[1] * rel[0] >= 0.0
    progress = cum_m[j] + t * (cum_m[j + 1] - cum_m[j])
    return j, float(progress), math.sqrt(d2) * (1.0 if left else -1.0)


def lookahead_point(
    path_xy_m: FloatArray, cum_m: FloatArray, progress_m: float, lookahead_m: float
) -> tuple[float, float]:
    """Pure pursuit's target: the path point ``lookahead_m`` beyond ``progress_m``; the final
    point when less than the look-ahead is left (it never runs past the goal)."""
    s = progress_m + lookahead_m
    if s >= cum_m[-1]:
        return float(path_xy_m[-1, 0]), float(path_xy_m[-1, 1])
    x = float(np.interp(s, cum_m, path_xy_m[:, 0]))
    y = float(np.interp(s, cum_m, path_xy_m[:, 1]))
    return x, y


def goal_outcome(
    params: DynamicsParams,
    goal_distance_m: float,
    closest_m: float,
    progress_m: float,
    length_m: float,
) -> int:
    """Whether this step reaches the goal (:class:`~roverpath.dynamics.params.OutcomeParams`):

    * ``kn.GOAL_WITHIN``: the centre is within the goal tolerance;
    * ``kn.GOAL_PASSED``: in the final approach (less than the look-ahead of path left, so
      the rover aims at the goal itself), its closest approach so far ``closest_m`` lies
      within the arrival radius and the distance has since risen by the arrival rise: it
      passed beside the goal and is now driving away;
    * ``kn.GOAL_NOT_YET`` otherwise.
    """
    o = params.outcome
    if goal_distance_m < o.goal_tolerance_m:
        return kn.GOAL_WITHIN
    final_approach = progress_m + params.follower.lookahead_m >= length_m
    moving_away = goal_distance_m > closest_m + o.arrival_rise_m
    if final_approach and closest_m <= o.arrival_radius_m and moving_away:
        return kn.GOAL_PASSED
    return kn.GOAL_NOT_YET
