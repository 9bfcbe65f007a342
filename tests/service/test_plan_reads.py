"""The status read's shortcuts against their references, on a real Redis:

- :meth:`PlanReads.probe` (one script) answers as :meth:`PlanReads.version` (the transaction)
  does, for a plan in every state that changes what it reads (none, running, succeeded, with
  operator paths) and with or without a rate-limit hit, and counts the hit the same;
- :func:`read_status` (probe, then the answers it served by ETag) answers as
  :func:`read_status_uncached` does, byte for byte, before and after every kind of change, and
  never serves a kept answer to a caller who may not see the plan, nor for a plan deleted.
"""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from typing import Any

import pytest
from service_helpers import scratch_prefix

from roverpath.services.access import Access
from roverpath.services.errors import NotFoundError
from roverpath.services.plans import StatusAnswer, read_status, read_status_uncached
from roverpath.store import Store
from roverpath.store.plan_reads import PlanReads
from roverpath.store.ratelimit import RateLimiter

OWNER = "owner-a"
REQUEST = {"terrain_id": "t" * 32, "start_m": [1.0, 1.0], "goal_m": [2.0, 2.0]}
RESULT = {"candidates": [{"label": "A", "nodes": [[0, 0], [1, 1]]}], "recommended": "A"}


@pytest.fixture()
def prefix(redis_url: str) -> Iterator[str]:
    with scratch_prefix(redis_url, "reads") as name:
        yield name


@pytest.fixture()
def store(redis_url: str, prefix: str) -> Iterator[Store]:
    store = Store.from_url(redis_url, key_prefix=prefix)
    yield store
    store.close()


def _run(coro_of: Any, redis_url: str, prefix: str) -> Any:
    """``coro_of(reads, limiter)`` on a fresh event loop with its own clients."""

    async def main() -> Any:
        reads = PlanReads.from_url(
            redis_url, key_prefix=prefix, connect_timeout_s=2, socket_timeout_s=5
        )
        limiter = RateLimiter.from_url(redis_url, key_prefix=prefix, window_s=600)
        try:
            return await coro_of(reads, limiter)
        finally:
            await reads.aclose()
            await limiter.aclose()

    return asyncio.run(main())


def test_the_probe_reads_what_the_transaction_reads(
    store: Store, redis_url: str, prefix: str
) -> None:
    running = store.plans.create("t" * 32, REQUEST, owner=OWNER)
    done = store.plans.create("t" * 32, REQUEST, owner="")
    assert store.plans.finish(done.id, RESULT, message="done")
    with_paths = store.plans.create("t" * 32, REQUEST, owner=OWNER)
    assert store.plans.finish(with_paths.id, RESULT, message="done")
    assert store.operator_paths.create(with_paths.id, {"waypoints": []}, max_paths=4)
    ids = [running.id, done.id, with_paths.id, "0" * 32]

    async def compare(reads: PlanReads, limiter: RateLimiter) -> list[Any]:
        seen = []
        for plan_id in ids:
            assert await reads.probe(plan_id) == await reads.version(plan_id)
            # the same hit counted once by each: the second decision has one less remaining
            at = 1_000_000.0 + 600 * len(seen)
            by_script = await reads.probe(plan_id, limiter.pending("read", "b", 10, now=at))
            by_pipe = await reads.version(plan_id, limiter.pending("read", "b", 10, now=at))
            assert by_script[0] == by_pipe[0]
            assert by_script[1] is not None and by_pipe[1] is not None
            assert (by_script[1].remaining, by_pipe[1].remaining) == (9, 8)
            assert by_script[1].allowed and by_script[1].limit == 10
            seen.append(by_script[0])
        return seen

    found = _run(compare, redis_url, prefix)
    assert [v.paths_version if v else "none" for v in found] == [None, None, 1, "none"]
    assert found[0] is not None and found[0].status == "queued" and found[0].owner == OWNER


def test_a_spent_budget_is_refused_by_the_probe_as_by_the_transaction(
    store: Store, redis_url: str, prefix: str
) -> None:
    plan = store.plans.create("t" * 32, REQUEST, owner=OWNER)

    async def spend(reads: PlanReads, limiter: RateLimiter) -> list[bool]:
        allowed = []
        for i in range(4):
            reader = reads.probe if i % 2 else reads.version
            _, decision = await reader(plan.id, limiter.pending("read", "c", 3, now=2e6))
            assert decision is not None
            allowed.append(decision.allowed)
        ttl = await limiter.redis.ttl(limiter.pending("read", "c", 3, now=2e6).key)
        assert 0 < ttl <= 601  # the counter expires with its window
        return allowed

    assert _run(spend, redis_url, prefix) == [True, True, True, False]


def _answers(reads: PlanReads, store: Store, access: Access, plan_id: str) -> Any:
    """(cached, reference) for the full view, the summary and a stale If-None-Match."""

    async def both() -> list[tuple[StatusAnswer, StatusAnswer]]:
        out = []
        for options in (
            {},
            {"with_result": False},
            {"if_none_match": '"stale.1"'},
        ):
            first = await read_status(reads, store, access, plan_id, **options)
            again = await read_status(reads, store, access, plan_id, **options)
            assert again == first  # the kept answer, byte for byte
            out.append(
                (first, await read_status_uncached(reads, store, access, plan_id, **options))
            )
        return out

    return both()


def test_kept_answers_are_the_reference_answers_through_every_change(
    store: Store, redis_url: str, prefix: str
) -> None:
    plan = store.plans.create("t" * 32, REQUEST, owner=OWNER)
    access = Access(owner=OWNER, enforced=True)
    changes = [
        lambda: None,
        lambda: store.plans.update_progress(plan.id, status="planning", fraction=0.2),
        lambda: store.plans.update_progress(plan.id, candidates={"A": "pending"}),
        lambda: store.plans.finish(plan.id, RESULT, message="done"),
        lambda: store.operator_paths.create(plan.id, {"waypoints": []}, max_paths=4),
    ]

    async def follow(reads: PlanReads, _: RateLimiter) -> set[str]:
        tags = set()
        for change in changes:
            change()
            for cached, reference in await _answers(reads, store, access, plan.id):
                assert cached.etag == reference.etag
                assert cached.body == reference.body
                tags.add(cached.etag)
        # a 304 for the current tag, from the probe alone
        current = await read_status(reads, store, access, plan.id)
        match = await read_status(reads, store, access, plan.id, if_none_match=current.etag)
        assert match == StatusAnswer(current.etag, None)
        # another caller: 404, although this process keeps the answer
        with pytest.raises(NotFoundError):
            await read_status(reads, store, Access(owner="someone-else", enforced=True), plan.id)
        store.plans.delete(plan.id)
        with pytest.raises(NotFoundError):
            await read_status(reads, store, access, plan.id)
        return tags

    tags = _run(follow, redis_url, prefix)
    assert len(tags) == 2 * len(changes) - 1  # a new tag for each change, full and summary


def test_no_answer_is_kept_when_the_cache_is_off(store: Store, redis_url: str, prefix: str) -> None:
    plan = store.plans.create("t" * 32, REQUEST, owner=OWNER)

    async def read(reads: PlanReads, _: RateLimiter) -> int:
        reads.bodies.max_bytes = 0
        await read_status(reads, store, Access(owner=OWNER, enforced=True), plan.id)
        return len(reads.bodies)

    assert _run(read, redis_url, prefix) == 0
