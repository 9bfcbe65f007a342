"""Soil distributions and their seeded draws (roverpath.terramechanics.uncertainty)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roverpath.errors import InputError
from roverpath.terramechanics import SOIL_PRESETS, soil_preset
from roverpath.terramechanics.uncertainty import (
    DEFAULT_SPREADS,
    PARAMETER_RANGES,
    SoilDistribution,
    Spread,
    default_distribution,
    distribution_from_dict,
    sample_soil,
    sample_soils,
    varied_values,
)

NOMINAL = soil_preset("lunar-regolith-simulant")


def test_the_same_seed_and_index_give_the_same_soil_in_any_order() -> None:
    dist = default_distribution(NOMINAL)
    forward = sample_soils(dist, 7, range(20))
    backward = sample_soils(dist, 7, list(reversed(range(20))))[::-1]
    assert forward == backward
    assert sample_soil(dist, 7, 5) == forward[5]
    assert sample_soils(dist, 8, range(20)) != forward


def test_every_spread_zero_gives_the_preset_itself() -> None:
    dist = distribution_from_dict(NOMINAL, {k: {"std": 0} for k in DEFAULT_SPREADS})
    assert dist.is_deterministic
    assert all(s is NOMINAL for s in sample_soils(dist, 3, range(5)))


def test_a_held_parameter_stays_at_the_preset_and_the_others_do_not_move_with_it() -> None:
    full = default_distribution(NOMINAL)
    held = distribution_from_dict(NOMINAL, {"friction_angle_deg": None})
    for i in range(10):
        a, b = sample_soil(full, 1, i), sample_soil(held, 1, i)
        assert b.friction_angle_deg == NOMINAL.friction_angle_deg
        assert a.friction_angle_deg != NOMINAL.friction_angle_deg
        # the other parameters keep their draws (fixed draw order)
        assert a.cohesion_pa == b.cohesion_pa
        assert a.pressure_sinkage == b.pressure_sinkage


def test_lognormal_draws_have_the_preset_as_median_and_the_stated_log_spread() -> None:
    # 4000 draws: the standard error of the log-std is 0.3/sqrt(2·4000) ≈ 0.0034, of the
    # log-median ≈ 1.25·0.3/sqrt(4000) ≈ 0.006; tolerances are ≈ 4 standard errors
    dist = SoilDistribution(NOMINAL, {"cohesion_pa": Spread("lognormal", 0.3)})
    c = np.array([s.cohesion_pa for s in sample_soils(dist, 11, range(4000))])
    logs = np.log(c / NOMINAL.cohesion_pa)
    assert abs(np.median(logs)) < 0.025
    assert logs.std(ddof=1) == pytest.approx(0.3, abs=0.015)


def test_normal_draws_are_clipped_to_the_range_the_model_accepts() -> None:
    dist = SoilDistribution(NOMINAL, {"friction_angle_deg": Spread("normal", 30.0)})
    phi = np.array([s.friction_angle_deg for s in sample_soils(dist, 2, range(500))])
    low, high = PARAMETER_RANGES["friction_angle_deg"]
    assert phi.min() >= low and phi.max() <= high
    assert (phi == high).any() and (phi == low).any()  # the clip was exercised


def test_every_preset_can_be_sampled_into_a_valid_soil() -> None:
    for name, soil in SOIL_PRESETS.items():
        for drawn in sample_soils(default_distribution(soil), 4, range(30)):
            assert drawn.pressure_sinkage.form == soil.pressure_sinkage.form
            assert math.isfinite(drawn.modulus(0.1, 9.81)), name
        assert set(varied_values(soil)) == set(PARAMETER_RANGES)


@pytest.mark.parametrize(
    ("spreads", "message"),
    [
        ({"cohesion": {"std": 0.1}}, "unknown soil parameter"),
        ({"cohesion_pa": {"distribution": "uniform", "std": 0.1}}, "'normal' or 'lognormal'"),
        ({"cohesion_pa": {"std": -1}}, "finite number ≥ 0"),
        ({"cohesion_pa": {"std": float("nan")}}, "finite number ≥ 0"),
        ({"cohesion_pa": {"distribution": "lognormal", "std": 5}}, "at most 2"),
        ({"cohesion_pa": 0.3}, "must be an object"),
    ],
)
def test_bad_spreads_are_refused_with_a_sentence(spreads: dict, message: str) -> None:
    with pytest.raises(InputError, match=message):
        distribution_from_dict(NOMINAL, spreads)


def test_a_negative_seed_is_refused() -> None:
    with pytest.raises(InputError, match="seed"):
        sample_soil(default_distribution(NOMINAL), -1, 0)
