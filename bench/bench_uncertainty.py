"""Soil-uncertainty benchmark: how fast the Monte Carlo runs, in-process and through the API.

``python -m bench uncertainty`` (or ``make bench``) prints

0. **one step, piece by piece** (:mod:`bench.step_pieces`): the wheel model direct and through
   the force table, terrain sampling, the solve, the slip kinematics, the path follower, and
   the whole step both ways, in ns per call;
1. **in-process CPU per run on one core**, the default demo's 4 candidates × ``DRAWS`` soil
   draws through :func:`roverpath.dynamics.simulate_batch` (what
   :func:`roverpath.pipeline.monte_carlo_samples` calls), with the wheel model called directly
   (``contact.wheel_model = "direct"``) against the force table (``"table"``, the default;
   :mod:`roverpath.terramechanics.table`), alternated ``REPEATS`` times in this one process, with
   their ratio. The table is timed cold (every run starts from an empty table, as a draw's
   new soil does in a worker) and warm (the 4 candidates of one draw share its table, as they do
   in one process); the largest deviation of the table's runs from the direct ones (status,
   energy, time); and the table with ``threads=2`` (wall time, same runs);
2. **through the API**, one Celery worker with two pool processes (the stack of
   :mod:`bench.bench_service`: a private Redis, ``roverpath serve``, the worker, all on this
   machine): the wall time of one plan asking ``"uncertainty": {"samples": 50, "seed": 1}``
   (planning, 4 deterministic runs + 200 sample runs in 24 jobs), after a warm-up plan with 2
   samples, whose wall time is printed too (mostly planning and job overhead);
3. **the demo's default sensitivity analysis** (4 candidates, Sobol' with N = 64 over the
   default parameters: :meth:`SensitivitySpec.runs_per_candidate` runs each), estimated from
   the measured cold CPU per run on two processes.

CPU times are the process's own (``time.process_time``), which a busy machine inflates less
than wall times; the machine here has 2 cores shared with other jobs, so compare the ratios
measured in one run, not figures across runs.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import httpx

from bench.bench_service import Service, wait_done
from bench.step_pieces import step_pieces
from roverpath.dynamics import DynamicsParams, simulate_batch
from roverpath.evaluation import mobility_index
from roverpath.evaluation.sensitivity import SensitivitySpec
from roverpath.pipeline import run_pipeline
from roverpath.terrain.fractal import (
    DEFAULT_DEMO_GOAL_M,
    DEFAULT_DEMO_START_M,
    default_demo_terrain,
)
from roverpath.terramechanics import table as force_table
from roverpath.terramechanics.uncertainty import distribution_from_dict, sample_soil

DRAWS = 10
REPEATS = 2
SAMPLES = 50
SEED = 1
SENSITIVITY_N = 64


def _with_model(params: Any, wheel_model: str) -> Any:
    return replace(params, contact=replace(params.contact, wheel_model=wheel_model))


def _batch(terrain: Any, paths: dict[str, Any], params: Any, soils: list[Any]) -> dict:
    return {label: simulate_batch(terrain, p, params, soils) for label, p in paths.items()}


def _cold(terrain: Any, paths: dict[str, Any], params: Any, soils: list[Any]) -> dict:
    """Every run with a fresh force table (the thread's cache emptied before each)."""
    out: dict[str, list[Any]] = {}
    for label, p in paths.items():
        out[label] = []
        for soil in soils:
            force_table.clear_cache()
            out[label] += simulate_batch(terrain, p, params, [soil])
    return out


def _warm(terrain: Any, paths: dict[str, Any], params: Any, soils: list[Any]) -> dict:
    force_table.clear_cache()  # filled by the first candidate, read by the others
    return _batch(terrain, paths, params, soils)


def _threads(terrain: Any, paths: dict[str, Any], params: Any, soils: list[Any]) -> dict:
    force_table.clear_cache()
    return {
        label: simulate_batch(terrain, p, params, soils, threads=2) for label, p in paths.items()
    }


def in_process() -> float:
    """Section 1; returns the table's cold CPU seconds per run."""
    terrain = default_demo_terrain()
    planned = run_pipeline(terrain, DEFAULT_DEMO_START_M, DEFAULT_DEMO_GOAL_M)
    paths = {c.label: c.smoothed_xyz_m for c in planned.planning.candidates}
    dist = distribution_from_dict(planned.soil_name, None)
    soils = [sample_soil(dist, SEED, i) for i in range(DRAWS)]
    direct = _with_model(planned.params, "direct")
    table = _with_model(planned.params, "table")
    for p in (direct, table):  # compile, and cache each draw's static sinkage for both
        _batch(terrain, {k: v[:3] for k, v in paths.items()}, p, soils)
    runs = len(paths) * DRAWS
    cpu: dict[str, list[float]] = {"direct": [], "table, cold": [], "table, warm": []}
    wall: dict[str, list[float]] = {"table, warm": [], "2 threads": []}
    results: dict[str, dict] = {}
    for _ in range(REPEATS):
        for name, fn, p in (
            ("direct", _batch, direct),
            ("table, cold", _cold, table),
            ("table, warm", _warm, table),
            ("2 threads", _threads, table),
        ):
            t0, w0 = time.process_time(), time.perf_counter()
            results[name] = fn(terrain, paths, p, soils)
            if name in cpu:
                cpu[name].append(time.process_time() - t0)
            if name in wall:
                wall[name].append(time.perf_counter() - w0)
    same = all(
        a.summary.tobytes() == b.summary.tobytes() == c.summary.tobytes()
        for label in paths
        for a, b, c in zip(
            results["table, cold"][label],
            results["table, warm"][label],
            results["2 threads"][label],
            strict=True,
        )
    )
    best = {k: min(v) for k, v in cpu.items()}
    print(f"in-process, {len(paths)} candidates × {DRAWS} draws ({runs} runs), best of {REPEATS}:")
    for name, s in best.items():
        print(f"  {name:12s} {runs / s:6.2f} runs/s per core ({1000 * s / runs:.0f} ms CPU/run)")
    print(
        f"  table / direct: {best['direct'] / best['table, cold']:.2f}× cold, "
        f"{best['direct'] / best['table, warm']:.2f}× warm "
        f"(cold, warm and 2 threads identical bit for bit: {same})"
    )
    w = {k: min(v) for k, v in wall.items()}
    print(
        f"  table with threads=2: {runs / w['2 threads']:.2f} runs/s wall against "
        f"{runs / w['table, warm']:.2f} in one thread ({w['table, warm'] / w['2 threads']:.2f}×; "
        "bounded by the cores the machine leaves free)"
    )
    statuses, energy, elapsed = 0, 0.0, 0.0
    for label in paths:
        for a, b in zip(results["direct"][label], results["table, cold"][label], strict=True):
            ia, ib = mobility_index(a), mobility_index(b)
            if ia.status != ib.status:
                statuses += 1
            elif ia.status == "reached":
                energy = max(energy, abs(ib.energy_wh / ia.energy_wh - 1.0))
                elapsed = max(elapsed, abs(ib.elapsed_s / ia.elapsed_s - 1.0))
    print(
        f"  table against direct: {statuses} of {runs} outcomes differ; reached runs within "
        f"{100 * energy:.2f} % in energy, {100 * elapsed:.2f} % in time"
    )
    return best["table, cold"] / runs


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
                small = _plan(http, demo["id"], 2)
                wall = _plan(http, demo["id"], SAMPLES)
        finally:
            service.close()
    runs = 4 * (SAMPLES + 1)
    print(
        f"through the API, 1 worker × 2 pool processes: 4 candidates × {SAMPLES} samples "
        f"({runs} runs) in {wall:.1f} s ({runs / wall:.1f} runs/s); the same plan with 2 "
        f"samples (12 runs) in {small:.1f} s"
    )
    return wall


#: Calls of each piece per step of a driving run: 4 wheels, each 1 + 2/10 wheel-model calls
#: (the finite-difference derivatives every 10 steps); the follower every 20 ms (every 2nd
#: step at the default 10 ms).
_STEPS_PER_TICK = max(
    1, round(DynamicsParams().follower.control_period_s / DynamicsParams().sim.dt_s)
)
PER_STEP = {
    "wheel model, direct": 4.8,
    "wheel model, table": 4.8,
    "terrain, one wheel": 4.0,
    "6 × 6 solve": 1.0,
    "slip kinematics, one wheel": 4.0,
    "path follower tick": 1.0 / _STEPS_PER_TICK,
}


def pieces() -> None:
    """Section 0: where a step's time goes (:mod:`bench.step_pieces`)."""
    ns = step_pieces()
    step = ns["step, direct"]
    print("one step, piece by piece (ns per call; × calls per step, as a share of a direct step):")
    for name, t in ns.items():
        n = PER_STEP.get(name, 1.0)
        print(f"  {name:28s} {t:8.0f} ns × {n:3.1f} = {100 * n * t / step:5.1f} %")
    print(f"  step, direct / step, table: {step / ns['step, table']:.2f}×")


def main() -> None:
    pieces()
    cpu_per_run = in_process()
    wall = through_api()
    spec = SensitivitySpec(samples=SENSITIVITY_N)
    total = 4 * spec.runs_per_candidate
    print(
        f"demo sensitivity, Sobol' N = {SENSITIVITY_N} over {len(spec.names)} parameters: "
        f"4 × {spec.runs_per_candidate} = {total} runs (estimate at the cold table's CPU per "
        f"run): {total * cpu_per_run:.0f} s on one core, {total * cpu_per_run / 2:.0f} s on "
        f"two processes; {total * wall / (4 * (SAMPLES + 1)):.0f} s at the API's Monte Carlo "
        "rate"
    )


if __name__ == "__main__":
    main()
