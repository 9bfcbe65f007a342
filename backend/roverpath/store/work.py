"""Work per key in Redis: the slots of an owner's active plans, and a plan's status for a job
that asks whether to stop.

Slots: ``P:owner:{oid}:active`` (zset) holds the ids of the owner's plans that were active when
last looked at, and reservations (``r:{token}``, scored by the Unix time they lapse) of submits
under way. :meth:`ActivePlans.reserve` runs as one Lua script, so the count and the new entry
are one atomic step: two submits at once cannot both take the last slot. The script looks at
every entry: a plan that has finished, failed, been cancelled or reaped (or expired) is
dropped there and then, and so is a lapsed reservation; the rest count. A plan therefore frees
its slot by leaving the active statuses, whichever process moved it, with no bookkeeping in the
code that moves plans. A reservation becomes the plan's entry once the plan is stored
(:meth:`ActivePlans.bind`), or is dropped when the submit fails (:meth:`ActivePlans.release`);
one left by a process that died lapses after ``reservation_ttl_s``.

The script reads the plan hashes by their names (built from the key prefix), which a
standalone Redis allows; the store does not support Redis Cluster anyway.
"""

from __future__ import annotations

import time
import uuid
from dataclasses import dataclass
from typing import Any

import redis

from roverpath.store.keys import KeyLayout
from roverpath.store.records import TERMINAL_STATUSES

_TERMINAL = ",".join(sorted(TERMINAL_STATUSES))

_RESERVE = """
local members = redis.call('ZRANGE', KEYS[1], 0, -1, 'WITHSCORES')
local cap = tonumber(ARGV[1])
local now = tonumber(ARGV[2])
local terminal = {}
for s in string.gmatch(ARGV[6], '[^,]+') do terminal[s] = true end
local active = 0
for i = 1, #members, 2 do
  local m = members[i]
  if string.sub(m, 1, 2) == 'r:' then
    if tonumber(members[i + 1]) < now then
      redis.call('ZREM', KEYS[1], m)
    else
      active = active + 1
    end
  else
    local status = redis.call('HGET', ARGV[5] .. m, 'status')
    if (not status) or terminal[status] then
      redis.call('ZREM', KEYS[1], m)
    else
      active = active + 1
    end
  end
end
if active >= cap then
  return {0, active}
end
redis.call('ZADD', KEYS[1], ARGV[4], 'r:' .. ARGV[3])
redis.call('EXPIRE', KEYS[1], ARGV[7])
return {1, active + 1}
"""


@dataclass(frozen=True)
class Reservation:
    """A slot taken (``granted``) or not; ``active`` counts the owner's active plans with it."""

    granted: bool
    active: int
    owner: str
    token: str


class ActivePlans:
    """An owner's active plans, capped (module docstring)."""

    def __init__(
        self,
        client: redis.Redis,
        keys: KeyLayout,
        *,
        ttl_s: int = 7 * 24 * 3600,
        reservation_ttl_s: float = 120.0,
    ) -> None:
        self.redis = client
        self.keys = keys
        self.ttl_s = ttl_s
        self.reservation_ttl_s = reservation_ttl_s

    @classmethod
    def of(cls, store: Any) -> ActivePlans:
        """The slots kept in a :class:`~roverpath.store.Store`'s Redis."""
        # bookkeeping, not a record: it needs an expiry even where plans are kept (TTL 0 would
        # make the script's EXPIRE delete the set at once)
        ttl_s = int(store.context.plan_ttl_s) or 7 * 24 * 3600
        return cls(store.redis, store.keys, ttl_s=ttl_s)

    def reserve(self, owner: str, cap: int) -> Reservation:
        """Take one of ``owner``'s ``cap`` slots for a plan about to be stored."""
        token = uuid.uuid4().hex
        now = time.time()
        granted, active = self.redis.eval(
            _RESERVE,
            1,
            self.keys.owner_active(owner),
            str(int(cap)),
            repr(now),
            token,
            repr(now + self.reservation_ttl_s),
            self.keys.plan(""),
            _TERMINAL,
            str(self.ttl_s),
        )
        return Reservation(bool(granted), int(active), owner, token)

    def bind(self, reservation: Reservation, plan_id: str) -> None:
        """The reserved slot is now the stored plan's."""
        key = self.keys.owner_active(reservation.owner)
        with self.redis.pipeline(transaction=True) as pipe:
            pipe.zrem(key, f"r:{reservation.token}")
            pipe.zadd(key, {plan_id: time.time()})
            pipe.expire(key, self.ttl_s)
            pipe.execute()

    def release(self, reservation: Reservation) -> None:
        """Give a reserved slot back (the submit failed before the plan was stored)."""
        self.redis.zrem(self.keys.owner_active(reservation.owner), f"r:{reservation.token}")

    def plan_ids(self, owner: str) -> list[str]:
        """The owner's plans in the index, oldest first (some may have finished since; the
        next reservation drops those)."""
        members = self.redis.zrange(self.keys.owner_active(owner), 0, -1)
        out = [m.decode() if isinstance(m, bytes) else str(m) for m in members]
        return [m for m in out if not m.startswith("r:")]


def plan_status(store: Any, plan_id: str) -> str | None:
    """The plan's status alone (one HGET: what a running job polls); None when it is gone."""
    raw = store.redis.hget(store.keys.plan(plan_id), "status")
    if raw is None:
        return None
    return raw.decode() if isinstance(raw, bytes) else str(raw)


@dataclass(frozen=True)
class PlanLoad:
    """What is left of one plan, for ordering the queue: its status, its candidates' statuses
    and its soil samples done of total."""

    status: str | None
    candidates: tuple[str, ...]
    samples_done: int
    samples_total: int


def plan_loads(store: Any, plan_ids: list[str]) -> list[PlanLoad]:
    """:class:`PlanLoad` of each plan, in one round trip."""
    if not plan_ids:
        return []
    with store.redis.pipeline(transaction=False) as pipe:
        for pid in plan_ids:
            pipe.hmget(store.keys.plan(pid), ["status", "samples_done", "samples_total"])
            pipe.hvals(store.keys.candidates(pid))
        raw = pipe.execute()

    def text(value: Any) -> str | None:
        return value.decode() if isinstance(value, bytes) else value

    out = []
    for i in range(len(plan_ids)):
        status, done, total = (text(v) for v in raw[2 * i])
        out.append(
            PlanLoad(
                status=status,
                candidates=tuple(str(text(v)) for v in raw[2 * i + 1]),
                samples_done=int(done or 0),
                samples_total=int(total or 0),
            )
        )
    return out
