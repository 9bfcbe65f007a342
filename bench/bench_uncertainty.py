"""Soil-uncertainty benchmark: the default demo's 4 candidates × 50 soil samples.

Through the service (a private Redis, the API and Celery workers of one process each, all on
this machine, the stack of :mod:`bench.bench_service`): the wall time of one plan asking
``"uncertainty": {"samples": 50, "seed": 1}`` (4 deterministic runs + 200 sample runs in 24
jobs) with one worker and with two, and their ratio. In-process, the same Monte Carlo on one
core (:func:`roverpath.pipeline.run_pipeline`) as the peer of the one-worker figure.

The two-worker speed-up is bounded by the machine's cores (this project's is 2) and by the
longest job: each Monte Carlo job drives 10 samples of one candidate.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import httpx

from bench.bench_service import Service, wait_done
from roverpath.evaluation.uncertainty import UncertaintySpec
from roverpath.pipeline import run_pipeline
from roverpath.terrain.fractal import (
    DEFAULT_DEMO_GOAL_M,
    DEFAULT_DEMO_START_M,
    default_demo_terrain,
)

SAMPLES = 50
SEED = 1


def plan_once(http: httpx.Client, terrain_id: str, samples: int) -> tuple[float, dict]:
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
    return time.perf_counter() - t0, done


def main() -> None:
    t0 = time.perf_counter()
    local = run_pipeline(
        default_demo_terrain(),
        DEFAULT_DEMO_START_M,
        DEFAULT_DEMO_GOAL_M,
        uncertainty=UncertaintySpec(SAMPLES, seed=SEED),
    ).to_dict()
    in_process = time.perf_counter() - t0
    n = len(local["candidates"])
    print(
        f"in-process: {n} candidates × {SAMPLES} samples ({n * (SAMPLES + 1)} runs) in "
        f"{in_process:.1f} s on one core",
        flush=True,
    )
    with tempfile.TemporaryDirectory(prefix="roverpath-bench-mc-") as tmp:
        service = Service(Path(tmp))
        try:
            service.set_workers(1)
            with httpx.Client(base_url=service.base_url, timeout=60) as http:
                demo = http.post("/api/v1/terrains/fractal", json={"demo": True}).json()
                walls = {}
                for workers in (1, 2):
                    service.set_workers(workers)
                    plan_once(http, demo["id"], 2)  # warm every worker process
                    walls[workers], done = plan_once(http, demo["id"], SAMPLES)
                    same = all(
                        a["uncertainty"] == b["uncertainty"]
                        for a, b in zip(
                            done["result"]["candidates"], local["candidates"], strict=True
                        )
                    )
                    print(
                        f"through the API, {workers} worker(s): {walls[workers]:.1f} s "
                        f"(distributions identical to in-process: {same})",
                        flush=True,
                    )
                print(
                    f"  1 worker / 2 workers: {walls[1] / walls[2]:.2f}×; "
                    f"1 worker / in-process: {walls[1] / in_process:.2f}×"
                )
                u = done["result"]["uncertainty"]
                print(f"  risk-aware: {u['recommended']} — {u['recommendation']}")
        finally:
            service.close()


if __name__ == "__main__":
    main()
