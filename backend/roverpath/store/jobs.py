"""Running jobs and the workers that run them: job leases, the active-plan index, the reaper's
lock and its conditional fail, and worker heartbeats.

Keys (:mod:`roverpath.store.keys`): ``P:plan:{pid}:jobs`` (job → last seen, while it runs),
``P:plan:{pid}:lease:{job}`` (a running job's lease: three heartbeats), ``P:plans:active``,
``P:reaper:lock`` and ``P:worker:{hostname}``. A worker heartbeat lives three heartbeat periods,
so a dead worker drops out within seconds; so does a running job's lease
(:meth:`JobRepository.alive`), which the reaper reads.
"""

from __future__ import annotations

import json
import time
from typing import Any

import redis

from roverpath.store import codec
from roverpath.store.context import StoreContext, as_str, str_mapping
from roverpath.store.plans import PlanRepository
from roverpath.store.records import FAILED, TERMINAL_STATUSES


class JobRepository:
    """The leases of a plan's running jobs and the reaper's bookkeeping."""

    def __init__(self, ctx: StoreContext, plans: PlanRepository) -> None:
        self.ctx = ctx
        #: the reaper fails a plan on all of its candidates' keys
        self.plans = plans

    def alive(self, plan_id: str, job: str, ttl_s: float, info: dict[str, Any]) -> None:
        """A job of the plan runs: (re)take its lease and note when it was last seen."""
        now = time.time()
        jkey = self.ctx.keys.jobs(plan_id)
        with self.ctx.redis.pipeline(transaction=True) as pipe:
            pipe.set(
                self.ctx.keys.lease(plan_id, job),
                codec.dumps_json({**info, "seen_at": now}),
                px=max(1, int(ttl_s * 1000)),
            )
            pipe.hset(jkey, job, repr(now))
            self.ctx.expire_plan(pipe, jkey)
            pipe.execute()

    _RENEW = (
        "if redis.call('HEXISTS', KEYS[1], ARGV[1]) == 1 then "
        "redis.call('SET', KEYS[2], ARGV[2], 'PX', ARGV[3]); "
        "redis.call('HSET', KEYS[1], ARGV[1], ARGV[4]); return 1 end return 0"
    )

    def renew(self, plan_id: str, job: str, ttl_s: float, info: dict[str, Any]) -> bool:
        """Renew a running job's lease, only while its entry exists (a job that finished a
        moment ago is not brought back); False when it has finished."""
        now = time.time()
        done = self.ctx.redis.eval(
            self._RENEW,
            2,
            self.ctx.keys.jobs(plan_id),
            self.ctx.keys.lease(plan_id, job),
            job,
            codec.dumps_json({**info, "seen_at": now}),
            str(max(1, int(ttl_s * 1000))),
            repr(now),
        )
        return bool(done)

    def finished(self, plan_id: str, job: str) -> None:
        """The job ended (with whatever outcome it stored): drop its lease and its entry."""
        with self.ctx.redis.pipeline(transaction=True) as pipe:
            pipe.delete(self.ctx.keys.lease(plan_id, job))
            pipe.hdel(self.ctx.keys.jobs(plan_id), job)
            pipe.execute()

    def running(self, plan_id: str) -> dict[str, tuple[float, bool]]:
        """Jobs of the plan that started and did not finish: job → (last seen, lease live)."""
        raw = self.ctx.redis.hgetall(self.ctx.keys.jobs(plan_id))
        jobs = {as_str(k): float(as_str(v)) for k, v in raw.items()}
        if not jobs:
            return {}
        names = sorted(jobs)
        with self.ctx.redis.pipeline(transaction=False) as pipe:
            for j in names:
                pipe.exists(self.ctx.keys.lease(plan_id, j))
            live = pipe.execute()
        return {j: (jobs[j], bool(n)) for j, n in zip(names, live, strict=True)}

    def clear(self, plan_id: str) -> None:
        """Forget the plan's started jobs (the reaper queued its remaining work again)."""
        self.ctx.redis.delete(self.ctx.keys.jobs(plan_id))

    def bump_attempts(self, plan_id: str) -> int:
        """Count one more re-run of the plan's remaining work; the new count."""
        return int(self.ctx.redis.hincrby(self.ctx.keys.plan(plan_id), "attempts", 1))

    def active_plan_ids(self, limit: int = 10_000) -> list[str]:
        """Ids in the active index, oldest first (it may hold a few finished or expired ones,
        which :meth:`drop_inactive` removes)."""
        members: list[Any] = list(self.ctx.redis.zrange(self.ctx.keys.active_plans, 0, limit - 1))
        return [as_str(m) for m in members]

    def drop_inactive(self, plan_id: str) -> None:
        self.ctx.redis.zrem(self.ctx.keys.active_plans, plan_id)

    def try_lock(self, token: str, ttl_s: float) -> bool:
        """Take the reaper's lock for ``ttl_s`` unless another process holds it."""
        return bool(
            self.ctx.redis.set(
                self.ctx.keys.reaper_lock, token, nx=True, px=max(1, int(ttl_s * 1000))
            )
        )

    def unlock(self, token: str) -> None:
        """Release the reaper's lock if ``token`` still holds it."""
        key = self.ctx.keys.reaper_lock
        with self.ctx.redis.pipeline(transaction=True) as pipe:
            try:
                pipe.watch(key)
                if as_str(pipe.get(key) or b"") != token:
                    pipe.unwatch()
                    return
                pipe.multi()
                pipe.delete(key)
                pipe.execute()
            except redis.WatchError:
                return

    def fail_if_unchanged(self, plan_id: str, version: int, error: dict[str, Any]) -> bool:
        """:meth:`PlanRepository.fail <roverpath.store.plans.PlanRepository.fail>`, but only
        while the plan is still at ``version`` (nothing moved since the reaper looked) and no job
        of it holds a lease."""
        key = self.ctx.keys.plan(plan_id)
        labels = self.plans.labels(plan_id)
        with self.ctx.redis.pipeline(transaction=True) as pipe:
            try:
                pipe.watch(key, self.ctx.keys.jobs(plan_id))
                current = pipe.hget(key, "version")
                status = pipe.hget(key, "status")
                if current is None or int(as_str(current)) != version:
                    pipe.unwatch()
                    return False
                if status is None or as_str(status) in TERMINAL_STATUSES:
                    pipe.unwatch()
                    return False
                jobs = [as_str(j) for j in pipe.hkeys(self.ctx.keys.jobs(plan_id))]
                if jobs and pipe.exists(*[self.ctx.keys.lease(plan_id, j) for j in jobs]):
                    pipe.unwatch()
                    return False
                pipe.multi()
                fields = {
                    "status": FAILED,
                    "stage": "failed",
                    "message": str(error.get("detail", "")),
                    "error": codec.dumps_json(error),
                    "updated_at": repr(time.time()),
                }
                pipe.hset(key, mapping=str_mapping(fields))
                pipe.hincrby(key, "version", 1)
                self.ctx.expire_plan(pipe, *self.ctx.keys.plan_keys(plan_id, labels))
                pipe.zrem(self.ctx.keys.active_plans, plan_id)
                pipe.publish(self.ctx.keys.events(plan_id), "changed")
                pipe.execute()
                return True
            except redis.WatchError:
                return False  # something moved meanwhile: look again next sweep


class WorkerRepository:
    """The heartbeats of live workers."""

    def __init__(self, ctx: StoreContext) -> None:
        self.ctx = ctx

    def beat(self, hostname: str, info: dict[str, Any], ttl_s: float) -> None:
        payload = codec.dumps_json({**info, "hostname": hostname, "seen_at": time.time()})
        self.ctx.redis.set(self.ctx.keys.worker(hostname), payload, px=int(ttl_s * 1000))

    def remove(self, hostname: str) -> None:
        self.ctx.redis.delete(self.ctx.keys.worker(hostname))

    def live(self) -> list[dict[str, Any]]:
        keys = sorted(self.ctx.redis.scan_iter(match=self.ctx.keys.worker_pattern, count=200))
        if not keys:
            return []
        values = self.ctx.redis.mget(keys)
        return [json.loads(v) for v in values if v is not None]
