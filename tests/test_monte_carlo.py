"""Soil-uncertainty Monte Carlo through the pipeline (docs/uncertainty.md)."""

from __future__ import annotations

import json

import pytest

from roverpath.evaluation.draws import DEFAULT_RUN_SPREADS
from roverpath.evaluation.uncertainty import UncertaintySpec
from roverpath.pipeline import monte_carlo_candidate, monte_carlo_samples, run_pipeline
from roverpath.planning.operator_path import prepare_operator_path
from roverpath.terrain.fractal import FractalSpec, fractal_terrain

TERRAIN = fractal_terrain(FractalSpec(size_m=4.0, nodes=26, sigma_m=0.05, seed=3))
START, GOAL = (0.8, 0.8), (3.2, 3.0)


@pytest.fixture(scope="module")
def deterministic():
    return run_pipeline(TERRAIN, START, GOAL)


def test_with_zero_variance_every_sample_is_the_deterministic_run(deterministic) -> None:
    zero = {k: {"std": 0} for k in DEFAULT_RUN_SPREADS}
    spec = UncertaintySpec(samples=3, seed=5, spreads=zero)
    for cand in deterministic.planning.candidates:
        runs = monte_carlo_samples(
            TERRAIN,
            cand.smoothed_xyz_m,
            deterministic.params,
            "lunar-regolith-simulant",
            spec,
            range(3),
        )
        index = deterministic.indices[cand.label].to_dict()
        for r in runs:
            for key in ("status", "energy_wh", "elapsed_s", "max_roll_deg", "max_slip_ratio"):
                assert r[key] == index[key], (cand.label, key)


def test_the_same_seed_gives_the_same_distributions_and_another_seed_others(deterministic) -> None:
    spec = UncertaintySpec(samples=4, seed=9)
    a = run_pipeline(TERRAIN, START, GOAL, uncertainty=spec).to_dict()
    b = run_pipeline(TERRAIN, START, GOAL, uncertainty=spec).to_dict()
    c = run_pipeline(TERRAIN, START, GOAL, uncertainty=UncertaintySpec(samples=4, seed=10))
    blocks = lambda d: [x["uncertainty"] for x in d["candidates"]]  # noqa: E731
    assert blocks(a) == blocks(b)
    assert blocks(a) != blocks(c.to_dict())
    assert a["uncertainty"]["recommendation"] == b["uncertainty"]["recommendation"]
    json.dumps(a, allow_nan=False)  # the result stays strict JSON
    for cand in a["candidates"]:
        u = cand["uncertainty"]
        assert u["samples"] == 4
        assert 0.0 <= u["success_probability"] <= 1.0
        if u["reached"]:
            e = u["energy_wh"]
            assert e["min"] <= e["p10"] <= e["p50"] <= e["p90"] <= e["max"]


def test_chunks_drawn_by_different_workers_add_up_to_the_whole_run(deterministic) -> None:
    cand = deterministic.to_dict()["candidates"][0]
    spec = {"samples": 5, "seed": 2}
    whole = monte_carlo_candidate(TERRAIN, cand, "default", None, None, spec, range(5))
    parts = monte_carlo_candidate(TERRAIN, cand, "default", None, None, spec, [3, 4])
    parts += monte_carlo_candidate(TERRAIN, cand, "default", None, None, spec, range(3))
    assert sorted(parts, key=lambda s: s["index"]) == whole
    assert len({json.dumps(s["soil"], sort_keys=True) for s in whole}) == 5  # five soils


def test_every_path_is_driven_on_the_same_soils(deterministic) -> None:
    spec = UncertaintySpec(samples=2, seed=4)
    first = deterministic.planning.candidates[0].smoothed_xyz_m
    other = prepare_operator_path(TERRAIN, [[0.8, 0.8], [2.5, 1.0], [3.2, 3.0]])
    runs = [
        monte_carlo_samples(TERRAIN, p, deterministic.params, "dry-sand", spec, range(2))
        for p in (first, other)
    ]
    assert [s["soil"] for s in runs[0]] == [s["soil"] for s in runs[1]]
    assert [s["energy_wh"] for s in runs[0]] != [s["energy_wh"] for s in runs[1]]


def test_a_result_carries_the_pareto_view(deterministic) -> None:
    d = deterministic.to_dict()
    front = d["pareto"]["front"]
    assert front and set(front) <= {c["label"] for c in d["candidates"]}
    assert [c["pareto_optimal"] for c in d["candidates"]] == [
        c["label"] in front for c in d["candidates"]
    ]
    assert "uncertainty" not in d  # only when asked


def test_with_a_soil_map_zero_variance_is_the_deterministic_map_run() -> None:
    from roverpath.terrain.soil_map import soil_map_from_regions

    soil_map = soil_map_from_regions(
        TERRAIN,
        "lunar-regolith-simulant",
        [{"polygon_m": [[0, 0], [4, 0], [4, 1.9], [0, 1.9]], "soil": "lete-sand"}],
    )
    det = run_pipeline(TERRAIN, START, GOAL, soil_map=soil_map)
    cand = det.planning.candidates[0]
    zero = UncertaintySpec(2, seed=1, spreads={k: {"std": 0} for k in DEFAULT_RUN_SPREADS})
    runs = monte_carlo_samples(
        TERRAIN,
        cand.smoothed_xyz_m,
        det.params,
        "lunar-regolith-simulant",
        zero,
        range(2),
        soil_map=soil_map,
    )
    assert all(r["energy_wh"] == det.indices[cand.label].to_dict()["energy_wh"] for r in runs)
    varied = monte_carlo_samples(
        TERRAIN,
        cand.smoothed_xyz_m,
        det.params,
        "lunar-regolith-simulant",
        UncertaintySpec(2, seed=1),
        range(2),
        soil_map=soil_map,
    )
    assert varied[0]["energy_wh"] != varied[1]["energy_wh"]
    # the record holds the draw of the soil under the start (LETE sand in the south strip)
    lete = soil_map.soil_at_xy(*START)
    assert lete.name == "lete-sand"
    assert varied[0]["soil"]["kphi"] != pytest.approx(lete.pressure_sinkage.kphi_n_per_m_np2)


# --- the model's own parameters in the draws, and the comparison over common draws ----------
def test_the_draws_vary_the_model_too_and_leave_the_soil_draws_as_they_were(deterministic) -> None:
    from roverpath.terramechanics.uncertainty import (
        distribution_from_dict,
        sample_soil,
        varied_values,
    )

    spec = UncertaintySpec(samples=3, seed=11)
    cand = deterministic.planning.candidates[0]
    runs = monte_carlo_samples(
        TERRAIN, cand.smoothed_xyz_m, deterministic.params, "dry-sand", spec, range(3)
    )
    soil_dist = distribution_from_dict("dry-sand", None)
    for r in runs:
        # the soil of draw i is what the soil-only draw gave before the model joined
        assert r["soil"] == varied_values(sample_soil(soil_dist, 11, r["index"]))
        assert set(r["model"]) == {"drive_gear_efficiency", "idle_power_w", "com_height_m"}
    assert len({json.dumps(r["model"], sort_keys=True) for r in runs}) == 3


def test_energy_rises_with_the_drawn_idle_power_by_idle_power_times_time(deterministic) -> None:
    # only the idle power varies: it adds its power over the run's time and nothing else
    spreads = {k: {"std": 0} for k in DEFAULT_RUN_SPREADS}
    spreads["idle_power_w"] = {"distribution": "lognormal", "std": 1.0}
    spec = UncertaintySpec(samples=5, seed=2, spreads=spreads)
    cand = deterministic.planning.candidates[0]
    nominal = deterministic.indices[cand.label]
    idle_w = 4 * (deterministic.params.drive.motor.idle_power_w)
    idle_w += 4 * deterministic.params.steering.motor.idle_power_w
    runs = monte_carlo_samples(
        TERRAIN,
        cand.smoothed_xyz_m,
        deterministic.params,
        "lunar-regolith-simulant",
        spec,
        range(5),
    )
    by_idle = sorted(runs, key=lambda r: r["model"]["idle_power_w"])
    energies = [r["energy_wh"] for r in by_idle]
    assert energies == sorted(energies) and len(set(energies)) == 5  # strictly rising
    for r in runs:
        assert r["elapsed_s"] == pytest.approx(nominal.elapsed_s, abs=1e-9)  # the nominal motion
        extra_wh = (r["model"]["idle_power_w"] - idle_w) * r["elapsed_s"] / 3600.0
        assert r["energy_wh"] == pytest.approx(nominal.energy_wh + extra_wh, abs=2e-4)


def _with_operator_path(result, spec):
    """``result`` (a run_pipeline result) as a document with an operator path driven on the
    same draws; returns the document and the samples by label."""
    from roverpath.evaluation.result import add_comparisons
    from roverpath.pipeline import evaluate_operator_path

    doc = result.to_dict()
    op = evaluate_operator_path(TERRAIN, [[0.8, 0.8], [2.5, 1.0], [3.2, 3.0]])
    op["simulation"].pop("trajectory")
    doc["operator_paths"] = [{"label": "op-1", "source": "operator", **op}]
    samples = dict(result.samples)
    samples["op-1"] = monte_carlo_candidate(
        TERRAIN, op, "default", None, None, spec.to_dict(), range(spec.samples)
    )
    return add_comparisons(doc, samples, spec, soil=result.soil_name), samples


def test_least_energy_shares_add_up_to_the_share_of_draws_in_which_any_path_reached() -> None:
    spec = UncertaintySpec(samples=8, seed=21)
    doc, samples = _with_operator_path(run_pipeline(TERRAIN, START, GOAL, uncertainty=spec), spec)
    paths = [*doc["candidates"], *doc["operator_paths"]]
    reached = [
        any(s["status"] == "reached" for lb in samples for s in samples[lb] if s["index"] == i)
        for i in range(spec.samples)
    ]
    counts = [p["uncertainty"]["least_energy_draws"] for p in paths]
    assert sum(counts) == sum(reached) == doc["uncertainty"]["any_reached_draws"]
    shares = [p["uncertainty"]["p_least_energy"] for p in paths]
    assert sum(shares) == pytest.approx(sum(reached) / spec.samples, abs=1e-5)
    # the operator path is in the Pareto view, marked, and has its own uncertainty block
    assert doc["pareto"]["operator_paths"] == ["op-1"]
    assert "op-1" in {**doc["pareto"]["values"], **doc["pareto"]["not_eligible"]}
    op = doc["operator_paths"][0]
    assert op["uncertainty"]["samples"] == spec.samples
    assert op["pareto_optimal"] == ("op-1" in doc["pareto"]["front"])
    # the stability is the candidates' own: the recommended candidate's share among them
    recommended = doc["recommended"]
    if recommended is not None:
        alone = run_pipeline(TERRAIN, START, GOAL, uncertainty=spec).to_dict()["uncertainty"]
        assert doc["uncertainty"]["recommendation_stability"] == alone["recommendation_stability"]


def test_with_every_spread_zero_the_recommendation_is_stable() -> None:
    zero = {k: {"std": 0} for k in DEFAULT_RUN_SPREADS}
    spec = UncertaintySpec(samples=3, seed=5, spreads=zero)
    doc = run_pipeline(TERRAIN, START, GOAL, uncertainty=spec).to_dict()
    recommended = doc["recommended"]
    assert recommended is not None  # the deterministic run reached
    assert doc["uncertainty"]["recommendation_stability"] == 1.0
    for c in doc["candidates"]:
        assert c["uncertainty"]["p_least_energy"] == (1.0 if c["label"] == recommended else 0.0)
