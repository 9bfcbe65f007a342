"""Soil-uncertainty benchmark: how fast the Monte Carlo runs, in-process and through the API.

``python -m bench uncertainty`` (or ``make bench``) prints

1. **in-process runs/s on one core**, the default demo's 4 candidates × ``DRAWS`` soil draws:
   the per-run path the Monte Carlo used before (:func:`roverpath.dynamics.simulate_path` in a
   loop, recording the time series) against :func:`roverpath.dynamics.simulate_batch` (what
   :func:`roverpath.pipeline.monte_carlo_samples` calls now), alternated ``REPEATS`` times in
   this one process, with their ratio and a check that every draw's summary is the same bit
   for bit; the batch with ``threads=2`` (wall time, same runs); and the batch at the opt-in
   8 ms step (``simulation.dt_s = 0.008``) with its largest deviation from the 4 ms runs
   (status, energy, time);
2. **through the API**, one Celery worker with two pool processes (the stack of
   :mod:`bench.bench_service`: a private Redis, ``roverpath serve``, the worker, all on this
   machine): the wall time of one plan asking ``"uncertainty": {"samples": 50, "seed": 1}``
   (4 deterministic runs + 200 sample runs in 24 jobs), after a warm-up plan;
3. **a 4 × 1100-run batch** (a Saltelli design with N = 64 over 8 parameters is
   N·(2k + 2) = 1152 runs per candidate), estimated from the measured rates: on one core, on
   two processes, and from the API's throughput.

CPU times are the process's own (``time.process_time``), which a busy machine inflates less
than wall times; the machine here has 2 cores shared with other jobs, so compare the ratios
measured in one run, not figures across runs.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

from bench.bench_service import Service, wait_done
from roverpath.dynamics import simulate_batch, simulate_path
from roverpath.evaluation import mobility_index
from roverpath.pipeline import run_pipeline
from roverpath.terrain.fractal import (
    DEFAULT_DEMO_GOAL_M,
    DEFAULT_DEMO_START_M,
    default_demo_terrain,
)
from roverpath.terramechanics.uncertainty import distribution_from_dict, sample_soil

DRAWS = 10
REPEATS = 2
SAMPLES = 50
SEED = 1
SALTELLI_RUNS = 1100


def _per_run(terrain: Any, paths: dict[str, Any], params: Any, soils: list[Any]) -> dict:
    return {
        label: [simulate_path(terrain, p, params, s) for s in soils] for label, p in paths.items()
    }


def _batch(terrain: Any, paths: dict[str, Any], params: Any, soils: list[Any]) -> dict:
    return {label: simulate_batch(terrain, p, params, soils) for label, p in paths.items()}


def _threads(terrain: Any, paths: dict[str, Any], params: Any, soils: list[Any]) -> dict:
    return {
        label: simulate_batch(terrain, p, params, soils, threads=2) for label, p in paths.items()
    }


def in_process() -> float:
    """Section 1; returns the batch's CPU seconds per run at the default step."""
    terrain = default_demo_terrain()
    planned = run_pipeline(terrain, DEFAULT_DEMO_START_M, DEFAULT_DEMO_GOAL_M)
    paths = {c.label: c.smoothed_xyz_m for c in planned.planning.candidates}
    dist = distribution_from_dict(planned.soil_name, None)
    soils = [sample_soil(dist, SEED, i) for i in range(DRAWS)]
    params = planned.params
    coarse = params.with_sim(dt_s=0.008)
    _batch(terrain, {k: v[:3] for k, v in list(paths.items())[:1]}, params, soils[:1])  # warm
    runs = len(paths) * DRAWS
    cpu: dict[str, list[float]] = {"per-run": [], "batch": [], "batch 8 ms": []}
    wall: dict[str, list[float]] = {"batch": [], "2 threads": []}
    results: dict[str, dict] = {}
    for _ in range(REPEATS):
        for name, fn, p in (
            ("per-run", _per_run, params),
            ("batch", _batch, params),
            ("batch 8 ms", _batch, coarse),
            ("2 threads", _threads, params),
        ):
            t0, w0 = time.process_time(), time.perf_counter()
            results[name] = fn(terrain, paths, p, soils)
            if name in cpu:
                cpu[name].append(time.process_time() - t0)
            if name in wall:
                wall[name].append(time.perf_counter() - w0)
    same = all(
        a.summary.tobytes() == b.summary.tobytes() == c.summary.tobytes() and a.event == b.event
        for label in paths
        for a, b, c in zip(
            results["per-run"][label],
            results["batch"][label],
            results["2 threads"][label],
            strict=True,
        )
    )
    best = {k: min(v) for k, v in cpu.items()}
    print(f"in-process, {len(paths)} candidates × {DRAWS} draws ({runs} runs), best of {REPEATS}:")
    for name, s in best.items():
        print(f"  {name:11s} {runs / s:6.2f} runs/s per core ({1000 * s / runs:.0f} ms CPU/run)")
    print(
        f"  batch / per-run: {best['per-run'] / best['batch']:.2f}× runs/s "
        f"(every summary and event identical: {same}); "
        f"8 ms / 4 ms: {best['batch'] / best['batch 8 ms']:.2f}×"
    )
    w = {k: min(v) for k, v in wall.items()}
    print(
        f"  batch with threads=2: {runs / w['2 threads']:.2f} runs/s wall against "
        f"{runs / w['batch']:.2f} in one thread ({w['batch'] / w['2 threads']:.2f}×; "
        "bounded by the cores the machine leaves free)"
    )
    statuses, energy, elapsed = 0, 0.0, 0.0
    for label in paths:
        for a, b in zip(results["batch"][label], results["batch 8 ms"][label], strict=True):
            ia, ib = mobility_index(a), mobility_index(b)
            if ia.status != ib.status:
                statuses += 1
            elif ia.status == "reached":
                energy = max(energy, abs(ib.energy_wh / ia.energy_wh - 1.0))
                elapsed = max(elapsed, abs(ib.elapsed_s / ia.elapsed_s - 1.0))
    print(
        f"  8 ms against 4 ms: {statuses} of {runs} outcomes differ; reached runs within "
        f"{100 * energy:.1f} % in energy, {100 * elapsed:.1f} % in time"
    )
    return best["batch"] / runs


def _plan(http: httpx.Client, terrain_id: str, samples: int) -> float:
    t0 = time.perf_counter()
    r = http.post(
        "/api/v1/plans",
        json={
            "terrain_id": terrain_id,
            "start_m": list(DEFAULT_DEMO_START_M),
            "goal_m": list(DEFAULT_DEMO_GOAL_M),
            "uncertainty": {"samples": samples, "seed": SEED},
        },
    )
    r.raise_for_status()
    done = wait_done(http, r.json()["id"], timeout_s=1800)
    if done["status"] != "succeeded":
        raise SystemExit(f"bench_uncertainty: plan {done['status']}: {done.get('error')}")
    return time.perf_counter() - t0


def through_api() -> float:
    """Section 2; returns the wall seconds of the 4 × 50 plan."""
    with tempfile.TemporaryDirectory(prefix="roverpath-bench-mc-") as tmp:
        service = Service(Path(tmp))
        try:
            service.set_workers(1, concurrency=2)
            with httpx.Client(base_url=service.base_url, timeout=60) as http:
                demo = http.post("/api/v1/terrains/fractal", json={"demo": True}).json()
                _plan(http, demo["id"], 2)  # warm both pool processes
                wall = _plan(http, demo["id"], SAMPLES)
        finally:
            service.close()
    runs = 4 * (SAMPLES + 1)
    print(
        f"through the API, 1 worker × 2 pool processes: 4 candidates × {SAMPLES} samples "
        f"({runs} runs) in {wall:.1f} s ({runs / wall:.1f} runs/s)"
    )
    return wall


def main() -> None:
    cpu_per_run = in_process()
    wall = through_api()
    total = 4 * SALTELLI_RUNS
    print(
        f"4 × {SALTELLI_RUNS} runs (estimate): {total * cpu_per_run:.0f} s on one core, "
        f"{total * cpu_per_run / 2:.0f} s on two processes (in-process rate); "
        f"{total * wall / (4 * (SAMPLES + 1)):.0f} s at the API's rate"
    )


if __name__ == "__main__":
    main()
