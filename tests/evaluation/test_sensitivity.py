"""The sensitivity design and analysis (evaluation/sensitivity.py) on functions whose Sobol'
indices are known in closed form, and the bookkeeping of failed runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roverpath.dynamics import DynamicsParams
from roverpath.errors import InputError
from roverpath.evaluation import sensitivity as sa
from roverpath.evaluation.model_parameters import nominal_values
from roverpath.terramechanics import soil_preset

NOMINAL = nominal_values(soil_preset("lunar-regolith-simulant"), DynamicsParams())
THREE = ("cohesion_pa", "friction_angle_deg", "drive_gear_efficiency")


def _unit(rows, names):
    """Each row's values scaled to [0, 1] on the design's intervals."""
    spec_ranges = {n: sa.input_range(n, NOMINAL[n]) for n in names}
    return np.array(
        [
            [(r[n] - spec_ranges[n][0]) / (spec_ranges[n][1] - spec_ranges[n][0]) for n in names]
            for r in rows
        ]
    )


def _ishigami(u: np.ndarray, a: float = 7.0, b: float = 0.1) -> np.ndarray:
    x = -math.pi + 2 * math.pi * u
    return np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])


def _ishigami_indices(a: float = 7.0, b: float = 0.1) -> tuple[list[float], list[float]]:
    pi = math.pi
    v1 = 0.5 * (1 + b * pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * pi**8 * (1 / 18 - 1 / 50)
    var = v1 + v2 + v13
    return [v1 / var, v2 / var, 0.0], [(v1 + v13) / var, v2 / var, v13 / var]


def test_sobol_indices_of_the_ishigami_function_within_salibs_confidence() -> None:
    spec = sa.SensitivitySpec(samples=256, seed=3, method="sobol", parameters=THREE)
    rows = sa.design(spec, NOMINAL)
    assert len(rows) == 256 * (3 + 2)
    y = _ishigami(_unit(rows, THREE))
    out = sa.analyse(spec, rows, {"y": list(y)})["y"]
    s1, st = _ishigami_indices()
    assert out["samples_used"] == 256 and out["excluded_runs"] == 0
    for j, name in enumerate(THREE):
        got = out["indices"][name]
        # the bootstrap's 95 % half-width, with a floor for the estimator's own small bias
        assert abs(got["S1"] - s1[j]) <= max(got["S1_conf"], 0.02), (name, got, s1[j])
        assert abs(got["ST"] - st[j]) <= max(got["ST_conf"], 0.02), (name, got, st[j])
    assert out["ranking"] == ["cohesion_pa", "friction_angle_deg", "drive_gear_efficiency"]


def test_a_linear_model_has_s1_equal_st_in_proportion_to_its_variance_shares() -> None:
    names = ("kc", "kphi", "idle_power_w", "com_height_m")
    coef = np.array([1.0, 2.0, 0.0, 3.0])
    spec = sa.SensitivitySpec(samples=256, seed=1, method="sobol", parameters=names)
    rows = sa.design(spec, NOMINAL)
    y = _unit(rows, names) @ coef  # each unit input has variance 1/12: shares ∝ coef²
    out = sa.analyse(spec, rows, {"y": list(y)})["y"]
    shares = coef**2 / (coef**2).sum()
    for j, name in enumerate(names):
        got = out["indices"][name]
        assert got["S1"] == pytest.approx(shares[j], abs=max(2 * got["S1_conf"], 0.02))
        assert got["ST"] == pytest.approx(shares[j], abs=max(2 * got["ST_conf"], 0.02))
    assert out["ranking"][:3] == ["com_height_m", "kphi", "kc"]


def test_morris_ranks_a_linear_model_by_its_coefficients_times_interval() -> None:
    names = ("kc", "kphi", "idle_power_w")
    spec = sa.SensitivitySpec(samples=8, seed=2, parameters=names)
    assert spec.resolved_method == "morris"
    rows = sa.design(spec, NOMINAL)
    assert len(rows) == 8 * (3 + 1)
    y = _unit(rows, names) @ np.array([1.0, 5.0, 0.0])
    out = sa.analyse(spec, rows, {"y": list(y)})["y"]
    # a linear model's elementary effect is its coefficient times the whole interval, always
    assert out["indices"]["kphi"]["mu_star"] == pytest.approx(5.0)
    assert out["indices"]["kc"]["mu_star"] == pytest.approx(1.0)
    assert out["indices"]["idle_power_w"]["mu_star"] == pytest.approx(0.0, abs=1e-12)
    assert out["indices"]["kphi"]["sigma"] == pytest.approx(0.0, abs=1e-9)
    assert out["ranking"] == ["kphi", "kc", "idle_power_w"]


def test_a_group_with_a_failed_run_is_excluded_whole_and_counted() -> None:
    names = ("kc", "kphi")
    spec = sa.SensitivitySpec(samples=16, seed=0, method="sobol", parameters=names)
    rows = sa.design(spec, NOMINAL)
    y: list[float | None] = list(_unit(rows, names) @ np.array([1.0, 1.0]))
    y[1] = None  # in block 0
    y[5] = float("nan")  # in block 1 (blocks of D + 2 = 4 rows)
    y[6] = None  # also block 1
    out = sa.analyse(spec, rows, {"y": y})["y"]
    assert out["samples_used"] == 14
    assert out["excluded_groups"] == 2
    assert out["excluded_runs"] == 3
    assert out["indices"] is not None
    none_left = sa.analyse(spec, rows, {"y": [None] * len(rows)})["y"]
    assert none_left["indices"] is None and "at least 2" in none_left["reason"]


def test_the_gap_is_second_minus_best_by_nominal_energy_among_reached() -> None:
    nominal = {
        "A": {"status": "reached", "energy_wh": 3.0},
        "B": {"status": "reached", "energy_wh": 2.0},
        "C": {"status": "tipped_over", "energy_wh": 0.5},
        "D": {"status": "reached", "energy_wh": 2.5},
    }
    pair = sa.best_two(nominal)
    assert pair == ("B", "D")
    runs = {
        "B": [{"status": "reached", "energy_wh": 2.0}, {"status": "stalled", "energy_wh": 1.0}],
        "D": [{"status": "reached", "energy_wh": 1.5}, {"status": "reached", "energy_wh": 2.6}],
    }
    series = sa.output_series(runs, pair)
    assert series[sa.GAP_KEY] == [-0.5, None]
    assert series["energy_wh:B"] == [2.0, None]
    assert sa.best_two({"A": {"status": "reached", "energy_wh": 1.0}}) is None


def test_default_intervals_are_the_central_90_percent_of_the_soil_spreads() -> None:
    lo, hi = sa.input_range("kc", NOMINAL["kc"])  # lognormal, std 0.3
    assert lo == pytest.approx(NOMINAL["kc"] * math.exp(-1.6448536 * 0.3))
    assert hi == pytest.approx(NOMINAL["kc"] * math.exp(1.6448536 * 0.3))
    lo, hi = sa.input_range("friction_angle_deg", 37.2)  # normal, std 2°
    assert (lo, hi) == pytest.approx((37.2 - 3.2897, 37.2 + 3.2897), abs=1e-3)
    assert sa.input_range("drive_gear_efficiency", 0.98) == pytest.approx((0.88, 1.0))  # clipped
    assert set(sa.DEFAULT_PARAMETERS) >= {"cohesion_pa", "rebound_ratio", "com_height_m"}
    # a zero cohesion cannot vary multiplicatively: held fixed, not a zero-width interval
    spec = sa.SensitivitySpec(samples=4)
    assert "cohesion_pa" in sa.held_fixed(spec, {**NOMINAL, "cohesion_pa": 0.0})


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"samples": 24, "method": "sobol"}, "sensitivity.samples"),  # not a power of two
        ({"samples": 1}, "sensitivity.samples"),
        ({"samples": 4096}, "sensitivity.samples"),  # past the run limit
        ({"samples": 8, "method": "fast"}, "sensitivity.method"),
        ({"samples": 8, "parameters": ("nope",)}, "sensitivity.parameters"),
        ({"samples": 8, "seed": -1}, "sensitivity.seed"),
        ({"samples": True}, "sensitivity.samples"),
    ],
)
def test_a_bad_spec_names_its_field(kwargs, field) -> None:
    with pytest.raises(InputError) as exc:
        sa.SensitivitySpec(**kwargs)
    assert exc.value.field == field


def test_from_dict_refuses_unknown_options_and_round_trips() -> None:
    with pytest.raises(InputError) as exc:
        sa.SensitivitySpec.from_dict({"samples": 8, "levels": 4})
    assert exc.value.field == "sensitivity"
    spec = sa.SensitivitySpec.from_dict({"samples": 32, "seed": 4, "parameters": ["kc", "kphi"]})
    assert sa.SensitivitySpec.from_dict(spec.to_dict()) == spec
    assert spec.runs_per_candidate == 32 * 4


@pytest.mark.parametrize("kwargs", [{"samples": 16}, {"samples": 4}, {"samples": 8, "seed": 3}])
def test_design_size_is_the_designs_row_count_without_building_it(kwargs) -> None:
    spec = sa.SensitivitySpec(**kwargs)
    nominal = {**NOMINAL, "cohesion_pa": 0.0}  # one parameter held fixed
    rows = sa.design(spec, nominal)
    assert sa.design_size(spec, nominal) == len(rows)
    assert all("cohesion_pa" not in r for r in rows)
    assert sa.design(spec, nominal) == rows  # the same spec, the same rows
