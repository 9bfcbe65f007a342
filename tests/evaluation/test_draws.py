"""A Monte Carlo draw of the soil and the model together (roverpath.evaluation.draws), and the
comparison of paths over common draws (roverpath.evaluation.uncertainty.compare_draws)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roverpath.dynamics import DynamicsParams
from roverpath.errors import InputError
from roverpath.evaluation.draws import (
    DEFAULT_RUN_SPREADS,
    MODEL_DEFAULT_SPREADS,
    draw_normals,
    run_distribution_from_dict,
    sample_run,
)
from roverpath.evaluation.model_parameters import (
    MODEL_PARAMETER_NAMES,
    PARAMETER_NAMES,
    nominal_values,
)
from roverpath.evaluation.uncertainty import compare_draws
from roverpath.terramechanics import soil_preset
from roverpath.terramechanics.uncertainty import (
    PARAMETER_RANGES,
    distribution_from_dict,
    sample_soil,
    varied_values,
)

NOMINAL = soil_preset("lunar-regolith-simulant")
PARAMS = DynamicsParams()


def test_every_model_parameter_and_the_soil_coefficients_have_a_default_spread() -> None:
    for name in ("rebound_ratio", "theta_m_a0", "theta_m_a1", *MODEL_PARAMETER_NAMES):
        assert DEFAULT_RUN_SPREADS[name].std > 0, name
    assert set(MODEL_DEFAULT_SPREADS) == set(MODEL_PARAMETER_NAMES)
    assert set(DEFAULT_RUN_SPREADS) <= set(PARAMETER_NAMES)


def test_the_soil_of_a_draw_is_exactly_what_sample_soil_draws() -> None:
    # the soil's normals are the first of the draw's: a longer draw does not change them
    for seed, i in ((0, 0), (7, 3), (123, 49)):
        z_soil = np.random.default_rng([seed, i]).standard_normal(len(PARAMETER_RANGES))
        assert np.array_equal(draw_normals(seed, i)[: len(PARAMETER_RANGES)], z_soil)
        dist = run_distribution_from_dict(NOMINAL, None)
        draw = sample_run(dist, PARAMS, seed, i)
        soil_only = sample_soil(distribution_from_dict(NOMINAL, None), seed, i)
        assert draw.soil == soil_only
        assert varied_values(draw.soil) == varied_values(soil_only)


def test_model_values_are_drawn_from_their_own_normals_and_recorded() -> None:
    dist = run_distribution_from_dict(NOMINAL, None)
    nominal = nominal_values(NOMINAL, PARAMS)
    draw = sample_run(dist, PARAMS, 5, 2)
    z = dict(zip(PARAMETER_NAMES, draw_normals(5, 2), strict=True))
    eta = nominal["drive_gear_efficiency"] + 0.08 * z["drive_gear_efficiency"]
    idle = nominal["idle_power_w"] * math.exp(0.30 * z["idle_power_w"])
    com = nominal["com_height_m"] + 0.02 * z["com_height_m"]
    assert draw.params.drive.motor.gear_efficiency == pytest.approx(eta)
    assert draw.model_values["idle_power_w"] == pytest.approx(idle, abs=1e-6)
    assert draw.params.rover.com_height_m == pytest.approx(com)
    assert set(draw.model_values) == set(MODEL_PARAMETER_NAMES)


def test_held_model_parameters_stay_nominal_and_all_held_is_the_nominal_run() -> None:
    dist = run_distribution_from_dict(NOMINAL, {"idle_power_w": {"std": 0}, "com_height_m": None})
    draw = sample_run(dist, PARAMS, 1, 0)
    assert draw.params.rover.com_height_m == PARAMS.rover.com_height_m
    assert draw.params.drive.motor.idle_power_w == PARAMS.drive.motor.idle_power_w
    assert draw.params.drive.motor.gear_efficiency != PARAMS.drive.motor.gear_efficiency
    zero = run_distribution_from_dict(NOMINAL, {k: {"std": 0} for k in DEFAULT_RUN_SPREADS})
    assert zero.is_deterministic
    held = sample_run(zero, PARAMS, 1, 0)
    assert held.soil is NOMINAL and held.params is PARAMS


@pytest.mark.parametrize(
    ("spreads", "named"),
    [
        ({"idle_power": {"std": 0.1}}, "idle_power"),
        ({"gear_efficiency": {"std": 0.1}, "cohesion_pa": {"std": 0.1}}, "gear_efficiency"),
        ({"com_height_m": {"distribution": "beta", "std": 0.1}}, "distribution"),
        ({"drive_gear_efficiency": {"std": -1}}, "std"),
        ({"drive_gear_efficiency": 0.1}, "drive_gear_efficiency"),
    ],
)
def test_bad_model_spreads_are_refused_naming_them(spreads: dict, named: str) -> None:
    with pytest.raises(InputError, match=named) as info:
        run_distribution_from_dict(NOMINAL, spreads)
    assert info.value.field == "uncertainty.spreads"


def _s(i: int, energy: float | None, status: str = "reached") -> dict:
    return {"index": i, "status": status if energy is not None else "stuck", "energy_wh": energy}


def test_least_energy_shares_of_a_hand_built_sample_set() -> None:
    # draw: 0 → B least; 1 → A least; 2 → nobody reached; 3 → A and C tie (A listed first);
    # 4 → only C reached, and the operator path op beats it; 5 → B (A has no record)
    samples = {
        "A": [_s(0, 1.2), _s(1, 1.0), _s(2, None), _s(3, 1.1), _s(4, None)],
        "B": [_s(0, 1.1), _s(1, 1.3), _s(2, None), _s(3, 1.4), _s(4, None), _s(5, 1.0)],
        "C": [_s(0, 1.5), _s(1, 1.5), _s(2, None), _s(3, 1.1), _s(4, 2.0), _s(5, 1.2)],
        "op": [_s(i, None) for i in range(4)] + [_s(4, 1.9), _s(5, 1.5)],
    }
    got = compare_draws(samples, ["A", "B", "C", "op"], 6, "A", ["A", "B", "C"])
    assert got.least_energy_draws == {"A": 2, "B": 2, "C": 0, "op": 1}
    assert got.any_reached_draws == 5
    assert got.p_least_energy("A") == pytest.approx(2 / 6)
    # the stability is among the candidates: A wins draws 1 and 3 (draw 4 goes to C there)
    assert got.recommendation_stability == pytest.approx(2 / 6)
    assert "2 of 6" in got.stability_explanation
    # a status other than reached, or a non-finite energy, does not compete
    bad = {"A": [{"index": 0, "status": "rollover", "energy_wh": 0.1}], "B": [_s(0, math.nan)]}
    assert compare_draws(bad, ["A", "B"], 1, None).any_reached_draws == 0


def test_without_a_deterministic_recommendation_the_stability_is_none_with_why() -> None:
    got = compare_draws({"A": [_s(0, 1.0)]}, ["A"], 1, None)
    assert got.recommendation_stability is None
    assert "no deterministic recommendation" in got.stability_explanation
    assert got.least_energy_draws == {"A": 1}
