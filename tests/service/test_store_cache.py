"""A worker's cache of decoded terrains and planning documents (roverpath.store.cache), on the
session's Redis under a key prefix of this module's.

Decodes are counted on the functions the repositories call (``decode_tile``, or
``unpack_elevation`` for a terrain stored before tiles; ``unpack_json_text`` for a planning
document): a second load is served from the cache, and a cached decode is never served for a
terrain or plan that expired or that is another owner's now.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from service_helpers import SMALL_GOAL_M, SMALL_START_M, small_terrain

from roverpath.jobs import context, steps
from roverpath.store import Store, codec, terrains
from roverpath.store.cache import DecodedCache
from roverpath.terrain.model import make_terrain

MiB = 1024 * 1024


def _store(redis_url: str, cache_bytes: int) -> Store:
    return Store.from_url(
        redis_url, key_prefix=f"cache-{uuid.uuid4().hex[:12]}", cache_bytes=cache_bytes
    )


@pytest.fixture()
def store(redis_url: str) -> Iterator[Store]:
    s = _store(redis_url, 64 * MiB)
    try:
        yield s
    finally:
        s.purge()
        s.close()


@pytest.fixture()
def decodes(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    """How many terrains (``terrain``) and planning documents (``planning``) were decoded."""
    counts = {"terrain": 0, "planning": 0}

    def counting(name: str, real: Callable[..., Any]) -> Callable[..., Any]:
        def wrapped(*args: Any) -> Any:
            counts[name] += 1
            return real(*args)

        return wrapped

    # a tile (the small terrains here are one tile each), or the one blob of a terrain stored
    # before tiles
    monkeypatch.setattr(terrains, "decode_tile", counting("terrain", terrains.decode_tile))
    monkeypatch.setattr(codec, "unpack_elevation", counting("terrain", codec.unpack_elevation))
    monkeypatch.setattr(codec, "unpack_json_text", counting("planning", codec.unpack_json_text))
    return counts


def _request(terrain_id: str) -> dict[str, Any]:
    return {
        "terrain_id": terrain_id,
        "start_m": list(SMALL_START_M),
        "goal_m": list(SMALL_GOAL_M),
        "soil": "dry-sand",
    }


def test_a_second_load_of_a_terrain_is_served_from_the_cache(
    store: Store, decodes: dict[str, int]
) -> None:
    record = store.terrains.save(small_terrain())
    first = store.terrains.load(record.id)
    second = store.terrains.load(record.id)
    assert first is not None and second is first
    assert decodes["terrain"] == 1
    np.testing.assert_array_equal(first.elevation_m, small_terrain().elevation_m)
    assert not first.elevation_m.flags.writeable  # shared between jobs: read-only
    assert store.context.cache is not None and store.context.cache.stats.hits == 1


def test_an_expired_or_deleted_terrain_is_not_served_from_the_cache(
    store: Store, decodes: dict[str, int]
) -> None:
    expired = store.terrains.save(small_terrain())
    deleted = store.terrains.save(small_terrain())
    assert store.terrains.load(expired.id) is not None
    assert store.terrains.load(deleted.id) is not None
    store.redis.delete(store.keys.terrain(expired.id))  # what its TTL does
    assert store.terrains.delete(deleted.id)
    assert store.terrains.load(expired.id) is None
    assert store.terrains.load(deleted.id) is None
    assert store.context.cache is not None and len(store.context.cache) == 0
    assert decodes["terrain"] == 2


def test_a_cached_terrain_is_not_served_once_its_owner_is_another(
    store: Store, decodes: dict[str, int]
) -> None:
    record = store.terrains.save(small_terrain(), owner="alice")
    cached = store.terrains.load(record.id)
    # the same key holding another owner's terrain (ids are never reused; the check holds anyway)
    other = make_terrain(np.full((9, 9), 7.0), 0.5, "npy")
    key = store.keys.terrain(record.id)
    store.redis.delete(key)
    store.redis.hset(  # as the version before tiles stored a terrain: one elevation field
        key,
        mapping={
            "record": codec.dumps_json(other.summary()),
            "grid": codec.dumps_json(codec.terrain_grid(other)),
            "owner": "bob",
            "elevation": codec.pack_elevation(other.elevation_m),
        },
    )
    fresh = store.terrains.load(record.id)
    assert fresh is not None and fresh is not cached
    np.testing.assert_array_equal(fresh.elevation_m, other.elevation_m)
    assert decodes["terrain"] == 2


def test_a_planning_document_is_decoded_once_and_not_served_once_expired(
    store: Store, decodes: dict[str, int]
) -> None:
    terrain = store.terrains.save(small_terrain())
    plan = store.plans.create(terrain.id, _request(terrain.id))
    planning = {"candidates": [{"label": "A", "smoothed_xyz": [[0.0, 0.0, 1.0]]}]}
    assert store.plans.save_planning(
        plan.id,
        planning,
        status="simulating",
        stage="simulating",
        fraction=0.3,
        message="",
        candidates={"A": "queued"},
    )
    first = store.plans.get_planning(plan.id)
    second = store.plans.get_planning(plan.id)
    assert first == second == planning
    assert first is not second  # a new dict each time: the cache's own is not handed out
    assert decodes["planning"] == 1
    store.redis.delete(store.keys.planning(plan.id))  # what its TTL does
    assert store.plans.get_planning(plan.id) is None
    assert decodes["planning"] == 1


def test_the_cache_keeps_at_most_its_bytes_least_recently_used_first() -> None:
    cache = DecodedCache(100)
    cache.put("a", "A", "o", 40)
    cache.put("b", "B", "o", 40)
    assert cache.peek("a") == ("A", "o")  # a is now the most recent
    cache.put("c", "C", "o", 40)  # over 100: b goes
    assert cache.peek("b") is None
    assert cache.peek("a") is not None and cache.peek("c") is not None
    assert cache.nbytes == 80 and cache.stats.evictions == 1
    cache.put("huge", "H", "o", 101)  # larger than the bound: not kept, nothing evicted
    assert cache.peek("huge") is None and len(cache) == 2


def test_a_store_without_a_cache_decodes_every_load(
    redis_url: str, decodes: dict[str, int]
) -> None:
    s = _store(redis_url, 0)
    try:
        assert s.context.cache is None
        record = s.terrains.save(small_terrain())
        first, second = s.terrains.load(record.id), s.terrains.load(record.id)
        assert first is not None and second is not None and first is not second
        assert decodes["terrain"] == 2
    finally:
        s.purge()
        s.close()


def test_a_worker_decodes_the_terrain_and_planning_once_for_all_its_jobs(
    store: Store, decodes: dict[str, int]
) -> None:
    """Planning, every candidate's simulation and the evaluation in one process: the terrain is
    decoded once (by the planning job) and the planning document once (by the first job that
    reads it), and the result is the one an uncached store gives."""
    terrain = store.terrains.save(small_terrain())
    plan = store.plans.create(terrain.id, _request(terrain.id))
    labels = steps.run_planning(store, plan.id)
    assert labels

    def simulate(terrain: Any, candidate: dict[str, Any], *args: Any) -> dict[str, Any]:
        return {"status": "reached", "energy_wh": float(len(candidate["label"])), "elapsed_s": 1}

    for label in labels:
        assert steps.run_simulation(store, plan.id, label, simulator=simulate) == "reached"
    assert steps.run_evaluation(store, plan.id)
    assert decodes == {"terrain": 1, "planning": 1}
    cached_result = store.plans.get_result(plan.id)
    assert cached_result is not None
    # the same plan again through a store without a cache
    plain = Store(store.redis, key_prefix=store.keys.prefix)
    again = plain.plans.create(terrain.id, _request(terrain.id))
    assert steps.run_planning(plain, again.id) == labels
    for label in labels:
        steps.run_simulation(plain, again.id, label, simulator=simulate)
    assert steps.run_evaluation(plain, again.id)
    assert plain.plans.get_result(again.id) == cached_result


def test_the_workers_store_and_its_cache_are_made_again_after_a_fork(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("ROVERPATH_WORKER_CACHE_BYTES", str(8 * MiB))
    context.get_settings.cache_clear()
    monkeypatch.setattr(context, "_store", None)
    try:
        parent = context.get_store()
        assert context.get_store() is parent
        assert parent.context.cache is not None and parent.context.cache.max_bytes == 8 * MiB
        monkeypatch.setattr(context.os, "getpid", lambda: -1)  # as in a forked child
        child = context.get_store()
        assert child is not parent and child.context.cache is not parent.context.cache
    finally:
        context.get_settings.cache_clear()
