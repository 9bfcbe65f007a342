"""The compiled simulation: one step of the rover's equations of motion, and the whole run.

:func:`step_kernel` is the same step as the readable :func:`roverpath.dynamics.reference.step`
(read that module for the model, stage by stage; the tests hold the two together), written as
scalar numba code over packed arrays. :func:`run_kernel` wraps it in the path follower, the
outcome checks, the energy integral and the 10 Hz recorder, so that a whole candidate runs in
one compiled call; :func:`run_start`, :func:`run_slice` and :func:`run_finish` are the same run
taken a few thousand steps at a time (the loop's state kept in arrays between slices), for a
caller that must be able to stop it, with the same numbers bit for bit. All are compiled on
first use and cached on disk (``cache=True``); the run functions release the GIL
(``nogil=True``), so runs in several threads of one process go in parallel
(:func:`roverpath.dynamics.simulate.simulate_batch` with ``threads``).

Packed arrays: ``k`` is :meth:`DynamicsParams.pack` (``K_*`` layout of
:mod:`roverpath.dynamics.params`); ``soils`` is the soil table ``(n_soils, N_PARAMS)``, one
:class:`~roverpath.terramechanics.fast.FastWheelModel`'s ``params`` per row, and
``nodes``/``weights`` their (shared) quadrature; ``dem`` the terrain's elevation array (row 0
north) with cell size ``d``; ``soil_classes`` a uint8 grid of row indices into ``soils``, either
the DEM's shape (a soil map, same cell convention as the DEM) or 1×1 (one soil everywhere).
Each wheel's forces use the row of the cell nearest to its contact point, clamped to the grid.
``values``/``filled`` are the force tables of those rows
(:func:`roverpath.terramechanics.table.tables_for`, filled during the run; with
:func:`~roverpath.terramechanics.table.direct_tables` every evaluation calls the compiled model,
which is what :func:`step_kernel` does).
The state vector has the ``S_*`` layout below.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
import numpy.typing as npt
from numba.core import cgutils, types
from numba.extending import intrinsic

from roverpath.terramechanics.fast import P_TAN_PHI
from roverpath.terramechanics.table import tabled_forces

from .params import (
    K_ARRIVAL_RADIUS,
    K_ARRIVAL_RISE,
    K_C_NORMAL,
    K_C_STICK,
    K_CONTROL_DT,
    K_DB,
    K_DRIVE_MOTOR,
    K_DS,
    K_DT,
    K_GOAL_TOL,
    K_GRAVITY,
    K_HUB,
    K_INDEX_DELAY,
    K_INDEX_TAU,
    K_IXX,
    K_IYY,
    K_IZZ,
    K_JAC_EVERY,
    K_KAPPA_MAX,
    K_KI,
    K_KP,
    K_LOADED,
    K_LOOKAHEAD,
    K_MASS,
    K_MAX_XTE,
    K_OUT_DT,
    K_PITCH_LIM,
    K_RADIUS,
    K_RAMP,
    K_ROLL_LIM,
    K_SCRUB_RATE,
    K_SETTLE,
    K_SPEED,
    K_SPEED_KI,
    K_SPEED_KP,
    K_SPIN_J,
    K_STEER_GAIN,
    K_STEER_J,
    K_STEER_MAX,
    K_STEER_MOTOR,
    K_STEER_RATE,
    K_STUCK_MIN,
    K_STUCK_WIN,
    K_TAU_MAX,
    K_V_LOW,
    K_WIDTH,
    M_ETA,
    M_IDLE,
    M_KT,
    M_N,
    M_R,
)

FloatArray = npt.NDArray[np.float64]

# --- state layout ------------------------------------------------------------------------------
S_P, S_Q, S_V, S_W = 0, 3, 7, 10  # COM position (world), quaternion (w,x,y,z) R_world_body,
# COM velocity (world), angular velocity (world)
S_SPIN = 13  # wheel spin rates ω (rad/s), 4
S_INT = 17  # drive PI integrators (N·m), 4
S_STEER = 21  # steering angles δ (rad), 4
S_STEER_RATE = 25  # steering rates (rad/s), 4
S_JAC = 29  # per wheel ∂Fx/∂s, ∂Fy/∂β, ∂T/∂s (cached), 12
S_TIME, S_STEP = 41, 42
N_STATE = 43

# --- control layout: wheel-rate commands (rad/s), then steering-angle commands (rad) ------------
C_SPIN, C_STEER = 0, 4
N_CONTROL = 8

# --- per-wheel diagnostics of a step (rows of diag[N_DIAG, 4]) --------------------------------
D_SINKAGE, D_SLIP, D_SLIP_ANGLE, D_FZ, D_TORQUE, D_POWER = 0, 1, 2, 3, 4, 5
D_STEER_TORQUE, D_STEER_POWER, D_CONTACT, D_FX, D_FY = 6, 7, 8, 9, 10
# work rows of the step (not diagnostics): the drive joint's dependence on the hub speed, kept
# from the wheel loop to after the chassis solve: g_x = (x_w, r × x_w) (6 rows), then
# ∂ω'/∂v_x and ∂τ/∂v_x (:func:`step_core`, "drive–chassis coupling")
D_GX, D_KAPPA_SPIN, D_KAPPA_TORQUE = 11, 17, 18
N_DIAG = 19

# --- run outcome codes ----------------------------------------------------------------------------
RUNNING, REACHED, STUCK, ROLLOVER, DEVIATED, TIMEOUT, FAILED = 0, 1, 2, 3, 4, 5, 6
STATUS_NAMES = ("running", "reached", "stuck", "rollover", "deviated", "timeout", "failed")

# --- recorded series columns (10 Hz by default) ---------------------------------------------------
SERIES_COLUMNS = (
    ["t_s", "x_m", "y_m", "z_m", "roll_deg", "pitch_deg", "yaw_deg", "speed_m_s"]
    + ["progress_m", "cross_track_m"]
    + [f"slip_ratio_{i}" for i in range(4)]
    + [f"slip_angle_deg_{i}" for i in range(4)]
    + [f"sinkage_m_{i}" for i in range(4)]
    + [f"drive_torque_nm_{i}" for i in range(4)]
    + [f"drive_power_w_{i}" for i in range(4)]
    + [f"steer_angle_deg_{i}" for i in range(4)]
    + [f"steer_power_w_{i}" for i in range(4)]
    + [f"fz_n_{i}" for i in range(4)]
    + ["total_power_w", "energy_wh"]
)
N_SERIES = len(SERIES_COLUMNS)
(
    X_T,
    X_X,
    X_Y,
    X_Z,
    X_ROLL,
    X_PITCH,
    X_YAW,
    X_SPEED,
    X_PROGRESS,
    X_XTE,
) = range(10)
X_SLIP, X_BETA, X_SINK, X_TORQUE, X_DPOW, X_STEER, X_SPOW, X_FZ = 10, 14, 18, 22, 26, 30, 34, 38
X_POWER, X_ENERGY = 42, 43

# --- run summary -------------------------------------------------------------------------------
(
    U_STATUS,
    U_T_EVENT,
    U_X,
    U_Y,
    U_Z,
    U_PROGRESS,
    U_ENERGY_J,
    U_LENGTH,
    U_MAX_ROLL,
    U_MAX_PITCH,
    U_MAX_SLIP,
    U_MAX_BETA,
    U_MAX_XTE,
    U_RAW_MAX_SLIP,
    U_RAW_MAX_BETA,
    U_DETAIL,
    U_CROSS_TRACK,
    U_T_MAX_ROLL,
    U_T_MAX_PITCH,
    U_ROLLOVER_AXIS,
    U_CLOSEST_GOAL,
    U_REACH_RULE,
) = range(22)
N_SUMMARY = 22

# --- how a goal was reached (:func:`goal_outcome`) -------------------------------------------
GOAL_NOT_YET, GOAL_WITHIN, GOAL_PASSED = 0, 1, 2


# --- borrowed arrays ---------------------------------------------------------------------------
def _borrowed(typingctx: object, arr: types.Array) -> object:
    """The array ``arr`` without its reference count (a view whose meminfo is null).

    numba counts the references of every array variable, with an atomic increment and
    decrement each time an array is bound to a new variable (a call's arguments, an inlined
    helper's parameters) that its pruning pass cannot prove redundant; in the run loop that
    was a fifth of a step. A borrowed array's count is never touched (``NRT_incref`` skips a
    null meminfo). Only for arrays that a caller keeps alive for as long as the view is used:
    the arguments of the function that borrows them, or a local array used again after the
    last use of its view.
    """
    if not isinstance(arr, types.Array):
        return None

    def codegen(context, builder, sig, args):  # type: ignore[no-untyped-def]
        src = context.make_array(sig.args[0])(context, builder, value=args[0])
        out = context.make_array(sig.return_type)(context, builder)
        out.meminfo = cgutils.get_null_value(out.meminfo.type)
        out.parent = cgutils.get_null_value(out.parent.type)
        out.nitems = src.nitems
        out.itemsize = src.itemsize
        out.data = src.data
        out.shape = src.shape
        out.strides = src.strides
        return out._getvalue()

    return arr(arr), codegen


#: ``borrowed(arr)`` in compiled code (:func:`_borrowed` says what it gives).
borrowed: Any = intrinsic(_borrowed)


# --- small vector helpers -----------------------------------------------------------------------
@numba.njit(cache=True, error_model="numpy", inline="always")
def _cross(
    a0: float, a1: float, a2: float, b0: float, b1: float, b2: float
) -> tuple[float, float, float]:
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


Rotation = tuple[float, float, float, float, float, float, float, float, float]


@numba.njit(cache=True, error_model="numpy", inline="always")
def rotation_entries(w: float, x: float, y: float, z: float) -> Rotation:
    """The 3×3 R_world_body of the unit quaternion (w, x, y, z), row by row (R00, R01, …, R22):
    the compiled step keeps it in scalars (no array to allocate or to reference-count)."""
    return (
        1 - 2 * (y * y + z * z),
        2 * (x * y - w * z),
        2 * (x * z + w * y),
        2 * (x * y + w * z),
        1 - 2 * (x * x + z * z),
        2 * (y * z - w * x),
        2 * (x * z - w * y),
        2 * (y * z + w * x),
        1 - 2 * (x * x + y * y),
    )


@numba.njit(cache=True, error_model="numpy", inline="always")
def rotation_from_quaternion(q: FloatArray, R: FloatArray) -> None:
    """Fill the 3×3 R_world_body of the unit quaternion q = (w, x, y, z)."""
    e = rotation_entries(q[0], q[1], q[2], q[3])
    for a_ in range(3):
        for b_ in range(3):
            R[a_, b_] = e[3 * a_ + b_]


@numba.njit(cache=True, error_model="numpy", inline="always")
def euler_from_entries(
    r00: float, r10: float, r20: float, r21: float, r22: float
) -> tuple[float, float, float]:
    """:func:`euler_zyx` from the five entries of R it reads."""
    roll = math.atan2(r21, r22)
    pitch = math.asin(min(1.0, max(-1.0, -r20)))
    yaw = math.atan2(r10, r00)
    return roll, pitch, yaw


@numba.njit(cache=True, error_model="numpy", inline="always")
def euler_zyx(R: FloatArray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad with R = Rz(yaw)·Ry(pitch)·Rx(roll)."""
    return euler_from_entries(R[0, 0], R[1, 0], R[2, 0], R[2, 1], R[2, 2])


@numba.njit(cache=True, error_model="numpy", inline="always")
def terrain_height(dem: FloatArray, d: float, x: float, y: float) -> float:
    """Bilinear DEM height at DEM-frame (x, y); clamped to the map's edge."""
    rows, cols = dem.shape
    fr = min(max((rows - 1) - y / d, 0.0), rows - 1.0)
    fc = min(max(x / d, 0.0), cols - 1.0)
    r0 = min(int(fr), rows - 2)  # fr ≥ 0: truncation is the floor
    c0 = min(int(fc), cols - 2)
    a = fr - r0
    b = fc - c0
    return (
        dem[r0, c0] * (1 - a) * (1 - b)
        + dem[r0, c0 + 1] * (1 - a) * b
        + dem[r0 + 1, c0] * a * (1 - b)
        + dem[r0 + 1, c0 + 1] * a * b
    )


@numba.njit(cache=True, error_model="numpy", inline="always")
def terrain_normal(dem: FloatArray, d: float, x: float, y: float) -> tuple[float, float, float]:
    """Unit upward normal from central differences of the bilinear height over ±d/2."""
    e = 0.5 * d
    gx = (terrain_height(dem, d, x + e, y) - terrain_height(dem, d, x - e, y)) / (2 * e)
    gy = (terrain_height(dem, d, x, y + e) - terrain_height(dem, d, x, y - e)) / (2 * e)
    inv = 1.0 / math.sqrt(1.0 + gx * gx + gy * gy)
    return -gx * inv, -gy * inv, inv


@numba.njit(cache=True, error_model="numpy", inline="always")
def soil_class_at(classes: npt.NDArray[np.uint8], d: float, x: float, y: float) -> int:
    """The class of the cell nearest to DEM-frame (x, y), clamped to the grid (0 for NaN).

    Same cell convention as :func:`terrain_height`: cell [row, col] is centred at
    x = col·d, y = (rows − 1 − row)·d. A 1×1 grid gives its one class everywhere.
    """
    rows, cols = classes.shape
    fr = (rows - 1) - y / d + 0.5
    fc = x / d + 0.5
    r = 0
    if fr >= rows:
        r = rows - 1
    elif fr > 0.0:
        r = int(fr)  # fr > 0: truncation is the floor
    c = 0
    if fc >= cols:
        c = cols - 1
    elif fc > 0.0:
        c = int(fc)
    return int(classes[r, c])


#: The soils under a contact point: (class a, b, c, d, weight a, b, c, d) of
#: :func:`soil_mix_at`, distinct classes with their summed weights (unused ones weigh 0).
SoilMix = tuple[int, int, int, int, float, float, float, float]


@numba.njit(cache=True, error_model="numpy", inline="always")
def _grid_cell(f: float, n: int) -> tuple[int, int, float]:
    """(lower node, upper node, fraction) of grid coordinate ``f`` on ``n`` nodes, clamped to
    the grid (a NaN coordinate gives the first node)."""
    if not f > 0.0:
        return 0, 0, 0.0
    if f >= n - 1:
        return n - 1, n - 1, 0.0
    i = int(f)  # f > 0: truncation is the floor
    return i, i + 1, f - i


@numba.njit(cache=True, error_model="numpy", inline="always")
def soil_mix_at(classes: npt.NDArray[np.uint8], d: float, x: float, y: float) -> SoilMix:
    """The soils under DEM-frame (x, y): the classes of the four cells around it with their
    bilinear weights, the weights of equal classes summed onto the first of them.

    Same convention as :func:`terrain_height` (cell [row, col] centred at x = col·d,
    y = (rows − 1 − row)·d, clamped to the grid). Between two cell centres of different
    soils the wheel's forces blend linearly from one soil's to the other's over one cell,
    where a nearest-cell lookup would switch them at once: a wheel in a loose soil's rut
    reaching a firm cell met the firm soil's force at that sinkage, many times its load, in
    one step (docs/dynamics.md, "Soil maps"). A 1×1 grid, or four equal classes, give one
    class of weight exactly 1.
    """
    rows, cols = classes.shape
    r0, r1, a = _grid_cell((rows - 1) - y / d, rows)
    c0, c1, b = _grid_cell(x / d, cols)
    ca, cb = int(classes[r0, c0]), int(classes[r0, c1])
    cc, cd = int(classes[r1, c0]), int(classes[r1, c1])
    if ca == cb and ca == cc and ca == cd:
        return ca, ca, ca, ca, 1.0, 0.0, 0.0, 0.0
    wa, wb = (1.0 - a) * (1.0 - b), (1.0 - a) * b
    wc, wd = a * (1.0 - b), a * b
    if cb == ca:
        wa, wb = wa + wb, 0.0
    if cc == ca:
        wa, wc = wa + wc, 0.0
    elif cc == cb and wb > 0.0:
        wb, wc = wb + wc, 0.0
    if cd == ca:
        wa, wd = wa + wd, 0.0
    elif cd == cb and wb > 0.0:
        wb, wd = wb + wd, 0.0
    elif cd == cc and wc > 0.0:
        wc, wd = wc + wd, 0.0
    return ca, cb, cc, cd, wa, wb, wc, wd


@numba.njit(cache=True, error_model="numpy", inline="always")
def soil_value(soils: FloatArray, mix: SoilMix, column: int) -> float:
    """A soil parameter (``P_*`` column of the soil table) blended over ``mix``."""
    ca, cb, cc, cd, wa, wb, wc, wd = mix
    if wa == 1.0:
        return soils[ca, column]
    acc = wa * soils[ca, column]
    if wb > 0.0:
        acc += wb * soils[cb, column]
    if wc > 0.0:
        acc += wc * soils[cc, column]
    if wd > 0.0:
        acc += wd * soils[cd, column]
    return acc


@numba.njit(cache=True, error_model="numpy", inline="always")
def mixed_forces(
    soils: FloatArray,
    nodes: FloatArray,
    weights: FloatArray,
    values: FloatArray,
    filled: npt.NDArray[np.uint8],
    mix: SoilMix,
    sinkage_m: float,
    slip_ratio: float,
    slip_angle_rad: float,
    direction: float,
) -> tuple[float, float, float, float]:
    """(Fx, Fy, Fz, T) of a wheel over the soils of ``mix``: each soil's
    :func:`~roverpath.terramechanics.table.tabled_forces`, weighted; one soil alone unweighted."""
    if mix[4] == 1.0:
        return tabled_forces(
            soils, mix[0], nodes, weights, values, filled, mix[0], sinkage_m, slip_ratio,
            slip_angle_rad, direction,
        )  # fmt: skip
    return _blended_forces(
        soils, nodes, weights, values, filled, mix, sinkage_m, slip_ratio, slip_angle_rad,
        direction,
    )  # fmt: skip


@numba.njit(cache=True, error_model="numpy")
def _blended_forces(
    soils: FloatArray,
    nodes: FloatArray,
    weights: FloatArray,
    values: FloatArray,
    filled: npt.NDArray[np.uint8],
    mix: SoilMix,
    sinkage_m: float,
    slip_ratio: float,
    slip_angle_rad: float,
    direction: float,
) -> tuple[float, float, float, float]:
    """:func:`mixed_forces` of a wheel between soils: a call, not inlined (a wheel is between
    soils on few steps, and four inlined copies of the table lookup at each of the step's
    call sites made every step about a third slower)."""
    ca, cb, cc, cd, wa, wb, wc, wd = mix
    fx, fy, fz, tq = tabled_forces(
        soils, ca, nodes, weights, values, filled, ca, sinkage_m, slip_ratio, slip_angle_rad,
        direction,
    )  # fmt: skip
    fx, fy, fz, tq = wa * fx, wa * fy, wa * fz, wa * tq
    for c, w in ((cb, wb), (cc, wc), (cd, wd)):
        if w > 0.0:
            gx, gy, gz, gt = tabled_forces(
                soils, c, nodes, weights, values, filled, c, sinkage_m, slip_ratio,
                slip_angle_rad, direction,
            )  # fmt: skip
            fx, fy, fz, tq = fx + w * gx, fy + w * gy, fz + w * gz, tq + w * gt
    return fx, fy, fz, tq


@numba.njit(cache=True, error_model="numpy", inline="always")
def motor_power_w(k: FloatArray, at: int, torque_nm: float, rate_rad_s: float) -> float:
    """Electrical power max(0, V·I) of one geared DC motor at joint torque and rate (no idle)."""
    n = k[at + M_N]
    eta = k[at + M_ETA]
    kt = k[at + M_KT]
    # the gear loses power in the direction the power flows
    tm = torque_nm / (n * eta) if torque_nm * rate_rad_s >= 0.0 else torque_nm * eta / n
    current = tm / kt
    volts = k[at + M_R] * current + kt * n * rate_rad_s
    return max(volts * current, 0.0)


#: Largest slip ratio a spinning wheel is given (1 − SPIN_EPS): keeps (1 − s)·tan β finite.
SPIN_EPS = 1e-3
#: With its rim or its hub below SLOW_FACTOR·low_speed_m_s a wheel's slip derivatives are
#: refreshed every step.
SLOW_FACTOR = 8.0
#: Cap of the implicit lateral damping coefficient (N·s/m per wheel).
SECANT_CAP = 1e6


@numba.njit(cache=True, error_model="numpy", inline="always")
def slip_regularised(
    wr: float, vx: float, vy: float, v_low: float
) -> tuple[float, float, float, float, float, float, float]:
    """(s, β, direction, fade φ, ∂s/∂(rω), ∂s/∂vx, ∂β/∂vy) of a wheel, robust at low speed.

    Above ``v_low`` and for 0 ≤ s < 1 − SPIN_EPS these equal
    :func:`roverpath.terramechanics.kinematics.slip_state`. The model's lateral shear
    displacement is jy = r(1 − s)(θf − θ) tan β = (vy/ω)(θf − θ): finite for a spinning wheel
    whatever vx. So a spinning wheel (rim faster than the hub, including the hub moving
    backwards) gets s = min(s, 1 − SPIN_EPS) and the slip angle that keeps (1 − s)·tan β =
    vy/(rω); below ``v_low`` in both speeds the denominators are held at ``v_low``.
    """
    dom = vx if abs(vx) >= abs(wr) else wr
    direction = 1.0 if dom >= 0.0 else -1.0
    wt = direction * wr
    ut = direction * vx
    if wt >= ut and wt >= v_low:  # driving (or spinning against the hub's travel)
        s = (wt - ut) / wt
        ds_dw, ds_du = ut / (wt * wt), -1.0 / wt
        if s > 1.0 - SPIN_EPS:
            s = 1.0 - SPIN_EPS
            ds_dw = ds_du = 0.0
        lateral_den = max(wt * (1.0 - s), v_low)
    elif ut > wt and ut >= v_low:  # braking
        s = (wt - ut) / ut
        ds_dw, ds_du = 1.0 / ut, -wt / (ut * ut)
        if s < -1.0:
            s = -1.0
            ds_dw = ds_du = 0.0
        lateral_den = ut
    else:  # both speeds below v_low: regularised
        s = min(max((wt - ut) / v_low, -1.0), 1.0 - SPIN_EPS)
        ds_dw, ds_du = 1.0 / v_low, -1.0 / v_low
        lateral_den = max(ut, v_low)
    beta_travel = math.atan(vy / lateral_den)
    cb = math.cos(beta_travel)
    db_dvy = direction * cb * cb / lateral_den
    fade = min(1.0, max(abs(wr), abs(vx)) / v_low)
    return s, direction * beta_travel, direction, fade, direction * ds_dw, direction * ds_du, db_dvy


@numba.njit(cache=True, error_model="numpy", inline="always")
def _inertia_entry(
    a0: float,
    a1: float,
    a2: float,
    b0: float,
    b1: float,
    b2: float,
    i0: float,
    i1: float,
    i2: float,
) -> float:
    """Entry (a, b) of R·diag(I)·Rᵀ from rows a and b of R, summed in the order c = 0, 1, 2."""
    acc = 0.0
    acc += a0 * i0 * b0
    acc += a1 * i1 * b1
    acc += a2 * i2 * b2
    return acc


@numba.njit(cache=True, error_model="numpy", inline="always")
def _solve6(A: FloatArray, b: FloatArray) -> None:
    """Solve A x = b in place (b becomes x) by Gaussian elimination with partial pivoting."""
    n = 6
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if p != c:
            for j in range(n):
                A[c, j], A[p, j] = A[p, j], A[c, j]
            b[c], b[p] = b[p], b[c]
        inv = 1.0 / A[c, c]
        for r in range(c + 1, n):
            f = A[r, c] * inv
            if f != 0.0:
                for j in range(c, n):
                    A[r, j] -= f * A[c, j]
                b[r] -= f * b[c]
    for c in range(n - 1, -1, -1):
        acc = b[c]
        for j in range(c + 1, n):
            acc -= A[c, j] * b[j]
        b[c] = acc / A[c, c]


@numba.njit(cache=True, error_model="numpy")
def step_kernel(
    k: FloatArray,
    soils: FloatArray,
    nodes: FloatArray,
    weights: FloatArray,
    dem: FloatArray,
    d: float,
    soil_classes: npt.NDArray[np.uint8],
    x: FloatArray,
    u: FloatArray,
    xo: FloatArray,
    diag: FloatArray,
) -> None:
    """One step from state ``x`` under control ``u`` into ``xo``; per-wheel values in ``diag``
    (the wheel model called directly, no force table)."""
    xs = np.empty((2, N_STATE))
    for a_ in range(N_STATE):
        xs[0, a_] = x[a_]
    values = np.zeros((soils.shape[0], 1, 1, 1, 4))
    filled = np.zeros((soils.shape[0], 1, 1, 1), dtype=np.uint8)
    A, gen = np.empty((6, 6)), np.empty(6)
    step_core(
        k, soils, nodes, weights, dem, d, soil_classes, values, filled, xs, 0, u, diag, A, gen
    )
    for a_ in range(N_STATE):
        xo[a_] = xs[1, a_]


@numba.njit(cache=True, error_model="numpy", inline="always")
def step_core(
    k: FloatArray,
    soils: FloatArray,
    nodes: FloatArray,
    weights: FloatArray,
    dem: FloatArray,
    d: float,
    soil_classes: npt.NDArray[np.uint8],
    values: FloatArray,
    filled: npt.NDArray[np.uint8],
    xs: FloatArray,
    cur: int,
    u: FloatArray,
    diag: FloatArray,
    A: FloatArray,
    gen: FloatArray,
) -> None:
    """:func:`step_kernel` on the two rows of ``xs`` (2, N_STATE): from row ``cur`` into row
    ``1 − cur``, with its work arrays given (``A`` float64[6, 6], ``gen`` float64[6], any
    contents): the run loop allocates them once instead of at every step, and indexes the
    state rows instead of making views of them (each view costs two atomic reference-count
    updates, which were a fifth of a step)."""
    nxt = 1 - cur
    dt = k[K_DT]
    m = k[K_MASS]
    g = k[K_GRAVITY]
    r = k[K_RADIUS]
    v_low = k[K_V_LOW]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_entries(
        xs[cur, S_Q], xs[cur, S_Q + 1], xs[cur, S_Q + 2], xs[cur, S_Q + 3]
    )
    px, py, pz = xs[cur, S_P], xs[cur, S_P + 1], xs[cur, S_P + 2]
    vx0, vy0, vz0 = xs[cur, S_V], xs[cur, S_V + 1], xs[cur, S_V + 2]
    wx0, wy0, wz0 = xs[cur, S_W], xs[cur, S_W + 1], xs[cur, S_W + 2]
    refresh = int(xs[cur, S_STEP]) % int(k[K_JAC_EVERY]) == 0
    # generalised force (F, M) and damping matrix of the linearly implicit step
    for a_ in range(6):
        gen[a_] = 0.0
    gen[2] = -m * g
    for a_ in range(6):
        for b_ in range(6):
            A[a_, b_] = 0.0
    for i in range(4):
        # --- steering servo: rate-limited position loop ---------------------------------------
        delta = xs[cur, S_STEER + i]
        rate_cmd = k[K_STEER_GAIN] * (u[C_STEER + i] - delta)
        rate_cmd = min(max(rate_cmd, -k[K_STEER_RATE]), k[K_STEER_RATE])
        delta_new = min(max(delta + dt * rate_cmd, -k[K_STEER_MAX]), k[K_STEER_MAX])
        rate_new = (delta_new - delta) / dt
        xs[nxt, S_STEER + i] = delta_new
        xs[nxt, S_STEER_RATE + i] = rate_new
        # --- hub, wheel heading and axle in the world ----------------------------------------
        hb0, hb1, hb2 = k[K_HUB + 3 * i], k[K_HUB + 3 * i + 1], k[K_HUB + 3 * i + 2]
        rx = r00 * hb0 + r01 * hb1 + r02 * hb2
        ry = r10 * hb0 + r11 * hb1 + r12 * hb2
        rz = r20 * hb0 + r21 * hb1 + r22 * hb2
        cd, sd = math.cos(delta), math.sin(delta)
        hx = r00 * cd + r01 * sd
        hy = r10 * cd + r11 * sd
        hz = r20 * cd + r21 * sd
        ax = -r00 * sd + r01 * cd
        ay = -r10 * sd + r11 * cd
        az = -r20 * sd + r21 * cd
        hubx, huby, hubz = px + rx, py + ry, pz + rz
        # --- terrain under the wheel: normal at the hub, lowest rim point, penetration --------
        nx, ny, nz = terrain_normal(dem, d, hubx, huby)
        na = nx * ax + ny * ay + nz * az
        ex, ey, ez = nx - na * ax, ny - na * ay, nz - na * az
        en = math.sqrt(ex * ex + ey * ey + ez * ez)
        cx, cy, cz = hubx - r * ex / en, huby - r * ey / en, hubz - r * ez / en
        zt = terrain_height(dem, d, cx, cy)
        h = (zt - cz) * nz
        mix = soil_mix_at(soil_classes, d, cx, cy)  # the soils under this wheel
        # --- velocities in the wheel's terrain frame ------------------------------------------
        c0, c1, c2 = _cross(wx0, wy0, wz0, rx, ry, rz)
        vhx, vhy, vhz = vx0 + c0, vy0 + c1, vz0 + c2
        hn = hx * nx + hy * ny + hz * nz
        xwx, xwy, xwz = hx - hn * nx, hy - hn * ny, hz - hn * nz
        xn = math.sqrt(xwx * xwx + xwy * xwy + xwz * xwz)
        xwx, xwy, xwz = xwx / xn, xwy / xn, xwz / xn
        ywx, ywy, ywz = _cross(nx, ny, nz, xwx, xwy, xwz)
        vxw = vhx * xwx + vhy * xwy + vhz * xwz
        vyw = vhx * ywx + vhy * ywy + vhz * ywz
        vnw = vhx * nx + vhy * ny + vhz * nz
        omega = xs[cur, S_SPIN + i]
        # --- wheel–soil forces (terramechanics) with damping and the low-speed fade ------------
        fx = fy = fz = tq = 0.0
        cxx = cyy = czz = dtdw = dfdw = dtdv = 0.0
        s = beta = 0.0
        j_fx = xs[cur, S_JAC + 3 * i]
        j_fy = xs[cur, S_JAC + 3 * i + 1]
        j_tq = xs[cur, S_JAC + 3 * i + 2]
        if h > 0.0:
            s, beta, direction, fade, ds_dw, ds_dvx, db_dvy = slip_regularised(
                r * omega, vxw, vyw, v_low
            )
            fx, fy, fz, tq = mixed_forces(
                soils, nodes, weights, values, filled, mix, h, s, beta, direction
            )
            # a wheel whose rim or hub is slow (starting, or spinning on a crawling hub)
            # refreshes its slip derivatives every step: there s = Δv/v and β = atan(v_y/…)
            # swing fast and a frozen derivative would under-damp the implicit step
            if refresh or min(abs(r * omega), abs(vxw)) < SLOW_FACTOR * v_low:
                s2 = s + k[K_DS] if s + k[K_DS] <= 1.0 else s - k[K_DS]
                fx2, _, _, tq2 = mixed_forces(
                    soils, nodes, weights, values, filled, mix, h, s2, beta, direction
                )
                b2 = beta + k[K_DB] if beta + k[K_DB] <= 0.5 * math.pi else beta - k[K_DB]
                _, fy3, _, _ = mixed_forces(
                    soils, nodes, weights, values, filled, mix, h, s, b2, direction
                )
                j_fx = (fx2 - fx) / (s2 - s)
                j_tq = (tq2 - tq) / (s2 - s)
                j_fy = (fy3 - fy) / (b2 - beta)
            blend_dvx = blend_dw = blend_fx_dw = blend_tq_dvx = 0.0
            wr = r * omega
            if wr * vxw < 0.0:
                # counter-rotation (wheel spinning against the hub's travel): blend the
                # spin-dominated branch (s = +1) and the travel-dominated one (s = −1)
                wa, wv = abs(wr), abs(vxw)
                wb = wv / (wa + wv)
                da = 1.0 if wr > 0.0 else -1.0
                fxa, fya, fza, tqa = fx, fy, fz, tq  # the spinning branch, as computed
                beta_b = -da * math.atan(vyw / wv)  # travelling with the hub, wheel "locked"
                fxb, fyb, fzb, tqb = mixed_forces(
                    soils, nodes, weights, values, filled, mix, h, -1.0, beta_b, -da
                )
                fx = (1.0 - wb) * fxa + wb * fxb
                fy = (1.0 - wb) * fya + wb * fyb
                fz = (1.0 - wb) * fza + wb * fzb
                tq = (1.0 - wb) * tqa + wb * tqb
                s = (1.0 - wb) * s - wb
                dwb = 1.0 / ((wa + wv) * (wa + wv))
                blend_dvx = (fxb - fxa) * dwb * wa * (1.0 if vxw > 0.0 else -1.0)
                blend_dw = (tqb - tqa) * dwb * (-wv) * r * da
                blend_fx_dw = (fxb - fxa) * dwb * (-wv) * r * da
                blend_tq_dvx = (tqb - tqa) * dwb * wa * (1.0 if vxw > 0.0 else -1.0)
            stick = (1.0 - fade) * k[K_C_STICK]
            fx = fade * fx - stick * vxw
            fy = fade * fy - stick * vyw
            tq = fade * tq
            fz = fz - k[K_C_NORMAL] * vnw
            czz = k[K_C_NORMAL]
            if fz < 0.0:
                fz = 0.0
                czz = 0.0
            cxx = max(0.0, -fade * (j_fx * ds_dvx + blend_dvx)) + stick
            # lateral: the larger of the tangent and the secant −Fy/vy, so that the bulldozing
            # term, which switches sign over 1° of slip angle like Coulomb friction, is
            # treated implicitly instead of chattering (capped to keep A well conditioned)
            secant = -fy * vyw / (vyw * vyw + 1e-18) if fy * vyw < 0.0 else 0.0
            cyy = min(max(0.0, -fade * j_fy * db_dvy, secant), SECANT_CAP) + stick
            dtdw = max(0.0, fade * (j_tq * ds_dw * r + blend_dw))
            # the cross terms of the wheel's slip: ∂Fx/∂ω (a faster wheel pulls harder) and
            # ∂T/∂v_x (a faster hub slips less, so the soil resists the wheel less)
            dfdw = fade * (j_fx * ds_dw * r + blend_fx_dw)
            dtdv = fade * (j_tq * ds_dvx + blend_tq_dvx)
            # longitudinal secants: where the slip saturates (clipped at ±1: a locked,
            # skidding or fully spinning wheel; or counter-rotating, the blend above) the pull
            # and the soil torque act like Coulomb friction against the rim's slip velocity
            # δ = rω − v_x, their tangent is 0 and an implicit step on it alone chattered
            # from one side to the other (a 2-cycle between ω = −0.6 and +1.75 rad/s at
            # 10 ms); the secants F/δ and T/δ treat them implicitly (as the lateral secant
            # does), in ω and v_x alike. Elsewhere the tangent is kept: a secant there
            # over-damps and biased the runs (0.22 % in energy at 10 ms against 0.03 %)
            saturated = (ds_dw == 0.0 and ds_dvx == 0.0) or wr * vxw < 0.0
            slip_v = r * omega - vxw if saturated else 0.0
            sec_f = fx * slip_v / (slip_v * slip_v + 1e-18) if fx * slip_v > 0.0 else 0.0
            if sec_f > cxx:
                cxx = min(sec_f, SECANT_CAP)
                dfdw = r * cxx
            sec_t = tq * slip_v / (slip_v * slip_v + 1e-18) if tq * slip_v > 0.0 else 0.0
            if r * sec_t > dtdw:
                dtdv = -min(sec_t, r * SECANT_CAP)
                dtdw = -r * dtdv
        else:
            h = 0.0
            j_fx = j_fy = j_tq = 0.0
        xs[nxt, S_JAC + 3 * i] = j_fx
        xs[nxt, S_JAC + 3 * i + 1] = j_fy
        xs[nxt, S_JAC + 3 * i + 2] = j_tq
        # --- drive joint: PI on the wheel rate, implicit in ω and coupled to the hub speed -----
        # J(ω' − ω)/dt = τ(ω') − T − ∂T/∂ω·(ω' − ω) − ∂T/∂v_x·Δv_x gives ω' = ω + Δω₀ +
        # κ_ω·Δv_x and τ = τ₀ + κ_τ·Δv_x, with Δv_x = g_xᵀΔu the change of the hub speed that
        # the chassis solve below finds; here Δω₀, τ₀ and the two slopes
        J = k[K_SPIN_J]
        tau_max = k[K_TAU_MAX]
        err = u[C_SPIN + i] - omega
        integ = xs[cur, S_INT + i]
        den = J / dt + k[K_KP] + dtdw
        d_omega = (k[K_KP] * err + integ - tq) / den
        tau = k[K_KP] * (err - d_omega) + integ
        kappa_w = -dtdv / den
        kappa_t = k[K_KP] * dtdv / den
        if tau > tau_max or tau < -tau_max:
            tau = tau_max if tau > 0.0 else -tau_max
            den = J / dt + dtdw
            d_omega = (tau - tq) / den
            kappa_w = -dtdv / den
            kappa_t = 0.0
        if u[C_SPIN + i] == 0.0:
            # parked: the wheel is braked, the brake holds whatever the soil and inertia need;
            # the PI integrator tracks that torque, so releasing the brake is bumpless
            d_omega = -omega
            tau = tq - J * omega / dt
            integ = min(max(tau, -tau_max), tau_max)
            kappa_w = kappa_t = 0.0
        xs[nxt, S_SPIN + i] = omega + d_omega  # ω + Δω₀; + κ_ω·Δv_x after the solve
        xs[nxt, S_INT + i] = integ  # updated after the solve
        diag[D_KAPPA_SPIN, i] = kappa_w
        diag[D_KAPPA_TORQUE, i] = kappa_t
        # --- steering torque: joint inertia plus the soil's scrub torque ----------------------
        scrub = 0.0  # tanh(0) = 0: a wheel whose steering is still has no scrub
        if rate_new != 0.0:
            tan_phi = soil_value(soils, mix, P_TAN_PHI)
            scrub = tan_phi * fz * k[K_WIDTH] / 4.0 * math.tanh(rate_new / k[K_SCRUB_RATE])
        steer_torque = k[K_STEER_J] * (rate_new - xs[cur, S_STEER_RATE + i]) / dt + scrub
        # --- forces and moments on the chassis -----------------------------------------------
        # the drawbar pull at the new wheel rate: Fx + ∂Fx/∂ω·Δω₀ now, and its κ_ω·Δv_x part
        # in the matrix (the x damping below)
        fx_new = fx + dfdw * d_omega
        fhx = fx_new * xwx + fz * nx
        fhy = fx_new * xwy + fz * ny
        fhz = fx_new * xwz + fz * nz
        flx, fly, flz = fy * ywx, fy * ywy, fy * ywz
        gen[0] += fhx + flx
        gen[1] += fhy + fly
        gen[2] += fhz + flz
        m0, m1, m2 = _cross(rx, ry, rz, fhx, fhy, fhz)
        l0, l1, l2 = _cross(cx - px, cy - py, cz - pz, flx, fly, flz)
        gen[3] += m0 + l0 - tau * ax - scrub * nx
        gen[4] += m1 + l1 - tau * ay - scrub * ny
        gen[5] += m2 + l2 - tau * az - scrub * nz
        # damping Σ c·e eᵀ over e = x_w, y_w, n, mapped to (v, ω) through g = (e, r × e); along
        # x_w the hub's damping in series with the wheel's spin, c_x − ∂Fx/∂ω·κ_ω (never
        # below zero), and the drive torque's change κ_τ·Δv_x acting on the chassis through
        # its reaction −τ·a
        cxx_eff = max(0.0, cxx - dfdw * kappa_w)
        q0, q1, q2 = _cross(rx, ry, rz, xwx, xwy, xwz)
        diag[D_GX, i], diag[D_GX + 1, i], diag[D_GX + 2, i] = xwx, xwy, xwz
        diag[D_GX + 3, i], diag[D_GX + 4, i], diag[D_GX + 5, i] = q0, q1, q2
        if kappa_t != 0.0:
            gx = (xwx, xwy, xwz, q0, q1, q2)
            for b_ in range(6):
                cb = dt * kappa_t * gx[b_]
                A[3, b_] += cb * ax
                A[4, b_] += cb * ay
                A[5, b_] += cb * az
        for kk in range(3):
            if kk == 0:
                cc, e0, e1, e2 = cxx_eff, xwx, xwy, xwz
            elif kk == 1:
                cc, e0, e1, e2 = cyy, ywx, ywy, ywz
            else:
                cc, e0, e1, e2 = czz, nx, ny, nz
            if cc == 0.0:
                continue
            q0, q1, q2 = _cross(rx, ry, rz, e0, e1, e2)
            gv = (e0, e1, e2, q0, q1, q2)
            for a_ in range(6):
                ca = dt * cc * gv[a_]
                for b_ in range(6):
                    A[a_, b_] += ca * gv[b_]
        # --- per-wheel diagnostics --------------------------------------------------------------
        diag[D_SINKAGE, i] = h
        diag[D_SLIP, i] = s
        diag[D_SLIP_ANGLE, i] = beta
        diag[D_FZ, i] = fz
        diag[D_FX, i] = fx
        diag[D_FY, i] = fy
        diag[D_TORQUE, i] = tau  # τ₀; + κ_τ·Δv_x after the solve
        diag[D_STEER_TORQUE, i] = steer_torque
        diag[D_STEER_POWER, i] = motor_power_w(k, K_STEER_MOTOR, steer_torque, rate_new)
        diag[D_CONTACT, i] = 1.0 if h > 0.0 else 0.0
    # --- chassis: inertia in the world, gyroscopic moment, linearly implicit solve -----------
    i0, i1, i2 = k[K_IXX], k[K_IYY], k[K_IZZ]
    iw00 = _inertia_entry(r00, r01, r02, r00, r01, r02, i0, i1, i2)
    iw01 = _inertia_entry(r00, r01, r02, r10, r11, r12, i0, i1, i2)
    iw02 = _inertia_entry(r00, r01, r02, r20, r21, r22, i0, i1, i2)
    iw10 = _inertia_entry(r10, r11, r12, r00, r01, r02, i0, i1, i2)
    iw11 = _inertia_entry(r10, r11, r12, r10, r11, r12, i0, i1, i2)
    iw12 = _inertia_entry(r10, r11, r12, r20, r21, r22, i0, i1, i2)
    iw20 = _inertia_entry(r20, r21, r22, r00, r01, r02, i0, i1, i2)
    iw21 = _inertia_entry(r20, r21, r22, r10, r11, r12, i0, i1, i2)
    iw22 = _inertia_entry(r20, r21, r22, r20, r21, r22, i0, i1, i2)
    Lx = iw00 * wx0 + iw01 * wy0 + iw02 * wz0
    Ly = iw10 * wx0 + iw11 * wy0 + iw12 * wz0
    Lz = iw20 * wx0 + iw21 * wy0 + iw22 * wz0
    g0, g1, g2 = _cross(wx0, wy0, wz0, Lx, Ly, Lz)
    gen[3] -= g0
    gen[4] -= g1
    gen[5] -= g2
    for a_ in range(3):
        A[a_, a_] += m
    A[3, 3] += iw00
    A[3, 4] += iw01
    A[3, 5] += iw02
    A[4, 3] += iw10
    A[4, 4] += iw11
    A[4, 5] += iw12
    A[5, 3] += iw20
    A[5, 4] += iw21
    A[5, 5] += iw22
    for a_ in range(6):
        gen[a_] *= dt
    _solve6(A, gen)
    # --- drive joints at the solved hub speeds: ω' = ω + Δω₀ + κ_ω·Δv_x, τ = τ₀ + κ_τ·Δv_x ----
    tau_max = k[K_TAU_MAX]
    for i in range(4):
        dvx = 0.0
        for a_ in range(6):
            dvx += diag[D_GX + a_, i] * gen[a_]
        omega_new = xs[nxt, S_SPIN + i] + diag[D_KAPPA_SPIN, i] * dvx
        tau = diag[D_TORQUE, i] + diag[D_KAPPA_TORQUE, i] * dvx
        integ_new = xs[nxt, S_INT + i] + k[K_KI] * (u[C_SPIN + i] - omega_new) * dt
        xs[nxt, S_SPIN + i] = omega_new
        xs[nxt, S_INT + i] = min(max(integ_new, -tau_max), tau_max)
        diag[D_TORQUE, i] = tau
        diag[D_POWER, i] = motor_power_w(k, K_DRIVE_MOTOR, tau, omega_new)
    # --- integrate: velocities first, then positions with the new velocities ----------------
    vx1, vy1, vz1 = vx0 + gen[0], vy0 + gen[1], vz0 + gen[2]
    wx1, wy1, wz1 = wx0 + gen[3], wy0 + gen[4], wz0 + gen[5]
    xs[nxt, S_V], xs[nxt, S_V + 1], xs[nxt, S_V + 2] = vx1, vy1, vz1
    xs[nxt, S_W], xs[nxt, S_W + 1], xs[nxt, S_W + 2] = wx1, wy1, wz1
    xs[nxt, S_P], xs[nxt, S_P + 1], xs[nxt, S_P + 2] = px + dt * vx1, py + dt * vy1, pz + dt * vz1
    wn = math.sqrt(wx1 * wx1 + wy1 * wy1 + wz1 * wz1)
    half = 0.5 * wn * dt
    if wn > 0.0:
        sc = math.sin(half) / wn
        dw, dx_, dy_, dz_ = math.cos(half), wx1 * sc, wy1 * sc, wz1 * sc
    else:
        dw, dx_, dy_, dz_ = 1.0, 0.0, 0.0, 0.0
    qw, qx, qy, qz = xs[cur, S_Q], xs[cur, S_Q + 1], xs[cur, S_Q + 2], xs[cur, S_Q + 3]
    nw = dw * qw - dx_ * qx - dy_ * qy - dz_ * qz
    nxq = dw * qx + dx_ * qw + dy_ * qz - dz_ * qy
    nyq = dw * qy - dx_ * qz + dy_ * qw + dz_ * qx
    nzq = dw * qz + dx_ * qy - dy_ * qx + dz_ * qw
    qn = math.sqrt(nw * nw + nxq * nxq + nyq * nyq + nzq * nzq)
    xs[nxt, S_Q], xs[nxt, S_Q + 1], xs[nxt, S_Q + 2], xs[nxt, S_Q + 3] = (
        nw / qn,
        nxq / qn,
        nyq / qn,
        nzq / qn,
    )
    xs[nxt, S_TIME] = xs[cur, S_TIME] + dt
    xs[nxt, S_STEP] = xs[cur, S_STEP] + 1.0


# --- path follower -----------------------------------------------------------------------------
@numba.njit(cache=True, error_model="numpy", inline="always")
def nearest_on_path(
    path: FloatArray, cum: FloatArray, x: float, y: float, hint: int
) -> tuple[int, float, float]:
    """(segment, progress along the path m, signed cross-track error m, + left) near ``hint``.

    Behind the start the first segment extends (progress negative); the last one does not
    extend past the goal: progress never exceeds the path's length, and past the goal the
    cross-track error is the distance to the goal (signed by the side of the last segment).
    """
    n = path.shape[0]
    lo = max(0, hint - 10)
    hi = min(n - 2, hint + 30)
    best, best_d2, best_t = lo, 1e300, 0.0
    for j in range(lo, hi + 1):
        sx, sy = path[j + 1, 0] - path[j, 0], path[j + 1, 1] - path[j, 1]
        ll = sx * sx + sy * sy
        dot = (x - path[j, 0]) * sx + (y - path[j, 1]) * sy
        # t = clip(dot/ll, 0, 1); the first segment extends behind the start (progress
        # negative), none past the goal. Most segments of the window lie wholly behind or
        # ahead of the point, clipped to 1 or 0: those skip the division (same t, bit for bit:
        # dot ≥ ll gives dot/ll ≥ 1, and dot ≤ 0 gives dot/ll ≤ 0)
        if ll == 0.0 or (dot <= 0.0 and j > 0):
            t = 0.0
        elif dot >= ll:
            t = 1.0
        else:
            t = min(max(dot / ll, 0.0 if j > 0 else -1e9), 1.0)
        qx, qy = path[j, 0] + t * sx - x, path[j, 1] + t * sy - y
        d2 = qx * qx + qy * qy
        if d2 < best_d2:
            best, best_d2, best_t = j, d2, t
    sx, sy = path[best + 1, 0] - path[best, 0], path[best + 1, 1] - path[best, 1]
    side = sx * (y - path[best, 1]) - sy * (x - path[best, 0])
    xte = math.sqrt(best_d2) * (1.0 if side >= 0.0 else -1.0)
    progress = cum[best] + best_t * (cum[best + 1] - cum[best])
    return best, progress, xte


@numba.njit(cache=True, error_model="numpy", inline="always")
def goal_outcome(
    k: FloatArray, goal_distance_m: float, closest_m: float, progress_m: float, length_m: float
) -> int:
    """Whether the goal is reached (``OutcomeParams``): ``GOAL_WITHIN`` the tolerance, or
    ``GOAL_PASSED`` in the final approach (less than the look-ahead of path left) with the
    closest approach so far (``closest_m``, this step's distance included) within the arrival
    radius and the distance risen the arrival rise above it; else ``GOAL_NOT_YET``."""
    if goal_distance_m < k[K_GOAL_TOL]:
        return GOAL_WITHIN
    if (
        progress_m + k[K_LOOKAHEAD] >= length_m
        and closest_m <= k[K_ARRIVAL_RADIUS]
        and goal_distance_m > closest_m + k[K_ARRIVAL_RISE]
    ):
        return GOAL_PASSED
    return GOAL_NOT_YET


@numba.njit(cache=True, error_model="numpy", inline="always")
def point_at(path: FloatArray, cum: FloatArray, s: float, hint: int) -> tuple[float, float]:
    """The path's (x, y) at arc length s (the goal beyond the end)."""
    n = path.shape[0]
    if s >= cum[n - 1]:
        return path[n - 1, 0], path[n - 1, 1]
    j = max(hint, 0)
    while j < n - 2 and cum[j + 1] < s:
        j += 1
    seg = cum[j + 1] - cum[j]
    t = 0.0 if seg == 0.0 else (s - cum[j]) / seg
    return path[j, 0] + t * (path[j + 1, 0] - path[j, 0]), path[j, 1] + t * (
        path[j + 1, 1] - path[j, 1]
    )


@numba.njit(cache=True, error_model="numpy", inline="always")
def pure_pursuit(
    k: FloatArray,
    px: float,
    py: float,
    yaw: float,
    tx: float,
    ty: float,
    v_base: float,
    u: FloatArray,
) -> float:
    """Fill the control ``u`` for pure pursuit of target (tx, ty) with symmetric 4-wheel steering.

    Curvature κ = 2·l_y/L² of the target in the yaw-aligned frame, clipped to ±κ_max. The turn
    centre lies on the body's lateral axis, so wheel i at (x_i, y_i) steers to
    atan2(κ x_i, 1 − κ y_i) and rolls at v·√((κ x_i)² + (1 − κ y_i)²)/r. Returns κ.
    """
    dx, dy = tx - px, ty - py
    c, s = math.cos(yaw), math.sin(yaw)
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    l2 = max(lx * lx + ly * ly, 1e-6)
    kappa = 2.0 * ly / l2
    kmax = k[K_KAPPA_MAX]
    kappa = min(max(kappa, -kmax), kmax)
    for i in range(4):
        xi, yi = k[K_HUB + 3 * i], k[K_HUB + 3 * i + 1]
        u[C_STEER + i] = math.atan2(kappa * xi, 1.0 - kappa * yi)
        u[C_SPIN + i] = (
            v_base * math.sqrt((kappa * xi) ** 2 + (1.0 - kappa * yi) ** 2) / k[K_RADIUS]
        )
    return kappa


# --- the run, in slices ------------------------------------------------------------------------
# A run's loop state between slices (:func:`run_slice`): the two state buffers, the controls,
# the last step's diagnostics, the stuck-detector ring, the low-pass filters, and these scalars.
F_NEXT_RING_T, F_SPEED_INT, F_ENERGY, F_LENGTH, F_NEXT_OUT, F_PROGRESS, F_XTE = range(7)
F_CLOSEST_GOAL = 7
N_CARRY_F = 8
I_RING_COUNT, I_HINT, I_STATUS, I_ROWS, I_STEP = range(5)
N_CARRY_I = 5


@numba.njit(cache=True, error_model="numpy", nogil=True)
def run_start(
    k: FloatArray,
    x0: FloatArray,
    summary: FloatArray,
) -> tuple[
    FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, npt.NDArray[np.int64]
]:
    """The loop state of a run that has not started: (xs, u, diag, ring, filt, fs, ints).

    ``xs`` (2, N_STATE) holds the current state in row 0 and the step's scratch in row 1;
    ``filt`` (2, 4) the slip and slip-angle low-pass values; ``fs``/``ints`` the ``F_*``/``I_*``
    scalars. ``summary`` is cleared.
    """
    xs = np.empty((2, N_STATE))
    for a_ in range(N_STATE):
        xs[0, a_] = x0[a_]
        xs[1, a_] = x0[a_]
    u = np.zeros(N_CONTROL)
    diag = np.zeros((N_DIAG, 4))
    ring = np.zeros(int(k[K_STUCK_WIN]) + 1)
    filt = np.zeros((2, 4))
    fs = np.zeros(N_CARRY_F)
    ints = np.zeros(N_CARRY_I, dtype=np.int64)
    ints[I_STATUS] = RUNNING
    fs[F_CLOSEST_GOAL] = 1e300
    for a_ in range(N_SUMMARY):
        summary[a_] = 0.0
    return xs, u, diag, ring, filt, fs, ints


@numba.njit(cache=True, error_model="numpy", nogil=True)
def run_slice(
    k: FloatArray,
    soils: FloatArray,
    nodes: FloatArray,
    weights: FloatArray,
    dem: FloatArray,
    d: float,
    soil_classes: npt.NDArray[np.uint8],
    values: FloatArray,
    filled: npt.NDArray[np.uint8],
    path: FloatArray,
    cum: FloatArray,
    max_drive_s: float,
    series: FloatArray,
    summary: FloatArray,
    xs: FloatArray,
    u: FloatArray,
    diag: FloatArray,
    ring: FloatArray,
    filt: FloatArray,
    fs: FloatArray,
    ints: npt.NDArray[np.int64],
    max_steps: int,
) -> int:
    """Run at most ``max_steps`` steps of a run from the loop state :func:`run_start` made
    (updated in place); the status (``RUNNING`` while the run goes on).

    The steps are those of one uninterrupted run whatever the slicing: every value the loop
    carries from one step to the next is in the state arrays, so a run in slices gives the
    same numbers, bit for bit, as a run in one call.
    """
    # every array of the loop borrowed: the caller holds the arguments, and the two work
    # arrays are used again after the loop (borrowed, above)
    k, soils, nodes, weights = borrowed(k), borrowed(soils), borrowed(nodes), borrowed(weights)
    dem, soil_classes = borrowed(dem), borrowed(soil_classes)
    values, filled, path, cum = borrowed(values), borrowed(filled), borrowed(path), borrowed(cum)
    series, summary, xs, u = borrowed(series), borrowed(summary), borrowed(xs), borrowed(u)
    diag, ring, filt = borrowed(diag), borrowed(ring), borrowed(filt)
    fs, ints = borrowed(fs), borrowed(ints)
    work_A, work_gen = np.empty((6, 6)), np.empty(6)
    A, gen = borrowed(work_A), borrowed(work_gen)
    dt = k[K_DT]
    settle = k[K_SETTLE]
    cur = 0  # the row of xs holding the current state
    goal_x, goal_y = path[path.shape[0] - 1, 0], path[path.shape[0] - 1, 1]
    total_len = cum[cum.shape[0] - 1]
    idle = 4.0 * (k[K_DRIVE_MOTOR + M_IDLE] + k[K_STEER_MOTOR + M_IDLE])
    n_ring = ring.shape[0]
    s_filt = filt[0]
    b_filt = filt[1]
    next_ring_t = fs[F_NEXT_RING_T]
    speed_int = fs[F_SPEED_INT]
    energy = fs[F_ENERGY]
    length = fs[F_LENGTH]
    next_out = fs[F_NEXT_OUT]
    progress = fs[F_PROGRESS]
    xte = fs[F_XTE]
    closest = fs[F_CLOSEST_GOAL]
    ring_count = ints[I_RING_COUNT]
    hint = ints[I_HINT]
    status = ints[I_STATUS]
    rows = ints[I_ROWS]
    step = ints[I_STEP]
    alpha = dt / (k[K_INDEX_TAU] + dt)
    n_steps_settle = round(settle / dt)
    control_every = max(1, round(k[K_CONTROL_DT] / dt))
    last_step = step + max_steps
    while status == RUNNING and step < last_step:
        t_drive = (step - n_steps_settle) * dt
        # --- path follower (at the control rate) ------------------------------------------------
        control_tick = step % control_every == 0
        if control_tick:
            hint, progress, xte = nearest_on_path(path, cum, xs[cur, S_P], xs[cur, S_P + 1], hint)
        if control_tick and t_drive < 0.0:
            for i in range(4):
                u[C_SPIN + i] = 0.0
                u[C_STEER + i] = 0.0
        elif control_tick:
            e = rotation_entries(xs[cur, S_Q], xs[cur, S_Q + 1], xs[cur, S_Q + 2], xs[cur, S_Q + 3])
            roll, pitch, yaw = euler_from_entries(e[0], e[3], e[6], e[7], e[8])
            v_ref = k[K_SPEED] * min(1.0, (t_drive + dt) / k[K_RAMP])
            hx, hy, hz = e[0], e[3], e[6]
            v_meas = xs[cur, S_V] * hx + xs[cur, S_V + 1] * hy + xs[cur, S_V + 2] * hz
            e_v = v_ref - v_meas
            speed_int += k[K_SPEED_KI] * e_v * dt * control_every
            speed_int = min(max(speed_int, -0.5 * k[K_SPEED]), 2.0 * k[K_SPEED])
            v_base = min(max(v_ref + k[K_SPEED_KP] * e_v + speed_int, 0.0), 3.0 * k[K_SPEED])
            tx, ty = point_at(path, cum, progress + k[K_LOOKAHEAD], hint)
            pure_pursuit(k, xs[cur, S_P], xs[cur, S_P + 1], yaw, tx, ty, v_base, u)
        # --- one step of the dynamics -----------------------------------------------------------
        step_core(
            k, soils, nodes, weights, dem, d, soil_classes, values, filled, xs, cur, u, diag, A, gen
        )
        step += 1
        ok = True
        for a_ in range(N_STATE):
            if not math.isfinite(xs[1 - cur, a_]):
                ok = False
        if not ok:
            status = FAILED
            summary[U_T_EVENT] = t_drive
            break
        cur = 1 - cur
        if t_drive < 0.0:
            continue
        t_now = t_drive + dt
        # --- energy, distance, indices ------------------------------------------------------------
        power = idle
        for i in range(4):
            power += diag[D_POWER, i] + diag[D_STEER_POWER, i]
        energy += power * dt
        sp = math.sqrt(xs[cur, S_V] ** 2 + xs[cur, S_V + 1] ** 2 + xs[cur, S_V + 2] ** 2)
        length += sp * dt
        e = rotation_entries(xs[cur, S_Q], xs[cur, S_Q + 1], xs[cur, S_Q + 2], xs[cur, S_Q + 3])
        roll, pitch, yaw = euler_from_entries(e[0], e[3], e[6], e[7], e[8])
        # the low-pass starts from the raw value when the index window opens, so its maxima
        # never exceed the raw ones over the window
        start_window = t_now >= k[K_INDEX_DELAY] and t_now - dt < k[K_INDEX_DELAY]
        for i in range(4):
            if start_window:
                s_filt[i] = diag[D_SLIP, i]
                b_filt[i] = diag[D_SLIP_ANGLE, i]
            elif diag[D_FZ, i] > k[K_LOADED]:
                s_filt[i] += alpha * (diag[D_SLIP, i] - s_filt[i])
                b_filt[i] += alpha * (diag[D_SLIP_ANGLE, i] - b_filt[i])
        if t_now >= k[K_INDEX_DELAY]:
            if abs(roll) > summary[U_MAX_ROLL]:
                summary[U_MAX_ROLL] = abs(roll)
                summary[U_T_MAX_ROLL] = t_now
            if abs(pitch) > summary[U_MAX_PITCH]:
                summary[U_MAX_PITCH] = abs(pitch)
                summary[U_T_MAX_PITCH] = t_now
            summary[U_MAX_XTE] = max(summary[U_MAX_XTE], abs(xte))
            for i in range(4):
                if diag[D_FZ, i] > k[K_LOADED]:
                    summary[U_MAX_SLIP] = max(summary[U_MAX_SLIP], s_filt[i])
                    summary[U_MAX_BETA] = max(summary[U_MAX_BETA], abs(b_filt[i]))
                    summary[U_RAW_MAX_SLIP] = max(summary[U_RAW_MAX_SLIP], diag[D_SLIP, i])
                    summary[U_RAW_MAX_BETA] = max(
                        summary[U_RAW_MAX_BETA], abs(diag[D_SLIP_ANGLE, i])
                    )
        # --- outcomes ---------------------------------------------------------------------------
        gx, gy = xs[cur, S_P] - goal_x, xs[cur, S_P + 1] - goal_y
        goal_dist = math.sqrt(gx * gx + gy * gy)
        closest = min(closest, goal_dist)
        goal = goal_outcome(k, goal_dist, closest, progress, total_len)
        if abs(roll) > k[K_ROLL_LIM] or abs(pitch) > k[K_PITCH_LIM]:
            status = ROLLOVER
            over_roll = abs(roll) > k[K_ROLL_LIM]
            summary[U_DETAIL] = roll if over_roll else pitch
            summary[U_ROLLOVER_AXIS] = 0.0 if over_roll else 1.0
        elif goal != GOAL_NOT_YET:
            status = REACHED
            summary[U_DETAIL] = goal_dist if goal == GOAL_WITHIN else closest
            summary[U_REACH_RULE] = goal
        elif abs(xte) > k[K_MAX_XTE]:
            status = DEVIATED
            summary[U_DETAIL] = xte
        elif t_now >= max_drive_s:
            status = TIMEOUT
            summary[U_DETAIL] = total_len - progress
        if t_now >= next_ring_t:
            ring[ring_count % n_ring] = progress
            ring_count += 1
            next_ring_t += 1.0
            if status == RUNNING and ring_count >= n_ring:
                gained = progress - ring[ring_count % n_ring]
                if gained < k[K_STUCK_MIN]:
                    status = STUCK
                    summary[U_DETAIL] = gained
        # --- recorder -----------------------------------------------------------------------------
        if (t_now >= next_out - 0.5 * dt or status != RUNNING) and rows < series.shape[0]:
            series[rows, X_T] = t_now
            series[rows, X_X], series[rows, X_Y], series[rows, X_Z] = (
                xs[cur, S_P],
                xs[cur, S_P + 1],
                xs[cur, S_P + 2],
            )
            series[rows, X_ROLL] = math.degrees(roll)
            series[rows, X_PITCH] = math.degrees(pitch)
            series[rows, X_YAW] = math.degrees(yaw)
            series[rows, X_SPEED] = sp
            series[rows, X_PROGRESS] = progress
            series[rows, X_XTE] = xte
            for i in range(4):
                series[rows, X_SLIP + i] = diag[D_SLIP, i]
                series[rows, X_BETA + i] = math.degrees(diag[D_SLIP_ANGLE, i])
                series[rows, X_SINK + i] = diag[D_SINKAGE, i]
                series[rows, X_TORQUE + i] = diag[D_TORQUE, i]
                series[rows, X_DPOW + i] = diag[D_POWER, i] + k[K_DRIVE_MOTOR + M_IDLE]
                series[rows, X_STEER + i] = math.degrees(xs[cur, S_STEER + i])
                series[rows, X_SPOW + i] = diag[D_STEER_POWER, i] + k[K_STEER_MOTOR + M_IDLE]
                series[rows, X_FZ + i] = diag[D_FZ, i]
            series[rows, X_POWER] = power
            series[rows, X_ENERGY] = energy / 3600.0
            rows += 1
            next_out += k[K_OUT_DT]
        if status != RUNNING:
            summary[U_T_EVENT] = t_now
            # the attitude at the outcome counts even before the index window opens (a
            # rollover in the first seconds must not report 0°)
            if abs(roll) > summary[U_MAX_ROLL]:
                summary[U_MAX_ROLL] = abs(roll)
                summary[U_T_MAX_ROLL] = t_now
            if abs(pitch) > summary[U_MAX_PITCH]:
                summary[U_MAX_PITCH] = abs(pitch)
                summary[U_T_MAX_PITCH] = t_now
    work_A[0, 0] = work_gen[0] = 0.0  # the work arrays live until here
    if cur == 1:  # the current state back into row 0
        for a_ in range(N_STATE):
            tmp = xs[0, a_]
            xs[0, a_] = xs[1, a_]
            xs[1, a_] = tmp
    fs[F_NEXT_RING_T] = next_ring_t
    fs[F_SPEED_INT] = speed_int
    fs[F_ENERGY] = energy
    fs[F_LENGTH] = length
    fs[F_NEXT_OUT] = next_out
    fs[F_PROGRESS] = progress
    fs[F_XTE] = xte
    fs[F_CLOSEST_GOAL] = closest
    ints[I_RING_COUNT] = ring_count
    ints[I_HINT] = hint
    ints[I_STATUS] = status
    ints[I_ROWS] = rows
    ints[I_STEP] = step
    return status


@numba.njit(cache=True, error_model="numpy", nogil=True)
def run_finish(
    xs: FloatArray,
    fs: FloatArray,
    ints: npt.NDArray[np.int64],
    summary: FloatArray,
    final_state: FloatArray,
) -> int:
    """Fill the summary's end values and ``final_state`` of a finished run; its row count."""
    summary[U_STATUS] = ints[I_STATUS]
    summary[U_X], summary[U_Y], summary[U_Z] = xs[0, S_P], xs[0, S_P + 1], xs[0, S_P + 2]
    summary[U_PROGRESS] = fs[F_PROGRESS]
    summary[U_CROSS_TRACK] = fs[F_XTE]
    summary[U_ENERGY_J] = fs[F_ENERGY]
    summary[U_LENGTH] = fs[F_LENGTH]
    summary[U_CLOSEST_GOAL] = fs[F_CLOSEST_GOAL] if fs[F_CLOSEST_GOAL] < 1e300 else -1.0
    for a_ in range(N_STATE):
        final_state[a_] = xs[0, a_]
    return int(ints[I_ROWS])


@numba.njit(cache=True, error_model="numpy", nogil=True)
def run_kernel(
    k: FloatArray,
    soils: FloatArray,
    nodes: FloatArray,
    weights: FloatArray,
    dem: FloatArray,
    d: float,
    soil_classes: npt.NDArray[np.uint8],
    values: FloatArray,
    filled: npt.NDArray[np.uint8],
    path: FloatArray,
    cum: FloatArray,
    x0: FloatArray,
    max_drive_s: float,
    series: FloatArray,
    summary: FloatArray,
    final_state: FloatArray,
) -> int:
    """Settle, then follow ``path`` until an outcome; returns the number of recorded rows.

    ``series`` (rows, N_SERIES) receives the samples every K_OUT_DT of driving time (t = 0 when
    the drive starts), ``summary`` (N_SUMMARY) the outcome and the index values. The whole run
    in one call: :func:`run_start`, :func:`run_slice` until an outcome, :func:`run_finish`.
    """
    xs, u, diag, ring, filt, fs, ints = run_start(k, x0, summary)
    while (
        run_slice(
            k,
            soils,
            nodes,
            weights,
            dem,
            d,
            soil_classes,
            values,
            filled,
            path,
            cum,
            max_drive_s,
            series,
            summary,
            xs,
            u,
            diag,
            ring,
            filt,
            fs,
            ints,
            1 << 62,
        )
        == RUNNING
    ):
        pass
    return run_finish(xs, fs, ints, summary, final_state)
