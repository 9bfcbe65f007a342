"""Parameters of the rover dynamics, its actuators, its path follower and its run outcomes.

Everything the simulation needs beyond :class:`roverpath.rover.Rover` (geometry, mass) and the
soil is a frozen dataclass here, with the default rover's values and where each came from
(docs/dynamics.md lists them again with the reasoning). :meth:`DynamicsParams.pack` flattens
them into the float64 array the compiled loop reads, in the ``K_*`` layout of this module.

Wheel order everywhere: 0 front-left, 1 front-right, 2 rear-left, 3 rear-right.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from roverpath.errors import InputError
from roverpath.rover import STANDARD_GRAVITY_M_S2, Rover

FloatArray = npt.NDArray[np.float64]

N_WHEELS = 4


@dataclass(frozen=True)
class MotorParams:
    """A brushed DC motor with a gearhead, seen from the joint side.

    Electrical model (steady state, inductance neglected: its time constant, ~0.1 ms, is far
    below the simulation step): motor speed ω_m = N·ω_joint, motor torque τ_m = τ_joint/(N·η)
    when the motor drives the load and τ_joint·η/N when the load drives the motor, current
    I = τ_m/k_t, voltage V = R·I + k_t·ω_m, electrical power max(0, V·I) (no regeneration) plus
    ``idle_power_w`` for the motor's driver electronics whenever the rover is running.
    """

    torque_constant_nm_a: float = 0.0234
    winding_resistance_ohm: float = 2.3
    gear_ratio: float = 120.0
    gear_efficiency: float = 0.6
    supply_voltage_v: float = 24.0
    idle_power_w: float = 1.0


@dataclass(frozen=True)
class DriveParams:
    """Velocity-controlled drive joint of each wheel: PI on the wheel rate with a torque limit.

    ``spin_inertia_kg_m2`` is the wheel's own inertia about its axle plus the rotor's reflected
    through the gear (J_rotor·N²).
    """

    spin_inertia_kg_m2: float = 0.015
    kp_nm_s_rad: float = 2.0
    ki_nm_rad: float = 20.0
    torque_limit_nm: float = 6.0
    motor: MotorParams = field(default_factory=MotorParams)


@dataclass(frozen=True)
class SteeringParams:
    """Steering joint of each wheel: a rate-limited position servo.

    The commanded rate is gain·(δ_cmd − δ) clipped to ±``rate_limit_rad_s``; the angle is
    clipped to ±``angle_limit_rad``. The torque the motor supplies is the joint inertia times the
    angular acceleration plus the soil's scrub torque μ·Fz·b/4 (a uniformly loaded contact line
    of length b twisted about its middle, μ = tan φ) smoothed by tanh(rate/``scrub_rate_rad_s``).
    """

    gain_1_s: float = 4.0
    rate_limit_rad_s: float = math.radians(20.0)
    angle_limit_rad: float = math.radians(60.0)
    inertia_kg_m2: float = 0.02
    scrub_rate_rad_s: float = 0.01
    motor: MotorParams = field(
        default_factory=lambda: MotorParams(gear_ratio=200.0, idle_power_w=0.5)
    )


#: The ways the simulation evaluates the wheel model (``ContactParams.wheel_model``).
WHEEL_MODELS = ("table", "direct")


@dataclass(frozen=True)
class ContactParams:
    """What the simulation adds around the terramechanics model at each wheel.

    * ``normal_damping_n_s_m``: dissipative normal force −c·(penetration rate) added to Fz
      (soil compaction is not elastic; without it the rover would bounce on the Fz(h) spring).
      About 0.6 of critical for a quarter of the rover on the static contact stiffness.
    * ``low_speed_m_s``: below this travel speed the slip ratio and slip angle are computed with
      this speed in the denominator, and the terramechanics Fx, Fy and torque are faded out
      linearly while a viscous stiction force ``stiction_n_s_m``·v takes over: at rest the
      rolling-wheel model has no meaning (its rolling resistance would push a parked rover).
    * ``gauss_points``: Gauss–Legendre points per contact segment of the compiled wheel model.
    * ``jacobian_every``: steps between refreshes of the slip derivatives ∂Fx/∂s, ∂Fy/∂β, ∂T/∂s
      that the linearly implicit step uses (finite differences of the wheel model).
    * ``wheel_model``: ``"table"`` reads the compiled wheel model's forces from a table of its
      values filled as the run needs them (:mod:`roverpath.terramechanics.table`; within 0.5 %
      of the static wheel load of the model, the model itself outside the table's domain),
      ``"direct"`` calls the compiled model at every evaluation (the reference; about 3× the
      CPU time of a run, docs/dynamics.md).
    """

    normal_damping_n_s_m: float = 250.0
    low_speed_m_s: float = 0.005
    stiction_n_s_m: float = 20000.0
    gauss_points: int = 4
    jacobian_every: int = 10
    slip_step: float = 1e-3
    slip_angle_step_rad: float = 1e-3
    wheel_model: str = "table"


@dataclass(frozen=True)
class FollowerParams:
    """Path following (paper §5.1 step 4): pure pursuit with symmetric four-wheel steering and a
    PI loop on the ground speed (the rover is assumed to measure its speed, e.g. by visual
    odometry, so it holds 0.06 m/s despite slip), updated every ``control_period_s``."""

    speed_m_s: float = 0.06
    lookahead_m: float = 0.5
    max_curvature_1_m: float = 1.0 / 0.6
    speed_kp: float = 0.5
    speed_ki_1_s: float = 0.5
    ramp_s: float = 2.0
    control_period_s: float = 0.02


@dataclass(frozen=True)
class OutcomeParams:
    """Tolerances of the run outcomes (docs/dynamics.md).

    * reached: the rover's centre within ``goal_tolerance_m`` of the goal (horizontal); or,
      in the final approach (the look-ahead point is the goal: less than ``lookahead_m`` of
      path left), the rover passing the goal within ``arrival_radius_m``: its distance to the
      goal has risen ``arrival_rise_m`` above the closest approach while within that radius.
      A rover whose turning circle cannot close onto a path that curls into its goal passes
      beside it instead of onto it; 0.2 m is less than half the track (0.23 m), so the goal
      passed under the body between the wheel tracks. The event's detail names the rule.
    * rollover: |roll| or |pitch| past the static stability angle of the geometry,
      atan((track/2)/h_com) and atan((wheelbase/2)/h_com), times ``stability_fraction``.
    * deviated: cross-track error to the reference path above ``max_cross_track_m``.
    * stuck: less than ``stuck_progress_m`` progress along the path in ``stuck_window_s``.
    * timeout: driving longer than ``timeout_factor``·length/speed + ``timeout_margin_s``.
    """

    goal_tolerance_m: float = 0.10
    arrival_radius_m: float = 0.20
    arrival_rise_m: float = 0.005
    stability_fraction: float = 1.0
    max_cross_track_m: float = 0.5
    stuck_window_s: float = 20.0
    stuck_progress_m: float = 0.05
    timeout_factor: float = 3.0
    timeout_margin_s: float = 60.0


@dataclass(frozen=True)
class SimSettings:
    """Time stepping and recording.

    The rover is placed on the terrain at ``initial_sinkage_m`` (None: the steady-state sinkage
    of its static wheel load) and left ``settle_s`` with its wheels held before it drives.
    Maxima are taken from ``index_delay_s`` after the drive starts (the speed ramp) and slip
    values through a first-order low-pass of time constant ``index_filter_s`` on loaded wheels
    (Fz above ``loaded_fraction`` of the static load); docs/dynamics.md says why.
    """

    dt_s: float = 0.010
    output_hz: float = 10.0
    settle_s: float = 1.0
    initial_sinkage_m: float | None = None
    index_delay_s: float = 3.0
    index_filter_s: float = 0.5
    loaded_fraction: float = 0.25
    max_drive_s: float | None = None


@dataclass(frozen=True)
class BodyParams:
    """Rigid chassis (with the wheels' mass lumped in) and where the wheel hubs sit.

    Principal inertias of the default rover: a 22 kg box 0.5 × 0.4 × 0.15 m plus four 1.1 kg
    wheels at the hubs, rounded (docs/dynamics.md). Body frame x forward, y left, z up, origin at
    the centre of mass.
    """

    inertia_xx_kg_m2: float = 0.6
    inertia_yy_kg_m2: float = 0.8
    inertia_zz_kg_m2: float = 1.2
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2


@dataclass(frozen=True)
class DynamicsParams:
    """All parameters of one simulation; :meth:`for_rover` builds the default for a rover."""

    rover: Rover = field(default_factory=Rover)
    body: BodyParams = field(default_factory=BodyParams)
    drive: DriveParams = field(default_factory=DriveParams)
    steering: SteeringParams = field(default_factory=SteeringParams)
    contact: ContactParams = field(default_factory=ContactParams)
    follower: FollowerParams = field(default_factory=FollowerParams)
    outcome: OutcomeParams = field(default_factory=OutcomeParams)
    sim: SimSettings = field(default_factory=SimSettings)

    def __post_init__(self) -> None:
        _check_positive(self)

    @classmethod
    def for_rover(cls, rover: Rover, **changes: Any) -> DynamicsParams:
        """The dynamics of ``rover``: its inertias and gravity (:class:`BodyParams`), its drive
        motor, torque limit and wheel spin inertia (:class:`DriveParams`), its steering limits
        (:class:`SteeringParams`); everything else at the default. ``changes`` replace whole
        groups. The default rover gets exactly ``DynamicsParams()``."""
        xx, yy, zz = rover.principal_inertia_kg_m2
        d = rover.drive
        built: dict[str, Any] = {
            "body": BodyParams(
                inertia_xx_kg_m2=xx,
                inertia_yy_kg_m2=yy,
                inertia_zz_kg_m2=zz,
                gravity_m_s2=rover.gravity_m_s2,
            ),
            "drive": replace(
                DriveParams(),
                spin_inertia_kg_m2=rover.spin_inertia_kg_m2,
                torque_limit_nm=d.torque_limit_nm,
                motor=replace(
                    MotorParams(),
                    torque_constant_nm_a=d.torque_constant_nm_a,
                    winding_resistance_ohm=d.winding_resistance_ohm,
                    gear_ratio=d.gear_ratio,
                    gear_efficiency=d.gear_efficiency,
                    idle_power_w=d.idle_power_w,
                ),
            ),
            "steering": replace(
                SteeringParams(),
                rate_limit_rad_s=math.radians(rover.steering.rate_limit_deg_s),
                angle_limit_rad=math.radians(rover.steering.angle_limit_deg),
            ),
        }
        return cls(rover=rover, **(built | changes))

    def with_sim(self, **changes: Any) -> DynamicsParams:
        return replace(self, sim=replace(self.sim, **changes))

    @property
    def hub_positions_body_m(self) -> FloatArray:
        """(4, 3) hub centres in the body frame: ±wheelbase/2, ±track/2, r − h_com."""
        r = self.rover
        z = r.wheel_radius_m - r.com_height_m
        a, b = 0.5 * r.wheelbase_m, 0.5 * r.track_m
        return np.array([[a, b, z], [a, -b, z], [-a, b, z], [-a, -b, z]], dtype=np.float64)

    @property
    def roll_limit_rad(self) -> float:
        """Static stability angle about the long axis: atan((track/2)/h_com)."""
        r = self.rover
        return self.outcome.stability_fraction * math.atan2(0.5 * r.track_m, r.com_height_m)

    @property
    def pitch_limit_rad(self) -> float:
        r = self.rover
        return self.outcome.stability_fraction * math.atan2(0.5 * r.wheelbase_m, r.com_height_m)

    def pack(self) -> FloatArray:
        """The float64 parameter vector of the compiled loop (``K_*`` layout)."""
        k = np.zeros(N_K)
        r, b, d, s, c, f, o, m = (
            self.rover,
            self.body,
            self.drive,
            self.steering,
            self.contact,
            self.follower,
            self.outcome,
            self.sim,
        )
        k[K_MASS] = r.mass_kg
        k[K_IXX], k[K_IYY], k[K_IZZ] = b.inertia_xx_kg_m2, b.inertia_yy_kg_m2, b.inertia_zz_kg_m2
        k[K_GRAVITY] = b.gravity_m_s2
        k[K_RADIUS], k[K_WIDTH] = r.wheel_radius_m, r.wheel_width_m
        k[K_HUB : K_HUB + 12] = self.hub_positions_body_m.reshape(-1)
        k[K_SPIN_J], k[K_KP], k[K_KI] = d.spin_inertia_kg_m2, d.kp_nm_s_rad, d.ki_nm_rad
        k[K_TAU_MAX] = d.torque_limit_nm
        _pack_motor(k, K_DRIVE_MOTOR, d.motor)
        k[K_STEER_GAIN], k[K_STEER_RATE], k[K_STEER_MAX] = (
            s.gain_1_s,
            s.rate_limit_rad_s,
            s.angle_limit_rad,
        )
        k[K_STEER_J], k[K_SCRUB_RATE] = s.inertia_kg_m2, s.scrub_rate_rad_s
        _pack_motor(k, K_STEER_MOTOR, s.motor)
        k[K_C_NORMAL], k[K_V_LOW], k[K_C_STICK] = (
            c.normal_damping_n_s_m,
            c.low_speed_m_s,
            c.stiction_n_s_m,
        )
        k[K_JAC_EVERY] = c.jacobian_every
        k[K_DS], k[K_DB] = c.slip_step, c.slip_angle_step_rad
        k[K_SPEED], k[K_LOOKAHEAD], k[K_KAPPA_MAX] = (
            f.speed_m_s,
            f.lookahead_m,
            f.max_curvature_1_m,
        )
        k[K_SPEED_KP], k[K_SPEED_KI], k[K_RAMP] = f.speed_kp, f.speed_ki_1_s, f.ramp_s
        k[K_CONTROL_DT] = f.control_period_s
        k[K_GOAL_TOL], k[K_MAX_XTE] = o.goal_tolerance_m, o.max_cross_track_m
        k[K_ROLL_LIM], k[K_PITCH_LIM] = self.roll_limit_rad, self.pitch_limit_rad
        k[K_STUCK_WIN], k[K_STUCK_MIN] = o.stuck_window_s, o.stuck_progress_m
        k[K_DT], k[K_OUT_DT], k[K_SETTLE] = m.dt_s, 1.0 / m.output_hz, m.settle_s
        k[K_INDEX_DELAY], k[K_INDEX_TAU] = m.index_delay_s, m.index_filter_s
        k[K_LOADED] = m.loaded_fraction * r.static_wheel_load_n
        k[K_ARRIVAL_RADIUS], k[K_ARRIVAL_RISE] = o.arrival_radius_m, o.arrival_rise_m
        return k

    def to_dict(self) -> dict[str, Any]:
        """Every parameter, nested by group (for the JSON result; the rover is echoed beside,
        :meth:`roverpath.rover.Rover.to_dict`)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            if f.name == "rover":
                continue
            out[f.name] = _as_dict(getattr(self, f.name))
        return out


def _as_dict(obj: Any) -> Any:
    if hasattr(obj, "__dataclass_fields__"):
        return {f.name: _as_dict(getattr(obj, f.name)) for f in fields(obj)}
    return obj


def _check_positive(p: DynamicsParams) -> None:
    checks = {
        "sim.dt_s": p.sim.dt_s,
        "sim.output_hz": p.sim.output_hz,
        "follower.speed_m_s": p.follower.speed_m_s,
        "follower.lookahead_m": p.follower.lookahead_m,
        "drive.spin_inertia_kg_m2": p.drive.spin_inertia_kg_m2,
        "drive.torque_limit_nm": p.drive.torque_limit_nm,
        "contact.low_speed_m_s": p.contact.low_speed_m_s,
    }
    for name, value in checks.items():
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"{name} must be a positive number, got {value!r}.", field=name)
    if not 1e-4 <= p.sim.dt_s <= 0.02:
        raise InputError(
            f"the time step must lie between 0.1 and 20 ms, got {p.sim.dt_s * 1e3:g} ms.",
            field="dt_s",
        )
    if p.sim.output_hz < 10.0 or p.sim.output_hz > 1.0 / p.sim.dt_s:
        raise InputError(
            "output_hz must be at least 10 and at most one sample per step, "
            f"got {p.sim.output_hz!r}.",
            field="output_hz",
        )
    if not 2 <= p.contact.gauss_points <= 64 or p.contact.jacobian_every < 1:
        raise InputError("contact.gauss_points must be 2..64 and jacobian_every ≥ 1.")
    if p.contact.wheel_model not in WHEEL_MODELS:
        raise InputError(
            f"contact.wheel_model must be one of {', '.join(WHEEL_MODELS)}, got "
            f"{p.contact.wheel_model!r}.",
            field="wheel_model",
        )


def _pack_motor(k: FloatArray, at: int, m: MotorParams) -> None:
    k[at + M_KT] = m.torque_constant_nm_a
    k[at + M_R] = m.winding_resistance_ohm
    k[at + M_N] = m.gear_ratio
    k[at + M_ETA] = m.gear_efficiency
    k[at + M_IDLE] = m.idle_power_w


# --- layout of the packed vector -------------------------------------------------------------
M_KT, M_R, M_N, M_ETA, M_IDLE = 0, 1, 2, 3, 4
N_MOTOR = 5

K_MASS, K_IXX, K_IYY, K_IZZ, K_GRAVITY, K_RADIUS, K_WIDTH = 0, 1, 2, 3, 4, 5, 6
K_HUB = 7  # 12 values, wheel-major
K_SPIN_J, K_KP, K_KI, K_TAU_MAX = 19, 20, 21, 22
K_DRIVE_MOTOR = 23  # N_MOTOR values
K_STEER_GAIN, K_STEER_RATE, K_STEER_MAX, K_STEER_J, K_SCRUB_RATE = 28, 29, 30, 31, 32
K_STEER_MOTOR = 33  # N_MOTOR values
K_C_NORMAL, K_V_LOW, K_C_STICK, K_JAC_EVERY, K_DS, K_DB = 38, 39, 40, 41, 42, 43
K_SPEED, K_LOOKAHEAD, K_KAPPA_MAX, K_SPEED_KP, K_SPEED_KI, K_RAMP = 44, 45, 46, 47, 48, 49
K_GOAL_TOL, K_MAX_XTE, K_ROLL_LIM, K_PITCH_LIM, K_STUCK_WIN, K_STUCK_MIN = 50, 51, 52, 53, 54, 55
K_DT, K_OUT_DT, K_SETTLE, K_INDEX_DELAY, K_INDEX_TAU, K_LOADED = 56, 57, 58, 59, 60, 61
K_CONTROL_DT = 62
K_ARRIVAL_RADIUS, K_ARRIVAL_RISE = 63, 64
N_K = 65
