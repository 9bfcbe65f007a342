"""The store: one Redis context and the repositories over it, one per resource.

:class:`Store` holds a :class:`~roverpath.store.context.StoreContext` (the Redis client, key
layout, TTLs, retry policy, storage ledger and decode cache every repository shares) and the
repositories: ``terrains`` (:mod:`.terrains`, with their soil maps), ``plans`` (:mod:`.plans`),
``operator_paths`` (:mod:`.operator_paths`), ``jobs`` and ``workers`` (:mod:`.jobs`),
``idempotency`` (:mod:`.idempotency`), ``metrics`` (:mod:`.metrics`) and ``quota`` (the storage
ledger, :mod:`.quota`). Rate limits have their own async client (:mod:`.ratelimit`). The key
layout is in :mod:`.keys`; docs/operations.md repeats it with the expiry policy.

Beside the repositories the store itself answers only what concerns all of Redis: ``ping``,
``memory_status``, ``purge``, ``fingerprint`` and ``close``.
"""

from __future__ import annotations

import hashlib
from typing import Any

import redis
from redis.client import Pipeline

from roverpath.store.context import (
    DEFAULT_TTL_S,
    PUBLIC_OWNER,
    StoreContext,
    as_bytes,
    as_str,
    connect,
    new_id,
    storage_problem,
)
from roverpath.store.idempotency import IdempotencyRepository
from roverpath.store.images import ImageRepository
from roverpath.store.jobs import JobRepository, WorkerRepository
from roverpath.store.keys import KeyLayout
from roverpath.store.memory import memory_status
from roverpath.store.metrics import MetricsRepository
from roverpath.store.operator_paths import OperatorPathRepository
from roverpath.store.plans import PlanRepository
from roverpath.store.quota import StorageLedger
from roverpath.store.terrains import TerrainRepository

__all__ = ["PUBLIC_OWNER", "Store", "new_id", "storage_problem"]


class Store:
    """The repositories of terrains, plans, operator paths, jobs, workers, idempotency keys and
    storage, over one :class:`~roverpath.store.context.StoreContext`.

    ``cache_bytes`` > 0 (a worker's store) keeps decoded terrains and planning documents in a
    per-process LRU of that many bytes (:mod:`roverpath.store.cache`)."""

    def __init__(
        self,
        client: redis.Redis,
        *,
        key_prefix: str = "roverpath",
        terrain_ttl_s: int = DEFAULT_TTL_S,
        plan_ttl_s: int = DEFAULT_TTL_S,
        storage_quota_bytes: int = 0,
        cache_bytes: int = 0,
    ) -> None:
        self.context = StoreContext(
            client,
            key_prefix=key_prefix,
            terrain_ttl_s=terrain_ttl_s,
            plan_ttl_s=plan_ttl_s,
            storage_quota_bytes=storage_quota_bytes,
            cache_bytes=cache_bytes,
        )
        self.terrains = TerrainRepository(self.context)
        self.images = ImageRepository(self.context)  # orthoimages beside a terrain
        self.plans = PlanRepository(self.context, self.terrains)
        self.operator_paths = OperatorPathRepository(self.context)
        self.jobs = JobRepository(self.context, self.plans)
        self.workers = WorkerRepository(self.context)
        self.idempotency = IdempotencyRepository(self.context)
        self.metrics = MetricsRepository(self.context)
        #: each owner's storage ledger (the context's): ``usage``, ``quota_bytes`` ...
        self.quota: StorageLedger = self.context.quota

    @classmethod
    def from_url(
        cls,
        url: str,
        *,
        key_prefix: str = "roverpath",
        terrain_ttl_s: int = DEFAULT_TTL_S,
        plan_ttl_s: int = DEFAULT_TTL_S,
        connect_timeout_s: float = 2.0,
        socket_timeout_s: float = 10.0,
        retry_s: float = 0.0,
        storage_quota_bytes: int = 0,
        cache_bytes: int = 0,
    ) -> Store:
        client = connect(
            url,
            connect_timeout_s=connect_timeout_s,
            socket_timeout_s=socket_timeout_s,
            retry_s=retry_s,
        )
        return cls(
            client,
            key_prefix=key_prefix,
            terrain_ttl_s=terrain_ttl_s,
            plan_ttl_s=plan_ttl_s,
            storage_quota_bytes=storage_quota_bytes,
            cache_bytes=cache_bytes,
        )

    @property
    def redis(self) -> redis.Redis:
        """The context's client (what tests and :mod:`roverpath.store.work` read directly)."""
        return self.context.redis

    @property
    def keys(self) -> KeyLayout:
        return self.context.keys

    def close(self) -> None:
        self.context.redis.close()

    # --- health ---------------------------------------------------------------------------
    def ping(self) -> bool:
        try:
            return bool(self.context.redis.ping())
        except redis.RedisError:
            return False

    def memory_status(self) -> dict[str, Any]:
        """Redis's memory limit, use and eviction policy (:func:`~roverpath.store.memory.
        memory_status`)."""
        return memory_status(self.context.redis)

    # --- inspection (tests, operations) ---------------------------------------------------------
    def purge(self) -> int:
        """Delete every key under the prefix (tests, a deliberate reset); the count deleted."""
        deleted = 0
        batch: list[bytes | str] = []
        for key in self.redis.scan_iter(match=self.keys.all_pattern, count=500):
            batch.append(key)
            if len(batch) >= 500:
                deleted += int(self.redis.delete(*batch))
                batch = []
        if batch:
            deleted += int(self.redis.delete(*batch))
        return deleted

    def fingerprint(self) -> dict[str, str]:
        """A digest of every stored value but the housekeeping (heartbeats, rate counters, job
        leases, the reaper's lock and the storage ledgers' due times, which running jobs, sweeps
        and reads change on their own): equal before and after means nothing a user stored
        changed (the ledgers' bytes included).

        Per page of SCAN (500 keys): one pipelined TYPE, then one pipelined read of each value
        by its type (GET, HGETALL, SMEMBERS, ZRANGE with scores, LRANGE), hashed in a canonical
        order. Not DUMP: Redis compresses what it dumps, which cost most of the time. A key
        that expires between the reads no longer counts, as it would not a moment later."""
        out: dict[str, str] = {}
        housekeeping = (
            self.keys.worker_pattern[:-1],
            self.keys.rate_pattern[:-1],
            self.keys.metrics_pattern[:-1],
        )
        cursor: int = 0
        while True:
            cursor, page = self.redis.scan(cursor, match=self.keys.all_pattern, count=500)
            names = [
                name
                for name in (as_str(k) for k in page)
                if not (
                    name.startswith(housekeeping)
                    or name == self.keys.reaper_lock
                    or ":lease:" in name
                    or name.endswith((":jobs", ":usage:due"))
                )
            ]
            if names:
                with self.redis.pipeline(transaction=False) as pipe:
                    for name in names:
                        pipe.type(name)
                    kinds = [as_str(k) for k in pipe.execute()]
                with self.redis.pipeline(transaction=False) as pipe:
                    for name, kind in zip(names, kinds, strict=True):
                        _read_value(pipe, name, kind)
                    values = pipe.execute()
                for name, kind, value in zip(names, kinds, values, strict=True):
                    digest = _value_digest(kind, value)
                    if digest is not None:
                        out[name] = digest
            if int(cursor) == 0:
                return out


def _read_value(pipe: Pipeline, name: str, kind: str) -> None:
    """Queue the read of one value of Redis type ``kind`` (``none``: gone, nothing to read)."""
    if kind == "string":
        pipe.get(name)
    elif kind == "hash":
        pipe.hgetall(name)
    elif kind == "set":
        pipe.smembers(name)
    elif kind == "zset":
        pipe.zrange(name, 0, -1, withscores=True)
    elif kind == "list":
        pipe.lrange(name, 0, -1)
    else:  # gone meanwhile ("none"), or a type the store never writes (a stream): DUMP it
        pipe.dump(name)


def _value_digest(kind: str, value: Any) -> str | None:
    """SHA-256 of a value read by :func:`_read_value`, independent of Redis's reply order; None
    when the key was gone."""
    if kind == "none" or value is None or (kind != "string" and not value):
        return None  # gone between SCAN and the read (Redis holds no empty aggregate)
    digest = hashlib.sha256(kind.encode() + b"\0")
    if kind == "string":
        parts: list[bytes] = [as_bytes(value)]
    elif kind == "hash":
        parts = [
            b
            for k, v in sorted((as_bytes(k), as_bytes(v)) for k, v in value.items())
            for b in (k, v)
        ]
    elif kind == "set":
        parts = sorted(as_bytes(m) for m in value)
    elif kind == "zset":
        parts = [b for m, score in value for b in (as_bytes(m), repr(float(score)).encode())]
    elif kind == "list":
        parts = [as_bytes(v) for v in value]
    else:  # DUMP's bytes
        parts = [as_bytes(value)]
    for part in parts:
        digest.update(len(part).to_bytes(8, "big"))
        digest.update(part)
    return digest.hexdigest()
