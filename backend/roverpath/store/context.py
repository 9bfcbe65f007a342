"""What every repository of the store shares: one Redis client, the key layout, the TTLs, the
storage ledger and, in a worker, the cache of decoded immutable values.

:class:`StoreContext` is made once per :class:`~roverpath.store.repository.Store` (so once per
process, after any fork) and handed to each repository (:mod:`.terrains`, :mod:`.plans`,
:mod:`.operator_paths`, :mod:`.jobs`, :mod:`.idempotency`). The repositories keep no state of
their own beyond it, so they all see the same connection pool, TTLs and ledger.

Timeouts: every command waits at most ``socket_timeout_s`` for its answer and a connection at
most ``connect_timeout_s``, so a Redis that is down makes a request fail in seconds, never hang.
``retry_s`` > 0 (the workers' store) retries through an outage of that length with backoff.

Storage: every write of a terrain, soil map, plan or its results is charged to its owner's
storage ledger first (:meth:`StoreContext.charged`, :mod:`roverpath.store.quota`), and refused
with :class:`~roverpath.store.quota.QuotaExceededError` before anything is written when it
would take the owner past ``quota_bytes``; a write that then fails has its charge undone.

Retention: a TTL of 0 (the default of ``terrain_ttl_s`` and ``plan_ttl_s``) keeps records until
their owner deletes them: writes then set no expiry at all (:meth:`StoreContext.expire`, the
``ex=`` of :meth:`StoreContext.plan_ex`), and a key written earlier with a TTL keeps the TTL it
has (nothing is migrated). A TTL > 0 makes every write (re)set that expiry, as before. Never
``EXPIRE key 0``: Redis deletes the key at once.

Owner indexes (:meth:`StoreContext.index`, :meth:`StoreContext.read_index`): with a TTL, an
owner's index of terrains (plans) lives as long as its newest entry and entries older than the
TTL plus a day are trimmed on every write; without one the index has no expiry and nothing is
trimmed. Either way entries whose record is gone (expired or deleted) are dropped when the
index is read.
"""

from __future__ import annotations

import contextlib
import datetime
import uuid
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import redis
from redis.backoff import ExponentialBackoff
from redis.client import Pipeline
from redis.retry import Retry

from roverpath.store.cache import DecodedCache
from roverpath.store.keys import KeyLayout
from roverpath.store.memory import STORE_FULL_DETAIL
from roverpath.store.quota import QuotaExceededError, StorageLedger

#: commands a conditional write queues inside its transaction
Writer = Callable[[Pipeline], None]

#: the owner of records made while the service runs without API keys
PUBLIC_OWNER = "public"
#: an index entry this much older than the record TTL is trimmed whatever its record does
INDEX_SLACK_S = 24 * 3600
#: records are kept until their owner deletes them (no expiry) unless a TTL is configured
DEFAULT_TTL_S = 0


def as_bytes(raw: bytes | str) -> bytes:
    return raw.encode() if isinstance(raw, str) else raw


def as_str(raw: bytes | str) -> str:
    return raw.decode() if isinstance(raw, bytes) else raw


def str_mapping(fields: dict[str, str]) -> Mapping[Any, Any]:
    # redis-py's mapping type is invariant in its key; a str → str dict is what it stores
    return fields


def expires_at(pttl_ms: int | None) -> str | None:
    """The ISO-8601 UTC time a key with ``pttl_ms`` left expires (Redis PTTL); None when it has
    no expiry (-1) or is gone (-2)."""
    if pttl_ms is None or int(pttl_ms) < 0:
        return None
    at = datetime.datetime.now(datetime.UTC) + datetime.timedelta(milliseconds=int(pttl_ms))
    return at.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def new_id() -> str:
    return uuid.uuid4().hex


def stored_bytes(*values: str | bytes | None) -> int:
    """The bytes of values as Redis stores them (str as UTF-8)."""
    return sum(len(as_bytes(v)) for v in values if v is not None)


def storage_problem(exc: BaseException) -> dict[str, Any]:
    """The problem a plan (or an operator path) fails with when its results could not be
    stored: the owner's quota, or a full Redis."""
    if isinstance(exc, QuotaExceededError):
        return {
            "type": "urn:roverpath:problem:storage-quota-exceeded",
            "title": "Storage quota exceeded",
            "status": exc.status,
            "detail": "the plan's results were not stored: " + exc.detail,
        }
    return {
        "type": "urn:roverpath:problem:store-full",
        "title": "Store full",
        "status": 503,
        "detail": "the plan's results were not stored: " + STORE_FULL_DETAIL,
    }


def connect(
    url: str,
    *,
    connect_timeout_s: float = 2.0,
    socket_timeout_s: float = 10.0,
    retry_s: float = 0.0,
) -> redis.Redis:
    """A client with the store's timeouts and retry policy (``retry_s`` 0: no retry)."""
    # backoff doubling from 0.1 s to a cap of 2 s: enough attempts to span retry_s
    attempts = 0 if retry_s <= 0 else max(1, int(retry_s / 2.0) + 5)
    return redis.Redis.from_url(
        url,
        socket_connect_timeout=connect_timeout_s,
        socket_timeout=socket_timeout_s,
        health_check_interval=30,
        retry=Retry(ExponentialBackoff(cap=2.0, base=0.1), attempts),
        retry_on_error=[redis.ConnectionError, redis.TimeoutError],
    )


class StoreContext:
    """The Redis client, key layout, TTLs, storage ledger and decode cache of one store.

    The TTLs are plain attributes, read at each write (a test may shorten them)."""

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
        self.redis = client
        self.keys = KeyLayout(key_prefix)
        self.terrain_ttl_s = terrain_ttl_s
        self.plan_ttl_s = plan_ttl_s
        #: each owner's storage ledger; ``storage_quota_bytes`` 0: counted, never refused
        self.quota = StorageLedger(client, self.keys, storage_quota_bytes)
        #: decoded terrains and planning documents (a worker's store); None: nothing cached
        self.cache: DecodedCache | None = DecodedCache(cache_bytes) if cache_bytes > 0 else None

    # --- storage quota ----------------------------------------------------------------------
    @contextlib.contextmanager
    def charged(
        self, owner: str, record: str, nbytes: int, *, what: str, expected: int = 0
    ) -> Iterator[None]:
        """Charge ``nbytes`` to the owner's ledger for the write inside the block (refused
        with QuotaExceededError before it runs); a block that raises has its charge undone."""
        ttl_s = self.terrain_ttl_s if record.startswith("terrain:") else self.plan_ttl_s
        self.quota.charge(
            owner,
            record,
            nbytes,
            what=what,
            ttl_s=ttl_s,
            expected=expected,
            ttls=(self.terrain_ttl_s, self.plan_ttl_s),
        )
        try:
            yield
        except BaseException:
            self.quota.undo(owner, record, nbytes)
            raise

    # --- expiry -----------------------------------------------------------------------------
    @staticmethod
    def expire(pipe: Pipeline, ttl_s: int, *keys: str) -> None:
        """Queue a TTL of ``ttl_s`` on each key; nothing when ``ttl_s`` is 0 (kept until deleted:
        a key that already has a TTL keeps it)."""
        if ttl_s > 0:
            for key in keys:
                pipe.expire(key, ttl_s)

    def expire_plan(self, pipe: Pipeline, *keys: str) -> None:
        self.expire(pipe, self.plan_ttl_s, *keys)

    def expire_terrain(self, pipe: Pipeline, *keys: str) -> None:
        self.expire(pipe, self.terrain_ttl_s, *keys)

    @property
    def plan_ex(self) -> int | None:
        """The ``ex=`` of a SET of a plan's key: None (no expiry) without a plan TTL."""
        return self.plan_ttl_s if self.plan_ttl_s > 0 else None

    def expiries(self, keys: list[str]) -> list[str | None]:
        """:func:`expires_at` of each key (one round trip)."""
        if not keys:
            return []
        with self.redis.pipeline(transaction=False) as pipe:
            for key in keys:
                pipe.pttl(key)
            return [expires_at(int(ms)) for ms in pipe.execute()]

    # --- owner indexes ----------------------------------------------------------------------
    @staticmethod
    def index(pipe: Pipeline, index: str, record_id: str, now: float, ttl_s: int) -> None:
        """Queue on ``pipe`` the entry of ``record_id`` in an owner's index (and, with a TTL, the
        trim and the index's expiry; without one the index is kept and nothing is trimmed)."""
        pipe.zadd(index, {record_id: now})
        if ttl_s > 0:
            pipe.zremrangebyscore(index, "-inf", now - ttl_s - INDEX_SLACK_S)
            pipe.expire(index, ttl_s + INDEX_SLACK_S)
        else:
            pipe.persist(index)  # an index written with a TTL before must not drop kept records

    def read_index(
        self, index: str, limit: int, read: Callable[[Pipeline, str], Any]
    ) -> tuple[list[str], list[Any]]:
        """Up to ``limit`` ids of an index, newest first, each with what ``read`` fetched;
        ids whose record is gone are dropped from the index (and from the answer)."""
        ids: list[str] = []
        rows: list[Any] = []
        seen: set[str] = set()
        start = 0
        while len(ids) < limit:
            found: Any = self.redis.zrevrange(index, start, start + limit - 1)
            raw = [as_str(r) for r in found]
            batch = [r for r in raw if r not in seen]
            if not raw:
                break
            seen.update(batch)
            start += len(raw)
            with self.redis.pipeline(transaction=False) as pipe:
                for record_id in batch:
                    read(pipe, record_id)
                fetched = pipe.execute()
            gone = []
            for record_id, row in zip(batch, fetched, strict=True):
                if not row or (isinstance(row, list) and row[0] is None):
                    gone.append(record_id)
                elif len(ids) < limit:
                    ids.append(record_id)
                    rows.append(row)
            if gone:
                self.redis.zrem(index, *gone)
                start -= len(gone)
        return ids, rows
