"""Plans: the record, its candidates' statuses, the planning document, simulations, soil
samples, trajectories, the result, progress and cancelling.

Keys (:mod:`roverpath.store.keys`): ``P:plan:{pid}`` and its ``:candidates``, ``:planning``,
``:simulation``, ``:samples``, ``:trajectory:{label}`` and ``:result``, the owner's index
``P:owner:{oid}:plans`` and the active index ``P:plans:active``. With ``plan_ttl_s`` 0 (the
default) a plan's keys have no expiry: they stay until the owner deletes the finished plan
(:meth:`PlanRepository.delete`). With a TTL every key of a plan expires ``plan_ttl_s`` after the
plan's last change (each write sets the TTL of what it writes, and the final write re-sets it on
all the plan's keys together); a plan renews its terrain's TTL and its soil maps' when it is
stored (:meth:`roverpath.store.terrains.TerrainRepository.renew`).

Writes that move a plan forward (stage, candidate results, the result) are conditional: they
happen only while the plan is still active (not succeeded, failed or cancelled), checked and
written in one optimistic transaction (WATCH/MULTI). So a cancelled plan stays cancelled, and a
job that finishes after the cancel changes nothing. Every change bumps the plan's ``version``
and publishes it on the plan's events channel.

A worker's results are charged to the plan's owner (:meth:`StoreContext.charged
<roverpath.store.context.StoreContext.charged>`); the writes that store several keys are
MULTI/EXEC transactions, so when Redis refuses one (``OutOfMemoryError``: maxmemory reached
under ``noeviction``) nothing is half-written and the charge is undone. A results write that is
refused (quota or a full Redis) fails the plan with a problem saying which, instead of raising
out of the job (:meth:`PlanRepository._write_results`).

A store with a decode cache (a worker's) keeps decoded planning documents
(:meth:`PlanRepository.get_planning`, :mod:`roverpath.store.cache`).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from typing import Any

import redis
from redis.client import Pipeline

from roverpath.store import codec
from roverpath.store.context import (
    PUBLIC_OWNER,
    StoreContext,
    Writer,
    as_bytes,
    as_str,
    expires_at,
    new_id,
    storage_problem,
    stored_bytes,
    str_mapping,
)
from roverpath.store.quota import QuotaExceededError
from roverpath.store.records import (
    CANCELLED,
    FAILED,
    QUEUED,
    SUCCEEDED,
    TERMINAL_STATUSES,
    PlanRecord,
)
from roverpath.store.terrains import TerrainRepository

log = logging.getLogger(__name__)

#: delete a finished plan's keys in one step (:meth:`PlanRepository.delete`): KEYS[1] the plan,
#: KEYS[2] its operator paths, KEYS[3..5] the owner's index, the active index, the owner's
#: active slots, KEYS[6..] every other key of the plan. ARGV[1] the plan id, ARGV[2] the paths
#: hash's ``next`` as read before (the path ids, hence trajectory keys, that KEYS holds),
#: ARGV[3] the finished statuses. Answers 1 deleted, 0 gone, -1 a path was added meanwhile
#: (read again), -2 the plan is not finished. A script, not MULTI: DEL is its first write, so
#: it runs when Redis is full (deleting is how space is freed).
_DELETE_PLAN = """
local status = redis.call('HGET', KEYS[1], 'status')
if not status then return 0 end
local finished = false
for s in string.gmatch(ARGV[3], '[^,]+') do
  if s == status then finished = true end
end
if not finished then return -2 end
local nxt = redis.call('HGET', KEYS[2], 'next') or ''
if nxt ~= ARGV[2] then return -1 end
redis.call('DEL', unpack(KEYS, 6))
redis.call('DEL', KEYS[1], KEYS[2])
redis.call('ZREM', KEYS[3], ARGV[1])
redis.call('ZREM', KEYS[4], ARGV[1])
redis.call('ZREM', KEYS[5], ARGV[1])
return 1
"""


class PlanRepository:
    """Plans and everything a plan's jobs store."""

    def __init__(self, ctx: StoreContext, terrains: TerrainRepository) -> None:
        self.ctx = ctx
        #: a plan renews the TTL of the terrain it is on
        self.terrains = terrains

    # --- plans: creation and reading --------------------------------------------------------
    def create(
        self,
        terrain_id: str,
        request: dict[str, Any],
        *,
        owner: str = PUBLIC_OWNER,
        expected_bytes: int = 0,
        request_id: str = "",
    ) -> PlanRecord:
        """Store a queued plan; QuotaExceededError when its record plus ``expected_bytes``
        (an estimate of the results to come, checked but not charged) would not fit."""
        plan_id = new_id()
        now = time.time()
        key = self.ctx.keys.plan(plan_id)
        fields = {
            "status": QUEUED,
            "terrain_id": terrain_id,
            "request": codec.dumps_json(request),
            "stage": "queued",
            "fraction": "0",
            "message": "waiting for a worker",
            "error": "",
            "created_at": repr(now),
            "updated_at": repr(now),
            "version": "1",
            "owner": owner,
            # the HTTP request that made it: carried into its jobs' log lines
            "request_id": request_id,
        }
        charge = self.ctx.charged(
            owner,
            f"plan:{plan_id}",
            stored_bytes(*fields.values()),
            what="plan",
            expected=expected_bytes,
        )
        soil_map_ids = self.terrains.soil_map_ids(terrain_id)
        with charge, self.ctx.redis.pipeline(transaction=True) as pipe:
            pipe.hset(key, mapping=str_mapping(fields))
            self.ctx.expire_plan(pipe, key)
            # the plan uses the terrain: it and every soil map of it live a full TTL from now
            self.terrains.renew(pipe, terrain_id, soil_map_ids)
            pipe.zadd(self.ctx.keys.active_plans, {plan_id: now})
            pipe.hincrby(self.ctx.keys.plan_counts, "submitted", 1)
            self.ctx.index(
                pipe, self.ctx.keys.owner_plans(owner), plan_id, now, self.ctx.plan_ttl_s
            )
            pipe.execute()
        record = self.get(plan_id)
        assert record is not None
        return record

    def get(self, plan_id: str) -> PlanRecord | None:
        with self.ctx.redis.pipeline(transaction=True) as pipe:
            pipe.hgetall(self.ctx.keys.plan(plan_id))
            pipe.hgetall(self.ctx.keys.candidates(plan_id))
            pipe.pttl(self.ctx.keys.plan(plan_id))
            plan, candidates, pttl = pipe.execute()
        if not plan:
            return None
        record = PlanRecord.from_hashes(plan_id, plan, candidates)
        return dataclasses.replace(record, expires_at=expires_at(int(pttl)))

    def request_id(self, plan_id: str) -> str:
        """The X-Request-ID of the request that created the plan ("" when none was stored)."""
        raw = self.ctx.redis.hget(self.ctx.keys.plan(plan_id), "request_id")
        return as_str(raw) if raw else ""

    def owned(self, owner: str, limit: int) -> list[PlanRecord]:
        """The owner's plans that still exist, newest first, at most ``limit`` (records
        without their candidates' statuses)."""
        ids, rows = self.ctx.read_index(
            self.ctx.keys.owner_plans(owner),
            limit,
            lambda pipe, pid: pipe.hgetall(self.ctx.keys.plan(pid)),
        )
        expiries = self.ctx.expiries([self.ctx.keys.plan(pid) for pid in ids])
        return [
            dataclasses.replace(PlanRecord.from_hashes(pid, row, {}), expires_at=expiry)
            for pid, row, expiry in zip(ids, rows, expiries, strict=True)
        ]

    def get_planning(self, plan_id: str) -> dict[str, Any] | None:
        """The plan's planning document; None when there is none (yet, or any more).

        With a decode cache, a document decoded before is answered from it once one round trip
        (EXISTS of the document, the plan's ``owner``) shows it is still stored and the same
        owner's. The answer is a new dict each time; what it holds is shared with the cache
        and must not be changed."""
        ctx = self.ctx
        key = ctx.keys.planning(plan_id)
        cache = ctx.cache
        if cache is None:
            raw = ctx.redis.get(key)
            return None if raw is None else dict(codec.unpack_json(as_bytes(raw)))
        hit = cache.peek(key)
        if hit is not None:
            with ctx.redis.pipeline(transaction=False) as pipe:
                pipe.exists(key)
                pipe.hget(ctx.keys.plan(plan_id), "owner")
                exists, stored_owner = pipe.execute()
            if exists and as_str(stored_owner or "") == hit[1]:
                return dict(hit[0])
            cache.discard(key)
            if not exists:
                return None
        with ctx.redis.pipeline(transaction=False) as pipe:
            pipe.get(key)
            pipe.hget(ctx.keys.plan(plan_id), "owner")
            raw, owner = pipe.execute()
        if raw is None:
            return None
        text = codec.unpack_json_text(as_bytes(raw))
        planning = dict(json.loads(text))
        cache.put(key, planning, as_str(owner or ""), 2 * len(text))
        return dict(planning)

    def get_simulations(self, plan_id: str) -> dict[str, dict[str, Any]]:
        raw = self.ctx.redis.hgetall(self.ctx.keys.simulation(plan_id))
        return {as_str(k): json.loads(v) for k, v in raw.items()}

    def get_trajectory(self, plan_id: str, label: str) -> Any | None:
        raw = self.ctx.redis.get(self.ctx.keys.trajectory(plan_id, label))
        return None if raw is None else codec.unpack_json(as_bytes(raw))

    def get_result_json(self, plan_id: str) -> bytes | None:
        """The stored result as JSON text (not parsed), for answering it as it is."""
        raw = self.ctx.redis.get(self.ctx.keys.result(plan_id))
        return None if raw is None else codec.unpack_json_text(as_bytes(raw))

    def get_result(self, plan_id: str) -> dict[str, Any] | None:
        raw = self.ctx.redis.get(self.ctx.keys.result(plan_id))
        return None if raw is None else dict(codec.unpack_json(as_bytes(raw)))

    # --- plans: conditional writes ------------------------------------------------------------
    def _write_if_active(
        self,
        plan_id: str,
        fields: dict[str, str],
        writer: Writer | None = None,
        *,
        touch_labels: list[str] | None = None,
    ) -> bool:
        """Apply ``fields`` (and ``writer``'s commands) only while the plan is active.

        Returns False, writing nothing, when the plan is gone or already finished.
        """
        key = self.ctx.keys.plan(plan_id)
        with self.ctx.redis.pipeline(transaction=True) as pipe:
            while True:
                try:
                    pipe.watch(key)
                    status = pipe.hget(key, "status")
                    if status is None or as_str(status) in TERMINAL_STATUSES:
                        pipe.unwatch()
                        return False
                    pipe.multi()
                    if writer is not None:
                        writer(pipe)
                    pipe.hset(key, mapping=str_mapping({**fields, "updated_at": repr(time.time())}))
                    pipe.hincrby(key, "version", 1)
                    keys = (
                        self.ctx.keys.plan_keys(plan_id, touch_labels)
                        if touch_labels is not None
                        else [key]
                    )
                    self.ctx.expire_plan(pipe, *keys)
                    if fields.get("status") in TERMINAL_STATUSES:
                        pipe.zrem(self.ctx.keys.active_plans, plan_id)
                        pipe.hincrby(self.ctx.keys.plan_counts, fields["status"], 1)
                    pipe.publish(self.ctx.keys.events(plan_id), "changed")
                    pipe.execute()
                    return True
                except redis.WatchError:
                    continue  # another job changed the plan meanwhile: check again

    def _write_results(
        self,
        plan_id: str,
        nbytes: int,
        fields: dict[str, str],
        writer: Writer | None = None,
        *,
        touch_labels: list[str] | None = None,
    ) -> bool:
        """:meth:`_write_if_active` for a worker's results, charged to the plan's owner. When
        they do not fit (the owner's quota, or Redis full) the plan fails with a problem that
        says so, nothing of this write is stored, and the answer is False (as for a plan that is
        no longer active: the job stops there)."""
        status, owner_raw = self.ctx.redis.hmget(self.ctx.keys.plan(plan_id), ["status", "owner"])
        if status is None or as_str(status) in TERMINAL_STATUSES:
            return False
        owner = as_str(owner_raw) if owner_raw else PUBLIC_OWNER
        try:
            with self.ctx.charged(owner, f"plan:{plan_id}", nbytes, what="plan's results"):
                done = self._write_if_active(plan_id, fields, writer, touch_labels=touch_labels)
        except (QuotaExceededError, redis.exceptions.OutOfMemoryError) as exc:
            log.warning("plan %s: results not stored (%s)", plan_id, exc)
            self._fail_for_storage(plan_id, storage_problem(exc))
            return False
        if not done:
            self.ctx.quota.undo(owner, f"plan:{plan_id}", nbytes)
        return done

    def _fail_for_storage(self, plan_id: str, error: dict[str, Any]) -> None:
        """Fail a plan whose results could not be stored. When Redis is too full even for
        that, the plan's partial results are deleted to make room (deleting is allowed when
        full) and it is tried once more; if that fails too the reaper fails the plan later."""
        try:
            self.fail(plan_id, error)
            return
        except redis.exceptions.OutOfMemoryError:
            pass
        labels = self.labels(plan_id)
        try:
            self.ctx.redis.delete(
                self.ctx.keys.planning(plan_id),
                self.ctx.keys.simulation(plan_id),
                self.ctx.keys.samples(plan_id),
                self.ctx.keys.result(plan_id),
                *(self.ctx.keys.trajectory(plan_id, label) for label in labels),
            )
            self.fail(plan_id, error)
        except redis.RedisError as exc:
            log.error("plan %s: could not be marked failed (%s): %s", plan_id, exc, error["detail"])

    def update_progress(
        self,
        plan_id: str,
        *,
        status: str | None = None,
        stage: str | None = None,
        fraction: float | None = None,
        message: str | None = None,
        candidates: dict[str, str] | None = None,
    ) -> bool:
        fields: dict[str, str] = {}
        if status is not None:
            fields["status"] = status
        if stage is not None:
            fields["stage"] = stage
        if fraction is not None:
            fields["fraction"] = repr(round(float(fraction), 4))
        if message is not None:
            fields["message"] = message
        writer: Writer | None = None
        if candidates:
            ckey = self.ctx.keys.candidates(plan_id)

            def writer(pipe: Pipeline) -> None:
                pipe.hset(ckey, mapping=str_mapping(candidates))
                self.ctx.expire_plan(pipe, ckey)

        return self._write_if_active(plan_id, fields, writer)

    def save_planning(
        self,
        plan_id: str,
        planning: dict[str, Any],
        *,
        status: str,
        stage: str,
        fraction: float,
        message: str,
        candidates: dict[str, str],
        samples_total: int = 0,
    ) -> bool:
        """Store the planning result and the candidates' first status in one step
        (``samples_total``: the soil-uncertainty runs to come, over all candidates)."""
        pkey = self.ctx.keys.planning(plan_id)
        ckey = self.ctx.keys.candidates(plan_id)
        packed = codec.pack_json(planning)

        def writer(pipe: Pipeline) -> None:
            pipe.set(pkey, packed, ex=self.ctx.plan_ex)
            pipe.delete(ckey)
            if candidates:
                pipe.hset(ckey, mapping=str_mapping(candidates))
                self.ctx.expire_plan(pipe, ckey)

        fields = {
            "status": status,
            "stage": stage,
            "fraction": repr(fraction),
            "message": message,
            "samples_total": str(int(samples_total)),
            "samples_done": "0",
        }
        nbytes = stored_bytes(packed, *candidates, *candidates.values())
        return self._write_results(plan_id, nbytes, fields, writer)

    def save_samples(
        self,
        plan_id: str,
        label: str,
        start: int,
        samples: list[dict[str, Any]],
        *,
        message: str | None = None,
    ) -> bool:
        """Store one Monte Carlo job's sample records (a repeat of the job replaces them and
        counts once); False, writing nothing, when the plan is no longer active."""
        key = self.ctx.keys.samples(plan_id)
        name = f"{label}:{int(start)}"
        packed = codec.pack_json(samples)
        first_time = not self.ctx.redis.hexists(key, name)
        pkey = self.ctx.keys.plan(plan_id)

        def writer(pipe: Pipeline) -> None:
            pipe.hset(key, name, packed)
            self.ctx.expire_plan(pipe, key)
            if first_time:
                pipe.hincrby(pkey, "samples_done", len(samples))

        fields = {"message": message} if message else {}
        return self._write_results(plan_id, stored_bytes(name, packed), fields, writer)

    def has_samples(self, plan_id: str, label: str, start: int) -> bool:
        return bool(self.ctx.redis.hexists(self.ctx.keys.samples(plan_id), f"{label}:{int(start)}"))

    def get_samples(self, plan_id: str) -> dict[str, list[dict[str, Any]]]:
        """Every stored sample record by candidate label, in sample order."""
        out: dict[str, list[dict[str, Any]]] = {}
        for name, raw in self.ctx.redis.hgetall(self.ctx.keys.samples(plan_id)).items():
            label = as_str(name).rsplit(":", 1)[0]
            out.setdefault(label, []).extend(codec.unpack_json(as_bytes(raw)))
        for records in out.values():
            records.sort(key=lambda r: int(r["index"]))
        return out

    def save_simulation(
        self,
        plan_id: str,
        label: str,
        summary: dict[str, Any],
        trajectory: Any | None,
        *,
        candidate_status: str,
        fraction: float | None = None,
        message: str | None = None,
    ) -> bool:
        """Store one candidate's run (summary and time series) and its status together."""
        skey = self.ctx.keys.simulation(plan_id)
        ckey = self.ctx.keys.candidates(plan_id)
        tkey = self.ctx.keys.trajectory(plan_id, label)
        packed = None if trajectory is None else codec.pack_json(trajectory)
        summary_json = codec.dumps_json(summary)

        def writer(pipe: Pipeline) -> None:
            pipe.hset(skey, label, summary_json)
            self.ctx.expire_plan(pipe, skey)
            pipe.hset(ckey, label, candidate_status)
            self.ctx.expire_plan(pipe, ckey)
            if packed is not None:
                pipe.set(tkey, packed, ex=self.ctx.plan_ex)

        fields: dict[str, str] = {}
        if fraction is not None:
            fields["fraction"] = repr(round(fraction, 4))
        if message is not None:
            fields["message"] = message
        nbytes = stored_bytes(label, summary_json, packed)
        return self._write_results(plan_id, nbytes, fields, writer)

    def finish(self, plan_id: str, result: dict[str, Any], *, message: str) -> bool:
        """Store the result and mark the plan succeeded; every plan key's TTL starts again."""
        rkey = self.ctx.keys.result(plan_id)
        packed = codec.pack_json(result)
        labels = [str(c["label"]) for c in result.get("candidates", [])]

        def writer(pipe: Pipeline) -> None:
            pipe.set(rkey, packed, ex=self.ctx.plan_ex)

        fields = {
            "status": SUCCEEDED,
            "stage": "done",
            "fraction": "1.0",
            "message": message,
            "has_result": "1",
            "recommended": str(result.get("recommended") or ""),
        }
        return self._write_results(plan_id, len(packed), fields, writer, touch_labels=labels)

    def fail(self, plan_id: str, error: dict[str, Any]) -> bool:
        """Mark the plan failed with a problem document (type, title, status, detail)."""
        fields = {
            "status": FAILED,
            "stage": "failed",
            "message": str(error.get("detail", "")),
            "error": codec.dumps_json(error),
        }
        return self._write_if_active(plan_id, fields, touch_labels=self.labels(plan_id))

    def cancel(self, plan_id: str) -> bool:
        """Mark an active plan cancelled; False when it is gone or already finished."""
        labels = self.labels(plan_id)
        ckey = self.ctx.keys.candidates(plan_id)
        pending = {
            label: CANCELLED
            for label, status in self.candidate_statuses(plan_id).items()
            if status in ("queued", "running")
        }

        def writer(pipe: Pipeline) -> None:
            if pending:
                pipe.hset(ckey, mapping=str_mapping(pending))

        fields = {
            "status": CANCELLED,
            "stage": "cancelled",
            "message": "cancelled on request; no further work is done for this plan",
        }
        return self._write_if_active(plan_id, fields, writer, touch_labels=labels)

    def candidate_statuses(self, plan_id: str) -> dict[str, str]:
        raw = self.ctx.redis.hgetall(self.ctx.keys.candidates(plan_id))
        return {as_str(k): as_str(v) for k, v in raw.items()}

    def labels(self, plan_id: str) -> list[str]:
        return sorted(self.candidate_statuses(plan_id))

    # --- deleting a finished plan -------------------------------------------------------------
    def delete(self, plan_id: str) -> int:
        """Delete a finished plan and everything it owns (record, candidates, planning document,
        simulations, samples, trajectories, result, operator paths and theirs, its jobs hash,
        its entries in the owner's and the active indexes) and release its storage. Answers 1
        deleted, 0 when it is gone, -2 when it is not finished (nothing is deleted: cancel it
        first). A worker that writes afterwards finds the plan gone and writes nothing (its
        writes are conditional on the plan: :meth:`_write_if_active`, and the operator paths'
        WATCH), so nothing is left behind and its charge is undone."""
        ctx = self.ctx
        keys = ctx.keys
        while True:
            owner_raw, status = ctx.redis.hmget(keys.plan(plan_id), ["owner", "status"])
            if status is None:
                return 0
            owner = as_str(owner_raw) if owner_raw else PUBLIC_OWNER
            paths = {as_str(k) for k in ctx.redis.hkeys(keys.operator_paths(plan_id))}
            nxt = as_str(ctx.redis.hget(keys.operator_paths(plan_id), "next") or "")
            path_ids = sorted(p for p in paths if p.startswith("op-"))
            labels = [*self.labels(plan_id), *path_ids]
            own = [
                k
                for k in keys.plan_keys(plan_id, labels)
                if k not in (keys.plan(plan_id), keys.operator_paths(plan_id))
            ]
            done = int(
                ctx.redis.eval(
                    _DELETE_PLAN,
                    5 + len(own),
                    keys.plan(plan_id),
                    keys.operator_paths(plan_id),
                    keys.owner_plans(owner),
                    keys.active_plans,
                    keys.owner_active(owner),
                    *own,
                    plan_id,
                    nxt,
                    ",".join(sorted(TERMINAL_STATUSES)),
                )
            )
            if done == -1:
                continue  # an operator path was added meanwhile: its keys too
            if done == 1:
                ctx.quota.release(owner, [f"plan:{plan_id}"])
                if ctx.cache is not None:
                    ctx.cache.discard(keys.planning(plan_id))
            return done
