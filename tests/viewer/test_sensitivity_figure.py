"""The viewer's sensitivity chart from a plan result's ``sensitivity`` block."""

from __future__ import annotations

from typing import Any

from roverpath_viewer import comparison as cmp


def _gap(method: str) -> dict[str, Any]:
    if method == "sobol":
        indices = {
            "kphi": {"S1": 0.5, "S1_conf": 0.1, "ST": 0.6, "ST_conf": 0.12},
            "cohesion_pa": {"S1": 0.05, "S1_conf": 0.03, "ST": 0.08, "ST_conf": 0.02},
        }
    else:
        indices = {
            "kphi": {"mu": 0.02, "mu_star": 0.03, "mu_star_conf": 0.01, "sigma": 0.004},
            "cohesion_pa": {"mu": 0.0, "mu_star": 0.001, "mu_star_conf": 0.0, "sigma": 0.0},
        }
    return {
        "output": "energy_gap_wh",
        "best": "C",
        "second": "D",
        "ranking_swaps": 3,
        "method": method,
        "samples_used": 30,
        "excluded_groups": 2,
        "excluded_runs": 2,
        "indices": indices,
        "ranking": ["kphi", "cohesion_pa"],
        "deciding": ["kphi"],
    }


def test_sobol_bars_are_st_then_s1_with_their_half_widths_largest_first() -> None:
    result = {"sensitivity": {"outputs": [{"output": "energy_wh", "indices": None}, _gap("sobol")]}}
    fig = cmp.sensitivity_figure(result)
    assert fig is not None
    st, s1 = fig.data
    assert list(st.x) == ["kphi", "cohesion_pa"] and list(st.y) == [0.6, 0.08]
    assert list(st.error_y.array) == [0.12, 0.02]
    assert list(s1.y) == [0.5, 0.05] and list(s1.error_y.array) == [0.1, 0.03]
    title = fig.layout.title.text
    assert "D − C" in title and "kphi" in title and "swapped in 3 runs" in title


def test_morris_bars_are_mu_star_and_sigma() -> None:
    fig = cmp.sensitivity_figure({"sensitivity": {"outputs": [_gap("morris")]}})
    assert fig is not None
    mu_star, sigma = fig.data
    assert list(mu_star.y) == [0.03, 0.001] and list(mu_star.error_y.array) == [0.01, 0.0]
    assert list(sigma.y) == [0.004, 0.0]


def test_no_chart_without_a_sensitivity_or_without_gap_indices() -> None:
    assert cmp.sensitivity_figure({}) is None
    gap = {**_gap("sobol"), "indices": None}
    assert cmp.sensitivity_figure({"sensitivity": {"outputs": [gap]}}) is None
