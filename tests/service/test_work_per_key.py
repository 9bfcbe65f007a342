"""Work per key on a stack of its own (two API keys, at most 2 active plans a key, a work
budget sized to key A's plans): the 429 past the cap and the slot a finished or cancelled plan
frees, two submits racing for the last slot, key B's plan starting while key A's plans hold
the workers, and a cancelled plan's pool processes going quiet.

Real Redis, a real worker (prefork, 2 processes) and the API under uvicorn, over HTTP.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import httpx
import psutil
import pytest
from bench.bench_service import cpu_by_pid
from service_helpers import SMALL_GOAL_M, SMALL_START_M, assert_problem, wait_for_plan
from stack_launcher import LaunchedStack, launched_stack

KEY_A = "work-per-key-alice-0123456789"
KEY_B = "work-per-key-bob-012345678901"
CAP = 2
# key A's plans: 1 candidate × (1 + 100 soil samples) runs at 1 ms steps, about 63 million
# steps by the submit's estimate (the budget below is 70 million): 11 jobs of a few seconds
BUDGET_STEPS = 70_000_000
BIG = {
    "planner": {"max_candidates": 1},
    "uncertainty": {"samples": 100, "seed": 1},
    "simulation": {"dt_s": 0.001},
}
# key B's plan: the demo's settings with two candidates (a few seconds of work in all)
DEMO = {"planner": {"max_candidates": 2}}
CHEAP = {"planner": {"max_candidates": 1}, "simulation": {"max_drive_s": 2.0, "dt_s": 0.01}}
# one simulation and two Monte Carlo jobs of 10 runs of 600,000 steps each
LONG = {
    "planner": {"max_candidates": 1},
    "uncertainty": {"samples": 20, "seed": 2},
    "simulation": {"dt_s": 1e-4, "max_drive_s": 60},
}
SMALL_FRACTAL = {"size_m": 6.4, "nodes": 40, "hurst": 0.8, "sigma_m": 0.12, "seed": 7}
ACTIVE = ("queued", "planning", "simulating")


@pytest.fixture(scope="module")
def launched(redis_url: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[LaunchedStack]:
    env = {
        "ROVERPATH_API_KEYS": f"{KEY_A},{KEY_B}",
        "ROVERPATH_MAX_ACTIVE_PLANS_PER_KEY": str(CAP),
        "ROVERPATH_MAX_PLAN_STEPS": str(BUDGET_STEPS),
        "ROVERPATH_RATE_LIMIT_READS": "0",
        "ROVERPATH_RATE_LIMIT_WRITES": "0",
        "ROVERPATH_CANCEL_CHECK_S": "0.2",
    }
    with launched_stack(redis_url, tmp_path_factory.mktemp("work-per-key"), env) as launched:
        yield launched


def _client(launched: LaunchedStack, key: str) -> httpx.Client:
    return httpx.Client(base_url=launched.stack.base_url, timeout=30.0, headers={"X-API-Key": key})


@pytest.fixture(scope="module")
def alice(launched: LaunchedStack) -> Iterator[httpx.Client]:
    with _client(launched, KEY_A) as client:
        yield client


@pytest.fixture(scope="module")
def bob(launched: LaunchedStack) -> Iterator[httpx.Client]:
    with _client(launched, KEY_B) as client:
        yield client


def _terrain(client: httpx.Client) -> str:
    r = client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL)
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


@pytest.fixture(scope="module")
def terrains(alice: httpx.Client, bob: httpx.Client) -> dict[str, str]:
    return {"a": _terrain(alice), "b": _terrain(bob)}


def _body(terrain_id: str, extra: dict[str, Any]) -> dict[str, Any]:
    return {
        "terrain_id": terrain_id,
        "start_m": list(SMALL_START_M),
        "goal_m": list(SMALL_GOAL_M),
        **extra,
    }


def _submit(client: httpx.Client, terrain_id: str, extra: dict[str, Any]) -> str:
    r = client.post("/api/v1/plans", json=_body(terrain_id, extra))
    assert r.status_code == 202, r.text
    return str(r.json()["id"])


def _cancel_all(*clients: httpx.Client) -> None:
    for client in clients:
        for item in client.get("/api/v1/plans", params={"limit": 500}).json()["items"]:
            if item["status"] in ACTIVE:
                client.delete(f"/api/v1/plans/{item['id']}")


@pytest.fixture(autouse=True)
def _idle_workers(alice: httpx.Client, bob: httpx.Client) -> Iterator[None]:
    yield
    _cancel_all(alice, bob)


def _assert_cap_problem(r: httpx.Response) -> None:
    body = assert_problem(r, 429, mentions="ROVERPATH_MAX_ACTIVE_PLANS_PER_KEY")
    assert body["type"] == "urn:roverpath:problem:too-many-active-plans"
    assert f"{CAP} plans" in body["detail"]
    assert int(r.headers["Retry-After"]) >= 1


def test_past_the_cap_a_submit_is_429_and_a_cancelled_or_finished_plan_frees_its_slot(
    alice: httpx.Client, bob: httpx.Client, terrains: dict[str, str]
) -> None:
    first = [_submit(alice, terrains["a"], BIG) for _ in range(CAP)]
    _assert_cap_problem(alice.post("/api/v1/plans", json=_body(terrains["a"], BIG)))
    # the cap is per key: B has slots of its own
    bobs = _submit(bob, terrains["b"], CHEAP)
    # a cancelled plan frees its slot at once
    assert alice.delete(f"/api/v1/plans/{first[0]}").json()["status"] == "cancelled"
    replacement = _submit(alice, terrains["a"], CHEAP)
    _assert_cap_problem(alice.post("/api/v1/plans", json=_body(terrains["a"], CHEAP)))
    alice.delete(f"/api/v1/plans/{first[1]}")
    # a finished plan frees its slot
    other = _submit(alice, terrains["a"], CHEAP)
    for plan_id in (replacement, other):
        assert wait_for_plan(alice, plan_id, timeout_s=60)["status"] == "succeeded"
    assert wait_for_plan(bob, bobs, timeout_s=60)["status"] == "succeeded"
    again = [_submit(alice, terrains["a"], CHEAP) for _ in range(CAP)]
    for plan_id in again:
        assert wait_for_plan(alice, plan_id, timeout_s=60)["status"] == "succeeded"


def test_concurrent_submits_cannot_both_take_the_last_slot(
    launched: LaunchedStack, terrains: dict[str, str]
) -> None:
    def post(_: int) -> httpx.Response:
        with _client(launched, KEY_A) as client:
            return client.post("/api/v1/plans", json=_body(terrains["a"], BIG))

    with ThreadPoolExecutor(max_workers=8) as pool:
        answers = list(pool.map(post, range(8)))
    codes = sorted(r.status_code for r in answers)
    assert codes == [202] * CAP + [429] * (8 - CAP), codes
    for r in answers:
        if r.status_code == 429:
            _assert_cap_problem(r)


def _pool(launched: LaunchedStack) -> list[psutil.Process]:
    return psutil.Process(launched.worker.pid).children(recursive=True)


def _pool_cpu_over(launched: LaunchedStack, window_s: float) -> float:
    """CPU seconds the worker's pool processes used over the next ``window_s`` (processes that
    started meanwhile count from their start, those that ended are left out)."""
    before = cpu_by_pid(_pool(launched))
    time.sleep(window_s)
    after = cpu_by_pid(_pool(launched))
    return sum(t - before.get(pid, 0.0) for pid, t in after.items())


def test_while_a_holds_the_workers_bs_plan_starts_within_seconds_and_finishes(
    launched: LaunchedStack, alice: httpx.Client, bob: httpx.Client, terrains: dict[str, str]
) -> None:
    a_plans = [_submit(alice, terrains["a"], BIG) for _ in range(CAP)]
    # both of A's plans planned and their jobs queued, both pool processes busy with them
    for plan_id in a_plans:
        wait_for_plan(alice, plan_id, timeout_s=60, until=("simulating",))
    assert _pool_cpu_over(launched, 1.0) > 0.5
    queued_jobs = sum(
        alice.get(f"/api/v1/plans/{p}").json()["progress"]["samples"]["total"] for p in a_plans
    )
    assert queued_jobs == 2 * 100
    submitted = time.monotonic()
    b_plan = _submit(bob, terrains["b"], DEMO)
    started = wait_for_plan(bob, b_plan, timeout_s=20, until=("planning", "simulating"))
    started_after_s = time.monotonic() - submitted
    done = wait_for_plan(bob, b_plan, timeout_s=60)
    finished_after_s = time.monotonic() - submitted
    assert done["status"] == "succeeded", done
    # A's plans were still running and queued all the while
    statuses = [alice.get(f"/api/v1/plans/{p}").json()["status"] for p in a_plans]
    assert all(s in ACTIVE for s in statuses), statuses
    print(
        f"\nB's plan left 'queued' {started_after_s:.1f} s after its submit "
        f"({started['status']}) and succeeded after {finished_after_s:.1f} s, "
        f"while A's plans were {statuses}"
    )


def test_a_cancelled_plans_pool_processes_go_quiet_within_two_seconds(
    launched: LaunchedStack, alice: httpx.Client, terrains: dict[str, str]
) -> None:
    plan_id = _submit(alice, terrains["a"], LONG)
    wait_for_plan(alice, plan_id, timeout_s=60, until=("simulating",))
    # the pool simulating the plan (the candidate and a Monte Carlo chunk, or two chunks); at
    # least half a core of it on a machine shared with other work
    deadline = time.monotonic() + 30
    while _pool_cpu_over(launched, 0.5) < 0.25:
        assert time.monotonic() < deadline, "the pool never got busy with the plan"
    r = alice.delete(f"/api/v1/plans/{plan_id}")
    cancelled = time.monotonic()
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    quiet_at = None
    while time.monotonic() - cancelled < 6.0:
        at = time.monotonic() - cancelled
        if _pool_cpu_over(launched, 0.25) < 0.05:
            quiet_at = at if quiet_at is None else quiet_at
        else:
            quiet_at = None
        if quiet_at is not None and time.monotonic() - cancelled - quiet_at >= 1.0:
            break  # quiet for a second on end
    assert quiet_at is not None and quiet_at <= 2.0, quiet_at
    assert _pool_cpu_over(launched, 1.0) < 0.1
    print(f"\nthe pool went quiet {quiet_at:.2f} s after DELETE answered")
