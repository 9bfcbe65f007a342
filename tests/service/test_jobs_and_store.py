"""The job steps and the store on the real Redis, without Celery in between.

The simulate step is driven with a stand-in simulator here (the ``simulator`` seam of
``steps.run_simulation``, whose default is ``roverpath.pipeline.simulate_candidate``), so the
wiring that takes its answer (summary, trajectory, outcome) into the store, the recommendation
and the trajectory endpoints is tested with outcomes chosen by the test.
"""

from __future__ import annotations

import csv
import io
import time
from typing import Any

import httpx
import numpy as np
import pytest
from service_helpers import SMALL_GOAL_M, SMALL_START_M, small_terrain

from roverpath.jobs import steps
from roverpath.store import Store
from roverpath.store.codec import pack_elevation, unpack_elevation


def fake_simulator(energy_by_label: dict[str, float], outcome: dict[str, str] | None = None):  # type: ignore[no-untyped-def]
    calls: list[tuple[str, str, str]] = []

    def simulate_candidate(
        terrain: Any, candidate: dict[str, Any], rover: str, soil: str, options: dict[str, Any]
    ) -> dict[str, Any]:
        label = candidate["label"]
        calls.append((label, rover, soil))
        n = len(candidate["smoothed_xyz"])
        t = [0.1 * i for i in range(n)]
        return {
            "status": (outcome or {}).get(label, "reached"),
            "energy_wh": energy_by_label.get(label, 1.0),
            "elapsed_s": t[-1],
            "max_roll_deg": 3.0,
            "trajectory": {
                "t_s": t,
                "x_m": [p[0] for p in candidate["smoothed_xyz"]],
                "y_m": [p[1] for p in candidate["smoothed_xyz"]],
            },
        }

    simulate_candidate.calls = calls  # type: ignore[attr-defined]
    return simulate_candidate


def planned(store: Store) -> tuple[str, list[str]]:
    record = store.terrains.save(small_terrain(), name="jobs test")
    plan = store.plans.create(
        record.id,
        {
            "terrain_id": record.id,
            "start_m": list(SMALL_START_M),
            "goal_m": list(SMALL_GOAL_M),
            "soil": "dry-sand",
        },
    )
    labels = steps.run_planning(store, plan.id)
    assert labels, "the small map has candidates"
    return plan.id, labels


def test_elevations_are_stored_exactly() -> None:
    z = np.array(small_terrain().elevation_m)
    z[3, 4] = np.nan
    back = unpack_elevation(pack_elevation(z))
    np.testing.assert_array_equal(back, z)


def test_simulated_candidates_are_recommended_by_energy_and_trajectories_served(
    stack: Any, http: httpx.Client
) -> None:
    store = stack.store
    plan_id, labels = planned(store)
    energies = {label: 2.0 + i for i, label in enumerate(labels)}
    energies[labels[-1]] = 0.5  # the most cautious one is cheapest
    simulate = fake_simulator(energies, outcome={labels[0]: "stuck"})
    for label in labels:
        assert steps.run_simulation(store, plan_id, label, simulator=simulate) in (
            "reached",
            "stuck",
        )
    assert [c[0] for c in simulate.calls] == labels
    assert all(c[1:] == ("default", "dry-sand") for c in simulate.calls)
    # a redelivered simulate job does not run again
    steps.run_simulation(store, plan_id, labels[0], simulator=simulate)
    assert len(simulate.calls) == len(labels)
    assert steps.run_evaluation(store, plan_id)

    body = http.get(f"/api/v1/plans/{plan_id}").json()
    assert body["status"] == "succeeded"
    result = body["result"]
    assert result["recommended"] == labels[-1]
    assert "least energy" in result["recommendation"]
    sims = {c["label"]: c["simulation"] for c in result["candidates"]}
    assert sims[labels[0]]["status"] == "stuck"
    assert "trajectory" not in sims[labels[0]]  # stored on its own, not in the result

    label = labels[1]
    traj = http.get(f"/api/v1/plans/{plan_id}/candidates/{label}/trajectory").json()
    assert traj["label"] == label and set(traj["columns"]) == {"t_s", "x_m", "y_m"}
    text = http.get(f"/api/v1/plans/{plan_id}/candidates/{label}/trajectory.csv").text
    rows = list(csv.reader(io.StringIO(text)))
    assert rows[0] == ["t_s", "x_m", "y_m"]
    assert len(rows) - 1 == len(traj["columns"]["t_s"])
    assert float(rows[2][0]) == pytest.approx(traj["columns"]["t_s"][1])
    r = http.get(f"/api/v1/plans/{plan_id}/candidates/Z/trajectory")
    assert r.status_code == 404 and "its candidates are" in r.json()["detail"]


def test_nothing_reached_means_no_recommendation_with_each_outcome(stack: Any) -> None:
    store = stack.store
    plan_id, labels = planned(store)
    simulate = fake_simulator({}, outcome={label: "rollover" for label in labels})
    for label in labels:
        steps.run_simulation(store, plan_id, label, simulator=simulate)
    steps.run_evaluation(store, plan_id)
    result = store.plans.get_result(plan_id)
    assert result["recommended"] is None
    assert "no candidate reached the goal" in result["recommendation"]
    assert f"{labels[0]}: rollover" in result["recommendation"]


def test_a_crashing_simulator_fails_its_candidate_only(stack: Any) -> None:
    store = stack.store
    plan_id, labels = planned(store)

    def broken(*args: Any) -> dict[str, Any]:
        raise ZeroDivisionError("division by zero")

    assert steps.run_simulation(store, plan_id, labels[0], simulator=broken) == "failed"
    sims = store.plans.get_simulations(plan_id)
    assert "ZeroDivisionError" in sims[labels[0]]["message"]
    assert store.plans.get(plan_id).status == "simulating"


def test_writes_after_a_cancel_change_nothing(stack: Any) -> None:
    store = stack.store
    plan_id, labels = planned(store)
    assert store.plans.cancel(plan_id)
    before = store.fingerprint()
    simulate = fake_simulator({})
    assert steps.run_simulation(store, plan_id, labels[0], simulator=simulate) is None
    assert not simulate.calls
    assert not steps.run_evaluation(store, plan_id)
    assert steps.run_planning(store, plan_id) is None
    assert not store.plans.update_progress(plan_id, stage="planning")
    assert not store.plans.finish(plan_id, {"candidates": []}, message="late")
    assert not store.plans.cancel(plan_id)
    assert store.fingerprint() == before
    record = store.plans.get(plan_id)
    assert record.status == "cancelled"
    assert set(record.candidates.values()) == {"cancelled"}


def test_every_plan_key_expires(stack: Any) -> None:
    store = stack.store
    plan_id, labels = planned(store)
    for label in labels:
        steps.run_simulation(store, plan_id, label, simulator=fake_simulator({}))
    steps.run_evaluation(store, plan_id)
    keys = [k for k in store.keys.plan_keys(plan_id, labels) if store.redis.exists(k)]
    assert len(keys) == 5 + len(labels)
    for key in keys:
        ttl = store.redis.ttl(key)
        assert 0 < ttl <= store.context.plan_ttl_s, key
    record = store.plans.get(plan_id)
    assert 0 < store.redis.ttl(store.keys.terrain(record.terrain_id)) <= store.context.terrain_ttl_s


def test_progress_events_are_published_on_every_change(stack: Any) -> None:
    store = stack.store
    record = store.terrains.save(small_terrain())
    plan = store.plans.create(
        record.id,
        {"terrain_id": record.id, "start_m": list(SMALL_START_M), "goal_m": list(SMALL_GOAL_M)},
    )
    pubsub = store.redis.pubsub(ignore_subscribe_messages=True)
    pubsub.subscribe(store.keys.events(plan.id))
    time.sleep(0.05)
    steps.run_planning(store, plan.id)
    messages = []
    deadline = time.monotonic() + 2
    while time.monotonic() < deadline and len(messages) < 2:
        m = pubsub.get_message(timeout=0.2)
        if m:
            messages.append(m)
    pubsub.close()
    assert len(messages) >= 2  # planning started, planning stored
    assert store.plans.get(plan.id).version >= 3


def test_an_operator_path_is_driven_on_the_draws_and_stops_them_at_the_time_limit(
    stack: Any,
) -> None:
    from celery.exceptions import SoftTimeLimitExceeded

    store = stack.store
    record = store.terrains.save(small_terrain(), name="operator path draws")
    plan = store.plans.create(
        record.id,
        {
            "terrain_id": record.id,
            "start_m": list(SMALL_START_M),
            "goal_m": list(SMALL_GOAL_M),
            "uncertainty": {"samples": 25, "seed": 4},
        },
    )
    path = store.operator_paths.create(
        plan.id,
        {
            "plan_id": plan.id,
            "source": "operator",
            "status": "queued",
            "waypoints_m": [list(SMALL_START_M), list(SMALL_GOAL_M)],
            "waypoint_count": 2,
        },
        max_paths=5,
    )
    assert path is not None
    xyz = [[*SMALL_START_M, 0.0], [*SMALL_GOAL_M, 0.0]]

    def runner(terrain: Any, waypoints: Any, *args: Any, **kwargs: Any) -> dict[str, Any]:
        sim = {"status": "reached", "energy_wh": 1.0, "trajectory": {"t_s": [0.0, 1.0]}}
        return {"smoothed_xyz": xyz, "length_m": 1.0, "simulation": sim}

    chunks: list[list[int]] = []

    def mc_runner(terrain: Any, candidate: dict[str, Any], *args: Any, **kwargs: Any) -> Any:
        uncertainty, indices = args[3], args[4]
        assert candidate["smoothed_xyz"] == xyz  # the driven path, on the plan's draws
        assert uncertainty["seed"] == 4 and uncertainty["samples"] == 25
        chunks.append(list(indices))
        if len(chunks) == 2:
            raise SoftTimeLimitExceeded()
        reached = {"status": "reached", "energy_wh": 1.0, "elapsed_s": 1.0}
        return [{"index": i, **reached} for i in indices]

    status = steps.run_operator_path(store, plan.id, path["id"], runner=runner, mc_runner=mc_runner)
    assert status == "reached"
    assert chunks == [list(range(10)), list(range(10, 20))]  # the last chunk is not begun
    stored = store.operator_paths.get(plan.id, path["id"])
    assert [s["index"] for s in stored["samples"]] == list(range(25))
    assert stored["uncertainty"]["samples"] == 25
    assert stored["uncertainty"]["outcomes"] == {"failed": 15, "reached": 10}
    assert "time limit" in stored["samples"][-1]["message"]
