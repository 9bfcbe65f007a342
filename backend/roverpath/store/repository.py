"""The Redis repository: the only code in roverpath that reads or writes Redis.

The key layout is in :mod:`roverpath.store.keys`; docs/operations.md repeats it with the expiry
policy:

- a terrain expires ``terrain_ttl_s`` after it was stored or last used by a plan;
- every key of a plan expires ``plan_ttl_s`` after the plan's last change (each write sets the
  TTL of what it writes, and the final write re-sets it on all the plan's keys together);
- a worker heartbeat lives three heartbeat periods, so a dead worker drops out within seconds.

Writes that move a plan forward (stage, candidate results, the result) are conditional: they
happen only while the plan is still active (not succeeded, failed or cancelled), checked and
written in one optimistic transaction (WATCH/MULTI). So a cancelled plan stays cancelled, and a
job that finishes after the cancel changes nothing. Every change bumps the plan's ``version``
and publishes it on the plan's events channel.
"""

from __future__ import annotations

import hashlib
import json
import time
import uuid
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import redis
from redis.client import Pipeline

from roverpath.store import codec
from roverpath.store.keys import KeyLayout
from roverpath.store.records import (
    CANCELLED,
    FAILED,
    QUEUED,
    SUCCEEDED,
    TERMINAL_STATUSES,
    PlanRecord,
    TerrainRecord,
)
from roverpath.terrain.model import Terrain
from roverpath.terrain.soil_map import SoilMap

Writer = Callable[[Pipeline], None]


def _b(raw: bytes | str) -> bytes:
    return raw.encode() if isinstance(raw, str) else raw


def _s(raw: bytes | str) -> str:
    return raw.decode() if isinstance(raw, bytes) else raw


def _m(fields: dict[str, str]) -> Mapping[Any, Any]:
    # redis-py's mapping type is invariant in its key; a str → str dict is what it stores
    return fields


def new_id() -> str:
    return uuid.uuid4().hex


class Store:
    """Terrains, plan records, planning results, simulations, trajectories, worker heartbeats."""

    def __init__(
        self,
        client: redis.Redis,
        *,
        key_prefix: str = "roverpath",
        terrain_ttl_s: int = 7 * 24 * 3600,
        plan_ttl_s: int = 7 * 24 * 3600,
    ) -> None:
        self.redis = client
        self.keys = KeyLayout(key_prefix)
        self.terrain_ttl_s = terrain_ttl_s
        self.plan_ttl_s = plan_ttl_s

    @classmethod
    def from_url(
        cls,
        url: str,
        *,
        key_prefix: str = "roverpath",
        terrain_ttl_s: int = 7 * 24 * 3600,
        plan_ttl_s: int = 7 * 24 * 3600,
    ) -> Store:
        client = redis.Redis.from_url(
            url, socket_connect_timeout=5, socket_timeout=30, health_check_interval=30
        )
        return cls(
            client, key_prefix=key_prefix, terrain_ttl_s=terrain_ttl_s, plan_ttl_s=plan_ttl_s
        )

    def close(self) -> None:
        self.redis.close()

    # --- health ---------------------------------------------------------------------------
    def ping(self) -> bool:
        try:
            return bool(self.redis.ping())
        except redis.RedisError:
            return False

    # --- terrains -------------------------------------------------------------------------
    def save_terrain(self, terrain: Terrain, *, name: str | None = None) -> TerrainRecord:
        terrain_id = new_id()
        record: dict[str, Any] = {
            **terrain.summary(),
            "name": name,
            "created_at": time.time(),
        }
        key = self.keys.terrain(terrain_id)
        with self.redis.pipeline(transaction=True) as pipe:
            pipe.hset(
                key,
                mapping={
                    "record": codec.dumps_json(record),
                    "grid": codec.dumps_json(codec.terrain_grid(terrain)),
                    "elevation": codec.pack_elevation(terrain.elevation_m),
                },
            )
            pipe.expire(key, self.terrain_ttl_s)
            pipe.execute()
        return TerrainRecord(id=terrain_id, record=record)

    def get_terrain_record(self, terrain_id: str) -> TerrainRecord | None:
        raw = self.redis.hget(self.keys.terrain(terrain_id), "record")
        if raw is None:
            return None
        return TerrainRecord(id=terrain_id, record=json.loads(raw))

    def load_terrain(self, terrain_id: str) -> Terrain | None:
        grid, elevation = self.redis.hmget(self.keys.terrain(terrain_id), ["grid", "elevation"])
        if grid is None or elevation is None:
            return None
        return codec.rebuild_terrain(json.loads(grid), codec.unpack_elevation(_b(elevation)))

    # --- soil maps (beside a terrain, immutable once stored) ------------------------------
    def save_soil_map(
        self, terrain_id: str, soil_map: SoilMap, *, name: str | None = None
    ) -> dict[str, Any] | None:
        """Store a soil map of the terrain; None when the terrain is gone."""
        soil_map_id = new_id()
        record = {
            "id": soil_map_id,
            "terrain_id": terrain_id,
            "name": name,
            **soil_map.to_dict(),
            "created_at": time.time(),
        }
        key = self.keys.soil_map(terrain_id, soil_map_id)
        index = self.keys.soil_maps(terrain_id)
        if not self.redis.exists(self.keys.terrain(terrain_id)):
            return None
        with self.redis.pipeline(transaction=True) as pipe:
            pipe.hset(
                key,
                mapping={
                    "record": codec.dumps_json(record),
                    "classes": codec.pack_array(np.asarray(soil_map.classes, dtype=np.uint8)),
                },
            )
            pipe.sadd(index, soil_map_id)
            for k in (key, index, self.keys.terrain(terrain_id)):
                pipe.expire(k, self.terrain_ttl_s)
            pipe.execute()
        return record

    def get_soil_map_record(self, terrain_id: str, soil_map_id: str) -> dict[str, Any] | None:
        raw = self.redis.hget(self.keys.soil_map(terrain_id, soil_map_id), "record")
        return None if raw is None else dict(json.loads(raw))

    def load_soil_map(self, terrain_id: str, soil_map_id: str) -> SoilMap | None:
        raw_record, raw_classes = self.redis.hmget(
            self.keys.soil_map(terrain_id, soil_map_id), ["record", "classes"]
        )
        if raw_record is None or raw_classes is None:
            return None
        record = json.loads(raw_record)
        legend = {int(k): str(v) for k, v in record["legend"].items()}
        return SoilMap(
            classes=codec.unpack_array(_b(raw_classes)),
            legend=legend,
            resolution_m=float(record["resolution_m"]),
        )

    def list_soil_maps(self, terrain_id: str) -> list[dict[str, Any]]:
        ids = sorted(_s(v) for v in self.redis.smembers(self.keys.soil_maps(terrain_id)))
        records = [self.get_soil_map_record(terrain_id, i) for i in ids]
        return sorted((r for r in records if r), key=lambda r: float(r["created_at"]))

    def touch_terrain(self, terrain_id: str) -> bool:
        """Restart the terrain's expiry (a plan uses it); False when it is gone."""
        for soil_map_id in self.redis.smembers(self.keys.soil_maps(terrain_id)):
            self.redis.expire(self.keys.soil_map(terrain_id, _s(soil_map_id)), self.terrain_ttl_s)
        self.redis.expire(self.keys.soil_maps(terrain_id), self.terrain_ttl_s)
        return bool(self.redis.expire(self.keys.terrain(terrain_id), self.terrain_ttl_s))

    # --- plans: creation and reading --------------------------------------------------------
    def create_plan(self, terrain_id: str, request: dict[str, Any]) -> PlanRecord:
        plan_id = new_id()
        now = time.time()
        key = self.keys.plan(plan_id)
        with self.redis.pipeline(transaction=True) as pipe:
            pipe.hset(
                key,
                mapping={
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
                },
            )
            pipe.expire(key, self.plan_ttl_s)
            pipe.expire(self.keys.terrain(terrain_id), self.terrain_ttl_s)
            pipe.execute()
        record = self.get_plan(plan_id)
        assert record is not None
        return record

    def get_plan(self, plan_id: str) -> PlanRecord | None:
        with self.redis.pipeline(transaction=True) as pipe:
            pipe.hgetall(self.keys.plan(plan_id))
            pipe.hgetall(self.keys.candidates(plan_id))
            plan, candidates = pipe.execute()
        if not plan:
            return None
        return PlanRecord.from_hashes(plan_id, plan, candidates)

    def get_planning(self, plan_id: str) -> dict[str, Any] | None:
        raw = self.redis.get(self.keys.planning(plan_id))
        return None if raw is None else dict(codec.unpack_json(_b(raw)))

    def get_simulations(self, plan_id: str) -> dict[str, dict[str, Any]]:
        raw = self.redis.hgetall(self.keys.simulation(plan_id))
        return {_s(k): json.loads(v) for k, v in raw.items()}

    def get_trajectory(self, plan_id: str, label: str) -> Any | None:
        raw = self.redis.get(self.keys.trajectory(plan_id, label))
        return None if raw is None else codec.unpack_json(_b(raw))

    def get_result_json(self, plan_id: str) -> bytes | None:
        """The stored result as JSON text (not parsed), for answering it as it is."""
        raw = self.redis.get(self.keys.result(plan_id))
        return None if raw is None else codec.unpack_json_text(_b(raw))

    def get_result(self, plan_id: str) -> dict[str, Any] | None:
        raw = self.redis.get(self.keys.result(plan_id))
        return None if raw is None else dict(codec.unpack_json(_b(raw)))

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
        key = self.keys.plan(plan_id)
        with self.redis.pipeline(transaction=True) as pipe:
            while True:
                try:
                    pipe.watch(key)
                    status = pipe.hget(key, "status")
                    if status is None or _s(status) in TERMINAL_STATUSES:
                        pipe.unwatch()
                        return False
                    pipe.multi()
                    if writer is not None:
                        writer(pipe)
                    pipe.hset(key, mapping=_m({**fields, "updated_at": repr(time.time())}))
                    pipe.hincrby(key, "version", 1)
                    keys = (
                        self.keys.plan_keys(plan_id, touch_labels)
                        if touch_labels is not None
                        else [key]
                    )
                    for k in keys:
                        pipe.expire(k, self.plan_ttl_s)
                    pipe.publish(self.keys.events(plan_id), "changed")
                    pipe.execute()
                    return True
                except redis.WatchError:
                    continue  # another job changed the plan meanwhile: check again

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
            ckey = self.keys.candidates(plan_id)

            def writer(pipe: Pipeline) -> None:
                pipe.hset(ckey, mapping=_m(candidates))
                pipe.expire(ckey, self.plan_ttl_s)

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
        pkey = self.keys.planning(plan_id)
        ckey = self.keys.candidates(plan_id)
        packed = codec.pack_json(planning)

        def writer(pipe: Pipeline) -> None:
            pipe.set(pkey, packed, ex=self.plan_ttl_s)
            pipe.delete(ckey)
            if candidates:
                pipe.hset(ckey, mapping=_m(candidates))
                pipe.expire(ckey, self.plan_ttl_s)

        fields = {
            "status": status,
            "stage": stage,
            "fraction": repr(fraction),
            "message": message,
            "samples_total": str(int(samples_total)),
            "samples_done": "0",
        }
        return self._write_if_active(plan_id, fields, writer)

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
        key = self.keys.samples(plan_id)
        name = f"{label}:{int(start)}"
        packed = codec.pack_json(samples)
        first_time = not self.redis.hexists(key, name)
        pkey = self.keys.plan(plan_id)

        def writer(pipe: Pipeline) -> None:
            pipe.hset(key, name, packed)
            pipe.expire(key, self.plan_ttl_s)
            if first_time:
                pipe.hincrby(pkey, "samples_done", len(samples))

        fields = {"message": message} if message else {}
        return self._write_if_active(plan_id, fields, writer)

    def has_samples(self, plan_id: str, label: str, start: int) -> bool:
        return bool(self.redis.hexists(self.keys.samples(plan_id), f"{label}:{int(start)}"))

    def get_samples(self, plan_id: str) -> dict[str, list[dict[str, Any]]]:
        """Every stored sample record by candidate label, in sample order."""
        out: dict[str, list[dict[str, Any]]] = {}
        for name, raw in self.redis.hgetall(self.keys.samples(plan_id)).items():
            label = _s(name).rsplit(":", 1)[0]
            out.setdefault(label, []).extend(codec.unpack_json(_b(raw)))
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
        skey = self.keys.simulation(plan_id)
        ckey = self.keys.candidates(plan_id)
        tkey = self.keys.trajectory(plan_id, label)
        packed = None if trajectory is None else codec.pack_json(trajectory)
        summary_json = codec.dumps_json(summary)

        def writer(pipe: Pipeline) -> None:
            pipe.hset(skey, label, summary_json)
            pipe.expire(skey, self.plan_ttl_s)
            pipe.hset(ckey, label, candidate_status)
            pipe.expire(ckey, self.plan_ttl_s)
            if packed is not None:
                pipe.set(tkey, packed, ex=self.plan_ttl_s)

        fields: dict[str, str] = {}
        if fraction is not None:
            fields["fraction"] = repr(round(fraction, 4))
        if message is not None:
            fields["message"] = message
        return self._write_if_active(plan_id, fields, writer)

    def finish_plan(self, plan_id: str, result: dict[str, Any], *, message: str) -> bool:
        """Store the result and mark the plan succeeded; every plan key's TTL starts again."""
        rkey = self.keys.result(plan_id)
        packed = codec.pack_json(result)
        labels = [str(c["label"]) for c in result.get("candidates", [])]

        def writer(pipe: Pipeline) -> None:
            pipe.set(rkey, packed, ex=self.plan_ttl_s)

        fields = {
            "status": SUCCEEDED,
            "stage": "done",
            "fraction": "1.0",
            "message": message,
            "has_result": "1",
        }
        return self._write_if_active(plan_id, fields, writer, touch_labels=labels)

    def fail_plan(self, plan_id: str, error: dict[str, Any]) -> bool:
        """Mark the plan failed with a problem document (type, title, status, detail)."""
        fields = {
            "status": FAILED,
            "stage": "failed",
            "message": str(error.get("detail", "")),
            "error": codec.dumps_json(error),
        }
        return self._write_if_active(plan_id, fields, touch_labels=self._labels(plan_id))

    def cancel_plan(self, plan_id: str) -> bool:
        """Mark an active plan cancelled; False when it is gone or already finished."""
        labels = self._labels(plan_id)
        ckey = self.keys.candidates(plan_id)
        pending = {
            label: CANCELLED
            for label, status in self._candidate_statuses(plan_id).items()
            if status in ("queued", "running")
        }

        def writer(pipe: Pipeline) -> None:
            if pending:
                pipe.hset(ckey, mapping=_m(pending))

        fields = {
            "status": CANCELLED,
            "stage": "cancelled",
            "message": "cancelled on request; no further work is done for this plan",
        }
        return self._write_if_active(plan_id, fields, writer, touch_labels=labels)

    # --- operator paths (written whatever the plan's status: a finished plan takes them) ----
    def create_operator_path(
        self, plan_id: str, record: dict[str, Any], *, max_paths: int
    ) -> dict[str, Any] | None:
        """Store a new operator path record under the next id ``op-N``; None when the plan
        already has ``max_paths``."""
        key = self.keys.operator_paths(plan_id)
        with self.redis.pipeline(transaction=True) as pipe:
            while True:
                try:
                    pipe.watch(key)
                    count = int(pipe.hget(key, "next") or 0)
                    if count >= max_paths:
                        pipe.unwatch()
                        return None
                    path_id = f"op-{count + 1}"
                    stored = {**record, "id": path_id, "created_at": time.time()}
                    pipe.multi()
                    pipe.hset(key, mapping=_m({"next": str(count + 1)}))
                    pipe.hset(key, path_id, codec.pack_json(stored))
                    pipe.expire(key, self.plan_ttl_s)
                    pipe.expire(self.keys.plan(plan_id), self.plan_ttl_s)
                    pipe.publish(self.keys.events(plan_id), "changed")
                    pipe.execute()
                    return stored
                except redis.WatchError:
                    continue

    def get_operator_path(self, plan_id: str, path_id: str) -> dict[str, Any] | None:
        raw = self.redis.hget(self.keys.operator_paths(plan_id), path_id)
        return None if raw is None else dict(codec.unpack_json(_b(raw)))

    def list_operator_paths(self, plan_id: str) -> list[dict[str, Any]]:
        raw = self.redis.hgetall(self.keys.operator_paths(plan_id))
        out = [dict(codec.unpack_json(_b(v))) for k, v in raw.items() if _s(k) != "next"]
        return sorted(out, key=lambda r: int(str(r["id"]).split("-")[1]))

    def update_operator_path(
        self, plan_id: str, path_id: str, changes: dict[str, Any], trajectory: Any | None = None
    ) -> bool:
        """Merge ``changes`` into the record (and store its time series); False when gone."""
        key = self.keys.operator_paths(plan_id)
        current = self.get_operator_path(plan_id, path_id)
        if current is None:
            return False
        with self.redis.pipeline(transaction=True) as pipe:
            pipe.hset(key, path_id, codec.pack_json({**current, **changes}))
            if trajectory is not None:
                pipe.set(
                    self.keys.trajectory(plan_id, path_id),
                    codec.pack_json(trajectory),
                    ex=self.plan_ttl_s,
                )
            pipe.expire(key, self.plan_ttl_s)
            pipe.publish(self.keys.events(plan_id), "changed")
            pipe.execute()
        return True

    def _candidate_statuses(self, plan_id: str) -> dict[str, str]:
        raw = self.redis.hgetall(self.keys.candidates(plan_id))
        return {_s(k): _s(v) for k, v in raw.items()}

    def _labels(self, plan_id: str) -> list[str]:
        return sorted(self._candidate_statuses(plan_id))

    # --- workers ------------------------------------------------------------------------------
    def beat_worker(self, hostname: str, info: dict[str, Any], ttl_s: float) -> None:
        payload = codec.dumps_json({**info, "hostname": hostname, "seen_at": time.time()})
        self.redis.set(self.keys.worker(hostname), payload, px=int(ttl_s * 1000))

    def remove_worker(self, hostname: str) -> None:
        self.redis.delete(self.keys.worker(hostname))

    def live_workers(self) -> list[dict[str, Any]]:
        keys = sorted(self.redis.scan_iter(match=self.keys.worker_pattern, count=200))
        if not keys:
            return []
        values = self.redis.mget(keys)
        return [json.loads(v) for v in values if v is not None]

    # --- inspection (tests, operations) ---------------------------------------------------------
    def count_keys(self) -> int:
        return sum(1 for _ in self.redis.scan_iter(match=self.keys.all_pattern, count=500))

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
        """A digest of every stored value but the heartbeats: equal before and after means
        nothing changed."""
        out: dict[str, str] = {}
        for key in self.redis.scan_iter(match=self.keys.all_pattern, count=500):
            name = key.decode()
            if name.startswith(self.keys.worker_pattern[:-1]):
                continue
            dumped = self.redis.dump(key)
            if dumped is not None:
                out[name] = hashlib.sha256(_b(dumped)).hexdigest()
        return out
