"""The tabulated wheel forces (terramechanics.table) against the compiled model they tabulate.

Within the table's domain every force is within 1 % of the force scale max(W, |Fz|) (W the
paper's static wheel load, Fz the model's normal force at that point: a stiff soil carries far
more than W at the deepest tabulated sinkage) and the torque within 1 % of that scale times r.
The error is the trilinear one, (Δ²/8)·|∂²F| on the table's grid; measured over 4000 random
points per soil it is at most 0.1 % on the lunar presets and the dry sand and 0.57 % on LETE
sand (1.7 mm static sinkage, where the √h grid is coarsest relative to h); 1 % leaves room for
soils drawn around them. Outside the domain, and with the direct tables, the answer is the
model's own, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import PAPER_LOAD_N, PAPER_WHEEL
from roverpath.terramechanics import SOIL_PRESETS, ContactModel
from roverpath.terramechanics import table as tb
from roverpath.terramechanics.fast import FastWheelModel, wheel_forces_kernel
from roverpath.terramechanics.uncertainty import distribution_from_dict, sample_soil

#: Bound on |table − model| as a share of the force scale max(W, |Fz|) (module docstring).
TOLERANCE = 0.01


def _models() -> list[tuple[str, FastWheelModel]]:
    out = [
        (name, FastWheelModel(ContactModel(soil=s, wheel=PAPER_WHEEL), 4))
        for name, s in sorted(SOIL_PRESETS.items())
    ]
    dist = distribution_from_dict("lunar-regolith-simulant", None)
    for i in range(3):  # soils as the Monte Carlo draws them
        soil = sample_soil(dist, 11, i)
        out.append((f"draw {i}", FastWheelModel(ContactModel(soil=soil, wheel=PAPER_WHEEL), 4)))
    return out


MODELS = _models()


def _both(m: FastWheelModel, values, filled, h: float, s: float, b: float, d: float):
    fast = tb.tabled_wheel_forces(m.params, m.nodes, m.weights, values, filled, 0, h, s, b, d)
    direct = wheel_forces_kernel(m.params, m.nodes, m.weights, h, s, b, d)
    return np.array(fast), np.array(direct)


def _beta_max(m: FastWheelModel) -> float:
    return float(tb.node_inputs(m.params, 0, 0, tb.N_SLIP_ANGLE - 1)[2])


@pytest.mark.parametrize(("name", "model"), MODELS, ids=[n for n, _ in MODELS])
def test_the_table_is_within_one_percent_of_the_force_scale_over_its_domain(
    name: str, model: FastWheelModel
) -> None:
    values, filled = tb.new_tables(1)
    rng = np.random.default_rng(3)
    h_max = tb.SINKAGE_MAX_FRACTION * PAPER_WHEEL.wheel_radius_m
    b_max = _beta_max(model)
    worst = np.zeros(4)
    for _ in range(4000):
        h = h_max * rng.random()
        s = tb.SLIP_MIN + (1.0 - tb.SLIP_MIN) * rng.random()
        b = b_max * (2.0 * rng.random() - 1.0)
        d = 1.0 if rng.random() < 0.7 else -1.0
        fast, direct = _both(model, values, filled, h, s, b, d)
        scale = max(PAPER_LOAD_N, abs(direct[2]))
        scales = np.array([scale, scale, scale, scale * PAPER_WHEEL.wheel_radius_m])
        worst = np.maximum(worst, np.abs(fast - direct) / scales)
    assert worst.max() <= TOLERANCE, (name, worst)


def test_at_its_nodes_the_table_is_the_model_and_it_keeps_the_models_symmetries() -> None:
    _, m = MODELS[0]
    values, filled = tb.new_tables(1)
    for i, j, k in [(5, 40, 0), (20, 70, 6), (48, 90, 28), (30, 0, 12)]:
        h, s, b = tb.node_inputs(m.params, i, j, k)
        for d, sb in ((1.0, b), (-1.0, b), (1.0, -b), (-1.0, -b)):
            fast, direct = _both(m, values, filled, h, s, sb, d)
            np.testing.assert_allclose(fast, direct, rtol=1e-12, atol=1e-12)
    # no contact: all zero
    assert tb.tabled_wheel_forces(
        m.params, m.nodes, m.weights, values, filled, 0, 0.0, 0.2, 0.1, 1.0
    ) == (0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    ("h_fraction", "s", "b_deg"),
    [(0.6, 0.2, 2.0), (0.2, -0.8, 2.0), (0.2, -1.0, 5.0), (0.2, 0.2, 45.0), (1.5, 0.5, 1.0)],
    ids=["deeper", "harder-braking", "locked", "wider-slip-angle", "past-the-axle"],
)
def test_outside_its_domain_the_table_calls_the_model(
    h_fraction: float, s: float, b_deg: float
) -> None:
    _, m = MODELS[0]
    values, filled = tb.new_tables(1)
    h = h_fraction * PAPER_WHEEL.wheel_radius_m
    for d in (1.0, -1.0):
        fast, direct = _both(m, values, filled, h, s, math.radians(b_deg), d)
        assert fast.tobytes() == direct.tobytes()
    assert tb.filled_nodes(filled) == 0  # nothing was tabulated


def test_a_nan_slip_or_slip_angle_goes_to_the_model_not_into_the_table() -> None:
    # a run that blows up steps once with NaN velocities before it is stopped as failed
    _, m = MODELS[0]
    values, filled = tb.new_tables(1)
    for s, b in ((math.nan, 0.01), (0.2, math.nan)):
        fast, direct = _both(m, values, filled, 0.015, s, b, 1.0)
        assert np.array_equal(fast, direct, equal_nan=True)
    assert tb.filled_nodes(filled) == 0


def test_the_direct_tables_always_call_the_model() -> None:
    _, m = MODELS[0]
    values, filled = tb.direct_tables(1)
    fast, direct = _both(m, values, filled, 0.015, 0.2, 0.01, 1.0)
    assert fast.tobytes() == direct.tobytes()


def test_a_value_does_not_depend_on_what_the_table_held_before() -> None:
    # nodes filled by other calls (in another order) give the same numbers, bit for bit
    _, m = MODELS[0]
    points = [(0.012, 0.15, 0.004, 1.0), (0.0121, 0.16, -0.005, 1.0), (0.02, 0.9, 0.3, -1.0)]
    fresh = []
    for p in points:
        values, filled = tb.new_tables(1)
        fresh.append(tb.tabled_wheel_forces(m.params, m.nodes, m.weights, values, filled, 0, *p))
    values, filled = tb.new_tables(1)
    for p in reversed(points):
        tb.tabled_wheel_forces(m.params, m.nodes, m.weights, values, filled, 0, *p)
    again = [
        tb.tabled_wheel_forces(m.params, m.nodes, m.weights, values, filled, 0, *p) for p in points
    ]
    assert again == fresh


def test_the_thread_keeps_one_table_per_soil_table() -> None:
    _, a = MODELS[0]
    _, b = MODELS[1]
    rows_a, rows_b = a.params[None, :], b.params[None, :]
    first = tb.tables_for(rows_a, a.nodes)
    assert tb.tables_for(rows_a.copy(), a.nodes)[0] is first[0]
    assert tb.tables_for(rows_b, b.nodes)[0] is not first[0]


def test_past_the_cache_size_an_evicted_tables_memory_serves_the_next_soil_as_a_new_table() -> None:
    # a sweep draws a new soil per run: past CACHE_SIZE soils the least recently used tables
    # are recycled (flags cleared), and what they then give is the new soil's own values
    _, m = MODELS[0]
    tb.clear_cache()
    point = (0.012, 0.15, 0.004, 1.0)
    rows = []
    for i in range(tb.CACHE_SIZE + 3):
        p = m.params.copy()
        p[2] *= 1.0 + 0.01 * i  # another modulus: another soil table
        rows.append(p[None, :])
    held = [tb.tables_for(r, m.nodes) for r in rows[: tb.CACHE_SIZE]]
    for values, filled in held:
        tb.tabled_wheel_forces(rows[0][0], m.nodes, m.weights, values, filled, 0, *point)
    for k, r in enumerate(rows[tb.CACHE_SIZE :]):
        values, filled = tb.tables_for(r, m.nodes)
        assert values is held[k][0] and filled is held[k][1]  # the oldest table, recycled
        assert not filled.any()
        got = tb.tabled_wheel_forces(r[0], m.nodes, m.weights, values, filled, 0, *point)
        fresh_values, fresh_filled = tb.new_tables(1)
        want = tb.tabled_wheel_forces(
            r[0], m.nodes, m.weights, fresh_values, fresh_filled, 0, *point
        )
        assert got == want
    # the soils still cached keep their tables
    assert tb.tables_for(rows[-1], m.nodes)[0] is held[2][0]
    tb.clear_cache()
