"""Per-key request counters for the API's rate limits (fixed windows, asyncio).

Each (kind, bucket) gets one counter per window of ``window_s`` seconds, key
``P:rate:{kind}:{bucket}:{window}`` (:mod:`roverpath.store.keys`): SET NX with an expiry (so
the counter disappears with its window; Redis 6 has no EXPIRE NX) then INCR, in one
transaction. A request is allowed while the count after
its own hit is at most the limit. Fixed windows admit up to twice the limit across one window
boundary; for an abuse guard in front of a job queue that is enough, and it costs one round trip.

When Redis does not answer the limiter lets the request through (it logs why): the request
then meets the unreachable store itself and answers 503 where it needs Redis.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import redis
import redis.asyncio as aioredis

from roverpath.store.keys import KeyLayout

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RateDecision:
    allowed: bool
    limit: int
    remaining: int
    reset_s: int  # whole seconds until the window ends (at least 1)


@dataclass(frozen=True)
class PendingHit:
    """One request to count against a budget, built by :meth:`RateLimiter.pending`.

    :meth:`queue` adds its two commands to a transaction (``MULTI``: SET NX with the expiry,
    then INCR, so the counter never outlives its window) and :meth:`decision` reads their two
    replies, so a read can count its caller's budget in its own round trip
    (:mod:`roverpath.store.plan_reads`).
    """

    kind: str
    key: str
    limit: int
    window_s: int
    reset_s: int

    #: the replies :meth:`queue` adds to a transaction
    REPLIES: ClassVar[int] = 2

    def queue(self, pipe: Any) -> None:
        pipe.set(self.key, 0, ex=self.window_s + 1, nx=True)
        pipe.incr(self.key)

    def decision(self, replies: list[Any]) -> RateDecision:
        return self.decision_of_count(int(replies[1]))

    def decision_of_count(self, count: int) -> RateDecision:
        """The decision once the counter, with this hit, stands at ``count``."""
        remaining = max(0, self.limit - count)
        return RateDecision(count <= self.limit, self.limit, remaining, self.reset_s)

    def unreachable(self) -> RateDecision:
        """The decision while Redis does not answer: let the request through."""
        return RateDecision(True, self.limit, self.limit, self.reset_s)


class RateLimiter:
    def __init__(
        self,
        client: aioredis.Redis,
        *,
        key_prefix: str,
        window_s: int,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.redis = client
        self.keys = KeyLayout(key_prefix)
        self.window_s = window_s
        #: the time that places a hit in its window when ``now`` is not given (tests fix it)
        self.clock = clock

    @classmethod
    def from_url(
        cls,
        url: str,
        *,
        key_prefix: str,
        window_s: int,
        client_name: str | None = None,
        max_connections: int = 32,
    ) -> RateLimiter:
        # a bounded pool: a burst of requests waits for a connection instead of opening one
        # each (tests/service/test_edges_http.py bounds the process's connections with it); a
        # wait that times out lets the request through uncounted. The status reads count their
        # hit in their own pool (store/plan_reads.py), so a burst of them does not wait here.
        pool = aioredis.BlockingConnectionPool.from_url(
            url,
            max_connections=max_connections,
            timeout=1,
            socket_connect_timeout=1,
            socket_timeout=1,
            client_name=client_name,
        )
        return cls(aioredis.Redis(connection_pool=pool), key_prefix=key_prefix, window_s=window_s)

    async def aclose(self) -> None:
        await self.redis.aclose()

    async def hit(
        self, kind: str, bucket: str, limit: int, *, now: float | None = None
    ) -> RateDecision:
        """Count one request of ``kind`` (``read``/``write``) for ``bucket`` against ``limit``."""
        return await self.count(self.pending(kind, bucket, limit, now=now))

    def pending(
        self, kind: str, bucket: str, limit: int, *, now: float | None = None
    ) -> PendingHit:
        """One hit of ``kind`` for ``bucket``, to be counted by :meth:`count` or inside another
        transaction on the same Redis (:meth:`PendingHit.queue`)."""
        now = self.clock() if now is None else now
        window = int(now // self.window_s)
        reset_s = max(1, math.ceil((window + 1) * self.window_s - now))
        return PendingHit(kind, self.keys.rate(kind, bucket, window), limit, self.window_s, reset_s)

    async def count(self, hit: PendingHit) -> RateDecision:
        """Count ``hit`` in a transaction of its own."""
        try:
            async with self.redis.pipeline(transaction=True) as pipe:
                hit.queue(pipe)
                replies = await pipe.execute()
        except redis.RedisError as exc:
            log.warning("rate limiter cannot reach Redis (%s); letting the request through", exc)
            return hit.unreachable()
        return hit.decision(replies)

    async def spent(self, kind: str, bucket: str, limit: int, *, now: float | None = None) -> int:
        """Seconds until the window ends when ``bucket`` has already spent ``limit`` hits of
        ``kind`` in this window (without counting one more), else 0."""
        now = self.clock() if now is None else now
        window = int(now // self.window_s)
        try:
            count = await self.redis.get(self.keys.rate(kind, bucket, window))
        except redis.RedisError as exc:
            log.warning("rate limiter cannot reach Redis (%s); letting the request through", exc)
            return 0
        if count is None or int(count) < limit:
            return 0
        return max(1, math.ceil((window + 1) * self.window_s - now))
