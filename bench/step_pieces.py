"""Where one simulation step's time goes: the pieces of ``kernel.step_core`` timed alone.

Used by :mod:`bench.bench_uncertainty`. Each piece runs ``CALLS`` times in a compiled loop on
inputs of a driving rover (the demo terrain, the default soil, 0.06 m/s, steering): the wheel
model called directly and through a warm force table, the terrain sampling of one wheel (normal,
height, soil class), the 6 × 6 solve, the slip kinematics of one wheel, one tick of the path
follower, and the whole step with the table and without. Nanoseconds per call, best of 2; a
loaded machine inflates them all alike, so read them as shares of the step.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numba
import numpy as np

from roverpath.dynamics import DynamicsParams
from roverpath.dynamics import kernel as kn
from roverpath.dynamics.rotations import matrix_from_quaternion
from roverpath.dynamics.simulate import initial_state, soil_table
from roverpath.terrain.fractal import default_demo_terrain
from roverpath.terramechanics import soil_preset
from roverpath.terramechanics.table import direct_tables, new_tables, tabled_wheel_forces

CALLS = 200_000


@numba.njit
def _wheel(p: Any, nodes: Any, weights: Any, values: Any, filled: Any, n: int) -> float:
    """The wheel model through ``values``/``filled`` (:func:`direct_tables`: the model)."""
    acc = 0.0
    for j in range(n):
        h, s, b = 0.015 + 0.005 * (j % 97) / 97, 0.1 + 0.2 * (j % 89) / 89, 0.04 * (j % 83) / 83
        f = tabled_wheel_forces(p, nodes, weights, values, filled, 0, h, s, b - 0.02, 1.0)
        acc += f[0] + f[1]
    return acc


@numba.njit
def _terrain(dem: Any, d: float, classes: Any, n: int) -> float:
    acc = 0.0
    for j in range(n):
        x, y = 1.0 + 3.0 * (j % 97) / 97, 1.0 + 3.0 * (j % 89) / 89
        nx, _, _ = kn.terrain_normal(dem, d, x, y)
        acc += kn.terrain_height(dem, d, x + 0.01, y) + nx + kn.soil_class_at(classes, d, x, y)
    return acc


@numba.njit
def _solve(n: int) -> float:
    A, b, acc = np.empty((6, 6)), np.empty(6), 0.0
    for j in range(n):
        for r in range(6):
            b[r] = 1.0 + r
            for c in range(6):
                A[r, c] = 1.0 if r == c else 0.01 * (r + c + j % 3)
        kn._solve6(A, b)
        acc += b[0]
    return acc


@numba.njit
def _slip(n: int) -> float:
    acc = 0.0
    for j in range(n):
        acc += kn.slip_regularised(0.07 + 0.001 * (j % 7), 0.06, 0.001 * (j % 5), 0.005)[0]
    return acc


@numba.njit
def _follower(k: Any, path: Any, cum: Any, n: int) -> float:
    u, acc = np.zeros(kn.N_CONTROL), 0.0
    for j in range(n):
        seg, progress, _ = kn.nearest_on_path(path, cum, 0.02 * (j % 300), 0.01, 100)
        tx, ty = kn.point_at(path, cum, progress + 0.5, seg)
        acc += kn.pure_pursuit(k, 0.02 * (j % 300), 0.01, 0.01, tx, ty, 0.06, u)
    return acc


@numba.njit
def _step(k: Any, soils: Any, nodes: Any, weights: Any, dem: Any, d: float, classes: Any,
          values: Any, filled: Any, x: Any, u: Any, n: int) -> float:  # fmt: skip
    xs, diag, acc = np.empty((2, kn.N_STATE)), np.zeros((kn.N_DIAG, 4)), 0.0
    A, gen = np.empty((6, 6)), np.empty(6)
    xs[0] = x
    # borrowed as the run loop borrows them (kernel.run_slice: no reference counts)
    k, soils, nodes, weights = (
        kn.borrowed(k),
        kn.borrowed(soils),
        kn.borrowed(nodes),
        kn.borrowed(weights),
    )
    dem, classes, u = kn.borrowed(dem), kn.borrowed(classes), kn.borrowed(u)
    values, filled = kn.borrowed(values), kn.borrowed(filled)
    b_xs, b_diag, b_A, b_gen = kn.borrowed(xs), kn.borrowed(diag), kn.borrowed(A), kn.borrowed(gen)
    for j in range(n):
        xs[0, kn.S_STEP] = j  # the derivatives refreshed every 10th step, as in a run
        kn.step_core(k, soils, nodes, weights, dem, d, classes, values, filled, b_xs, 0, u,
                     b_diag, b_A, b_gen)  # fmt: skip
        acc += xs[1, 0]
    A[0, 0] = gen[0] = diag[0, 0] = 0.0  # the work arrays live until here
    return acc


def step_pieces() -> dict[str, float]:
    """Nanoseconds per call of each piece (module docstring)."""
    params, soil, terrain = (
        DynamicsParams(),
        soil_preset("lunar-regolith-simulant"),
        default_demo_terrain(),
    )
    soils, nodes, weights = soil_table((soil,), params)
    p = soils[0]
    values, filled = new_tables(1)
    # rolling at 0.06 m/s along its heading (14 % slip), steering into a gentle turn
    x = initial_state(params, terrain, np.array([[1.5, 1.5, 0.0], [3.0, 2.0, 0.0]]), soil)
    heading = matrix_from_quaternion(x[kn.S_Q : kn.S_Q + 4])[:, 0]
    x[kn.S_V : kn.S_V + 3], x[kn.S_SPIN : kn.S_SPIN + 4] = 0.06 * heading, 0.775
    u = np.concatenate([[0.78, 0.80, 0.78, 0.80], [0.05, 0.03, -0.05, -0.03]])
    dem, d = np.ascontiguousarray(terrain.elevation_m), float(terrain.resolution_m)
    classes, k = np.zeros((1, 1), dtype=np.uint8), params.pack()
    path = np.column_stack([np.linspace(0, 8, 400), np.zeros(400), np.zeros(400)])
    cum = np.linspace(0.0, 8.0, 400)
    step = (k, soils, nodes, weights, dem, d, classes)
    pieces: dict[str, tuple[Callable[..., float], tuple[Any, ...]]] = {
        "wheel model, direct": (_wheel, (p, nodes, weights, *direct_tables(1))),
        "wheel model, table": (_wheel, (p, nodes, weights, values, filled)),
        "terrain, one wheel": (_terrain, (dem, d, classes)),
        "6 × 6 solve": (_solve, ()),
        "slip kinematics, one wheel": (_slip, ()),
        "path follower tick": (_follower, (k, path, cum)),
        "step, direct": (_step, (*step, *direct_tables(1), x.copy(), u)),
        "step, table": (_step, (*step, values, filled, x.copy(), u)),
    }
    best: dict[str, float] = {}
    for _ in range(2):
        for name, (fn, args) in pieces.items():
            fn(*args, 10)  # compile (and fill the table's nodes)
            t0 = time.perf_counter()
            fn(*args, CALLS)
            ns = 1e9 * (time.perf_counter() - t0) / CALLS
            best[name] = min(best.get(name, ns), ns)
    return best
