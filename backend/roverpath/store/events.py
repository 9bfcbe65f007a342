r"""Watching a plan change, for the server-sent events stream.

:class:`PlanEvents` is what the API uses: one per API process (on ``app.state``), holding **one**
Redis pub/sub connection for all of that process's streams and a small bounded pool for the
record reads. A stream :meth:`~PlanEvents.open`\ s a :class:`Subscription` (refused past the
per-key and per-process caps), waits until its plan's channel is subscribed, then
:meth:`~PlanEvents.watch`\ es; :meth:`~PlanEvents.close` gives the slot back. Opening and closing
are plain (not ``async``) calls, so a stream cancelled by its client's disconnect releases
what it holds even while the cancellation is still being delivered. One task per process owns
the pub/sub connection: it subscribes a plan's channel when its first listener arrives,
unsubscribes it when its last one leaves, closes the connection (and the idle read connections)
when there is none, and sets the listeners' ``changed`` flags when a message arrives.

:func:`watch_plan` is the older one-connection-per-stream form, for a single client script.

Both yield the plan record now and then again after every change heard of on the plan's events
channel (:mod:`roverpath.store.keys`), until the plan is finished. A record is yielded only when
its ``version`` moved, so a burst of changes gives one event per state a reader can see. When no
change arrives for ``keepalive_s`` they yield ``None`` (the stream sends a comment, keeping
proxies from closing it) and re-read the record, so a lost message only delays an event.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
from collections import Counter
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from typing import Any

import redis
import redis.asyncio as aioredis
from redis.asyncio.client import PubSub

from roverpath.store.context import expires_at
from roverpath.store.keys import KeyLayout
from roverpath.store.records import PlanRecord

log = logging.getLogger(__name__)

#: how often the pub/sub task looks for new or finished subscriptions while it waits for messages
POLL_S = 0.1
#: pause before the pub/sub task reconnects after Redis failed it
RECONNECT_S = 1.0


async def _read(client: aioredis.Redis, keys: KeyLayout, plan_id: str) -> PlanRecord | None:
    async with client.pipeline(transaction=True) as pipe:
        pipe.hgetall(keys.plan(plan_id))
        pipe.hgetall(keys.candidates(plan_id))
        pipe.pttl(keys.plan(plan_id))
        plan, candidates, pttl = await pipe.execute()
    if not plan:
        return None
    record = PlanRecord.from_hashes(plan_id, plan, candidates)
    return dataclasses.replace(record, expires_at=expires_at(int(pttl)))


async def watch_plan(
    redis_url: str, key_prefix: str, plan_id: str, *, keepalive_s: float = 15.0
) -> AsyncIterator[PlanRecord | None]:
    keys = KeyLayout(key_prefix)
    client = aioredis.Redis.from_url(url=redis_url, socket_connect_timeout=5)
    pubsub = client.pubsub(ignore_subscribe_messages=True)
    try:
        # subscribe before the first read: a change between the two is then not missed
        await pubsub.subscribe(keys.events(plan_id))
        last_version = -1
        while True:
            record = await _read(client, keys, plan_id)
            if record is None:
                return
            if record.version != last_version:
                last_version = record.version
                yield record
            if record.terminal:
                return
            try:
                message = await asyncio.wait_for(
                    pubsub.get_message(timeout=keepalive_s), keepalive_s + 1.0
                )
            except TimeoutError:
                message = None
            if message is None:
                yield None
            else:  # drain the burst: one read covers all of it
                while await pubsub.get_message(timeout=0.0) is not None:
                    pass
    finally:
        await pubsub.aclose()
        await client.aclose()


class StreamLimitError(Exception):
    """No more event streams: ``per_key`` for the caller's own cap, else the process's."""

    def __init__(self, *, per_key: bool, limit: int) -> None:
        super().__init__("per key" if per_key else "per process")
        self.per_key = per_key
        self.limit = limit


@dataclass(eq=False)
class Subscription:
    """One stream's hold on its plan's channel: ``changed`` is set by every message."""

    channel: str
    bucket: str
    changed: asyncio.Event = field(default_factory=asyncio.Event)
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    closed: bool = False


class PlanEvents:
    def __init__(
        self,
        redis_url: str,
        *,
        key_prefix: str,
        max_streams_per_key: int,
        max_streams: int,
        client_name: str | None = None,
        read_connections: int = 8,
        connect_timeout_s: float = 2.0,
        socket_timeout_s: float = 10.0,
    ) -> None:
        self.keys = KeyLayout(key_prefix)
        self.max_streams_per_key = max_streams_per_key
        self.max_streams = max_streams
        self.socket_timeout_s = socket_timeout_s
        pool = aioredis.BlockingConnectionPool.from_url(
            redis_url,
            max_connections=read_connections,
            timeout=socket_timeout_s,
            socket_connect_timeout=connect_timeout_s,
            socket_timeout=socket_timeout_s,
            client_name=client_name,
        )
        self.redis = aioredis.Redis(connection_pool=pool)
        # the pub/sub connection blocks on reads by design, so no socket timeout of its own
        self._pubsub_client = aioredis.Redis.from_url(
            redis_url, socket_connect_timeout=connect_timeout_s, client_name=client_name
        )
        self._listeners: dict[str, set[Subscription]] = {}
        self._per_bucket: Counter[str] = Counter()
        self._open = 0
        self._wake = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self._subscribed: set[str] = set()  # channels SUBSCRIBE was sent for
        self._confirmed: set[str] = set()  # ... and Redis confirmed

    # --- slots --------------------------------------------------------------------------------
    @property
    def open_streams(self) -> int:
        return self._open

    @property
    def channels(self) -> int:
        """Channels the pub/sub connection is subscribed to now."""
        return len(self._subscribed)

    def open(self, plan_id: str, bucket: str) -> Subscription:
        """A slot for one stream of ``plan_id`` held by ``bucket`` (an owner id or an address
        bucket); :class:`StreamLimitError` past a cap. Give it back with :meth:`close`."""
        if self._open >= self.max_streams:
            raise StreamLimitError(per_key=False, limit=self.max_streams)
        if self._per_bucket[bucket] >= self.max_streams_per_key:
            raise StreamLimitError(per_key=True, limit=self.max_streams_per_key)
        sub = Subscription(channel=self.keys.events(plan_id), bucket=bucket)
        self._listeners.setdefault(sub.channel, set()).add(sub)
        self._per_bucket[bucket] += 1
        self._open += 1
        if sub.channel in self._confirmed:
            sub.ready.set()
        self._ensure_task()
        self._wake.set()
        return sub

    def close(self, sub: Subscription) -> None:
        """Give the slot back (idempotent). Not ``async``: safe inside a cancelled task."""
        if sub.closed:
            return
        sub.closed = True
        listeners = self._listeners.get(sub.channel)
        if listeners is not None:
            listeners.discard(sub)
            if not listeners:
                del self._listeners[sub.channel]
        self._per_bucket[sub.bucket] -= 1
        if self._per_bucket[sub.bucket] <= 0:
            del self._per_bucket[sub.bucket]
        self._open -= 1
        self._wake.set()

    async def subscribed(self, sub: Subscription, timeout_s: float | None = None) -> None:
        """Wait until Redis confirmed the subscription of ``sub``'s channel: a change after this
        is heard. ``redis.TimeoutError`` when it does not come in time (Redis down)."""
        try:
            await asyncio.wait_for(sub.ready.wait(), timeout_s or self.socket_timeout_s)
        except TimeoutError:
            raise redis.TimeoutError("Redis did not confirm the events subscription") from None

    async def watch(
        self, sub: Subscription, plan_id: str, *, keepalive_s: float = 15.0
    ) -> AsyncIterator[PlanRecord | None]:
        last_version = -1
        while not sub.closed:
            sub.changed.clear()  # before the read: a change during it sets the flag again
            record = await _read(self.redis, self.keys, plan_id)
            if record is None:
                return
            if record.version != last_version:
                last_version = record.version
                yield record
            if record.terminal:
                return
            try:
                await asyncio.wait_for(sub.changed.wait(), keepalive_s)
            except TimeoutError:
                yield None

    async def aclose(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        await self._pubsub_client.aclose()
        await self.redis.aclose()

    # --- the pub/sub task ---------------------------------------------------------------------
    def _ensure_task(self) -> None:
        if self._task is None or self._task.done():
            self._task = asyncio.get_running_loop().create_task(
                self._run(), name="roverpath-plan-events"
            )

    async def _run(self) -> None:
        pubsub: PubSub | None = None
        try:
            while True:
                wanted = set(self._listeners)
                if not wanted:
                    if pubsub is not None:  # nobody listens: close what streams used
                        await _quietly_close(pubsub)
                        pubsub = None
                        self._subscribed, self._confirmed = set(), set()
                        with contextlib.suppress(redis.RedisError, OSError):
                            await self.redis.connection_pool.disconnect(inuse_connections=False)
                    self._wake.clear()
                    if not self._listeners:
                        await self._wake.wait()
                    continue
                try:
                    if pubsub is None:
                        pubsub = self._pubsub_client.pubsub()
                    if wanted - self._subscribed:
                        await pubsub.subscribe(*sorted(wanted - self._subscribed))
                    if self._subscribed - wanted:
                        self._confirmed -= self._subscribed - wanted
                        await pubsub.unsubscribe(*sorted(self._subscribed - wanted))
                    self._subscribed = wanted
                    self._wake.clear()
                    message = await pubsub.get_message(timeout=POLL_S)
                    while message is not None:
                        self._deliver(message)
                        message = await pubsub.get_message(timeout=0.0)
                except (redis.RedisError, OSError) as exc:
                    log.warning("plan events: Redis failed the pub/sub connection (%s)", exc)
                    if pubsub is not None:
                        await _quietly_close(pubsub)
                    pubsub = None
                    self._subscribed, self._confirmed = set(), set()
                    for listeners in self._listeners.values():
                        for sub in listeners:  # re-read now: changes may have been missed
                            sub.changed.set()
                    await asyncio.sleep(RECONNECT_S)
        finally:
            if pubsub is not None:
                await _quietly_close(pubsub)
            self._subscribed, self._confirmed = set(), set()

    def _deliver(self, message: dict[str, Any]) -> None:
        channel = message.get("channel")
        if isinstance(channel, bytes):
            channel = channel.decode()
        listeners = self._listeners.get(str(channel), set())
        kind = message.get("type")
        if kind == "subscribe":
            self._confirmed.add(str(channel))
            for sub in listeners:
                sub.ready.set()
        elif kind == "unsubscribe":
            self._confirmed.discard(str(channel))
        elif kind == "message":
            for sub in listeners:
                sub.changed.set()


async def _quietly_close(pubsub: PubSub) -> None:
    with contextlib.suppress(redis.RedisError, OSError):
        await pubsub.aclose()
