"""Ownership per API key, the list endpoints, Idempotency-Key, rate limits, parameter bounds.

The ownership and rate-limit tests run the API in-process (TestClient) with API keys set, on the
session's real Redis and against its real worker (same key prefix and queue); the others go
through the session's live API over HTTP.
"""

from __future__ import annotations

import hashlib
import io
import time
import uuid
import warnings
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import httpx
import numpy as np
import pytest
from service_helpers import (
    SMALL_GOAL_M,
    SMALL_SPEC,
    SMALL_START_M,
    assert_problem,
    upload,
    wait_for_plan,
)

from roverpath.api.app import create_app
from roverpath.services.access import owner_of_key
from roverpath.settings import Settings

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

KEY_A = "key-of-alice-0123456789abcdef"
KEY_B = "key-of-bob-0123456789abcdefgh"
ALICE = {"X-API-Key": KEY_A}
BOB = {"X-API-Key": KEY_B}
SMALL_FRACTAL = {
    "size_m": SMALL_SPEC.size_m,
    "nodes": SMALL_SPEC.nodes,
    "hurst": SMALL_SPEC.hurst,
    "sigma_m": SMALL_SPEC.sigma_m,
    "seed": SMALL_SPEC.seed,
}


# a plan the worker finishes quickly: one candidate, driven for 2 simulated seconds
CHEAP = {"planner": {"max_candidates": 1}, "simulation": {"max_drive_s": 2.0, "dt_s": 0.01}}


def plan_body(terrain_id: str, **extra: Any) -> dict[str, Any]:
    return {
        "terrain_id": terrain_id,
        "start_m": list(SMALL_START_M),
        "goal_m": list(SMALL_GOAL_M),
        **CHEAP,
        **extra,
    }


def keyed_app(stack: Any, keys: tuple[str, ...] = (KEY_A, KEY_B), **settings: Any) -> TestClient:
    return TestClient(
        create_app(
            Settings(
                redis_url=stack.redis_url,
                key_prefix=stack.key_prefix,
                queue=stack.queue,
                api_keys=list(keys),
                **settings,
            )
        )
    )


@pytest.fixture(scope="module")
def keyed(stack: Any) -> Iterator[TestClient]:
    with keyed_app(stack) as client:
        yield client


@pytest.fixture(scope="module", autouse=True)
def no_plans_left_running(stack: Any, keyed: TestClient) -> Iterator[None]:
    """Cancel what this module's plans still have to do, so no worker writes into the store
    while the next module's tests compare it before and after."""
    yield
    with stack.client() as http:
        for client, headers in ((http, {}), (keyed, ALICE), (keyed, BOB)):
            listed = client.get("/api/v1/plans", params={"limit": 500}, headers=headers)
            for plan in listed.json()["items"]:
                if plan["status"] in ("queued", "planning", "simulating"):
                    client.delete(f"/api/v1/plans/{plan['id']}", headers=headers)


@pytest.fixture(scope="module")
def terrain_id(stack: Any) -> str:
    with stack.client() as http:
        r = http.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL)
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


# --- ownership --------------------------------------------------------------------------------
def test_another_key_gets_404_for_every_route_of_a_record_it_does_not_own(
    keyed: TestClient, stack: Any
) -> None:
    r = keyed.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL, headers=ALICE)
    assert r.status_code == 201, r.text
    tid = r.json()["id"]
    r = keyed.post("/api/v1/plans", json=plan_body(tid), headers=ALICE)
    assert r.status_code == 202, r.text
    pid = r.json()["id"]
    done = keyed.get(f"/api/v1/plans/{pid}", headers=ALICE)
    assert done.status_code == 200

    unknown_plan = keyed.get(f"/api/v1/plans/{uuid.uuid4().hex}", headers=BOB)
    for method, path in [
        ("GET", f"/api/v1/terrains/{tid}"),
        ("GET", f"/api/v1/terrains/{tid}/elevation"),
        ("GET", f"/api/v1/terrains/{tid}/elevation?format=npy"),
        ("GET", f"/api/v1/plans/{pid}"),
        ("DELETE", f"/api/v1/plans/{pid}"),
        ("GET", f"/api/v1/plans/{pid}/events"),
        ("GET", f"/api/v1/plans/{pid}/candidates/A/trajectory"),
        ("GET", f"/api/v1/plans/{pid}/candidates/A/trajectory.csv"),
    ]:
        r = keyed.request(method, path, headers=BOB)
        body = assert_problem(r, 404, mentions="there is no")
        assert body["type"] == "urn:roverpath:problem:not-found", (path, body)
        if "/plans/" in path:  # the same answer as for an id that never existed
            assert body["detail"].replace(pid, "X") == unknown_plan.json()["detail"].replace(
                unknown_plan.json()["instance"].rsplit("/", 1)[1], "X"
            ), path
    # a plan may use only a terrain of its own key
    assert_problem(
        keyed.post("/api/v1/plans", json=plan_body(tid), headers=BOB), 404, mentions="terrain"
    )
    # Alice still has all of it: Bob's DELETE cancelled nothing
    assert keyed.get(f"/api/v1/terrains/{tid}", headers=ALICE).status_code == 200
    mine = keyed.get(f"/api/v1/plans/{pid}", headers=ALICE).json()
    assert mine["status"] != "cancelled"
    assert keyed.get(f"/api/v1/terrains/{tid}/elevation", headers=ALICE).status_code == 200

    # lists: each key sees its own only
    alice_plans = keyed.get("/api/v1/plans", headers=ALICE).json()
    bob_plans = keyed.get("/api/v1/plans", headers=BOB).json()
    assert pid in [p["id"] for p in alice_plans["items"]]
    assert pid not in [p["id"] for p in bob_plans["items"]]
    assert tid in [t["id"] for t in keyed.get("/api/v1/terrains", headers=ALICE).json()["items"]]
    assert tid not in [t["id"] for t in keyed.get("/api/v1/terrains", headers=BOB).json()["items"]]

    # the store keeps an owner id, never the key
    raw = stack.store.redis.hgetall(stack.store.keys.plan(pid))
    assert raw[b"owner"].decode() == owner_of_key(KEY_A) != owner_of_key(KEY_B)
    for key in (stack.store.keys.plan(pid), stack.store.keys.terrain(tid)):
        for value in stack.store.redis.hgetall(key).values():
            assert KEY_A.encode() not in value


def test_without_keys_everything_is_shared(http: httpx.Client, terrain_id: str) -> None:
    r = http.post("/api/v1/plans", json=plan_body(terrain_id))
    assert r.status_code == 202, r.text
    pid = r.json()["id"]
    with httpx.Client(base_url=str(http.base_url), timeout=30) as other:
        assert other.get(f"/api/v1/plans/{pid}").status_code == 200
        assert pid in [p["id"] for p in other.get("/api/v1/plans").json()["items"]]


# --- lists ------------------------------------------------------------------------------------
def test_lists_are_newest_first_bounded_and_small(http: httpx.Client, terrain_id: str) -> None:
    made = []
    for seed in (11, 12, 13):
        r = http.post("/api/v1/terrains/fractal", json={**SMALL_FRACTAL, "seed": seed})
        made.append(r.json()["id"])
    listed = http.get("/api/v1/terrains", params={"limit": 2}).json()
    assert listed["limit"] == 2 and listed["count"] == 2
    assert [t["id"] for t in listed["items"]] == made[::-1][:2]
    assert "elevation_m" not in listed["items"][0]

    pids = [http.post("/api/v1/plans", json=plan_body(t)).json()["id"] for t in made]
    wait_for_plan(http, pids[-1])
    plans = http.get("/api/v1/plans", params={"limit": 3}).json()
    assert [p["id"] for p in plans["items"]] == pids[::-1]
    first = plans["items"][0]
    assert set(first) == {
        "id",
        "status",
        "created_at",
        "updated_at",
        "terrain_id",
        "start_m",
        "goal_m",
        "recommended",
        "expires_at",
        "links",
    }
    assert first["terrain_id"] == made[-1] and first["start_m"] == list(SMALL_START_M)
    assert first["links"]["self"] == f"/api/v1/plans/{pids[-1]}"
    created = [p["created_at"] for p in http.get("/api/v1/plans").json()["items"]]
    assert created == sorted(created, reverse=True)

    for bad in (0, 501, -1):
        body = assert_problem(http.get("/api/v1/plans", params={"limit": bad}), 422)
        assert body["field"] == "limit"
    assert http.get("/api/v1/terrains", params={"limit": 500}).status_code == 200


def test_an_expired_record_drops_out_of_the_list(stack: Any, http: httpx.Client) -> None:
    tid = http.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL).json()["id"]
    assert tid in [t["id"] for t in http.get("/api/v1/terrains").json()["items"]]
    stack.store.redis.delete(stack.store.keys.terrain(tid))  # what its TTL does
    assert tid not in [t["id"] for t in http.get("/api/v1/terrains").json()["items"]]
    assert_problem(http.get(f"/api/v1/terrains/{tid}"), 404)


# --- idempotency ------------------------------------------------------------------------------
def test_a_repeated_plan_with_the_same_key_answers_the_first_plan(
    http: httpx.Client, terrain_id: str
) -> None:
    key = {"Idempotency-Key": uuid.uuid4().hex}
    first = http.post("/api/v1/plans", json=plan_body(terrain_id), headers=key)
    again = http.post("/api/v1/plans", json=plan_body(terrain_id), headers=key)
    assert first.status_code == again.status_code == 202
    assert again.json()["id"] == first.json()["id"]
    assert again.headers["location"] == first.headers["location"]
    assert again.headers["idempotent-replayed"] == "true"
    assert "idempotent-replayed" not in first.headers
    # the same key with another body is refused and names the header
    other = http.post(
        "/api/v1/plans", json=plan_body(terrain_id, planner={"max_candidates": 2}), headers=key
    )
    body = assert_problem(other, 422, mentions="Idempotency-Key")
    assert body["field"] == "Idempotency-Key"
    # without the header every POST is a new plan
    assert http.post("/api/v1/plans", json=plan_body(terrain_id)).json()["id"] != first.json()["id"]


def test_concurrent_repeats_create_one_plan(
    stack: Any, http: httpx.Client, terrain_id: str
) -> None:
    key = {"Idempotency-Key": f"concurrent-{uuid.uuid4().hex}"}
    before = {p["id"] for p in http.get("/api/v1/plans", params={"limit": 500}).json()["items"]}

    def post(_: int) -> httpx.Response:
        with stack.client() as client:
            return client.post("/api/v1/plans", json=plan_body(terrain_id), headers=key)

    with ThreadPoolExecutor(max_workers=8) as pool:
        answers = list(pool.map(post, range(8)))
    assert {r.status_code for r in answers} == {202}
    ids = {r.json()["id"] for r in answers}
    assert len(ids) == 1
    after = {p["id"] for p in http.get("/api/v1/plans", params={"limit": 500}).json()["items"]}
    assert after - before == ids
    assert sum(r.headers.get("idempotent-replayed") == "true" for r in answers) == 7
    done = wait_for_plan(http, ids.pop())
    assert done["status"] == "succeeded", done


def test_concurrent_repeated_uploads_store_one_terrain(stack: Any, http: httpx.Client) -> None:
    buffer = io.BytesIO()
    np.save(buffer, np.random.default_rng(5).normal(0.0, 0.1, (24, 24)))
    content = buffer.getvalue()
    key = {"Idempotency-Key": uuid.uuid4().hex}

    def post(_: int) -> httpx.Response:
        with stack.client() as client:
            return client.post(
                "/api/v1/terrains",
                files={"file": ("rep.npy", content, "application/octet-stream")},
                data={"resolution_m": "0.2"},
                headers=key,
            )

    with ThreadPoolExecutor(max_workers=6) as pool:
        answers = list(pool.map(post, range(6)))
    assert {r.status_code for r in answers} == {201}
    assert len({r.json()["id"] for r in answers}) == 1
    named = [t for t in http.get("/api/v1/terrains", params={"limit": 500}).json()["items"]]
    assert sum(t["name"] == "rep.npy" for t in named) == 1
    # another file under the same key is refused
    r = http.post(
        "/api/v1/terrains",
        files={"file": ("rep.npy", content[:-8] + b"\0" * 8, "application/octet-stream")},
        data={"resolution_m": "0.2"},
        headers=key,
    )
    assert_problem(r, 422, mentions="Idempotency-Key")


def test_a_refused_first_request_is_not_remembered(http: httpx.Client, terrain_id: str) -> None:
    key = {"Idempotency-Key": uuid.uuid4().hex}
    bad = http.post("/api/v1/plans", json=plan_body(terrain_id, goal_m=[99.0, 99.0]), headers=key)
    assert_problem(bad, 422)
    good = http.post("/api/v1/plans", json=plan_body(terrain_id), headers=key)
    assert good.status_code == 202, good.text


def test_idempotency_keys_are_per_owner_and_expire(stack: Any) -> None:
    with keyed_app(stack, idempotency_ttl_s=30) as client:
        key = {"Idempotency-Key": "same-key-for-both"}
        a = client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL, headers={**ALICE, **key})
        b = client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL, headers={**BOB, **key})
        assert a.status_code == b.status_code == 201
        assert a.json()["id"] != b.json()["id"]
        again = client.post(
            "/api/v1/terrains/fractal", json=SMALL_FRACTAL, headers={**ALICE, **key}
        )
        assert again.json()["id"] == a.json()["id"]
        # the entry lives ROVERPATH_IDEMPOTENCY_TTL_S (30 s: long enough that a loaded machine
        # cannot let it lapse between the requests above); its expiry is Redis's, so what is
        # checked is that TTL, then the expiry is done as Redis does it (no sleep, no race with
        # a clock)
        store = client.app.state.store  # type: ignore[attr-defined]
        entry_key = store.keys.idempotency(
            owner_of_key(KEY_A), hashlib.sha256(b"same-key-for-both").hexdigest()
        )
        assert 0 < store.redis.pttl(entry_key) <= 30_000
        store.redis.delete(entry_key)  # what its TTL does
        later = client.post(
            "/api/v1/terrains/fractal", json=SMALL_FRACTAL, headers={**ALICE, **key}
        )
        assert later.status_code == 201 and later.json()["id"] != a.json()["id"]


@pytest.mark.parametrize("value", ["", "x" * 256, "has space", "tab\there"])
def test_a_malformed_idempotency_key_is_422(
    http: httpx.Client, terrain_id: str, value: str
) -> None:
    r = http.post("/api/v1/plans", json=plan_body(terrain_id), headers={"Idempotency-Key": value})
    body = assert_problem(r, 422)
    assert body["field"] == "Idempotency-Key"


# --- rate limits ------------------------------------------------------------------------------
def _mid_window(window_s: int, into_s: float) -> float:
    """A time ``into_s`` seconds into a fixed window that starts after now (no earlier test's
    counters are in it)."""
    return (int(time.time() // window_s) + 2) * window_s + into_s


def test_rate_limits_answer_429_with_retry_after_per_key_and_kind(stack: Any) -> None:
    # fresh keys: budgets other tests spent in this window do not count
    alice, bob = f"alice-{uuid.uuid4().hex}", f"bob-{uuid.uuid4().hex}"
    ALICE, BOB = {"X-API-Key": alice}, {"X-API-Key": bob}
    limits = {"rate_limit_reads": 3, "rate_limit_writes": 2, "rate_limit_window_s": 60}
    with keyed_app(stack, (alice, bob), **limits) as c:
        # every hit at one instant, 45 s into a window: the counts cannot straddle a boundary,
        # and the wait is exactly the 15 s left
        now = [_mid_window(60, 45.0)]
        c.app.state.limiter.clock = lambda: now[0]  # type: ignore[attr-defined]
        for _ in range(3):
            assert c.get("/api/v1/presets", headers=ALICE).status_code == 200
        r = c.get("/api/v1/presets", headers=ALICE)
        body = assert_problem(r, 429, mentions="Retry-After")
        assert body["type"] == "urn:roverpath:problem:rate-limited"
        assert r.headers["retry-after"] == "15"
        assert r.headers["ratelimit-limit"] == "3" and r.headers["ratelimit-remaining"] == "0"
        assert "ROVERPATH_RATE_LIMIT_READS" in body["detail"]
        # another key has its own budget; writes have their own; health is never limited
        assert c.get("/api/v1/presets", headers=BOB).status_code == 200
        made = [
            c.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL, headers=ALICE) for _ in range(3)
        ]
        assert [r.status_code for r in made] == [201, 201, 429]
        assert "ROVERPATH_RATE_LIMIT_WRITES" in made[2].json()["detail"]
        assert c.get("/healthz").status_code == 200
        # a wrong key is refused before it can spend anyone's budget
        assert c.get("/api/v1/presets", headers={"X-API-Key": "w" * 20}).status_code == 401
        # the next window has the whole budget again
        now[0] += 15.0
        assert c.get("/api/v1/presets", headers=ALICE).status_code == 200


def test_without_keys_the_budget_is_the_client_address(stack: Any) -> None:
    settings = Settings(
        redis_url=stack.redis_url,
        key_prefix=f"{stack.key_prefix}-rate-{uuid.uuid4().hex[:8]}",  # counters of its own
        queue=stack.queue,
        rate_limit_reads=2,
    )
    with TestClient(create_app(settings)) as c:
        at = _mid_window(settings.rate_limit_window_s, 0.5 * settings.rate_limit_window_s)
        c.app.state.limiter.clock = lambda: at  # type: ignore[attr-defined]
        assert [c.get("/api/v1/presets").status_code for _ in range(3)] == [200, 200, 429]


def plan_records(stack: Any) -> set[str]:
    return {
        k.decode()
        for k in stack.store.redis.scan_iter(match=f"{stack.key_prefix}:plan:*")
        if k.decode().count(":") == 2
    }


# --- parameter bounds -------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("extra", "field", "mentions"),
    [
        ({"planner": {"w_l_step": 0}}, "planner.w_l_step", "0.0001"),
        ({"planner": {"w_l_step": 0.0002}}, "planner.w_l_step", "ROVERPATH_MAX_SWEEP_POINTS"),
        ({"planner": {"w_l_max": 1000}}, "planner.w_l_max", "≤ 100"),
        ({"planner": {"max_candidates": 27}}, "planner.max_candidates", "≤ 26"),
        ({"planner": {"similarity_m": -1}}, "planner.similarity_m", "> 0"),
        ({"simulation": {"dt_s": 0.5}}, "simulation.dt_s", "≤ 0.02"),
        ({"simulation": {"dt_s": 1e-6}}, "simulation.dt_s", "≥ 0.0001"),
        ({"simulation": {"output_hz": 5}}, "simulation.output_hz", "≥ 10"),
        ({"simulation": {"dt_s": 0.02, "output_hz": 100}}, "simulation.output_hz", "per step"),
        ({"simulation": {"speed_m_s": 3}}, "simulation.speed_m_s", "≤ 1"),
        ({"simulation": {"speed_m_s": 0}}, "simulation.speed_m_s", "≥ 0.005"),
        ({"simulation": {"max_drive_s": 1e6}}, "simulation.max_drive_s", "≤ 86400"),
        ({"simulation": {"max_drive_s": 5000}}, "simulation.max_drive_s", "ROVERPATH_MAX_DRIVE_S"),
        ({"simulation": {"gravity": 1}}, "simulation.gravity", "extra"),
    ],
)
def test_every_plan_parameter_is_bounded(
    stack: Any,
    http: httpx.Client,
    terrain_id: str,
    extra: dict[str, Any],
    field: str,
    mentions: str,
) -> None:
    # nothing stored: no new plan record (this module's earlier plans may still be running,
    # so the store as a whole is not compared)
    before = plan_records(stack)
    r = http.post("/api/v1/plans", json=plan_body(terrain_id, **extra))
    body = assert_problem(r, 422, mentions=mentions)
    assert body["field"] == field, body
    assert plan_records(stack) == before


def test_plan_parameters_inside_the_bounds_are_accepted(
    http: httpx.Client, terrain_id: str
) -> None:
    extra = {
        "planner": {"w_l_step": 0.05, "max_candidates": 3},
        "simulation": {"dt_s": 0.004, "output_hz": 20, "speed_m_s": 0.06, "max_drive_s": 600},
    }
    r = http.post("/api/v1/plans", json=plan_body(terrain_id, **extra))
    assert r.status_code == 202, r.text
    assert r.json()["request"]["simulation"] == extra["simulation"]


def test_upload_form_numbers_are_bounded(http: httpx.Client) -> None:
    buffer = io.BytesIO()
    np.save(buffer, np.zeros((20, 20)))
    for fields in ({"resolution_m": "nan"}, {"resolution_m": "-1"}, {"resolution_m": "1e9"}):
        r = upload(http, "z.npy", buffer.getvalue(), fields)
        body = assert_problem(r, 422)
        assert body["field"] == "resolution_m"
