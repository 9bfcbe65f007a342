"""Operator paths: routes an operator drew on a plan, each evaluated by a worker.

Keys (:mod:`roverpath.store.keys`): the hash ``P:plan:{pid}:paths`` (path id ``op-N`` → its
compressed JSON record; field ``next`` counts the ids given out, ``version`` the writes) and
each path's time series at ``P:plan:{pid}:trajectory:{path id}``. They are written whatever the
plan's status (a finished plan takes them), charged to the plan's owner, and every write renews
the plan's ``plan_ttl_s`` and publishes on its events channel.
"""

from __future__ import annotations

import contextlib
import logging
import time
from typing import Any

import redis

from roverpath.store import codec
from roverpath.store.context import (
    PUBLIC_OWNER,
    StoreContext,
    as_bytes,
    as_str,
    storage_problem,
    stored_bytes,
    str_mapping,
)
from roverpath.store.quota import QuotaExceededError
from roverpath.store.records import CANDIDATE_FAILED

log = logging.getLogger(__name__)

#: The field of the paths hash counting its writes (besides ``next``, the ids given out).
VERSION_FIELD = "version"


class OperatorPathRepository:
    """A plan's operator paths and their time series."""

    def __init__(self, ctx: StoreContext) -> None:
        self.ctx = ctx

    def create(
        self, plan_id: str, record: dict[str, Any], *, max_paths: int
    ) -> dict[str, Any] | None:
        """Store a new operator path record under the next id ``op-N``; None when the plan
        already has ``max_paths``."""
        key = self.ctx.keys.operator_paths(plan_id)
        owner_raw = self.ctx.redis.hget(self.ctx.keys.plan(plan_id), "owner")
        owner = as_str(owner_raw) if owner_raw else PUBLIC_OWNER
        # the id and the time are not known yet: a margin for them
        nbytes = len(codec.pack_json(record)) + 64
        with (
            self.ctx.charged(owner, f"plan:{plan_id}", nbytes, what="operator path"),
            self.ctx.redis.pipeline(transaction=True) as pipe,
        ):
            while True:
                try:
                    pipe.watch(key)
                    count = int(pipe.hget(key, "next") or 0)
                    if count >= max_paths:
                        pipe.unwatch()
                        self.ctx.quota.undo(owner, f"plan:{plan_id}", nbytes)
                        return None
                    path_id = f"op-{count + 1}"
                    stored = {**record, "id": path_id, "created_at": time.time()}
                    pipe.multi()
                    pipe.hset(key, mapping=str_mapping({"next": str(count + 1)}))
                    pipe.hset(key, path_id, codec.pack_json(stored))
                    pipe.hincrby(key, VERSION_FIELD, 1)
                    pipe.expire(key, self.ctx.plan_ttl_s)
                    pipe.expire(self.ctx.keys.plan(plan_id), self.ctx.plan_ttl_s)
                    pipe.publish(self.ctx.keys.events(plan_id), "changed")
                    pipe.execute()
                    return stored
                except redis.WatchError:
                    continue

    def version(self, plan_id: str) -> int | None:
        """How many times the plan's operator paths were written (a new path, a driven one);
        None when the plan has none. One round trip: the plan's ETag and its merged result
        (:meth:`roverpath.services.plans.PlanService.result`) follow it."""
        key = self.ctx.keys.operator_paths(plan_id)
        with self.ctx.redis.pipeline(transaction=False) as pipe:
            pipe.exists(key)
            pipe.hget(key, VERSION_FIELD)
            exists, version = pipe.execute()
        return int(version or 0) if exists else None

    def get(self, plan_id: str, path_id: str) -> dict[str, Any] | None:
        raw = self.ctx.redis.hget(self.ctx.keys.operator_paths(plan_id), path_id)
        return None if raw is None else dict(codec.unpack_json(as_bytes(raw)))

    def of_plan(self, plan_id: str) -> list[dict[str, Any]]:
        raw = self.ctx.redis.hgetall(self.ctx.keys.operator_paths(plan_id))
        out = [
            dict(codec.unpack_json(as_bytes(v)))
            for k, v in raw.items()
            if as_str(k) not in ("next", VERSION_FIELD)
        ]
        return sorted(out, key=lambda r: int(str(r["id"]).split("-")[1]))

    def update(
        self, plan_id: str, path_id: str, changes: dict[str, Any], trajectory: Any | None = None
    ) -> bool:
        """Merge ``changes`` into the record (and store its time series); False when gone.

        The growth is charged to the plan's owner; when it does not fit (quota, or Redis full)
        the path is marked failed with a message saying so and its time series is not stored."""
        key = self.ctx.keys.operator_paths(plan_id)
        current = self.get(plan_id, path_id)
        if current is None:
            return False
        packed = codec.pack_json({**current, **changes})
        packed_trajectory = None if trajectory is None else codec.pack_json(trajectory)
        grown = len(packed) - len(codec.pack_json(current)) + stored_bytes(packed_trajectory)
        owner_raw = self.ctx.redis.hget(self.ctx.keys.plan(plan_id), "owner")
        owner = as_str(owner_raw) if owner_raw else PUBLIC_OWNER
        try:
            with (
                self.ctx.charged(owner, f"plan:{plan_id}", max(0, grown), what="operator path"),
                self.ctx.redis.pipeline(transaction=True) as pipe,
            ):
                pipe.hset(key, path_id, packed)
                pipe.hincrby(key, VERSION_FIELD, 1)
                if packed_trajectory is not None:
                    pipe.set(
                        self.ctx.keys.trajectory(plan_id, path_id),
                        packed_trajectory,
                        ex=self.ctx.plan_ttl_s,
                    )
                pipe.expire(key, self.ctx.plan_ttl_s)
                pipe.expire(self.ctx.keys.plan(plan_id), self.ctx.plan_ttl_s)
                pipe.publish(self.ctx.keys.events(plan_id), "changed")
                pipe.execute()
        except (QuotaExceededError, redis.exceptions.OutOfMemoryError) as exc:
            log.warning("plan %s: operator path %s not stored (%s)", plan_id, path_id, exc)
            failed = {
                **current,
                "status": CANDIDATE_FAILED,
                "message": storage_problem(exc)["detail"],
            }
            with contextlib.suppress(redis.RedisError):
                self.ctx.redis.hset(key, path_id, codec.pack_json(failed))
                self.ctx.redis.hincrby(key, VERSION_FIELD, 1)
                self.ctx.redis.publish(self.ctx.keys.events(plan_id), "changed")
        return True
