"""Tabulated wheel–soil forces: the compiled model read from a grid, filled as it is needed.

The simulation calls the wheel–soil model four to five times per wheel and step (the forces,
and every few steps the finite-difference slip derivatives); each call of the compiled model of
:mod:`roverpath.terramechanics.fast` integrates the contact patch with an exp, a pow and a
sin/cos per node, which is most of a run's time. This module replaces the call by trilinear
interpolation in a table of that same model's values (Fx, Fy, Fz, T) over the model's three
inputs:

* sinkage h through a = √(h/h_max), h_max = :data:`SINKAGE_MAX_FRACTION`·r, on
  :data:`N_SINK` evenly spaced nodes: the forces grow like powers of θf ≈ √(2h/r), so they are
  smooth in a where they are not in h (and a = 0 is the no-contact node, all forces 0);
* slip ratio s on :data:`N_SLIP` evenly spaced nodes over [:data:`SLIP_MIN`, 1];
* travel-frame slip angle |βt| through u = asinh(|βt|/β_ramp) (β_ramp the model's bulldozing
  ramp, 1° by default) with :data:`RAMP_DIVISIONS` steps up to the end of the ramp, so that the
  kink of the ramp ρ(β) = clip(β/β_ramp, −1, 1) lies on a node and the steep part of Fy near
  β = 0 has fine nodes; :data:`N_SLIP_ANGLE` nodes, up to β_ramp·sinh((N − 1)·Δu) (30.6° at the
  default ramp).

Exact symmetries reduce the table to one direction and βt ≥ 0: the model runs in the travel
frame (its ``direction`` d flips Fx and T and mirrors βt), and its Fx, Fz and T are even in βt
while Fy is odd (κ and kx, ky depend on |βt|, tan βt and ρ(βt) are odd). So
F(h, s, β, d) = (d·Fx, sign(βt)·Fy, Fz, d·T) at (h, s, |βt|, +1) with βt = d·β, exactly.

Outside the table's domain (sinkage above h_max, slip below :data:`SLIP_MIN` — the braking and
locked-wheel corner where κ = 1/(1 + s) makes Fy a step in β — or slip angle past the last
node) the call goes to the compiled model itself: the table only ever stands in for it where
it is known to be close.

The nodes are computed on first use (a run touches a few thousand of the table's 129 311
nodes, see docs/terramechanics.md) with :func:`~roverpath.terramechanics.fast.
wheel_forces_kernel`, and kept in the arrays the caller passes. A node's value depends only
on the soil, the wheel and the node, never on the order in which the nodes are filled, so a run
gives the same numbers, bit for bit, with a fresh table or one that earlier runs of the same
soil filled.

Error bound (tests/terramechanics/test_force_table.py, docs/terramechanics.md): over the
domain, every force within 1 % of the force scale max(W, |Fz|) (W = 64.68 N, the static load of
a wheel of the default rover; Fz the model's normal force there) and the torque within 1 % of
that scale times r, against the compiled model with the same Gauss points. The error is the
trilinear one, (Δ²/8)·|∂²F| per coordinate; measured, it is at most 0.1 % on the lunar presets
and the dry sand and 0.57 % on LETE sand, whose 1.7 mm static sinkage lies where the √h grid
is coarsest relative to h.

Use it from numba code: :func:`tables_for` gives the arrays for the rows of a soil table (kept
in this thread's memory for the next run on the same soils, :data:`CACHE_SIZE` soil tables at
most; :func:`new_tables` makes fresh ones, :func:`direct_tables` ones that send every call to
the compiled model), and :func:`tabled_wheel_forces` is a drop-in for ``wheel_forces_kernel``
with the table's row. The cache is per thread because a table is filled while it is read:
two runs in two threads never share one.

Reference: G. Ishigami, A. Miwa, K. Nagatani, K. Yoshida, "Terramechanics-Based Model for
Steering Maneuver of Planetary Exploration Rovers on Loose Soil", J. Field Robotics 24(3),
233–250, 2007 (the model tabulated, as in :mod:`roverpath.terramechanics.contact`).
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict

import numba
import numpy as np
import numpy.typing as npt

from .fast import P_RADIUS, P_RAMP, wheel_forces_kernel

FloatArray = npt.NDArray[np.float64]
FlagArray = npt.NDArray[np.uint8]

#: The deepest tabulated sinkage, as a fraction of the wheel radius (0.5: θf = 60°).
SINKAGE_MAX_FRACTION = 0.5
#: Nodes in a = √(h/h_max) over [0, 1].
N_SINK = 49
#: The lowest tabulated slip ratio (braking harder than this goes to the compiled model).
SLIP_MIN = -0.5
#: Nodes in s over [SLIP_MIN, 1] (Δs = 1/60).
N_SLIP = 91
#: Steps of u = asinh(|βt|/β_ramp) from 0 to the end of the bulldozing ramp (u = asinh 1).
RAMP_DIVISIONS = 6
#: Nodes in u; the last lies at β_ramp·sinh((N_SLIP_ANGLE − 1)·asinh(1)/RAMP_DIVISIONS).
N_SLIP_ANGLE = 29
#: Step of u between two slip-angle nodes.
SLIP_ANGLE_STEP = math.asinh(1.0) / RAMP_DIVISIONS


def new_tables(n_soils: int) -> tuple[FloatArray, FlagArray]:
    """Empty tables for ``n_soils`` rows of a soil table: the values
    ``(n_soils, N_SINK, N_SLIP, N_SLIP_ANGLE, 4)`` (not initialised; a node is read only after
    it is computed) and the flags saying which nodes are computed (all 0)."""
    shape = (n_soils, N_SINK, N_SLIP, N_SLIP_ANGLE)
    return np.empty((*shape, 4)), np.zeros(shape, dtype=np.uint8)


def direct_tables(n_soils: int) -> tuple[FloatArray, FlagArray]:
    """Tables of one node per axis: :func:`tabled_wheel_forces` then always calls the model."""
    return np.zeros((n_soils, 1, 1, 1, 4)), np.zeros((n_soils, 1, 1, 1), dtype=np.uint8)


#: Soil tables whose force tables a thread keeps (a table is 4.1 MB of address space per soil,
#: of which a run touches a few hundred kB).
CACHE_SIZE = 32

_local = threading.local()


def tables_for(soil_rows: FloatArray, nodes: FloatArray) -> tuple[FloatArray, FlagArray]:
    """The force tables of the soil table ``soil_rows`` (``(n_soils, N_PARAMS)``, packed
    :class:`~roverpath.terramechanics.fast.FastWheelModel` parameters) with Gauss nodes
    ``nodes``: the ones this thread filled on an earlier run of the same soils, else new."""
    cache: OrderedDict[bytes, tuple[FloatArray, FlagArray]] | None = getattr(_local, "lru", None)
    if cache is None:
        cache = _local.lru = OrderedDict()
    key = np.ascontiguousarray(soil_rows).tobytes() + np.ascontiguousarray(nodes).tobytes()
    found = cache.get(key)
    if found is not None:
        cache.move_to_end(key)
        return found
    made: tuple[FloatArray, FlagArray] | None = None
    while len(cache) >= CACHE_SIZE:
        _, evicted = cache.popitem(last=False)
        if made is None and evicted[1].shape[0] == len(soil_rows):
            made = evicted
    if made is None:
        made = new_tables(len(soil_rows))
    else:
        # the evicted tables' memory serves the new soils: a node is read only once its
        # flag says it is computed, so clearing the flags makes them new tables. A fresh
        # 4 MB allocation per soil instead (a sensitivity sweep draws a soil per run) left
        # each run faulting in the pages it touched, and on some runs the allocator's and the
        # kernel's handling of those pages made a whole sweep two to three times slower
        # with several times the memory (docs/uncertainty.md)
        made[1].fill(0)
    cache[key] = made
    return made


def clear_cache() -> None:
    """Forget this thread's tables (the next run of every soil starts from an empty table)."""
    cache = getattr(_local, "lru", None)
    if cache is not None:
        cache.clear()


@numba.njit(cache=True, error_model="numpy", inline="always")
def node_inputs(p: FloatArray, i: int, j: int, k: int) -> tuple[float, float, float]:
    """(sinkage_m, slip_ratio, travel slip angle rad) of node (i, j, k)."""
    a = i / (N_SINK - 1)
    h = SINKAGE_MAX_FRACTION * p[P_RADIUS] * a * a
    s = SLIP_MIN + (1.0 - SLIP_MIN) * j / (N_SLIP - 1)
    b = p[P_RAMP] * math.sinh(k * SLIP_ANGLE_STEP)
    return h, s, b


@numba.njit(cache=True, error_model="numpy", inline="always")
def tabled_wheel_forces(
    p: FloatArray,
    nodes: FloatArray,
    weights: FloatArray,
    values: FloatArray,
    filled: FlagArray,
    row: int,
    sinkage_m: float,
    slip_ratio: float,
    slip_angle_rad: float,
    direction: float,
) -> tuple[float, float, float, float]:
    """(fx_n, fy_n, fz_n, torque_nm) of one wheel as ``wheel_forces_kernel(p, nodes, weights,
    sinkage_m, slip_ratio, slip_angle_rad, direction)``, interpolated in row ``row`` of the
    tables (:func:`new_tables`, filled here as needed) inside their domain, the model itself
    outside it or with :func:`direct_tables`. No validation: a NaN input is the model's answer
    (NaN, or 0 for a NaN sinkage, as the model gives), without touching the table."""
    return tabled_forces(
        p.reshape((1, p.shape[0])),
        0,
        nodes,
        weights,
        values,
        filled,
        row,
        sinkage_m,
        slip_ratio,
        slip_angle_rad,
        direction,
    )


@numba.njit(cache=True, error_model="numpy", inline="always")
def tabled_forces(
    soils: FloatArray,
    soil_row: int,
    nodes: FloatArray,
    weights: FloatArray,
    values: FloatArray,
    filled: FlagArray,
    row: int,
    sinkage_m: float,
    slip_ratio: float,
    slip_angle_rad: float,
    direction: float,
) -> tuple[float, float, float, float]:
    """:func:`tabled_wheel_forces` with the model's parameters as row ``soil_row`` of a soil
    table ``soils`` (``(n_soils, N_PARAMS)``), the form the simulation step calls: it reads
    the row in place, and makes the row's view (whose reference count is an atomic update)
    only to call the compiled model, when a node is filled or the input is outside the
    table."""
    if values.shape[1] < 2:
        return wheel_forces_kernel(
            soils[soil_row], nodes, weights, sinkage_m, slip_ratio, slip_angle_rad, direction
        )
    ramp = soils[soil_row, P_RAMP]
    h_max = SINKAGE_MAX_FRACTION * soils[soil_row, P_RADIUS]
    s = min(max(slip_ratio, -1.0), 1.0)
    d = -1.0 if direction < 0 else 1.0
    bt = d * min(max(slip_angle_rad, -0.5 * math.pi), 0.5 * math.pi)
    if not sinkage_m > 0.0:
        return 0.0, 0.0, 0.0, 0.0
    fk = math.asinh(abs(bt) / ramp) / SLIP_ANGLE_STEP
    # written so that NaN (a run blowing up) also goes to the model, never into the table
    if not (sinkage_m <= h_max and s >= SLIP_MIN and fk <= N_SLIP_ANGLE - 1):
        return wheel_forces_kernel(
            soils[soil_row], nodes, weights, sinkage_m, slip_ratio, slip_angle_rad, direction
        )
    fi = math.sqrt(sinkage_m / h_max) * (N_SINK - 1)
    fj = (s - SLIP_MIN) / (1.0 - SLIP_MIN) * (N_SLIP - 1)
    i = min(int(fi), N_SINK - 2)  # all ≥ 0: truncation is the floor
    j = min(int(fj), N_SLIP - 2)
    k = min(int(fk), N_SLIP_ANGLE - 2)
    ta, tb, tc = fi - i, fj - j, fk - k
    fx = fy = fz = tq = 0.0
    for di in range(2):
        wa = ta if di == 1 else 1.0 - ta
        for dj in range(2):
            wab = wa * (tb if dj == 1 else 1.0 - tb)
            for dk in range(2):
                w = wab * (tc if dk == 1 else 1.0 - tc)
                if filled[row, i + di, j + dj, k + dk] == 0:  # first use: compute the node
                    _fill(
                        soils[soil_row], nodes, weights, values, filled, row, i + di, j + dj, k + dk
                    )
                fx += w * values[row, i + di, j + dj, k + dk, 0]
                fy += w * values[row, i + di, j + dj, k + dk, 1]
                fz += w * values[row, i + di, j + dj, k + dk, 2]
                tq += w * values[row, i + di, j + dj, k + dk, 3]
    side = 1.0 if bt > 0.0 else (-1.0 if bt < 0.0 else 0.0)
    return d * fx, side * fy, fz, d * tq


@numba.njit(cache=True, error_model="numpy")
def _fill(
    p: FloatArray,
    nodes: FloatArray,
    weights: FloatArray,
    values: FloatArray,
    filled: FlagArray,
    row: int,
    i: int,
    j: int,
    k: int,
) -> None:
    """Compute node (i, j, k) of row ``row`` with the model ``p`` and flag it."""
    hn, sn, bn = node_inputs(p, i, j, k)
    fx, fy, fz, tq = wheel_forces_kernel(p, nodes, weights, hn, sn, bn, 1.0)
    values[row, i, j, k, 0] = fx
    values[row, i, j, k, 1] = fy
    values[row, i, j, k, 2] = fz
    values[row, i, j, k, 3] = tq
    filled[row, i, j, k] = 1


def filled_nodes(filled: FlagArray) -> int:
    """How many nodes of the tables are computed."""
    return int(np.count_nonzero(filled))
