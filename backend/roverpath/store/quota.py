"""The storage quota per owner: a ledger of the bytes each owner's records hold in Redis.

What is counted: the bytes of the values the store writes for a record (compressed elevations
and class grids, compressed JSON, the plan's fields), per record: a terrain
(``terrain:{tid}``), each of its soil maps (``terrain:{tid}:soilmap:{sid}``) and a plan
(``plan:{pid}``: its request, planning result, simulations, trajectories, soil samples,
result and operator paths). A record's name is its key without the prefix. Redis's own
overhead per key is not counted; a value written again (a job run again after its worker died)
is counted again: the ledger can count more than is held until the record goes, never less.

The ledger (keys in :mod:`roverpath.store.keys`) is a hash ``P:owner:{oid}:usage`` of
record → bytes plus ``*total`` (their sum), and a sorted set ``P:owner:{oid}:usage:due`` of
record → a time before which the record cannot have expired.

Charging is one Lua script (:data:`_CHARGE`): it checks ``total + bytes (+ expected) <= quota``
and adds the bytes in one step, so concurrent uploads cannot overshoot the quota at all (there
is no gap between the check and the count). The charge is made just before the record is
written; a write that then fails undoes its charge. A process that dies between the two leaves
a charge for a record that never appeared: its due time is :data:`GRACE_S` after the charge
(or the record's TTL, when that is shorter), and the first look after that finds no key and
releases it.

Expiry: Redis drops records by TTL without telling anyone, so the ledger is reconciled against
the keys that still exist. Looking at every record on every write would cost O(records); the
due times make it O(records due): a record cannot expire sooner than its due time, because every
write and every touch of a record sets its full TTL again (an expiry only ever moves later).
Every charge first looks at the owner's records that are due (PTTL of each key): a key that is
gone is released (bytes off the total, entry dropped; the script releases an entry once even
when two processes race), a key still there gets its real expiry as its new due time. So each
record is looked at about once per TTL it lives through; a record kept without expiry (the
default, TTL 0) once a day (:data:`NO_EXPIRY_RECHECK_S`), and at once when it is deleted.
:meth:`StorageLedger.usage` looks at all of the owner's records (for ``GET /api/v1/usage`` and
the refusal's numbers). Records deleted by the store (:meth:`TerrainRepository.delete
<roverpath.store.terrains.TerrainRepository.delete>`) are released in the same call.

Why not the alternatives: measuring with MEMORY USAGE after a write cannot refuse before it;
keyspace notifications of expiry are fire-and-forget (missed while no process listens) and
need ``notify-keyspace-events`` set, a CONFIG change on a Redis that may be shared; a
reconcile of every record on every write is O(records) per write.

The scripts compute no key names inside Lua: every key they touch is passed in ``KEYS``.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import redis

from roverpath.store.keys import KeyLayout

log = logging.getLogger(__name__)

#: the ledger's field that holds the sum of the owner's records
TOTAL = "*total"
#: a new record's first look comes this long after its charge (its write is done by then)
GRACE_S = 60.0
#: a record without an expiry (kept until deleted: the default) is looked at again daily
NO_EXPIRY_RECHECK_S = 24 * 3600.0

_CHARGE = """
local total = tonumber(redis.call('HGET', KEYS[1], ARGV[6]) or '0')
local n = tonumber(ARGV[2])
local quota = tonumber(ARGV[3])
if quota > 0 and n > 0 and total + n + tonumber(ARGV[4]) > quota then
  return {0, total}
end
redis.call('HINCRBY', KEYS[1], ARGV[1], n)
redis.call('HINCRBY', KEYS[1], ARGV[6], n)
redis.call('ZADD', KEYS[2], ARGV[5], ARGV[1])
return {1, total + n}
"""

# HDEL first: a script whose first write frees memory may go on writing when Redis is full
_RELEASE = """
local freed = 0
for i = 2, #ARGV do
  local b = redis.call('HGET', KEYS[1], ARGV[i])
  if b then
    redis.call('HDEL', KEYS[1], ARGV[i])
    freed = freed + tonumber(b)
  end
  redis.call('ZREM', KEYS[2], ARGV[i])
end
if freed > 0 then redis.call('HINCRBY', KEYS[1], ARGV[1], -freed) end
if redis.call('HLEN', KEYS[1]) <= 1 and tonumber(redis.call('HGET', KEYS[1], ARGV[1]) or '0') <= 0
then
  redis.call('DEL', KEYS[1], KEYS[2])
end
return freed
"""

_UNDO = """
local cur = tonumber(redis.call('HGET', KEYS[1], ARGV[1]) or '0')
local n = math.min(tonumber(ARGV[2]), cur)
if n <= 0 then return 0 end
if cur - n <= 0 then
  redis.call('HDEL', KEYS[1], ARGV[1])
  redis.call('ZREM', KEYS[2], ARGV[1])
else
  redis.call('HINCRBY', KEYS[1], ARGV[1], -n)
end
redis.call('HINCRBY', KEYS[1], ARGV[3], -n)
return n
"""


def record_kind(record: str) -> str:
    """``terrain``, ``soil_map``, ``image`` or ``plan`` of a ledger record name."""
    if record.startswith("terrain:"):
        if ":image:" in record:
            return "image"
        return "soil_map" if ":soilmap:" in record else "terrain"
    return "plan" if record.startswith("plan:") else "other"


@dataclass(frozen=True)
class UsageEntry:
    record: str
    bytes: int
    #: Unix time the record expires (None: being written, or no expiry)
    expires_at: float | None


@dataclass(frozen=True)
class Usage:
    """An owner's records in the ledger after a full reconcile."""

    used_bytes: int
    entries: list[UsageEntry] = field(default_factory=list)

    def counts(self) -> dict[str, int]:
        plural = {
            "terrain": "terrains",
            "soil_map": "soil_maps",
            "image": "images",
            "plan": "plans",
        }
        out = dict.fromkeys(plural.values(), 0)
        for entry in self.entries:
            kind = plural.get(record_kind(entry.record))
            if kind:
                out[kind] += 1
        return out

    def next_expiry(self) -> float | None:
        times = [e.expires_at for e in self.entries if e.expires_at is not None]
        return min(times) if times else None

    def free_at(self, needed: int, quota: int) -> float | None:
        """When enough of the owner's records will have expired for ``needed`` more bytes to
        fit (if nothing is touched meanwhile); None when expiry alone never makes room."""
        if needed > quota:
            return None
        if self.used_bytes + needed <= quota:
            return time.time()
        held = self.used_bytes
        for entry in sorted(
            (e for e in self.entries if e.expires_at is not None), key=lambda e: e.expires_at or 0
        ):
            held -= entry.bytes
            if held + needed <= quota:
                return entry.expires_at
        return None


class QuotaExceededError(Exception):
    """Storing ``requested`` bytes (with ``expected`` more to come) would take the owner past
    the quota; nothing was stored. The API answers it as 413 (it can never fit) or 429 (it
    fits once the owner's records are deleted or expire; ``retry_after_s`` says when)."""

    def __init__(
        self,
        *,
        what: str,
        requested: int,
        expected: int,
        used: int,
        quota: int,
        usage: Usage | None,
        terrain_ttl_s: int,
        plan_ttl_s: int,
    ) -> None:
        super().__init__(f"storage quota exceeded storing {what}")
        self.what = what
        self.requested = requested
        self.expected = expected
        self.used = used if usage is None else usage.used_bytes
        self.quota = quota
        self.usage = usage
        self.terrain_ttl_s = terrain_ttl_s
        self.plan_ttl_s = plan_ttl_s

    @property
    def status(self) -> int:
        """413 when the request alone is larger than the quota, else 429."""
        return 413 if self.never_fits else 429

    @property
    def needed(self) -> int:
        return self.requested + self.expected

    @property
    def never_fits(self) -> bool:
        return self.needed > self.quota

    @property
    def retry_after_s(self) -> int | None:
        if self.never_fits or self.usage is None:
            return None
        at = self.usage.free_at(self.needed, self.quota)
        return None if at is None else max(1, math.ceil(at - time.time()))

    @property
    def detail(self) -> str:
        need = _size(self.requested) + (
            f" now and about {_size(self.expected)} of results to come" if self.expected else ""
        )
        head = (
            f"storing this {self.what} needs {need}, and this key's storage quota is "
            f"{_size(self.quota)} (ROVERPATH_STORAGE_QUOTA_BYTES); "
        )
        if self.never_fits:
            return head + (
                "it can never fit: make it smaller (crop or downsample the DEM, fewer nodes, "
                "fewer candidates or a shorter simulation) or ask the operator to raise the quota."
            )
        when = self.retry_after_s
        wait = (
            f"enough of it expires in {when} s (Retry-After) if nothing is used meanwhile"
            if when is not None
            else "nothing held expires soon enough on its own"
        )
        if self.terrain_ttl_s > 0 or self.plan_ttl_s > 0:
            expiry = (
                f"or wait for records to expire: terrains {_kept(self.terrain_ttl_s)}, plans "
                f"{_kept(self.plan_ttl_s, 'change')}; {wait}."
            )
        else:
            expiry = "records are kept until deleted on this service."
        return head + (
            f"this key holds {_size(self.used)} already (GET /api/v1/usage lists it). Free "
            "space by deleting terrains, soil maps or finished plans you no longer need "
            "(DELETE /api/v1/terrains/{id}, DELETE /api/v1/plans/{id}) " + expiry
        )


def _kept(ttl_s: int, what: str = "use") -> str:
    return f"{_duration(ttl_s)} after their last {what}" if ttl_s > 0 else "are kept"


def _size(n: int) -> str:
    for unit, scale in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n} bytes"


def _duration(seconds: int) -> str:
    for unit, scale in (("days", 86400), ("h", 3600), ("min", 60)):
        if seconds >= scale and seconds % scale == 0:
            return f"{seconds // scale} {unit}"
    return f"{seconds} s"


class StorageLedger:
    """Charges, releases and reconciles the owners' ledgers (``quota_bytes`` 0: no quota,
    usage is still counted)."""

    def __init__(self, client: redis.Redis, keys: KeyLayout, quota_bytes: int) -> None:
        self.redis = client
        self.keys = keys
        self.quota_bytes = quota_bytes
        self._charge = client.register_script(_CHARGE)
        self._release = client.register_script(_RELEASE)
        self._undo = client.register_script(_UNDO)

    def _ledger(self, owner: str) -> list[str]:
        return [self.keys.owner_usage(owner), self.keys.owner_usage_due(owner)]

    def record_key(self, record: str) -> str:
        return f"{self.keys.prefix}:{record}"

    def charge(
        self,
        owner: str,
        record: str,
        nbytes: int,
        *,
        what: str,
        ttl_s: float,
        expected: int = 0,
        ttls: tuple[int, int] = (0, 0),
    ) -> None:
        """Count ``nbytes`` more for ``record`` (whose key lives ``ttl_s`` after this write),
        or raise :class:`QuotaExceededError` (counting nothing) when the owner's total plus
        ``nbytes`` plus ``expected`` passes the quota. ``ttls``: the terrain and plan TTLs, for
        the refusal's sentence."""
        self.reconcile(owner)
        ok, used = self._charge(
            keys=self._ledger(owner),
            args=[
                record,
                int(nbytes),
                int(self.quota_bytes),
                int(expected),
                # a record kept without expiry (ttl_s 0) gets the grace alone
                repr(time.time() + (min(GRACE_S, ttl_s) if ttl_s > 0 else GRACE_S)),
                TOTAL,
            ],
        )
        if int(ok):
            return
        usage = self.usage(owner)
        raise QuotaExceededError(
            what=what,
            requested=int(nbytes),
            expected=int(expected),
            used=int(used),
            quota=self.quota_bytes,
            usage=usage,
            terrain_ttl_s=ttls[0],
            plan_ttl_s=ttls[1],
        )

    def undo(self, owner: str, record: str, nbytes: int) -> None:
        """Take back a charge whose write did not happen (best effort: a failure to undo is
        logged and leaves an over-count, which the record's expiry or absence clears)."""
        try:
            self._undo(keys=self._ledger(owner), args=[record, int(nbytes), TOTAL])
        except redis.RedisError as exc:
            log.warning("could not undo the storage charge of %s (%s)", record, exc)

    def free(self, owner: str, record: str, nbytes: int) -> int:
        """Take ``nbytes`` off ``record``'s count (part of it was deleted, e.g. an operator path
        of a plan), never below 0; the bytes taken off."""
        return int(self._undo(keys=self._ledger(owner), args=[record, int(nbytes), TOTAL]))

    def release(self, owner: str, records: list[str]) -> int:
        """Drop records from the owner's ledger (they were deleted or expired); bytes freed."""
        if not records:
            return 0
        return int(self._release(keys=self._ledger(owner), args=[TOTAL, *records]))

    def used(self, owner: str) -> int:
        return int(self.redis.hget(self.keys.owner_usage(owner), TOTAL) or 0)

    def reconcile(self, owner: str, *, everything: bool = False) -> list[UsageEntry]:
        """Look at the owner's records that are due (all of them with ``everything``): release
        those whose key is gone, move the others' due time to their real expiry. The entries
        looked at, the released ones left out."""
        now = time.time()
        due_key = self.keys.owner_usage_due(owner)
        items: Any = (
            self.redis.zrange(due_key, 0, -1, withscores=True)
            if everything
            else self.redis.zrangebyscore(due_key, "-inf", now, withscores=True)
        )
        if not items:
            return []
        records = [(m.decode() if isinstance(m, bytes) else str(m), float(s)) for m, s in items]
        with self.redis.pipeline(transaction=False) as pipe:
            for record, _ in records:
                pipe.pttl(self.record_key(record))
            ttls = pipe.execute()
        gone: list[str] = []
        moved: dict[str, float] = {}
        out: list[UsageEntry] = []
        for (record, due), pttl in zip(records, ttls, strict=True):
            pttl = int(pttl)
            if pttl == -2:  # no such key
                if due <= now:
                    gone.append(record)
                else:  # charged a moment ago, being written
                    out.append(UsageEntry(record, 0, None))
            elif pttl == -1:
                moved[record] = now + NO_EXPIRY_RECHECK_S
                out.append(UsageEntry(record, 0, None))
            else:
                moved[record] = now + pttl / 1000.0
                out.append(UsageEntry(record, 0, moved[record]))
        try:
            if moved:
                self.redis.zadd(due_key, dict(moved), xx=True)
            self.release(owner, gone)
        except redis.exceptions.OutOfMemoryError as exc:  # bookkeeping: next look does it
            log.warning("storage ledger of %s not reconciled: Redis is full (%s)", owner, exc)
        return out

    def usage(self, owner: str) -> Usage:
        """The owner's usage after looking at every record it holds."""
        looked = self.reconcile(owner, everything=True)
        raw = self.redis.hgetall(self.keys.owner_usage(owner))
        sizes = {(k.decode() if isinstance(k, bytes) else str(k)): int(v) for k, v in raw.items()}
        total = sizes.pop(TOTAL, 0)
        entries = [
            UsageEntry(e.record, sizes[e.record], e.expires_at) for e in looked if e.record in sizes
        ]
        return Usage(used_bytes=max(0, total), entries=entries)
