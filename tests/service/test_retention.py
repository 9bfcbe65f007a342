"""Retention and deletion: records are kept until their owner deletes them (no TTL by default),
``expires_at`` says so, a configured TTL is what ``expires_at`` shows, and every DELETE removes
exactly its record's keys and frees exactly its storage.

The full-run tests use the API in-process (TestClient) with API keys of their own, on the
session's real Redis and against its real worker (same key prefix and queue, as
tests/service/test_access_and_limits.py does). The tests that need a plan to stay queued (an
active plan on the terrain) or another TTL run the API in-process on a key prefix and queue of
their own that no worker serves.
"""

from __future__ import annotations

import datetime
import threading
import time
import uuid
import warnings
from collections.abc import Iterator
from typing import Any

import pytest
from service_helpers import SMALL_GOAL_M, SMALL_SPEC, SMALL_START_M, assert_problem

from roverpath.api.app import create_app
from roverpath.services.access import owner_of_key
from roverpath.settings import Settings
from roverpath.store import Store
from roverpath.terrain.fractal import fractal_terrain

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

SMALL_FRACTAL = {
    "size_m": SMALL_SPEC.size_m,
    "nodes": SMALL_SPEC.nodes,
    "hurst": SMALL_SPEC.hurst,
    "sigma_m": SMALL_SPEC.sigma_m,
    "seed": SMALL_SPEC.seed,
}
CHEAP = {"planner": {"max_candidates": 1}, "simulation": {"max_drive_s": 2.0, "dt_s": 0.01}}
SOIL = {"default_soil": "lete-sand", "regions": []}


def _keys() -> tuple[dict[str, str], dict[str, str], list[str]]:
    a, b = f"retention-a-{uuid.uuid4().hex}", f"retention-b-{uuid.uuid4().hex}"
    return {"X-API-Key": a}, {"X-API-Key": b}, [a, b]


def _plan_body(terrain_id: str, **extra: Any) -> dict[str, Any]:
    return {
        "terrain_id": terrain_id,
        "start_m": list(SMALL_START_M),
        "goal_m": list(SMALL_GOAL_M),
        **CHEAP,
        **extra,
    }


def _wait(client: TestClient, url: str, headers: dict[str, str], done: set[str]) -> Any:
    deadline = time.monotonic() + 180
    while True:
        body = client.get(url, headers=headers).json()
        if body["status"] in done:
            return body
        assert time.monotonic() < deadline, body
        time.sleep(0.1)


def _used(client: TestClient, headers: dict[str, str]) -> int:
    return int(client.get("/api/v1/usage", headers=headers).json()["used_bytes"])


def _matching(store: Store, pattern: str) -> list[str]:
    return sorted(k.decode() for k in store.redis.scan_iter(match=pattern, count=500))


def _terrain_keys(store: Store, terrain_id: str) -> list[str]:
    return _matching(store, store.keys.terrain(terrain_id) + "*")


def _plan_keys(store: Store, plan_id: str) -> list[str]:
    return _matching(store, store.keys.plan(plan_id) + "*")


def _seconds_left(iso: str) -> float:
    at = datetime.datetime.fromisoformat(iso.replace("Z", "+00:00"))
    return (at - datetime.datetime.now(datetime.UTC)).total_seconds()


@pytest.fixture()
def shared_stack_app(stack: Any) -> Iterator[tuple[TestClient, dict[str, str], dict[str, str]]]:
    alice, bob, keys = _keys()
    settings = Settings(
        redis_url=stack.redis_url, key_prefix=stack.key_prefix, queue=stack.queue, api_keys=keys
    )
    with TestClient(create_app(settings)) as client:
        yield client, alice, bob


def _private_app(redis_url: str, keys: list[str], **settings: Any) -> TestClient:
    name = f"roverpath-retention-{uuid.uuid4().hex[:10]}"
    return TestClient(
        create_app(
            Settings(redis_url=redis_url, key_prefix=name, queue=name, api_keys=keys, **settings)
        )
    )


def test_records_are_kept_and_each_delete_frees_exactly_its_storage(
    shared_stack_app: tuple[TestClient, dict[str, str], dict[str, str]], stack: Any
) -> None:
    client, alice, bob = shared_stack_app
    store = stack.store
    assert _used(client, alice) == 0
    terrain = client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL, headers=alice).json()
    tid = terrain["id"]
    after_terrain = _used(client, alice)
    soil = client.post(f"/api/v1/terrains/{tid}/soil-maps/regions", json=SOIL, headers=alice)
    assert soil.status_code == 201, soil.text
    sid = soil.json()["id"]
    after_soil = _used(client, alice)
    r = client.post("/api/v1/plans", json=_plan_body(tid, soil_map_id=sid), headers=alice)
    assert r.status_code == 202, r.text
    pid = r.json()["id"]
    plan = _wait(client, f"/api/v1/plans/{pid}", alice, {"succeeded", "failed"})
    assert plan["status"] == "succeeded", plan
    after_plan = _used(client, alice)
    path = client.post(
        f"/api/v1/plans/{pid}/paths",
        json={"waypoints_m": [list(SMALL_START_M), list(SMALL_GOAL_M)]},
        headers=alice,
    )
    assert path.status_code == 202, path.text
    path_url = path.json()["links"]["self"]
    ran = _wait(client, path_url, alice, {"reached", "stuck", "rollover", "deviated", "timeout"})
    assert after_terrain < after_soil < after_plan < _used(client, alice)

    # kept: no key of the terrain or the plan has a TTL, and every record says so
    owner = owner_of_key(alice["X-API-Key"])
    kept = [
        *_terrain_keys(store, tid),
        *_plan_keys(store, pid),
        store.keys.owner_terrains(owner),
        store.keys.owner_plans(owner),
    ]
    assert store.keys.trajectory(pid, ran["id"]) in kept
    assert {k: store.redis.ttl(k) for k in kept} == dict.fromkeys(kept, -1)
    for url in (
        f"/api/v1/terrains/{tid}",
        f"/api/v1/terrains/{tid}/soil-maps/{sid}",
        f"/api/v1/plans/{pid}",
        path_url,
    ):
        body = client.get(url, headers=alice).json()
        assert "expires_at" in body and body["expires_at"] is None, (url, body)
    for url in ("/api/v1/terrains", "/api/v1/plans"):
        items = client.get(url, headers=alice).json()["items"]
        assert [i["expires_at"] for i in items] == [None]
    assert (
        client.get(f"/api/v1/terrains/{tid}/soil-maps", headers=alice).json()[0]["expires_at"]
        is None
    )

    # another key sees none of it and deletes none of it: 404, everything untouched
    before = store.fingerprint()
    for url in (path_url, f"/api/v1/plans/{pid}", f"/api/v1/terrains/{tid}/soil-maps/{sid}"):
        assert_problem(client.delete(url, headers=bob), 404)
    assert_problem(client.delete(f"/api/v1/terrains/{tid}", headers=bob), 404)
    assert_problem(client.post(f"/api/v1/plans/{pid}/cancel", headers=bob), 404)
    assert store.fingerprint() == before

    # the operator path: 204, then 404; its time series gone; the plan's storage as before it
    assert client.delete(path_url, headers=alice).status_code == 204
    assert_problem(client.delete(path_url, headers=alice), 404, mentions=ran["id"])
    assert not store.redis.exists(store.keys.trajectory(pid, ran["id"]))
    assert _used(client, alice) == after_plan
    assert client.get(f"/api/v1/plans/{pid}/paths", headers=alice).json() == []

    # a finished plan: POST …/cancel refuses it (409, nothing changed); DELETE removes it
    before = store.fingerprint()
    assert_problem(client.post(f"/api/v1/plans/{pid}/cancel", headers=alice), 409)
    assert store.fingerprint() == before
    assert client.delete(f"/api/v1/plans/{pid}", headers=alice).status_code == 204
    assert _plan_keys(store, pid) == []
    assert store.redis.zscore(store.keys.owner_plans(owner), pid) is None
    assert store.redis.zscore(store.keys.active_plans, pid) is None
    assert _used(client, alice) == after_soil
    assert_problem(client.get(f"/api/v1/plans/{pid}", headers=alice), 404)
    assert_problem(client.delete(f"/api/v1/plans/{pid}", headers=alice), 404)
    assert client.get("/api/v1/plans", headers=alice).json()["items"] == []

    # the soil map, then the terrain
    soil_url = f"/api/v1/terrains/{tid}/soil-maps/{sid}"
    assert client.delete(soil_url, headers=alice).status_code == 204
    assert_problem(client.delete(soil_url, headers=alice), 404)
    assert not store.redis.exists(store.keys.soil_map(tid, sid))
    assert _used(client, alice) == after_terrain
    assert client.delete(f"/api/v1/terrains/{tid}", headers=alice).status_code == 204
    assert_problem(client.delete(f"/api/v1/terrains/{tid}", headers=alice), 404)
    assert _terrain_keys(store, tid) == []
    assert _used(client, alice) == 0
    assert client.get("/api/v1/usage", headers=alice).json()["counts"] == {
        "terrains": 0,
        "soil_maps": 0,
        "images": 0,
        "plans": 0,
    }


def test_in_use_records_answer_409_and_cancel_never_deletes(redis_url: str) -> None:
    alice, bob, keys = _keys()
    with _private_app(redis_url, keys) as client:  # no worker: a plan stays queued
        store = client.app.state.store  # type: ignore[attr-defined]
        tid = client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL, headers=alice).json()[
            "id"
        ]
        sid = client.post(
            f"/api/v1/terrains/{tid}/soil-maps/regions", json=SOIL, headers=alice
        ).json()["id"]
        pid = client.post(
            "/api/v1/plans", json=_plan_body(tid, soil_map_id=sid), headers=alice
        ).json()["id"]
        before = store.fingerprint()
        body = assert_problem(client.delete(f"/api/v1/terrains/{tid}", headers=alice), 409)
        assert pid in body["detail"] and "cancel" in body["detail"]
        soil_url = f"/api/v1/terrains/{tid}/soil-maps/{sid}"
        body = assert_problem(client.delete(soil_url, headers=alice), 409)
        assert pid in body["detail"] and "cancel" in body["detail"]
        assert_problem(client.delete(f"/api/v1/terrains/{tid}", headers=bob), 404)
        assert store.fingerprint() == before

        # POST …/cancel cancels and keeps the plan; again answers the same
        for _ in range(2):
            r = client.post(f"/api/v1/plans/{pid}/cancel", headers=alice)
            assert r.status_code == 200 and r.json()["status"] == "cancelled", r.text
        assert client.get(f"/api/v1/plans/{pid}", headers=alice).json()["status"] == "cancelled"

        # DELETE of an active plan cancels it (200, kept); DELETE once finished removes it
        other = client.post("/api/v1/plans", json=_plan_body(tid), headers=alice).json()["id"]
        r = client.delete(f"/api/v1/plans/{other}", headers=alice)
        assert r.status_code == 200 and r.json()["status"] == "cancelled", r.text
        assert client.delete(f"/api/v1/plans/{other}", headers=alice).status_code == 204
        assert_problem(client.get(f"/api/v1/plans/{other}", headers=alice), 404)

        # nothing active on them any more: the soil map and the terrain go; the plan stays
        assert client.delete(soil_url, headers=alice).status_code == 204
        assert client.delete(f"/api/v1/terrains/{tid}", headers=alice).status_code == 204
        assert client.get(f"/api/v1/plans/{pid}", headers=alice).json()["status"] == "cancelled"
        assert client.delete(f"/api/v1/plans/{pid}", headers=alice).status_code == 204
        assert _used(client, alice) == 0
        leftover = {
            k: v
            for k, v in store.fingerprint().items()
            if not k.startswith(store.keys.owner_active(owner_of_key(keys[0])))
        }
        assert leftover == {}, leftover


def test_records_without_a_ttl_by_default_and_with_one_when_configured(redis_url: str) -> None:
    alice, _, keys = _keys()
    with _private_app(redis_url, keys) as client:
        store = client.app.state.store  # type: ignore[attr-defined]
        terrain = client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL, headers=alice).json()
        assert terrain["expires_at"] is None
        plan = client.post("/api/v1/plans", json=_plan_body(terrain["id"]), headers=alice).json()
        assert plan["expires_at"] is None
        names = [
            k
            for k in _matching(store, f"{store.keys.prefix}:*")
            if ":rate:" not in k and not k.endswith(":active")  # bookkeeping, not records
        ]
        assert names and {k: store.redis.ttl(k) for k in names} == dict.fromkeys(names, -1)
        # the open-ended settings say so
        usage = client.get("/api/v1/usage", headers=alice).json()
        assert usage["terrain_ttl_s"] == 0 and usage["plan_ttl_s"] == 0
        assert usage["next_expiry_at"] is None

    with _private_app(redis_url, keys, terrain_ttl_s=1000, plan_ttl_s=2000) as client:
        store = client.app.state.store  # type: ignore[attr-defined]
        tid = client.post("/api/v1/terrains/fractal", json=SMALL_FRACTAL, headers=alice).json()[
            "id"
        ]
        sid = client.post(
            f"/api/v1/terrains/{tid}/soil-maps/regions", json=SOIL, headers=alice
        ).json()["id"]
        pid = client.post("/api/v1/plans", json=_plan_body(tid), headers=alice).json()["id"]
        checks = [
            (f"/api/v1/terrains/{tid}", store.keys.terrain(tid)),
            (f"/api/v1/terrains/{tid}/soil-maps/{sid}", store.keys.soil_map(tid, sid)),
            (f"/api/v1/plans/{pid}", store.keys.plan(pid)),
        ]
        for url, key in checks:
            shown = client.get(url, headers=alice).json()["expires_at"]
            assert shown is not None, url
            assert abs(_seconds_left(shown) - store.redis.pttl(key) / 1000) < 1.0, (url, shown)
        listed = client.get("/api/v1/plans", headers=alice).json()["items"][0]["expires_at"]
        assert 1990 < _seconds_left(listed) <= 2000
        listed = client.get("/api/v1/terrains", headers=alice).json()["items"][0]["expires_at"]
        assert 990 < _seconds_left(listed) <= 1000
        client.post(f"/api/v1/plans/{pid}/cancel", headers=alice)
        assert client.delete(f"/api/v1/plans/{pid}", headers=alice).status_code == 204
        assert client.delete(f"/api/v1/terrains/{tid}", headers=alice).status_code == 204
        assert _used(client, alice) == 0


def test_deleting_a_plan_while_workers_write_leaves_no_keys_and_no_charge(redis_url: str) -> None:
    """A finished plan deleted while its jobs still write (a late simulation of a cancelled
    plan, an operator path's run) keeps nothing: every late write is conditional on the plan
    (and the path) and undoes its charge, so no key comes back and the ledger ends exactly where
    it was before the plan, never below."""
    store = Store.from_url(redis_url, key_prefix=f"retention-race-{uuid.uuid4().hex[:10]}")
    try:
        owner = "race-owner"
        terrain = store.terrains.save(fractal_terrain(SMALL_SPEC), owner=owner)
        before = store.quota.used(owner)
        request = {"terrain_id": terrain.id, "start_m": [1, 1], "goal_m": [3, 3]}
        pid = store.plans.create(terrain.id, request, owner=owner).id
        assert store.plans.save_planning(
            pid,
            {"candidates": []},
            status="simulating",
            stage="simulating",
            fraction=0.3,
            message="m",
            candidates={"A": "queued"},
        )
        path = store.operator_paths.create(pid, {"plan_id": pid, "status": "queued"}, max_paths=5)
        assert path is not None
        assert store.plans.cancel(pid)
        series = {"columns": {"t_s": list(range(200))}}
        stop = threading.Event()

        def late_jobs() -> None:
            i = 0
            while not stop.is_set():
                i += 1
                store.plans.save_simulation(pid, "A", {"i": i}, series, candidate_status="reached")
                store.operator_paths.update(pid, path["id"], {"status": "reached", "i": i}, series)

        workers = [threading.Thread(target=late_jobs) for _ in range(3)]
        for t in workers:
            t.start()
        time.sleep(0.3)
        assert store.redis.exists(store.keys.trajectory(pid, path["id"]))  # they are writing
        assert store.plans.delete(pid) == 1
        time.sleep(0.3)
        stop.set()
        for t in workers:
            t.join(timeout=30)
        assert _plan_keys(store, pid) == []
        assert store.redis.hget(store.keys.owner_usage(owner), f"plan:{pid}") is None
        assert store.quota.used(owner) == before
        assert store.quota.usage(owner).used_bytes == before
    finally:
        store.purge()
        store.close()
