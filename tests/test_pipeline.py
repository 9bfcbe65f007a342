"""Plan → simulate → evaluate in-process, and ``roverpath plan`` end to end
(docs/architecture.md)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from roverpath.cli import main as run
from roverpath.dynamics import DynamicsParams
from roverpath.errors import InputError
from roverpath.pipeline import candidate_time_series, run_pipeline
from roverpath.terrain.fractal import (
    DEFAULT_DEMO_GOAL_M,
    DEFAULT_DEMO_START_M,
    FractalSpec,
    default_demo_terrain,
    fractal_terrain,
)

STATUSES = {"reached", "stuck", "rollover", "deviated", "timeout"}

#: The default demo's results as the JSON carries them (energy to 1e-4 Wh), dt = 4 ms; they are
#: docs/paper-reproduction.md's table ("Ours, default settings": 1.226, 1.211, 1.142, 1.185 Wh;
#: 29.9, 27.1, 23.5, 23.9 W; 147.6, 160.7, 175.0, 178.3 s) to its rounding.
DEMO_ENERGY_WH = {"A": 1.2263, "B": 1.2115, "C": 1.1425, "D": 1.1848}
DEMO_MEAN_POWER_W = {"A": 29.9133, "B": 27.145, "C": 23.5044, "D": 23.9268}
DEMO_ELAPSED_S = {"A": 147.584, "B": 160.668, "C": 174.988, "D": 178.268}
#: The tolerances are what the step study supports: halving the default step (4 → 2 ms)
#: moves the energies by 4.6e-4 Wh (A: 1.22631 → 1.22677), 3.4e-4 (B), 5.6e-5 (C)
#: and 2.5e-5 Wh (D), the times by at most 0.012 s (measured for this change). Digits below
#: that are integration error, not a result: energy ±5e-4 Wh (0.04 %, 1/80 of the gap the
#: recommendation rests on, C 1.1425 vs D 1.1848 Wh), time ±0.02 s, mean power ±0.02 W
#: (5e-4 Wh over ~150 s is 0.012 W). The values are still the 4 ms step's of the integrator before
#: the drive joints were coupled to the chassis (issue 15 §6); the default 10 ms step of the
#: coupled one gives 1.2266, 1.2118, 1.1426, 1.1848 Wh and 147.57, 160.66, 174.99, 178.27 s,
#: and a 1 ms step of it 1.2268, 1.2119, 1.1425, 1.1847 Wh: inside these tolerances.
ENERGY_TOL_WH = 5e-4
POWER_TOL_W = 0.02
ELAPSED_TOL_S = 0.02


def test_pipeline_json_carries_a_simulation_block_per_candidate_and_a_recommendation() -> None:
    terrain = fractal_terrain(FractalSpec(size_m=4.0, nodes=26, sigma_m=0.05, seed=3))
    result = run_pipeline(terrain, (0.8, 0.8), (3.2, 3.0))
    payload = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert payload["candidates"]
    for cand in payload["candidates"]:
        sim = cand["simulation"]
        assert sim["status"] in STATUSES
        for key in (
            "max_roll_deg",
            "max_pitch_deg",
            "max_slip_ratio",
            "max_slip_angle_deg",
            "elapsed_s",
            "energy_wh",
            "mean_power_w",
            "length_travelled_m",
        ):
            assert isinstance(sim[key], float)
        assert {"t_s", "x_m", "y_m", "z_m", "detail"} <= set(sim["event"])
    reached = [c for c in payload["candidates"] if c["simulation"]["status"] == "reached"]
    if reached:
        best = min(reached, key=lambda c: c["simulation"]["energy_wh"])
        assert payload["recommended"] == best["label"]
    else:
        assert payload["recommended"] is None
    assert payload["recommendation"]
    series = candidate_time_series(result, payload["candidates"][0]["label"])
    assert np.all(np.diff(series["t_s"])[:-1] <= 0.1 + 1e-9)
    assert {"roll_deg", "pitch_deg", "total_power_w", "slip_ratio_0"} <= set(series)
    with pytest.raises(InputError):
        candidate_time_series(result, "Z")


@pytest.fixture(scope="module")
def demo() -> dict:  # type: ignore[type-arg]
    # the pinned DEMO_* are the direct wheel model's (the reference); the default force table
    # is held to it in tests/test_force_table_runs.py (energy within 0.07 % here)
    direct = DynamicsParams()
    direct = replace(direct, contact=replace(direct.contact, wheel_model="direct"))
    return run_pipeline(
        default_demo_terrain(), DEFAULT_DEMO_START_M, DEFAULT_DEMO_GOAL_M, params=direct
    ).to_dict()


def test_paper_demonstration_on_the_default_terrain(demo: dict) -> None:  # type: ignore[type-arg]
    # Paper §5: 3–6 candidates; the most cautious is the longest and reaches the goal with the
    # lowest roll of the runs that reached it; elapsed time ≈ distance driven / 0.06 m/s;
    # energy, mean power and time are the demo's own, pinned (DEMO_* above; the paper's are
    # 0.98–1.22 Wh and 18–24 W, docs/paper-reproduction.md compares them).
    cands = demo["candidates"]
    assert 3 <= len(cands) <= 6
    lengths = [c["length_m"] for c in cands]
    assert max(lengths) == lengths[-1] and min(lengths) == lengths[0]
    last = cands[-1]["simulation"]
    assert last["status"] == "reached"
    reached = [c["simulation"] for c in cands if c["simulation"]["status"] == "reached"]
    assert last["max_roll_deg"] == min(s["max_roll_deg"] for s in reached)
    for s in reached:
        assert s["elapsed_s"] == pytest.approx(s["length_travelled_m"] / 0.06, rel=0.05)
    by_label = {c["label"]: c["simulation"] for c in cands}
    assert {label: s["energy_wh"] for label, s in by_label.items()} == pytest.approx(
        DEMO_ENERGY_WH, abs=ENERGY_TOL_WH
    )
    assert {label: s["mean_power_w"] for label, s in by_label.items()} == pytest.approx(
        DEMO_MEAN_POWER_W, abs=POWER_TOL_W
    )
    assert {label: s["elapsed_s"] for label, s in by_label.items()} == pytest.approx(
        DEMO_ELAPSED_S, abs=ELAPSED_TOL_S
    )
    # the shortest path is not the recommended (least-energy feasible) one
    assert demo["recommended"] is not None and demo["recommended"] != cands[0]["label"]


def test_every_default_demo_candidate_reaches_and_the_shortest_costs_more_than_the_winner(
    demo: dict,  # type: ignore[type-arg]
) -> None:
    """On the default terrain every candidate completes, as in the paper's Table 2, and the
    shortest path's climb over the hill costs more energy than the recommended path (fixed:
    on an earlier, rougher default three of four candidates stalled on climbs past this soil's
    limit, so the "not the shortest" result came from stalling, not from energy)."""
    sims = {c["label"]: c["simulation"] for c in demo["candidates"]}
    assert all(s["status"] == "reached" for s in sims.values())
    shortest = demo["candidates"][0]["label"]
    assert sims[shortest]["energy_wh"] > sims[demo["recommended"]]["energy_wh"]
    assert sims[shortest]["mean_power_w"] > sims[demo["recommended"]]["mean_power_w"]


def test_plan_prints_table_2_and_the_recommendation_and_writes_the_json(
    tmp_path, capsys: pytest.CaptureFixture[str]
) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "plan.json"
    assert run(["plan", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for row in ("Roll angle (abs.) (deg)", "Energy consumed (Wh)", "Elapsed time (sec)"):
        assert row in text
    assert "recommended:" in text
    payload = json.loads(out.read_text())
    assert all("simulation" in c for c in payload["candidates"])
    assert "recommended" in payload and "simulation_settings" in payload


def test_plan_simulates_on_the_soil_it_is_given(capsys: pytest.CaptureFixture[str]) -> None:
    # The Apollo-derived soil has a smaller shear modulus K than the simulant: the same climbs
    # that stall the rover on the simulant are driven at lower slip, so every candidate arrives.
    assert run(["plan", "--soil", "apollo-lunar-soil", "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["simulation_settings"]["soil"] == "apollo-lunar-soil"
    statuses = [c["simulation"]["status"] for c in payload["candidates"]]
    assert statuses == ["reached"] * len(statuses)
    assert payload["recommended"] in [c["label"] for c in payload["candidates"]]


def test_simulate_candidate_drives_one_candidate_of_the_planning_json() -> None:
    # the job workers' entry point: a candidate as the planning JSON holds it
    terrain = default_demo_terrain()
    from roverpath.planning import plan_candidates

    plan = plan_candidates(terrain, DEFAULT_DEMO_START_M, DEFAULT_DEMO_GOAL_M).to_dict()
    from roverpath.pipeline import simulate_candidate

    out = simulate_candidate(terrain, plan["candidates"][-1], "default", None, {"dt_s": 0.008})
    assert out["status"] == "reached"
    traj = out.pop("trajectory")
    assert len(traj["t_s"]) == out["samples"] and "total_power_w" in traj
    json.dumps(out, allow_nan=False)
    with pytest.raises(InputError):
        simulate_candidate(terrain, plan["candidates"][0], "default", None, {"warp": 9})
    with pytest.raises(InputError):
        simulate_candidate(terrain, {"label": "A"}, "default", None, None)


def test_simulate_candidate_with_a_soil_map_matches_the_pipeline_run() -> None:
    # the job workers' path and the in-process pipeline must drive the same soil map alike
    from roverpath.pipeline import simulate_candidate
    from roverpath.planning import PlannerSpec
    from roverpath.terrain.soil_map import make_soil_map

    terrain = fractal_terrain(FractalSpec(size_m=4.0, nodes=26, sigma_m=0.05, seed=3))
    classes = np.zeros(terrain.shape, dtype=np.uint8)
    classes[:, terrain.cols // 2 :] = 1  # firm west half, loose east half
    soil_map = make_soil_map(classes, {0: "lete-sand", 1: "dry-sand"}, terrain)
    result = run_pipeline(
        terrain, (0.8, 0.8), (3.2, 3.0), spec=PlannerSpec(max_candidates=1), soil_map=soil_map
    )
    payload = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert payload["simulation_settings"]["soil_map"]["legend"] == {
        "0": "lete-sand",
        "1": "dry-sand",
    }
    cand = payload["candidates"][0]
    out = simulate_candidate(terrain, cand, "default", None, None, soil_map=soil_map)
    assert out["energy_wh"] == cand["simulation"]["energy_wh"]
    uniform = simulate_candidate(terrain, cand, "default", "dry-sand", None)
    assert uniform["energy_wh"] > out["energy_wh"]  # half the way on firm sand is cheaper
