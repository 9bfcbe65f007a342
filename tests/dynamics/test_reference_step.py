"""The compiled step is the readable reference step (same model, same numbers)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roverpath.dynamics import DynamicsParams
from roverpath.dynamics import kernel as kn
from roverpath.dynamics import reference as ref
from roverpath.dynamics.simulate import fast_wheel_model, initial_state, soil_table
from roverpath.terrain.fractal import default_demo_terrain
from roverpath.terramechanics import WheelParams, soil_preset
from roverpath.terramechanics.fast import wheel_forces_kernel

#: The class grid of a uniform soil: one class, everywhere.
ONE_SOIL = np.zeros((1, 1), dtype=np.uint8)


def test_compiled_step_follows_the_reference_step_over_three_seconds_on_rough_terrain() -> None:
    # Both use the same compiled wheel model, so they must agree to round-off: 750 steps
    # of 4 ms on the fractal demo terrain, turning, from a rolling start.
    terrain = default_demo_terrain()
    soil = soil_preset("lunar-regolith-simulant")
    params = DynamicsParams()
    fm = fast_wheel_model(
        soil, WheelParams(), params.body.gravity_m_s2, params.contact.gauss_points
    )
    x = initial_state(params, terrain, np.array([[1.5, 1.5, 0.0], [3.0, 2.0, 0.0]]), soil)
    R = np.empty((3, 3))
    kn.rotation_from_quaternion(x[kn.S_Q : kn.S_Q + 4], R)
    x[kn.S_V : kn.S_V + 3] = 0.06 * R[:, 0]
    x[kn.S_SPIN : kn.S_SPIN + 4] = 0.06 / (0.09 * 0.86)
    u = np.array([0.78, 0.80, 0.78, 0.80, 0.05, 0.03, -0.05, -0.03])

    def forces(h: float, s: float, b: float, d: float) -> tuple[float, float, float, float]:
        out: tuple[float, float, float, float] = wheel_forces_kernel(
            fm.params, fm.nodes, fm.weights, h, s, b, d
        )
        return out

    model = ref.Model(params, terrain, forces, math.tan(soil.friction_angle_rad))
    state = ref.State.from_vector(x)
    control = ref.Control(u[:4].copy(), u[4:].copy())
    xo = np.zeros_like(x)
    diag = np.zeros((kn.N_DIAG, 4))
    dem = np.ascontiguousarray(terrain.elevation_m)
    worst = 0.0
    for _ in range(750):
        kn.step_kernel(
            params.pack(),
            fm.params[None, :],
            fm.nodes,
            fm.weights,
            dem,
            terrain.resolution_m,
            ONE_SOIL,
            x,
            u,
            xo,
            diag,
        )
        x, xo = xo, x
        state, wheels = ref.step(model, state, control)
        gap = np.abs(state.to_vector() - x) / (1.0 + np.abs(x))
        worst = max(worst, float(gap[: kn.S_JAC].max()))
    assert worst < 1e-9
    assert x[kn.S_P] > 1.6  # it did drive
    assert np.allclose([w.sinkage_m for w in wheels], diag[kn.D_SINKAGE], rtol=1e-9)


def test_reference_with_the_direct_wheel_model_stays_close_to_the_compiled_run() -> None:
    # The direct (Simpson) wheel model differs from the 4-point Gauss one by ~1e-4 N, so one
    # second of driving may differ by far less than a millimetre.
    from roverpath.terramechanics import ContactModel, wheel_forces

    terrain = default_demo_terrain()
    soil = soil_preset("lunar-regolith-simulant")
    params = DynamicsParams()
    fm = fast_wheel_model(
        soil, WheelParams(), params.body.gravity_m_s2, params.contact.gauss_points
    )
    contact = ContactModel(soil=soil, steps_per_segment=60)
    x = initial_state(params, terrain, np.array([[5.0, 2.0, 0.0], [6.0, 3.0, 0.0]]), soil)
    R = np.empty((3, 3))
    kn.rotation_from_quaternion(x[kn.S_Q : kn.S_Q + 4], R)
    x[kn.S_V : kn.S_V + 3] = 0.06 * R[:, 0]
    x[kn.S_SPIN : kn.S_SPIN + 4] = 0.06 / (0.09 * 0.86)
    u = np.array([0.78] * 4 + [0.0] * 4)

    def direct(h: float, s: float, b: float, d: float) -> tuple[float, float, float, float]:
        f = wheel_forces(contact, h, s, b, direction=d)
        return f.fx_n, f.fy_n, f.fz_n, f.torque_nm

    model = ref.Model(params, terrain, direct, math.tan(soil.friction_angle_rad))
    state = ref.State.from_vector(x)
    control = ref.Control(u[:4].copy(), u[4:].copy())
    xo, diag = np.zeros_like(x), np.zeros((kn.N_DIAG, 4))
    dem = np.ascontiguousarray(terrain.elevation_m)
    for _ in range(250):
        kn.step_kernel(
            params.pack(),
            fm.params[None, :],
            fm.nodes,
            fm.weights,
            dem,
            terrain.resolution_m,
            ONE_SOIL,
            x,
            u,
            xo,
            diag,
        )
        x, xo = xo, x
        state, _ = ref.step(model, state, control)
    assert np.allclose(state.p_world_m, x[kn.S_P : kn.S_P + 3], atol=1e-4)
    assert np.allclose(state.spin_rad_s, x[kn.S_SPIN : kn.S_SPIN + 4], rtol=1e-3)


@pytest.mark.parametrize(
    ("other", "tolerance"),
    [
        # two loose soils (static sinkage 16 and 17.5 mm)
        ("dry-sand", 1e-12),
        # firm LETE sand (1.7 mm) beside the loose simulant: the wheels ride from the firm
        # soil into the loose soil's rut and out of it again (blended over a cell, so no hop)
        ("lete-sand", 1e-12),
    ],
)
def test_compiled_step_follows_the_reference_step_on_a_two_soil_map(
    other: str, tolerance: float
) -> None:
    # Stripes two cells (0.32 m) wide of two soils across the path: over three seconds every
    # wheel crosses soil boundaries, and the two steps must agree (same soil blend under each
    # wheel, same soil rows): each step taken by the kernel from the reference's state lands
    # on the reference's next state to round-off, and the two whole trajectories agree. The
    # rover starts at the first (firmer) soil's sinkage: wheels over the looser soil sink
    # into it, where a start at the looser soil's sinkage would push the wheels over firm
    # soil out of a rut they never made.
    terrain = default_demo_terrain()
    params = DynamicsParams()
    soils = (soil_preset(other), soil_preset("lunar-regolith-simulant"))
    classes = np.ascontiguousarray(
        ((np.arange(terrain.cols) // 2) % 2)[None, :].repeat(terrain.rows, axis=0), np.uint8
    )
    table, nodes, weights = soil_table(soils, params)
    x = initial_state(params, terrain, np.array([[1.5, 1.5, 0.0], [3.0, 2.0, 0.0]]), soils[0])
    R = np.empty((3, 3))
    kn.rotation_from_quaternion(x[kn.S_Q : kn.S_Q + 4], R)
    x[kn.S_V : kn.S_V + 3] = 0.06 * R[:, 0]
    x[kn.S_SPIN : kn.S_SPIN + 4] = 0.06 / (0.09 * 0.86)
    u = np.array([0.78, 0.80, 0.78, 0.80, 0.05, 0.03, -0.05, -0.03])

    def forces_of(row: int) -> ref.WheelForceFn:
        def forces(h: float, s: float, b: float, d: float) -> tuple[float, float, float, float]:
            out: tuple[float, float, float, float] = wheel_forces_kernel(
                table[row], nodes, weights, h, s, b, d
            )
            return out

        return forces

    model = ref.Model(
        params,
        terrain,
        [forces_of(0), forces_of(1)],
        [math.tan(sp.friction_angle_rad) for sp in soils],
        soil_classes=classes,
    )
    state = ref.State.from_vector(x)
    control = ref.Control(u[:4].copy(), u[4:].copy())
    xo = np.zeros_like(x)
    diag = np.zeros((kn.N_DIAG, 4))
    dem = np.ascontiguousarray(terrain.elevation_m)
    worst = worst_step = 0.0
    seen: set[tuple[int, ...]] = set()
    k = params.pack()
    for _ in range(750):
        kn.step_kernel(k, table, nodes, weights, dem, terrain.resolution_m, classes, x, u, xo, diag)
        x, xo = xo, x
        from_ref = np.zeros_like(x)
        kn.step_kernel(
            k, table, nodes, weights, dem, terrain.resolution_m, classes, state.to_vector(), u,
            from_ref, np.zeros((kn.N_DIAG, 4)),
        )  # fmt: skip
        state, wheels = ref.step(model, state, control)
        seen.add(tuple(model.soil_at(*w.contact_world_m[:2]) for w in wheels))
        step_gap = np.abs(state.to_vector() - from_ref) / (1.0 + np.abs(from_ref))
        worst_step = max(worst_step, float(step_gap[: kn.S_JAC].max()))
        gap = np.abs(state.to_vector() - x) / (1.0 + np.abs(x))
        worst = max(worst, float(gap[: kn.S_JAC].max()))
    # one step of each from the same state, and the whole runs: round-off (6e-15 and 5e-14
    # seen on the LETE stripes; before the blend, a wheel in the rut reaching a firm cell met
    # twenty times its load, hopped, and the runs parted chaotically)
    assert worst_step < 1e-12
    assert worst < tolerance
    assert x[kn.S_P] > 1.6  # it did drive: at least 10 cm from x = 1.5 m
    # both soils were under the wheels, and under different wheels at once
    assert any(0 in c and 1 in c for c in seen)
    assert {c for cs in seen for c in cs} == {0, 1}
