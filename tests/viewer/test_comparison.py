"""The comparison table, recommendation, legend and charts from a plan result."""

from __future__ import annotations

from typing import Any

from roverpath_viewer import comparison as cmp


def candidate(label: str, length: float, w_l: tuple[float, float], sim: Any = None) -> dict:
    out: dict[str, Any] = {
        "label": label,
        "length_m": length,
        "weights": {
            "w_b": 0.25,
            "w_l_min": w_l[0],
            "w_l_max": w_l[1],
            "w_roll_min": (0.75 - w_l[1]) / 2,
            "w_roll_max": (0.75 - w_l[0]) / 2,
            "w_pitch_min": (0.75 - w_l[1]) / 2,
            "w_pitch_max": (0.75 - w_l[0]) / 2,
        },
    }
    if sim is not None:
        out["simulation"] = sim
    return out


RUN = {
    "status": "reached",
    "max_roll_deg": 5.2421,
    "max_pitch_deg": 10.307,
    "max_slip_ratio": 0.5763,
    "max_slip_angle_deg": 7.4374,
    "elapsed_s": 210.368,
    "energy_wh": 1.4984,
    "mean_power_w": 25.6423,
}


def test_planned_only_candidates_say_not_simulated() -> None:
    result = {
        "candidates": [
            candidate("A", 8.84, (0.56, 0.75), {"status": "not_simulated", "message": "…"}),
            candidate("B", 9.23, (0.44, 0.55)),
        ],
        "recommended": None,
        "recommendation": {"label": None, "reason": "no candidate was simulated"},
    }
    rows = cmp.table_rows(result)
    assert [r["path"] for r in rows] == ["A", "B"]
    assert all(r["outcome"] == cmp.NOT_SIMULATED for r in rows)
    assert rows[0]["W_L"] == "0.56–0.75" and rows[0]["length m"] == "8.84"
    assert rows[0]["energy Wh"] == "–"
    text = cmp.recommendation_markdown(result)
    assert "not simulated" in text and "no candidate was simulated" in text


def test_simulated_candidates_fill_table_two_and_star_the_recommended() -> None:
    stuck = {**RUN, "status": "stuck", "energy_wh": 0.8635}
    result = {
        "candidates": [
            candidate("A", 9.07, (0.58, 0.75), stuck),
            candidate("D", 13.8, (0, 0), RUN),
        ],
        "recommended": "D",
        "recommendation": "Path D needs the least energy among the runs that reached the goal.",
    }
    rows = cmp.table_rows(result)
    assert rows[1]["path"] == "D ★" and rows[0]["path"] == "A"
    assert rows[1]["W_L"] == "0.00"  # a one-point range shows one number
    assert rows[1]["outcome"] == "reached" and rows[0]["outcome"] == "stuck"
    assert rows[1]["max roll °"] == "5.24" and rows[1]["max slip ratio"] == "0.576"
    assert rows[1]["time s"] == "210.4" and rows[1]["energy Wh"] == "1.498"
    assert rows[1]["mean power W"] == "25.64"
    assert "Recommended: path D" in cmp.recommendation_markdown(result)
    table = cmp.table_markdown(result)
    assert table.count("\n") == 3 and "| D ★ |" in table


def test_recommended_label_nested_in_recommendation() -> None:
    result = {"candidates": [], "recommendation": {"label": "C", "reason": "least energy"}}
    assert cmp.recommended_label(result) == "C"


def test_job_status_shows_while_a_candidate_runs() -> None:
    result = {"candidates": [candidate("A", 8.0, (0.5, 0.75))]}
    assert cmp.table_rows(result, {"A": "running"})[0]["outcome"] == "running"


def test_legend_names_each_candidate_in_its_path_colour() -> None:
    result = {"candidates": [candidate("A", 8.0, (0.5, 0.75)), candidate("B", 9.0, (0, 0.5))]}
    html = cmp.legend_html(result)
    for i, label in enumerate("AB"):
        assert cmp.hex_of(cmp.colour_of(i)) in html and f"━━ {label}" in html


def test_charts_have_one_trace_per_simulated_candidate_and_series() -> None:
    series = {
        "A": {"t_s": [0, 1], "roll_deg": [0, 1], "pitch_deg": [0, 2], "total_power_w": [9, 10]},
    }
    attitude, power = cmp.charts(series, ["A", "B"])
    assert len(attitude.data) == 2 and len(power.data) == 1
    assert attitude.data[0].line.color == cmp.hex_of(cmp.colour_of(0))


def test_candidate_colours_are_distinct() -> None:
    assert len(set(cmp.CANDIDATE_RGB)) == len(cmp.CANDIDATE_RGB)


# --- past the paper: soil uncertainty, Pareto, operator paths -------------------------------


def sampled(p: float, ci: tuple[float, float], reached: int, energy: dict | None) -> dict:
    return {
        "samples": 3,
        "reached": reached,
        "success_probability": p,
        "success_probability_95": list(ci),
        "outcomes": {"reached": reached},
        "energy_wh": energy,
        "elapsed_s": None,
    }


ENERGY = {
    "mean": 1.2,
    "std": 0.1,
    "min": 1.05,
    "p10": 1.08,
    "p50": 1.1834,
    "p90": 1.3517,
    "max": 1.4,
}


def beyond_result() -> dict[str, Any]:
    a = candidate("A", 9.0, (0.5, 0.75), {**RUN, "status": "stuck"})
    a["uncertainty"] = sampled(0.0, (0.0, 0.5615), 0, None)
    b = candidate("B", 10.0, (0.2, 0.5), RUN)
    b["uncertainty"] = sampled(2 / 3, (0.2077, 0.9385), 2, ENERGY)
    c = candidate("C", 11.0, (0.0, 0.2), {**RUN, "energy_wh": 1.6})
    c["uncertainty"] = sampled(1.0, (0.4385, 1.0), 3, {**ENERGY, "p50": 1.5, "p90": 1.7})
    return {
        "candidates": [a, b, c],
        "recommended": "B",
        "recommendation": "Path B needs the least energy.",
        "pareto": {
            "objectives": ["energy_wh", "elapsed_s", "max_tilt_deg", "max_slip_ratio"],
            "front": ["B"],
            "dominated_by": {"B": [], "C": ["B"]},
            "not_eligible": {"A": "did not reach the goal (stuck)"},
            "values": {
                "B": {
                    "energy_wh": 1.4984,
                    "elapsed_s": 210.4,
                    "max_tilt_deg": 10.3,
                    "max_slip_ratio": 0.58,
                },
                "C": {
                    "energy_wh": 1.6,
                    "elapsed_s": 220.0,
                    "max_tilt_deg": 10.3,
                    "max_slip_ratio": 0.58,
                },
            },
        },
        "uncertainty": {
            "samples": 3,
            "recommended": "C",
            "recommendation": "Path C reaches the goal in 100 % of 3 soil samples.",
        },
    }


def test_risk_rows_give_reach_probability_interval_and_energy_percentiles() -> None:
    rows = cmp.risk_rows(beyond_result())
    assert list(rows) == [
        "Pareto-optimal",
        "P(reach goal)",
        "energy p50 Wh",
        "energy p90 Wh",
    ]
    assert rows["P(reach goal)"] == {
        "A": "0.00 (0.00–0.56) 0/3",
        "B": "0.67 (0.21–0.94) 2/3",
        "C": "1.00 (0.44–1.00) 3/3",
    }
    assert rows["energy p50 Wh"] == {"A": "–", "B": "1.183", "C": "1.500"}
    assert rows["energy p90 Wh"]["B"] == "1.352"
    assert rows["Pareto-optimal"] == {"A": "not eligible", "B": "yes", "C": "no (by B)"}


def test_without_samples_only_the_pareto_row_and_operator_paths_read_dash() -> None:
    result = beyond_result()
    for c in result["candidates"]:
        del c["uncertainty"]
    rows = cmp.risk_rows(result, [{"id": "op-1", "status": "reached"}])
    assert list(rows) == ["Pareto-optimal"]
    assert rows["Pareto-optimal"]["op-1"] == "– (operator)"
    assert cmp.energy_figure(result) is None
    table = cmp.risk_table_markdown(result, [{"id": "op-1"}])
    assert table.splitlines()[0] == "| | A | B | C | op-1 |"


def test_risk_aware_sentence_stands_beside_the_deterministic_one() -> None:
    text = cmp.recommendation_markdown(beyond_result())
    assert text.index("Recommended: path B") < text.index("Risk-aware (3 soil samples): path C")
    assert "100 % of 3 soil samples" in text
    result = beyond_result()
    result["uncertainty"]["recommended"] = None
    assert "no path is reliable enough" in cmp.recommendation_markdown(result)


def test_energy_boxes_span_p10_to_p90_for_the_sampled_candidates_that_reached() -> None:
    fig = cmp.energy_figure(beyond_result())
    assert fig is not None
    assert [t.name for t in fig.data] == ["B", "C"]  # A never reached: no energy to show
    b = fig.data[0]
    assert (b.q1, b.median, b.q3) == ((1.08,), (1.1834,), (1.3517,))
    assert (b.lowerfence, b.upperfence) == ((1.05,), (1.4,))
    assert b.marker.color == cmp.hex_of(cmp.colour_of(1))


def test_pareto_chart_highlights_the_front_and_fades_the_dominated() -> None:
    fig = cmp.pareto_figure(beyond_result())
    assert fig is not None
    front, dominated = fig.data
    assert front.name == "Pareto front" and list(front.text) == ["B"]
    assert list(front.x) == [1.4984] and list(front.y) == [10.3]
    assert dominated.name == "dominated" and list(dominated.text) == ["C"]
    assert dominated.marker.opacity < front.marker.opacity
    assert "not in the view: A" in fig.layout.annotations[0].text
    assert cmp.pareto_figure({"candidates": []}) is None


def test_operator_paths_follow_the_candidates_with_the_same_columns() -> None:
    path = {
        "id": "op-1",
        "name": "ridge",
        "status": "reached",
        "length_m": 8.756,
        "simulation": RUN,
    }
    queued = {"id": "op-2", "status": "queued", "length_m": None, "simulation": None}
    rows = cmp.table_rows(beyond_result(), None, [path, queued])
    assert [r["path"] for r in rows] == ["A", "B ★", "C", "op-1", "op-2"]
    assert list(rows[3]) == list(rows[0])
    assert rows[3]["length m"] == "8.76" and rows[3]["energy Wh"] == "1.498"
    assert rows[3]["W_L"] == "operator" and rows[4]["outcome"] == "queued"
    html = cmp.legend_html(beyond_result(), [path])
    assert "╌╌ op-1" in html and "ridge" in html


def test_operator_paths_are_dashed_grey_in_the_charts() -> None:
    series = {
        lb: {"t_s": [0, 1], "roll_deg": [0, 1], "pitch_deg": [0, 2], "total_power_w": [9, 10]}
        for lb in ("A", "op-1")
    }
    attitude, power = cmp.charts(series, ["A"], ["op-1"])
    assert [t.name for t in attitude.data] == ["A", "A", "op-1", "op-1"]
    assert [t.name for t in power.data] == ["A", "op-1"]
    assert power.data[1].line.dash == "dash"
    assert power.data[1].line.color == cmp.hex_of(cmp.OPERATOR_CHART_RGB)


def with_operator_path() -> dict[str, Any]:
    """beyond_result with the shares of the draws and an operator path the API merged in."""
    result = beyond_result()
    shares = ((0.0, 0), (1 / 3, 1), (1 / 3, 1))
    for c, (share, draws) in zip(result["candidates"], shares, strict=True):
        c["uncertainty"] |= {"p_least_energy": round(share, 6), "least_energy_draws": draws}
    op_block = sampled(1 / 3, (0.06, 0.79), 1, {**ENERGY, "p50": 1.2, "p90": 1.25})
    op_block |= {"p_least_energy": 0.333333, "least_energy_draws": 1}
    result["operator_paths"] = [
        {
            "label": "op-1",
            "source": "operator",
            "simulation": {**RUN, "energy_wh": 1.45},
            "pareto_optimal": True,
            "uncertainty": op_block,
        }
    ]
    result["pareto"]["front"] = ["B", "op-1"]
    result["pareto"]["dominated_by"]["op-1"] = []
    result["pareto"]["operator_paths"] = ["op-1"]
    result["pareto"]["values"]["op-1"] = {
        "energy_wh": 1.45,
        "elapsed_s": 230.0,
        "max_tilt_deg": 11.0,
        "max_slip_ratio": 0.6,
    }
    result["uncertainty"] |= {
        "recommendation_stability": 0.333333,
        "recommendation_stability_explanation": "B, the deterministic recommendation, is "
        "the least-energy candidate in 1 of 3 draws",
    }
    return result


def test_the_risk_table_shows_the_least_energy_shares_and_the_merged_operator_path() -> None:
    rows = cmp.risk_rows(with_operator_path(), [{"id": "op-1", "status": "reached"}])
    assert list(rows) == [
        "Pareto-optimal",
        "P(reach goal)",
        "P(least energy)",
        "energy p50 Wh",
        "energy p90 Wh",
    ]
    assert rows["P(least energy)"] == {
        "A": "0.00 0/3",
        "B": "0.33 1/3",
        "C": "0.33 1/3",
        "op-1": "0.33 1/3",
    }
    assert rows["Pareto-optimal"]["op-1"] == "yes (operator)"
    assert rows["energy p50 Wh"]["op-1"] == "1.200"
    # a path the result does not hold yet (still driving) reads "–"
    later = cmp.risk_rows(with_operator_path(), [{"id": "op-2", "status": "running"}])
    assert later["P(least energy)"]["op-2"] == "–"
    assert later["Pareto-optimal"]["op-2"] == "– (operator)"


def test_the_recommendation_stability_stands_beside_the_risk_aware_verdict() -> None:
    text = cmp.recommendation_markdown(with_operator_path())
    assert "Recommendation stability: 0.33" in text
    assert "1 of 3 draws" in text
    result = with_operator_path()
    result["uncertainty"]["recommendation_stability"] = None
    assert "Recommendation stability: none" in cmp.recommendation_markdown(result)


def test_operator_paths_in_the_pareto_chart_are_grey_diamonds() -> None:
    fig = cmp.pareto_figure(with_operator_path())
    assert fig is not None
    front = next(t for t in fig.data if t.name == "Pareto front")
    at = list(front.text).index("op-1")
    assert front.marker.symbol[at] == "diamond"
    assert front.marker.color[at] == cmp.hex_of(cmp.OPERATOR_CHART_RGB)
    assert front.marker.symbol[list(front.text).index("B")] == "circle"
