"""Through the real HTTP API, a real worker and a real Redis: upload, plan, follow, results."""

from __future__ import annotations

import io
import json
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from service_helpers import (
    SMALL_GOAL_M,
    SMALL_START_M,
    dem_file,
    small_terrain,
    upload,
    wait_for_plan,
)

from roverpath.pipeline import run_pipeline
from roverpath.planning import plan_candidates
from roverpath.terrain import read_dem_bytes
from roverpath.terrain.fractal import (
    DEFAULT_DEMO_GOAL_M,
    DEFAULT_DEMO_START_M,
    default_demo_terrain,
)

FORMATS = ["geotiff", "npy", "asc", "csv", "png"]
SOURCE_FORMAT = {
    "geotiff": "geotiff",
    "npy": "npy",
    "asc": "esri-ascii",
    "csv": "csv",
    "png": "png",
}


def submit(http: httpx.Client, terrain_id: str, start: Any, goal: Any, **extra: Any) -> str:
    body = {"terrain_id": terrain_id, "start_m": list(start), "goal_m": list(goal), **extra}
    r = http.post("/api/v1/plans", json=body)
    assert r.status_code == 202, r.text
    plan = r.json()
    assert r.headers["location"] == f"/api/v1/plans/{plan['id']}"
    assert plan["status"] == "queued"
    return str(plan["id"])


@pytest.mark.parametrize("fmt", FORMATS)
def test_upload_each_format_then_plan_matches_in_process(
    fmt: str, http: httpx.Client, tmp_path: Path
) -> None:
    name, content, fields = dem_file(fmt, small_terrain(), tmp_path)
    r = upload(http, name, content, fields)
    assert r.status_code == 201, r.text
    record = r.json()
    assert r.headers["location"] == f"/api/v1/terrains/{record['id']}"
    assert (record["rows"], record["cols"]) == (40, 40)
    assert record["resolution_m"] == pytest.approx(0.16)
    assert record["source_format"] == SOURCE_FORMAT[fmt]
    assert http.get(f"/api/v1/terrains/{record['id']}").json() == record

    plan_id = submit(http, record["id"], SMALL_START_M, SMALL_GOAL_M)
    done = wait_for_plan(http, plan_id)
    assert done["status"] == "succeeded", done
    result = done["result"]

    # the same file read and planned in-process gives the same candidates
    terrain = read_dem_bytes(
        content,
        name,
        resolution_m=float(fields["resolution_m"]) if "resolution_m" in fields else None,
        z_scale_m=float(fields["z_scale_m"]) if "z_scale_m" in fields else None,
    )
    expected = plan_candidates(terrain, SMALL_START_M, SMALL_GOAL_M).to_dict()
    assert [c["label"] for c in result["candidates"]] == [
        c["label"] for c in expected["candidates"]
    ]
    for got, want in zip(result["candidates"], expected["candidates"], strict=True):
        assert got["nodes"] == want["nodes"]
        assert got["weights"] == want["weights"]
        assert got["length_m"] == pytest.approx(want["length_m"], rel=1e-12)
    assert result["sweep"] == json.loads(json.dumps(expected["sweep"]))
    assert done["progress"]["stage"] == "done"
    assert done["progress"]["fraction"] == 1.0
    assert set(done["progress"]["candidates"]) == {c["label"] for c in result["candidates"]}


def test_demo_plan_is_simulated_and_recommended_as_in_process_with_trajectories(
    http: httpx.Client,
) -> None:
    """The default demo through the API, worker and real simulation: the same candidates,
    outcomes, energies and recommendation as ``roverpath plan`` in-process, and each candidate's
    time series in JSON and CSV."""
    r = http.post("/api/v1/terrains/fractal", json={"demo": True})
    assert r.status_code == 201, r.text
    terrain = r.json()
    assert terrain["source_format"] == "fractal" and terrain["rows"] == 50
    done = wait_for_plan(
        http,
        submit(http, terrain["id"], DEFAULT_DEMO_START_M, DEFAULT_DEMO_GOAL_M),
        timeout_s=240,
    )
    assert done["status"] == "succeeded", done
    result = done["result"]
    expected = run_pipeline(
        default_demo_terrain(), DEFAULT_DEMO_START_M, DEFAULT_DEMO_GOAL_M
    ).to_dict()
    assert [c["nodes"] for c in result["candidates"]] == [
        c["nodes"] for c in expected["candidates"]
    ]
    for got, want in zip(result["candidates"], expected["candidates"], strict=True):
        sim, ref = got["simulation"], want["simulation"]
        assert sim["status"] == ref["status"]
        # the same simulation; the worker reads the path from the stored JSON, rounded to the
        # micrometre, and the run's contact transients make energy sensitive to that at the
        # 1e-4 level (measured 2.4e-4 relative on path A)
        assert sim["energy_wh"] == pytest.approx(ref["energy_wh"], rel=2e-3)
        assert sim["elapsed_s"] == pytest.approx(ref["elapsed_s"], abs=0.5)
    assert result["recommended"] == expected["recommended"]
    assert result["recommended"] is not None
    assert result["recommendation"].startswith(f"Path {result['recommended']} needs the least")

    label = result["recommended"]
    sim = next(c["simulation"] for c in result["candidates"] if c["label"] == label)
    r = http.get(f"/api/v1/plans/{done['id']}/candidates/{label}/trajectory")
    assert r.status_code == 200, r.text
    columns = r.json()["columns"]
    t = np.asarray(columns["t_s"], dtype=float)
    assert np.all(np.diff(t) > 0) and np.median(np.diff(t)) <= 0.1 + 1e-9  # ≥ 10 Hz
    assert t[-1] == pytest.approx(sim["elapsed_s"], abs=0.2)
    assert {"x_m", "y_m", "z_m"} <= set(columns)
    r = http.get(f"/api/v1/plans/{done['id']}/candidates/{label}/trajectory.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    lines = r.text.strip().splitlines()
    assert lines[0].split(",") == list(columns)
    assert len(lines) == len(t) + 1


def test_fractal_terrain_elevation_as_json_and_npy(http: httpx.Client) -> None:
    spec = {"size_m": 4.0, "nodes": 20, "hurst": 0.7, "sigma_m": 0.1, "seed": 3}
    terrain = http.post("/api/v1/terrains/fractal", json=spec).json()
    assert (terrain["rows"], terrain["cols"], terrain["resolution_m"]) == (20, 20, 0.2)
    grid = http.get(f"/api/v1/terrains/{terrain['id']}/elevation").json()
    z = np.array(grid["elevation_m"], dtype=float)
    assert z.shape == (20, 20)
    assert z.min() == pytest.approx(terrain["z_min_m"], abs=1e-6)
    r = http.get(f"/api/v1/terrains/{terrain['id']}/elevation", params={"format": "npy"})
    assert r.headers["content-type"] == "application/x-npy"
    exact = np.load(io.BytesIO(r.content))
    np.testing.assert_allclose(exact, z, atol=1e-6)


def test_events_stream_shows_each_stage_in_order(http: httpx.Client) -> None:
    # a 450×450 map: planning takes most of a second, long enough to be seen
    terrain = http.post(
        "/api/v1/terrains/fractal",
        json={"size_m": 72.0, "nodes": 450, "sigma_m": 0.3, "seed": 1},
    ).json()
    plan_id = submit(http, terrain["id"], (1.0, 1.0), (70.0, 70.0))
    events: list[tuple[str, dict[str, Any]]] = []
    with http.stream("GET", f"/api/v1/plans/{plan_id}/events", timeout=60) as r:
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("text/event-stream")
        event, data, event_id = "", "", None
        for line in r.iter_lines():
            if line.startswith("event:"):
                event = line[6:].strip()
            elif line.startswith("id:"):
                event_id = int(line[3:])
            elif line.startswith("data:"):
                data = line[5:].strip()
            elif not line and data:
                payload = json.loads(data)
                if event == "progress":
                    assert event_id == payload["version"]
                events.append((event, payload))
                if event == "end":
                    break
                data = ""
    assert events[-1] == ("end", {"id": plan_id, "status": "succeeded"})
    progress = [p for e, p in events if e == "progress"]
    stages = [p["progress"]["stage"] for p in progress]
    assert "planning" in stages and stages[-1] == "done"
    order = ["queued", "planning", "simulating", "evaluating", "done"]
    assert [order.index(s) for s in stages] == sorted(order.index(s) for s in stages)
    versions = [p["version"] for p in progress]
    assert versions == sorted(set(versions))
    fractions = [p["progress"]["fraction"] for p in progress]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert all(p["result"] is None for p in progress)  # the stream carries progress only


def test_two_plans_at_once_run_side_by_side(http: httpx.Client, stack: Any) -> None:
    big = {"size_m": 72.0, "nodes": 450, "sigma_m": 0.3}
    terrains = [
        http.post("/api/v1/terrains/fractal", json={**big, "seed": seed}).json() for seed in (2, 3)
    ]
    ids = [submit(http, t["id"], (1.0, 1.0), (70.0, 70.0)) for t in terrains]
    seen_planning: set[str] = set()
    both_at_once = False
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        statuses = {pid: http.get(f"/api/v1/plans/{pid}").json()["status"] for pid in ids}
        planning = {pid for pid, st in statuses.items() if st == "planning"}
        seen_planning |= planning
        both_at_once |= len(planning) == 2
        if all(st in ("succeeded", "failed", "cancelled") for st in statuses.values()):
            break
        time.sleep(0.05)
    results = [wait_for_plan(http, pid) for pid in ids]
    assert [r["status"] for r in results] == ["succeeded", "succeeded"]
    assert both_at_once, "the worker's two processes should plan both at the same time"
    assert results[0]["result"]["candidates"] != results[1]["result"]["candidates"]
    for r, t in zip(results, terrains, strict=True):
        assert r["terrain_id"] == t["id"]


def test_cancel_stops_the_running_job_and_the_queued_one_never_runs(
    http: httpx.Client, stack: Any
) -> None:
    # two long plans fill both worker processes; a third waits in the queue
    big = {"size_m": 128.0, "nodes": 800, "sigma_m": 0.3}
    long_ids = []
    for seed in (5, 6):
        terrain = http.post("/api/v1/terrains/fractal", json={**big, "seed": seed}).json()
        long_ids.append(submit(http, terrain["id"], (1.0, 1.0), (126.0, 126.0)))
    small = http.post("/api/v1/terrains/fractal", json={"demo": True}).json()
    queued_id = submit(http, small["id"], DEFAULT_DEMO_START_M, DEFAULT_DEMO_GOAL_M)
    running_id, other_id = long_ids
    wait_for_plan(http, running_id, until=("planning",), timeout_s=30)

    for pid in (running_id, queued_id):
        r = http.delete(f"/api/v1/plans/{pid}")
        assert r.status_code == 200, r.text
        assert r.json()["status"] == "cancelled"
        again = http.delete(f"/api/v1/plans/{pid}")  # cancelling twice is harmless
        assert again.status_code == 200 and again.json()["status"] == "cancelled"

    # the running job was terminated: no task of the plan stays active on the worker
    deadline = time.monotonic() + 10
    while True:
        active = stack.celery.control.inspect(destination=[stack.worker_name], timeout=1.0)
        tasks = [t for ts in (active.active() or {}).values() for t in ts]
        if not any(t["id"].startswith(running_id) for t in tasks):
            break
        assert time.monotonic() < deadline, f"the cancelled plan's job still runs: {tasks}"
        time.sleep(0.2)

    other = wait_for_plan(http, other_id, timeout_s=90)
    assert other["status"] == "succeeded"
    # by now the queued plan's job has been delivered: it did nothing
    time.sleep(1.0)
    for pid in (running_id, queued_id):
        body = http.get(f"/api/v1/plans/{pid}").json()
        assert body["status"] == "cancelled" and body["result"] is None
        assert body["progress"]["stage"] == "cancelled"
        assert stack.store.plans.get_planning(pid) is None, "a cancelled plan must not be planned"
    r = http.delete(f"/api/v1/plans/{other_id}")
    assert r.status_code == 409
    assert "already succeeded" in r.json()["detail"]


def test_readyz_sees_the_worker_and_healthz_answers(http: httpx.Client, stack: Any) -> None:
    assert http.get("/healthz").json()["status"] == "ok"
    ready = http.get("/readyz")
    assert ready.status_code == 200
    body = ready.json()
    assert body["ready"] is True and body["redis"] == "ok"
    assert stack.worker_name in body["worker_names"]


def test_presets_list_rovers_and_soils_with_sources(http: httpx.Client) -> None:
    body = http.get("/api/v1/presets").json()
    assert body["default_rover"] == "default"
    assert body["default_soil"] == "lunar-regolith-simulant"
    soils = {s["name"]: s for s in body["soils"]}
    assert soils["lunar-regolith-simulant"]["cohesion_pa"] == 800.0
    assert all(s["source"] for s in body["soils"])
    assert body["rovers"][0]["wheel_radius_m"] == 0.09
    # the Monte Carlo's default spreads, the model's parameters last (docs/uncertainty.md)
    spreads = body["soil_uncertainty"]
    assert spreads["parameters"][-3:] == ["drive_gear_efficiency", "idle_power_w", "com_height_m"]
    assert spreads["default_spreads"]["idle_power_w"] == {"distribution": "lognormal", "std": 0.3}
    assert spreads["default_spreads"]["rebound_ratio"] == {"distribution": "normal", "std": 0.15}


def test_openapi_lists_every_endpoint_with_examples(http: httpx.Client) -> None:
    spec = http.get("/openapi.json").json()
    paths = spec["paths"]
    for path, method in [
        ("/api/v1/terrains", "post"),
        ("/api/v1/terrains/fractal", "post"),
        ("/api/v1/terrains/{terrain_id}", "get"),
        ("/api/v1/terrains/{terrain_id}/elevation", "get"),
        ("/api/v1/plans", "post"),
        ("/api/v1/plans/{plan_id}", "get"),
        ("/api/v1/plans/{plan_id}", "delete"),
        ("/api/v1/plans/{plan_id}/events", "get"),
        ("/api/v1/plans/{plan_id}/candidates/{label}/trajectory", "get"),
        ("/api/v1/plans/{plan_id}/candidates/{label}/trajectory.csv", "get"),
        ("/api/v1/presets", "get"),
        ("/healthz", "get"),
        ("/readyz", "get"),
    ]:
        assert method in paths[path], (path, method)
    schemas = spec["components"]["schemas"]
    assert schemas["PlanRequest"]["examples"]
    assert schemas["Plan"]["examples"]
    assert "202" in paths["/api/v1/plans"]["post"]["responses"]


def test_many_readers_while_a_plan_runs(http: httpx.Client, stack: Any) -> None:
    terrain = http.post("/api/v1/terrains/fractal", json={"demo": True}).json()
    plan_id = submit(http, terrain["id"], DEFAULT_DEMO_START_M, DEFAULT_DEMO_GOAL_M)
    errors: list[str] = []

    def reader() -> None:
        with stack.client() as client:
            for _ in range(10):
                r = client.get(f"/api/v1/plans/{plan_id}")
                if r.status_code != 200:
                    errors.append(r.text)

    threads = [threading.Thread(target=reader) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert wait_for_plan(http, plan_id)["status"] == "succeeded"


def test_a_job_whose_process_dies_runs_again_and_the_plan_still_succeeds(
    http: httpx.Client, stack: Any
) -> None:
    terrain = http.post(
        "/api/v1/terrains/fractal",
        json={"size_m": 96.0, "nodes": 600, "sigma_m": 0.3, "seed": 9},
    ).json()
    plan_id = submit(http, terrain["id"], (1.0, 1.0), (94.0, 94.0))
    wait_for_plan(http, plan_id, until=("planning",), timeout_s=30)
    inspect = stack.celery.control.inspect(destination=[stack.worker_name], timeout=1.0)
    running: list[dict[str, Any]] = []
    deadline = time.monotonic() + 10
    while not running and time.monotonic() < deadline:
        # only a job a pool process has started (time_start set) is one whose loss the pool sees
        running = [
            t
            for ts in (inspect.active() or {}).values()
            for t in ts
            if t["id"] == f"{plan_id}-plan" and t.get("time_start")
        ]
        time.sleep(0.2)
    assert running, "the plan job should be running"
    pid = int(running[0]["worker_pid"])
    assert pid != os.getpid() and pid > 1
    os.kill(pid, signal.SIGKILL)  # the pool process, as an OOM kill
    # Celery re-queues the job (reject on worker lost); where it did not (issue 7, seen only in
    # the whole suite), the reaper finds the plan job's lease gone and queues planning again
    done = wait_for_plan(http, plan_id, timeout_s=180)
    assert done["status"] == "succeeded", done
    assert done["result"]["candidates"]
