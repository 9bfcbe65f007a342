"""The soils under a wheel on a soil map: the four cells around the contact point, blended."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roverpath.dynamics import DynamicsParams
from roverpath.dynamics import kernel as kn
from roverpath.dynamics.simulate import soil_table
from roverpath.terramechanics import soil_preset
from roverpath.terramechanics.fast import P_TAN_PHI
from roverpath.terramechanics.table import new_tables

D_M = 0.1


def mix_of(classes: np.ndarray, x_m: float, y_m: float) -> dict[int, float]:
    """{class: weight} of :func:`kn.soil_mix_at`, zero weights dropped; checks the form."""
    mix = kn.soil_mix_at(np.ascontiguousarray(classes, np.uint8), D_M, x_m, y_m)
    out: dict[int, float] = {}
    for c, w in zip(mix[:4], mix[4:], strict=True):
        assert w >= 0.0
        if w > 0.0:
            assert c not in out  # equal classes are summed onto one entry
            out[c] = w
    assert sum(out.values()) == pytest.approx(1.0, abs=1e-15)
    return out


def grid(rows: int = 5, cols: int = 6, seed: int = 3) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 3, size=(rows, cols)).astype(np.uint8)


def test_one_soil_and_four_equal_cells_give_one_class_of_weight_exactly_one() -> None:
    assert kn.soil_mix_at(np.full((1, 1), 2, np.uint8), D_M, 123.4, -5.0)[4] == 1.0
    classes = np.ones((4, 4), np.uint8)
    for x, y in [(0.13, 0.07), (0.3, 0.3), (-1.0, 9.0)]:
        mix = kn.soil_mix_at(classes, D_M, x, y)
        assert mix[0] == 1 and mix[4] == 1.0 and mix[5:] == (0.0, 0.0, 0.0)


def test_on_a_cell_centre_the_wheel_meets_that_cells_soil_alone() -> None:
    classes = grid()
    rows, cols = classes.shape
    for r in range(rows):
        for c in range(cols):
            x, y = c * D_M, (rows - 1 - r) * D_M  # the DEM's node convention
            got = {k: w for k, w in mix_of(classes, x, y).items() if w > 1e-12}  # round-off
            assert got == pytest.approx({int(classes[r, c]): 1.0}, abs=1e-12)


def test_between_two_centres_the_weights_are_linear_in_the_position() -> None:
    classes = np.zeros((2, 2), np.uint8)
    classes[:, 1] = 1  # class 0 west (x = 0), class 1 east (x = 0.1 m)
    for f in (0.0, 0.1, 0.25, 0.5, 0.9):
        assert mix_of(classes, f * D_M, 0.05) == pytest.approx(
            {k: v for k, v in {0: 1.0 - f, 1: f}.items() if v > 0}, abs=1e-15
        )
    # bilinear in both directions, with equal classes summed
    rng = np.random.default_rng(0)
    classes = grid()
    rows, cols = classes.shape
    for _ in range(200):
        x, y = rng.uniform(0, (cols - 1) * D_M), rng.uniform(0, (rows - 1) * D_M)
        fr, fc = (rows - 1) - y / D_M, x / D_M
        r0, c0 = int(fr), int(fc)
        a, b = fr - r0, fc - c0
        want: dict[int, float] = {}
        for dr, dc, w in [(0, 0, (1 - a) * (1 - b)), (0, 1, (1 - a) * b), (1, 0, a * (1 - b)),
                          (1, 1, a * b)]:  # fmt: skip
            cls = int(classes[min(r0 + dr, rows - 1), min(c0 + dc, cols - 1)])
            want[cls] = want.get(cls, 0.0) + w
        got = mix_of(classes, x, y)
        assert got == pytest.approx({k: v for k, v in want.items() if v > 0}, abs=1e-12)


def test_outside_the_map_the_edge_cells_hold_and_nan_gives_the_first_cell() -> None:
    classes = grid()
    rows, cols = classes.shape
    assert mix_of(classes, -5.0, 50.0) == {int(classes[0, 0]): 1.0}  # north-west corner
    assert mix_of(classes, 50.0, -5.0) == {int(classes[rows - 1, cols - 1]): 1.0}
    assert mix_of(classes, math.nan, math.nan) == {int(classes[0, 0]): 1.0}
    # along the west edge, beyond it: the two west cells of that row pair, by y alone
    assert mix_of(classes, -1.0, (rows - 1.5) * D_M) == pytest.approx(
        mix_of(classes, 0.0, (rows - 1.5) * D_M)
    )


def test_the_blended_forces_are_the_weighted_sum_of_each_soils_forces() -> None:
    soils = (soil_preset("lete-sand"), soil_preset("lunar-regolith-simulant"))
    table, nodes, weights = soil_table(soils, DynamicsParams())
    values, filled = new_tables(len(soils))
    classes = np.array([[0, 1], [0, 1]], np.uint8)
    for f in (0.0, 0.3, 0.5, 1.0):
        mix = kn.soil_mix_at(classes, D_M, f * D_M, 0.05)
        got = kn.mixed_forces.py_func(
            table, nodes, weights, values, filled, mix, 0.01, 0.2, 0.05, 1.0
        )
        each = [
            np.array(kn.mixed_forces.py_func(
                table, nodes, weights, values, filled, (c, c, c, c, 1.0, 0.0, 0.0, 0.0),
                0.01, 0.2, 0.05, 1.0,
            ))
            for c in (0, 1)
        ]  # fmt: skip
        assert np.allclose(got, (1 - f) * each[0] + f * each[1], rtol=1e-12, atol=1e-12)
        tan_phi = kn.soil_value.py_func(table, mix, P_TAN_PHI)
        want = (1 - f) * math.tan(soils[0].friction_angle_rad) + f * math.tan(
            soils[1].friction_angle_rad
        )
        assert tan_phi == pytest.approx(want, rel=1e-12)
