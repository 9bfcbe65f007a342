"""The storage quota per key, GET /api/v1/usage, and a full Redis (maxmemory, noeviction).

The quota tests run the API in-process (TestClient) on the session's real Redis, each with a
key prefix of its own and a small ``storage_quota_bytes``. The tests of a full Redis start a
private redis-server with a small ``maxmemory`` (the shared one's settings are never changed)
and fill it under another prefix until it refuses writes.
"""

from __future__ import annotations

import os
import threading
import time
import uuid
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import redis
from service_helpers import SMALL_GOAL_M, SMALL_SPEC, SMALL_START_M, assert_problem, wait_for_plan

from roverpath.api.app import create_app
from roverpath.devstack import find_redis_server, free_port, start_redis_server, stop_process
from roverpath.settings import Settings
from roverpath.store import PUBLIC_OWNER, Store
from roverpath.terrain.fractal import fractal_terrain

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

KEY_A = "storage-key-alice-0123456789"
KEY_B = "storage-key-bob-0123456789ab"
SMALL_FRACTAL = {
    "size_m": SMALL_SPEC.size_m,
    "nodes": SMALL_SPEC.nodes,
    "hurst": SMALL_SPEC.hurst,
    "sigma_m": SMALL_SPEC.sigma_m,
    "seed": SMALL_SPEC.seed,
}


def problem_of(response: Any, status: int, slug: str) -> dict[str, Any]:
    body = assert_problem(response, status)
    assert body["type"].startswith(f"urn:roverpath:problem:{slug}"), body
    return body


def app(redis_url: str, prefix: str, **settings: Any) -> TestClient:
    return TestClient(
        create_app(Settings(redis_url=redis_url, key_prefix=prefix, queue=prefix, **settings))
    )


@pytest.fixture()
def prefix(redis_url: str) -> Iterator[str]:
    name = f"roverpath-storage-{uuid.uuid4().hex[:10]}"
    yield name
    store = Store.from_url(redis_url, key_prefix=name)
    store.purge()
    store.close()


def stored_size(redis_url: str, prefix: str, **spec: Any) -> int:
    """The bytes one fractal terrain of ``spec`` is charged (measured with no quota)."""
    with app(redis_url, prefix + "-measure", storage_quota_bytes=0) as client:
        assert client.post("/api/v1/terrains/fractal", json=spec).status_code == 201
        used = int(client.get("/api/v1/usage").json()["used_bytes"])
    store = Store.from_url(redis_url, key_prefix=prefix + "-measure")
    store.purge()
    store.close()
    return used


def test_usage_counts_what_is_stored_and_is_documented(redis_url: str, prefix: str) -> None:
    with app(redis_url, prefix) as client:
        empty = client.get("/api/v1/usage").json()
        assert empty["used_bytes"] == 0 and empty["counts"] == {
            "terrains": 0,
            "soil_maps": 0,
            "images": 0,
            "plans": 0,
        }
        assert empty["quota_bytes"] == Settings().storage_quota_bytes
        terrain = client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL).json()
        soil = client.post(
            f"/api/v1/terrains/{terrain['id']}/soil-maps/regions",
            json={"default_soil": "lete-sand", "regions": []},
        )
        assert soil.status_code == 201, soil.text
        plan = client.post(
            "/api/v1/plans",
            json={
                "terrain_id": terrain["id"],
                "start_m": list(SMALL_START_M),
                "goal_m": list(SMALL_GOAL_M),
            },
        )
        assert plan.status_code == 202, plan.text
        client.delete(f"/api/v1/plans/{plan.json()['id']}")  # no worker here: stop it
        usage = client.get("/api/v1/usage").json()
        assert usage["counts"] == {"terrains": 1, "soil_maps": 1, "images": 0, "plans": 1}
        # the terrain's elevations alone are packed bytes of 40 × 40 float64
        assert usage["used_bytes"] > 1000
        assert usage["available_bytes"] == usage["quota_bytes"] - usage["used_bytes"]
        assert usage["next_expiry_at"] is None  # kept until deleted: nothing expires
        schema = client.get("/openapi.json").json()
        op = schema["paths"]["/api/v1/usage"]["get"]
        assert op["responses"]["200"]["content"]["application/json"]["schema"]["$ref"].endswith(
            "/Usage"
        )


def test_a_terrain_past_the_quota_is_refused_with_429_and_nothing_is_stored(
    redis_url: str, prefix: str
) -> None:
    one = stored_size(redis_url, prefix, **SMALL_FRACTAL)
    week = 7 * 86400  # records expire here (they are kept by default: then no Retry-After)
    quota = {"storage_quota_bytes": int(one * 1.5), "terrain_ttl_s": week, "plan_ttl_s": week}
    with app(redis_url, prefix, **quota) as client:
        first = client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL)
        assert first.status_code == 201
        store = client.app.state.store  # type: ignore[attr-defined]
        before = store.fingerprint()
        second = client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL)
        problem = problem_of(second, 429, "storage-quota-exceeded")
        assert "ROVERPATH_STORAGE_QUOTA_BYTES" in problem["detail"]
        assert "DELETE /api/v1/terrains/{id}" in problem["detail"] and "7 days" in problem["detail"]
        # the same terrain as measured, its creation time's digits aside
        assert abs(problem["used_bytes"] - one) <= 8 and problem["quota_bytes"] == int(one * 1.5)
        # the first terrain expires in 7 days (nothing else frees space before)
        assert 6 * 86400 < int(second.headers["Retry-After"]) <= 7 * 86400
        assert store.fingerprint() == before
        assert client.get("/api/v1/usage").json()["counts"]["terrains"] == 1


def test_with_records_kept_a_refusal_says_deleting_frees_space_and_it_does(
    redis_url: str, prefix: str
) -> None:
    one = stored_size(redis_url, prefix, **SMALL_FRACTAL)
    with app(redis_url, prefix, storage_quota_bytes=int(one * 1.5)) as client:  # TTLs 0: kept
        first = client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL).json()
        second = client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL)
        problem = problem_of(second, 429, "storage-quota-exceeded")
        assert "kept until deleted" in problem["detail"]
        assert "DELETE /api/v1/terrains/{id}" in problem["detail"]
        assert "Retry-After" not in second.headers  # nothing expires: no wait helps
        assert client.delete(f"/api/v1/terrains/{first['id']}").status_code == 204
        assert client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL).status_code == 201


def test_a_terrain_larger_than_the_whole_quota_is_413_without_retry_after(
    redis_url: str, prefix: str
) -> None:
    with app(redis_url, prefix, storage_quota_bytes=4096) as client:
        store = client.app.state.store  # type: ignore[attr-defined]
        before = store.fingerprint()
        refused = client.post("/api/v1/terrains/fractal", json={**SMALL_FRACTAL, "nodes": 200})
        problem = problem_of(refused, 413, "storage-quota-exceeded")
        assert "never fit" in problem["detail"]
        assert "Retry-After" not in refused.headers
        assert store.fingerprint() == before


def test_a_plan_whose_results_cannot_fit_is_refused_at_submit(redis_url: str, prefix: str) -> None:
    one = stored_size(redis_url, prefix, **SMALL_FRACTAL)
    with app(redis_url, prefix, storage_quota_bytes=one + 50_000) as client:
        terrain = client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL).json()
        store = client.app.state.store  # type: ignore[attr-defined]
        before = store.fingerprint()
        body = {"terrain_id": terrain["id"], "start_m": [1, 1], "goal_m": [5, 5]}
        # the estimate (6 candidates driven ~2 minutes at 10 Hz) is far above 50 KB
        problem = problem_of(client.post("/api/v1/plans", json=body), 413, "storage")
        assert "results to come" in problem["detail"]
        assert store.fingerprint() == before


def test_delete_frees_a_terrain_and_its_soil_maps(redis_url: str, prefix: str) -> None:
    with app(redis_url, prefix) as client:
        terrain = client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL).json()
        client.post(
            f"/api/v1/terrains/{terrain['id']}/soil-maps/regions",
            json={"default_soil": "lete-sand", "regions": []},
        )
        assert client.get("/api/v1/usage").json()["counts"]["soil_maps"] == 1
        assert client.delete(f"/api/v1/terrains/{terrain['id']}").status_code == 204
        usage = client.get("/api/v1/usage").json()
        assert usage["used_bytes"] == 0
        assert usage["counts"] == {"terrains": 0, "soil_maps": 0, "images": 0, "plans": 0}
        problem_of(client.get(f"/api/v1/terrains/{terrain['id']}"), 404, "not-found")
        problem_of(client.delete(f"/api/v1/terrains/{terrain['id']}"), 404, "not-found")
        store = client.app.state.store  # type: ignore[attr-defined]
        assert store.fingerprint() == {}  # the ledger went with its last record


def test_expired_records_release_their_bytes(redis_url: str, prefix: str) -> None:
    one = stored_size(redis_url, prefix, **SMALL_FRACTAL)
    with app(redis_url, prefix, terrain_ttl_s=1, storage_quota_bytes=int(one * 1.5)) as client:
        first = client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL).json()
        store = client.app.state.store  # type: ignore[attr-defined]
        deadline = time.monotonic() + 30
        while store.redis.exists(store.keys.terrain(first["id"])):  # Redis expires it
            assert time.monotonic() < deadline
            time.sleep(0.1)
        # its due time (the charge + its 1 s TTL) is not after its key's expiry: it is due now
        assert client.get("/api/v1/usage").json()["used_bytes"] == 0
        # and the space is there again for a new terrain
        assert client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL).status_code == 201


def test_each_key_has_its_own_quota(redis_url: str, prefix: str) -> None:
    one = stored_size(redis_url, prefix, **SMALL_FRACTAL)
    settings = {"api_keys": [KEY_A, KEY_B], "storage_quota_bytes": int(one * 1.5)}
    with app(redis_url, prefix, **settings) as client:
        alice, bob = {"X-API-Key": KEY_A}, {"X-API-Key": KEY_B}
        post = client.post
        assert (
            post("/api/v1/terrains/fractal", json=SMALL_FRACTAL, headers=alice).status_code == 201
        )
        assert (
            post("/api/v1/terrains/fractal", json=SMALL_FRACTAL, headers=alice).status_code == 429
        )
        assert post("/api/v1/terrains/fractal", json=SMALL_FRACTAL, headers=bob).status_code == 201
        # the same terrain (its owner field is the key's 32-digit id instead of "public")
        assert 0 <= client.get("/api/v1/usage", headers=bob).json()["used_bytes"] - one < 64


def test_concurrent_uploads_never_pass_the_quota(redis_url: str, prefix: str) -> None:
    """The charge is one script (check and count together): eight stores racing for room for
    three terrains store exactly three (no overshoot at all), and the ledger holds their bytes."""
    terrain = fractal_terrain(SMALL_SPEC)
    store = Store.from_url(redis_url, key_prefix=prefix)
    store.terrains.save(terrain)
    one = store.quota.usage(PUBLIC_OWNER).used_bytes
    store.purge()
    quota = int(one * 3.5)
    outcomes: list[str] = []
    barrier = threading.Barrier(8)

    def upload() -> None:
        mine = Store.from_url(redis_url, key_prefix=prefix, storage_quota_bytes=quota)
        barrier.wait()
        try:
            mine.terrains.save(terrain)
            outcomes.append("stored")
        except Exception as exc:  # QuotaExceededError
            outcomes.append(type(exc).__name__)
        finally:
            mine.close()

    threads = [threading.Thread(target=upload) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(outcomes) == ["QuotaExceededError"] * 5 + ["stored"] * 3
    usage = store.quota.usage(PUBLIC_OWNER)
    assert usage.counts()["terrains"] == 3 and usage.used_bytes <= quota
    # three terrains' bytes (their times' digits may differ by one) and the total is their sum
    assert abs(usage.used_bytes - 3 * one) <= 8
    assert usage.used_bytes == sum(e.bytes for e in usage.entries)
    assert len(store.terrains.owned(PUBLIC_OWNER, 50)) == 3
    store.close()


def test_a_plans_results_are_counted_as_the_worker_stores_them(stack: Any) -> None:
    """Through the session's real API and worker: the plan's ledger entry grows by at least
    what its planning result, trajectories and result take in Redis."""
    store = stack.store
    with stack.client() as http:
        terrain = http.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL).json()
        body = {
            "terrain_id": terrain["id"],
            "start_m": list(SMALL_START_M),
            "goal_m": list(SMALL_GOAL_M),
            "planner": {"max_candidates": 1},
            "simulation": {"max_drive_s": 2.0, "dt_s": 0.01},
        }
        plan = http.post("/api/v1/plans", json=body).json()
        done = wait_for_plan(http, plan["id"])
        assert done["status"] == "succeeded", done
        charged = int(store.redis.hget(store.keys.owner_usage(PUBLIC_OWNER), f"plan:{plan['id']}"))
        held = sum(
            int(store.redis.strlen(k))
            for k in (
                store.keys.planning(plan["id"]),
                store.keys.result(plan["id"]),
                *(
                    store.keys.trajectory(plan["id"], label)
                    for label in done["progress"]["candidates"]
                ),
            )
        )
        assert held > 0 and charged >= held
        usage = http.get("/api/v1/usage").json()
        assert usage["counts"]["plans"] >= 1 and usage["used_bytes"] >= charged


def test_results_past_the_quota_fail_the_plan_cleanly(redis_url: str, prefix: str) -> None:
    """A worker's results write that would pass the quota stores nothing and fails the plan
    with a problem saying so (the store's call the planning job makes)."""
    store = Store.from_url(redis_url, key_prefix=prefix, storage_quota_bytes=200_000)
    terrain = store.terrains.save(fractal_terrain(SMALL_SPEC))
    plan = store.plans.create(terrain.id, {"terrain_id": terrain.id})
    planning = {"candidates": [], "blob": [f"{i:08x}{i * 7919:08x}" for i in range(40_000)]}
    saved = store.plans.save_planning(
        plan.id,
        planning,
        status="simulating",
        stage="simulating",
        fraction=0.3,
        message="planned",
        candidates={},
    )
    assert saved is False
    failed = store.plans.get(plan.id)
    assert failed is not None and failed.status == "failed"
    assert failed.error is not None
    assert failed.error["type"] == "urn:roverpath:problem:storage-quota-exceeded"
    assert "ROVERPATH_STORAGE_QUOTA_BYTES" in failed.error["detail"]
    assert store.plans.get_planning(plan.id) is None
    # the ledger holds the terrain and the plan's record, not the refused results
    assert store.quota.usage(PUBLIC_OWNER).used_bytes < 200_000
    store.close()


# --- a full Redis ------------------------------------------------------------------------------
@pytest.fixture()
def small_redis(tmp_path: Path) -> Iterator[str]:
    """A private redis-server with 8 MB of memory and maxmemory-policy noeviction."""
    binary = find_redis_server()
    assert binary is not None
    port = free_port()
    process = start_redis_server(binary, port, tmp_path, persistent=False, maxmemory="8mb")
    try:
        yield f"redis://127.0.0.1:{port}/0"
    finally:
        stop_process(process)


def fill(url: str, margin_bytes: int = 64 * 1024) -> None:
    """Make the private Redis full: 1 MB of values under another prefix, then its maxmemory
    lowered to ``margin_bytes`` below what it uses, so every write is refused until that much
    is deleted (a margin, because Redis's own buffers grow and shrink by a few KB)."""
    client = redis.Redis.from_url(url)
    try:
        with client.pipeline(transaction=False) as pipe:
            for i in range(1024):
                pipe.set(f"filler:{i}", os.urandom(1024))
            pipe.execute()
        used = int(client.info("memory")["used_memory"])
        client.config_set("maxmemory", used - margin_bytes)
    finally:
        client.close()


def test_a_full_redis_answers_503_with_retry_after_and_nothing_half_written(
    small_redis: str,
) -> None:
    with app(small_redis, "roverpath-full") as client:
        ready = client.get("/readyz").json()
        assert ready["memory"]["policy"] == "noeviction" and "warning" not in ready["memory"]
        assert ready["memory"]["maxmemory_bytes"] == 8 * 1024 * 1024
        kept = client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL).json()
        store = client.app.state.store  # type: ignore[attr-defined]
        before = store.fingerprint()
        fill(small_redis)
        for attempt in (
            lambda: client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL),
            lambda: client.post(
                f"/api/v1/terrains/{kept['id']}/soil-maps/regions",
                json={"default_soil": "lete-sand", "regions": []},
            ),
            lambda: client.post(
                "/api/v1/plans",
                json={"terrain_id": kept["id"], "start_m": [1, 1], "goal_m": [5, 5]},
            ),
        ):
            refused = attempt()
            problem = problem_of(refused, 503, "store-full")
            assert int(refused.headers["Retry-After"]) > 0
            assert "maxmemory" in problem["detail"] and "full" in problem["detail"]
            assert store.fingerprint() == before
        # reading still works, and so does deleting (which frees space)
        assert client.get(f"/api/v1/terrains/{kept['id']}").status_code == 200
        assert client.delete(f"/api/v1/terrains/{kept['id']}").status_code == 204


def test_a_worker_whose_results_meet_a_full_redis_fails_the_plan(small_redis: str) -> None:
    store = Store.from_url(small_redis, key_prefix="roverpath-full")
    terrain = store.terrains.save(fractal_terrain(SMALL_SPEC))
    plan = store.plans.create(terrain.id, {"terrain_id": terrain.id})
    # a first result stored while there was room (its deletion makes room to fail the plan)
    planning = {"candidates": [], "blob": os.urandom(150_000).hex()}
    assert store.plans.save_planning(
        plan.id,
        planning,
        status="simulating",
        stage="simulating",
        fraction=0.3,
        message="",
        candidates={},
    )
    fill(small_redis)
    saved = store.plans.save_simulation(
        plan.id, "A", {"status": "reached"}, {"t": list(range(5000))}, candidate_status="reached"
    )
    assert saved is False
    failed = store.plans.get(plan.id)
    assert failed is not None and failed.status == "failed" and failed.error is not None
    assert failed.error["type"] == "urn:roverpath:problem:store-full"
    assert "maxmemory" in failed.error["detail"]
    assert (
        store.plans.get_trajectory(plan.id, "A") is None
        and store.plans.get_simulations(plan.id) == {}
    )
    store.close()


def test_a_redis_that_evicts_is_warned_about_but_the_api_runs(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    binary = find_redis_server()
    assert binary is not None
    port = free_port()
    process = start_redis_server(binary, port, tmp_path, persistent=False)
    url = f"redis://127.0.0.1:{port}/0"
    try:
        redis.Redis.from_url(url).config_set("maxmemory-policy", "allkeys-lru")  # private
        with (
            caplog.at_level("WARNING", logger="roverpath.services.health"),
            app(url, "roverpath-evicts") as client,
        ):
            ready = client.get("/readyz").json()
            assert client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL).status_code == 201
        assert ready["memory"]["policy"] == "allkeys-lru"
        assert "noeviction" in ready["memory"]["warning"]
        assert any("allkeys-lru" in r.getMessage() for r in caplog.records)
    finally:
        stop_process(process)
