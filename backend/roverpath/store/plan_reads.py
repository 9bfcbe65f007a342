"""The plan reads the status endpoint answers from, on the asyncio Redis client.

``GET /api/v1/plans/{id}`` is what every client polls. Served through the blocking store it ran
in FastAPI's thread pool: one thread hop per request and, under many concurrent readers, the
event loop and the pool's threads taking the GIL from each other on every blocking call. These
reads are the same commands as :meth:`roverpath.store.plans.PlanRepository.get` and
:meth:`~roverpath.store.plans.PlanRepository.get_result_json`, decoded by the same
:meth:`PlanRecord.from_hashes` and :func:`roverpath.store.codec.unpack_json_text`, but awaited on
the event loop, and the record and the result come back in one round trip.

``version(plan_id)`` reads only the plan's owner and version: all that an ``If-None-Match``
revalidation needs to answer 304, and all that a read needs to know that the answer it served
for an ETag before is still the answer (:class:`roverpath.services.plans.StatusBodies`).
:meth:`PlanReads.probe` is the same read as one Redis command (a server-side script, with the
rate-limit hit in it): redis-py spends most of a status read's CPU packing and parsing the
seven commands of the :meth:`PlanReads.version` transaction; one ``EVALSHA`` with one reply
costs a fraction of that, and sent on raw connections (:mod:`roverpath.store.script_link`) a
fraction again. :meth:`PlanReads.version` stays the readable reference
(``tests/service/test_plan_reads.py`` holds the two to the same answers).

Each read may count a hit of the caller's rate limit (:class:`roverpath.store.ratelimit.
PendingHit`) in the same transaction, so a status read with its rate limit is one round trip,
not two; the decision comes back beside what was read.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import redis
import redis.asyncio as aioredis

from roverpath.store import codec
from roverpath.store.cache import DecodedCache
from roverpath.store.context import as_bytes, as_str, expires_at
from roverpath.store.keys import KeyLayout
from roverpath.store.operator_paths import VERSION_FIELD
from roverpath.store.ratelimit import PendingHit, RateDecision
from roverpath.store.records import SUCCEEDED, PlanRecord
from roverpath.store.script_link import ScriptLink, script_link_for


@dataclass(frozen=True)
class PlanVersion:
    """What a conditional read compares: the plan's owner (who may see it), its version and
    status, and the version of its operator paths (None: it has none), which a succeeded plan's
    result is merged with."""

    owner: str
    version: int
    status: str
    paths_version: int | None


@dataclass(frozen=True)
class PlanRead:
    """A plan's record (None: no such plan), its stored result as JSON text (when asked for and
    succeeded) and the version of its operator paths (None: it has none)."""

    record: PlanRecord | None
    result_json: bytes | None
    paths_version: int | None
    budget: RateDecision | None = None


#: :meth:`PlanReads.probe`: KEYS the plan, its operator paths and the rate-limit counter (the
#: plan again when no hit is counted); ARGV the counter's expiry in seconds ('' for no hit) and
#: the operator paths' version field. The commands and their order are those of
#: :meth:`PlanReads.version` with :meth:`PendingHit.queue` first; a script runs atomically, as
#: the transaction does.
PROBE_SCRIPT = """
local count = false
if ARGV[1] ~= '' then
  redis.call('SET', KEYS[3], 0, 'EX', ARGV[1], 'NX')
  count = redis.call('INCR', KEYS[3])
end
local plan = redis.call('HMGET', KEYS[1], 'owner', 'version', 'status')
local paths = false
if redis.call('EXISTS', KEYS[2]) == 1 then
  paths = redis.call('HGET', KEYS[2], ARGV[2]) or '0'
end
return {count, plan[1], plan[2], plan[3], paths}
"""


#: the bytes of answers :attr:`PlanReads.bodies` keeps by default (a few hundred plans' views)
BODY_CACHE_BYTES = 64 * 1024 * 1024


class PlanReads:
    """The status reads of one API process, and :attr:`bodies`: the answers it served, by
    their strong ETag (an ETag names one representation byte for byte, and every change of a
    plan, or of its operator paths, gives it a new one), with the owner they belong to; an
    answer is served again only after :meth:`probe` found that ETag current."""

    def __init__(
        self,
        redis: aioredis.Redis,
        keys: KeyLayout,
        *,
        body_cache_bytes: int = BODY_CACHE_BYTES,
        probe_link: ScriptLink | None = None,
    ) -> None:
        self.redis = redis
        self.keys = keys
        self.bodies = DecodedCache(body_cache_bytes)
        #: the probe's script through redis-py: the reference, and what runs without a link
        self.probe_script = redis.register_script(PROBE_SCRIPT)
        #: the probe's script on raw connections (:mod:`roverpath.store.script_link`)
        self.probe_link = probe_link
        self._probe: Any = self.probe_script if probe_link is None else probe_link

    @classmethod
    def from_url(
        cls,
        url: str,
        *,
        key_prefix: str,
        connect_timeout_s: float,
        socket_timeout_s: float,
        client_name: str | None = None,
        max_connections: int = 128,
        body_cache_bytes: int = BODY_CACHE_BYTES,
        lean_probe: bool = True,
    ) -> PlanReads:
        """``lean_probe``: :meth:`probe` on a :class:`~roverpath.store.script_link.ScriptLink`
        where the URL allows one (plain TCP or a unix socket), else through redis-py."""
        # Bounded, so a burst waits for a connection instead of opening one. The pool is not
        # fair (a newcomer can take a connection a woken waiter was about to get), so it is
        # sized above the clients one API process serves at once, and a wait is bounded by the
        # answer timeout rather than the connect timeout: with 32 connections and 2 s, 50
        # keep-alive clients saw "No connection available." (503) while Redis was up.
        pool = aioredis.BlockingConnectionPool.from_url(
            url,
            max_connections=max_connections,
            timeout=socket_timeout_s,
            socket_connect_timeout=connect_timeout_s,
            socket_timeout=socket_timeout_s,
            client_name=client_name,
        )
        link = (
            script_link_for(
                url,
                PROBE_SCRIPT,
                connect_timeout_s=connect_timeout_s,
                socket_timeout_s=socket_timeout_s,
                max_connections=max_connections,
                client_name=None if client_name is None else f"{client_name}:probe",
            )
            if lean_probe
            else None
        )
        return cls(
            aioredis.Redis(connection_pool=pool),
            KeyLayout(key_prefix),
            body_cache_bytes=body_cache_bytes,
            probe_link=link,
        )

    async def aclose(self) -> None:
        if self.probe_link is not None:
            await self.probe_link.aclose()
        await self.redis.aclose()

    async def version(
        self, plan_id: str, hit: PendingHit | None = None
    ) -> tuple[PlanVersion | None, RateDecision | None]:
        """The plan's owner and version (None when there is no such plan), and the decision
        on ``hit`` when one is given (counted in the same transaction)."""
        # a transaction only to count a hit: its SET NX EX and INCR must not be split
        async with self.redis.pipeline(transaction=hit is not None) as pipe:
            if hit is not None:
                hit.queue(pipe)
            pipe.hmget(self.keys.plan(plan_id), ["owner", "version", "status"])
            self._paths_version(pipe, plan_id)
            replies = await pipe.execute()
        (owner, version, status), *paths = replies[-3:]
        found = _plan_version(owner, version, status, self._paths_version_of(paths))
        return found, _decision(hit, replies)

    async def probe(
        self, plan_id: str, hit: PendingHit | None = None
    ) -> tuple[PlanVersion | None, RateDecision | None]:
        """:meth:`version` in one command (:data:`PROBE_SCRIPT`): the same answer."""
        plan_key = self.keys.plan(plan_id)
        keys = [plan_key, self.keys.operator_paths(plan_id), plan_key if hit is None else hit.key]
        args = ["" if hit is None else hit.window_s + 1, VERSION_FIELD]
        count, owner, version, status, paths = await self._probe(keys=keys, args=args)
        found = _plan_version(owner, version, status, None if paths is None else int(paths))
        return found, None if hit is None else hit.decision_of_count(int(count))

    async def charge(self, hit: PendingHit) -> RateDecision:
        """Count ``hit`` alone (a read that needs nothing else from Redis); the request is let
        through while Redis does not answer, as :meth:`RateLimiter.count` does."""
        try:
            async with self.redis.pipeline(transaction=True) as pipe:
                hit.queue(pipe)
                return hit.decision(await pipe.execute())
        except redis.RedisError:
            return hit.unreachable()

    async def record_and_result(
        self, plan_id: str, *, with_result: bool, hit: PendingHit | None = None
    ) -> PlanRead:
        """The plan's record, its operator paths' version and, with ``with_result`` and a
        succeeded plan, its result as the stored JSON text (not parsed); with ``hit`` the
        decision on it, counted in the same transaction."""
        async with self.redis.pipeline(transaction=True) as pipe:
            if hit is not None:
                hit.queue(pipe)
            pipe.hgetall(self.keys.plan(plan_id))
            pipe.hgetall(self.keys.candidates(plan_id))
            self._paths_version(pipe, plan_id)
            if with_result:
                pipe.get(self.keys.result(plan_id))
            pipe.pttl(self.keys.plan(plan_id))  # the record's expires_at (last: added after)
            replies = await pipe.execute()
        budget = _decision(hit, replies)
        if hit is not None:
            replies = replies[hit.REPLIES :]
        plan, candidates = replies[0], replies[1]
        raw = replies[4] if with_result else None
        if not plan:
            return PlanRead(None, None, None, budget)
        record = PlanRecord.from_hashes(plan_id, plan, candidates)
        record = dataclasses.replace(record, expires_at=expires_at(int(replies[-1])))
        paths_version = self._paths_version_of(replies[2:4])
        if not with_result or raw is None or record.status != SUCCEEDED:
            return PlanRead(record, None, paths_version, budget)
        return PlanRead(record, codec.unpack_json_text(as_bytes(raw)), paths_version, budget)

    def _paths_version(self, pipe: Any, plan_id: str) -> None:
        """Queue the two replies :meth:`_paths_version_of` reads (as
        :meth:`roverpath.store.operator_paths.OperatorPathRepository.version` does)."""
        key = self.keys.operator_paths(plan_id)
        pipe.exists(key)
        pipe.hget(key, VERSION_FIELD)

    @staticmethod
    def _paths_version_of(replies: list[Any]) -> int | None:
        exists, version = replies
        return int(version or 0) if exists else None


def _plan_version(
    owner: Any, version: Any, status: Any, paths_version: int | None
) -> PlanVersion | None:
    """The :class:`PlanVersion` of the plan hash's three fields as read (None: no plan)."""
    if version is None:
        return None
    return PlanVersion(
        as_str(owner) if owner is not None else "",
        int(version),
        as_str(status) if status is not None else "",
        paths_version,
    )


def _decision(hit: PendingHit | None, replies: list[Any]) -> RateDecision | None:
    """The decision on ``hit`` from the first replies of its transaction."""
    return None if hit is None else hit.decision(replies[: hit.REPLIES])
