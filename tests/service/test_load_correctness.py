"""A small run of the load bench (bench/bench_service.py ``run_load``) against the test service,
for correctness only: no request fails and no accepted plan is lost. The timing figures belong
to ``make bench``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import httpx

sys.path.insert(0, str(Path(__file__).parents[2]))
from bench.bench_service import ACTIVE, TERMINAL, run_load


def test_mixed_submissions_and_reads_lose_nothing(stack: Any, http: httpx.Client) -> None:
    out = run_load(stack.base_url, plans=20, reads=300, clients=10, seed=3)
    assert out["errors"] == []
    assert len(out["accepted"]) == 20 and len(set(out["accepted"])) == 20
    assert len(out["latencies"]["read"]) == 300
    assert out["lost"] == [] and out["unlisted"] == []
    assert sum(out["statuses"].values()) == 20
    assert set(out["statuses"]) <= set(TERMINAL + ACTIVE)
    for plan_id in out["accepted"]:  # leave the worker free for the next tests
        http.delete(f"/api/v1/plans/{plan_id}")
