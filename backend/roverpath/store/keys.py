"""Every Redis key and channel name the store uses, in one place.

``P`` is the ``key_prefix`` setting (default ``roverpath``). Ids are 32 lowercase hex digits
(uuid4), labels are ``A``, ``B``, ... (docs/architecture.md).

=========================================  ======  ===============================================
key                                        type    holds
=========================================  ======  ===============================================
``P:terrain:{tid}``                        hash    ``record`` (JSON terrain record),
                                                   ``grid`` (JSON: rows, cols, resolution,
                                                   origin, CRS, transform, z range, tile size,
                                                   storage dtype ...), ``tile:{ti}:{tj}`` (one
                                                   compressed tile of elevations each, NaN =
                                                   nodata; :mod:`roverpath.store.tiles`),
                                                   ``owner`` (owner id); a terrain stored before
                                                   tiles has ``elevation`` (zlib ``.npy`` of
                                                   the float64 grid) instead of tiles
``P:terrain:{tid}:staging``                hash    the tiles of a terrain being saved, renamed
                                                   to ``P:terrain:{tid}`` once all are written
                                                   (expires after an hour if the save died)
``P:terrain:{tid}:soilmap:{sid}``          hash    ``record`` (JSON: legend, class counts ...),
                                                   ``classes`` (zlib ``.npy`` uint8 class grid)
``P:terrain:{tid}:soilmaps``               set     the ids of the terrain's soil maps
``P:terrain:{tid}:image:{iid}``            hash    ``record`` (JSON), ``rgba`` (zlib ``.npy``
                                                   uint8 RGBA on the terrain grid; images.py)
``P:terrain:{tid}:images``                 set     the ids of the terrain's orthoimages
``P:plan:{pid}``                           hash    ``status``, ``terrain_id``, ``request`` (JSON),
                                                   ``stage``, ``fraction``, ``message``, ``error``
                                                   (JSON problem or empty), ``created_at``,
                                                   ``updated_at`` (Unix s), ``version`` (counter),
                                                   ``owner``, ``recommended`` (label or empty)
``P:plan:{pid}:candidates``                hash    label → candidate status (``queued``,
                                                   ``running``, ``reached``, ``stuck`` ...,
                                                   ``not_simulated``, ``failed``)
``P:plan:{pid}:planning``                  string  zlib JSON of ``PlanningResult.to_dict()``
``P:plan:{pid}:simulation``                hash    label → JSON summary of that candidate's run
``P:plan:{pid}:trajectory:{label}``        string  zlib JSON time series of that run
``P:plan:{pid}:samples``                   hash    ``{label}:{start}`` → zlib JSON list of the
                                                   soil-uncertainty sample records of one
                                                   Monte Carlo job (samples start, start+1 ...)
``P:plan:{pid}:result``                    string  zlib JSON of the finished plan's result
``P:plan:{pid}:paths``                     hash    operator path id (``op-1``, ``op-2`` ...) →
                                                   zlib JSON record: name, waypoints, status,
                                                   the evaluated path and its simulation block;
                                                   field ``next`` counts the ids given out,
                                                   ``charged:{path id}`` the bytes charged for
                                                   that path (freed when it is deleted)
``P:plan:{pid}:trajectory:{path id}``      string  an operator path's time series, as above
``P:plan:{pid}:jobs``                      hash    job (``plan``, ``simulate-A``, ``evaluate``)
                                                   → last time it was seen alive, while it runs
``P:plan:{pid}:lease:{job}``               string  a running job's lease (TTL three heartbeats)
``P:plans:active``                         zset    ids of the plans not finished, by creation
``P:reaper:lock``                          string  held by the process sweeping (short TTL)
``P:worker:{hostname}``                    string  JSON heartbeat of a live worker (short TTL)
``P:owner:{oid}:terrains``                 zset    terrain id → created_at: the owner's terrains
``P:owner:{oid}:plans``                    zset    plan id → created_at: the owner's plans
``P:owner:{oid}:usage``                    hash    the owner's storage ledger: record → bytes
                                                   (records ``terrain:{tid}``,
                                                   ``terrain:{tid}:soilmap:{sid}``,
                                                   ``plan:{pid}``), ``*total`` → their sum
``P:owner:{oid}:usage:due``                zset    record → when to look whether it still
                                                   exists (:mod:`roverpath.store.quota`)
``P:owner:{oid}:active``                   zset    the owner's active plans (and ``r:{token}``
                                                   reservations of submits under way, scored by
                                                   when they lapse): :mod:`roverpath.store.work`
``P:idem:{oid}:{digest}``                  string  JSON of an Idempotency-Key's first request
                                                   (``digest``: SHA-256 of the header's value)
``P:rate:{kind}:{bucket}:{window}``        string  request counter of one rate-limit window
                                                   (``kind``: ``read``, ``write`` or ``authfail``;
                                                   ``bucket``: an owner id or ``ip-`` and a hash
                                                   of the client address; :func:`safe_segment`)
=========================================  ======  ===============================================

No key of a record has an expiry unless ``terrain_ttl_s`` / ``plan_ttl_s`` set one (they are 0 by
default: kept until the owner deletes them); the short-lived ones above (staging, leases, locks,
heartbeats, rate counters, Idempotency-Key entries) keep their own.

``oid`` is the owner id: a hash of the API key that made the record (never the key itself), or
``public`` when the service runs without keys. Terrain and plan hashes carry it as ``owner``.

Channel ``P:plan:{pid}:events`` (pub/sub, not a key) carries the plan's ``version`` after every
change; the events stream re-reads the record when it hears one.

Celery keeps its own keys beside these (``celery-task-meta-*``, ``_kombu.*``, ``unacked*`` and
the queue list named by the ``queue`` setting); roverpath code never reads or writes them.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass

ID_PATTERN = re.compile(r"^[0-9a-f]{32}$")
LABEL_PATTERN = re.compile(r"^[A-Z]{1,2}$")
PATH_ID_PATTERN = re.compile(r"^op-[1-9][0-9]{0,5}$")
SAFE_SEGMENT = re.compile(r"^[a-z0-9-]{1,64}$")


def safe_segment(value: str) -> str:
    """``value`` when it is 1–64 of ``a-z 0-9 -``, else its BLAKE2b-128 hex digest: whatever a
    request supplied never reaches a key name in any other alphabet or length."""
    if SAFE_SEGMENT.match(value):
        return value
    return hashlib.blake2b(value.encode("utf-8", "surrogatepass"), digest_size=16).hexdigest()


@dataclass(frozen=True)
class KeyLayout:
    prefix: str = "roverpath"

    def terrain(self, terrain_id: str) -> str:
        return f"{self.prefix}:terrain:{terrain_id}"

    def terrain_staging(self, terrain_id: str) -> str:
        return f"{self.prefix}:terrain:{terrain_id}:staging"

    def image(self, terrain_id: str, image_id: str) -> str:
        return f"{self.terrain(terrain_id)}:image:{image_id}"

    def images(self, terrain_id: str) -> str:
        return f"{self.terrain(terrain_id)}:images"

    def soil_map(self, terrain_id: str, soil_map_id: str) -> str:
        return f"{self.prefix}:terrain:{terrain_id}:soilmap:{soil_map_id}"

    def soil_maps(self, terrain_id: str) -> str:
        return f"{self.prefix}:terrain:{terrain_id}:soilmaps"

    def plan(self, plan_id: str) -> str:
        return f"{self.prefix}:plan:{plan_id}"

    def candidates(self, plan_id: str) -> str:
        return f"{self.prefix}:plan:{plan_id}:candidates"

    def planning(self, plan_id: str) -> str:
        return f"{self.prefix}:plan:{plan_id}:planning"

    def simulation(self, plan_id: str) -> str:
        return f"{self.prefix}:plan:{plan_id}:simulation"

    def trajectory(self, plan_id: str, label: str) -> str:
        return f"{self.prefix}:plan:{plan_id}:trajectory:{label}"

    def samples(self, plan_id: str) -> str:
        return f"{self.prefix}:plan:{plan_id}:samples"

    def operator_paths(self, plan_id: str) -> str:
        return f"{self.prefix}:plan:{plan_id}:paths"

    def result(self, plan_id: str) -> str:
        return f"{self.prefix}:plan:{plan_id}:result"

    def events(self, plan_id: str) -> str:
        return f"{self.prefix}:plan:{plan_id}:events"

    def jobs(self, plan_id: str) -> str:
        return f"{self.prefix}:plan:{plan_id}:jobs"

    def lease(self, plan_id: str, job: str) -> str:
        return f"{self.prefix}:plan:{plan_id}:lease:{job}"

    @property
    def active_plans(self) -> str:
        return f"{self.prefix}:plans:active"

    @property
    def plan_counts(self) -> str:
        """Plans by status they reached (hash: status → count), for /metrics."""
        return f"{self.prefix}:metrics:plans"

    def stage_durations(self, stage: str) -> str:
        """A job stage's duration histogram (hash: bucket bounds, sum, count), for /metrics."""
        return f"{self.prefix}:metrics:stage:{stage}"

    @property
    def metrics_pattern(self) -> str:
        return f"{self.prefix}:metrics:*"

    @property
    def reaper_lock(self) -> str:
        return f"{self.prefix}:reaper:lock"

    def worker(self, hostname: str) -> str:
        return f"{self.prefix}:worker:{hostname}"

    def owner_terrains(self, owner: str) -> str:
        return f"{self.prefix}:owner:{owner}:terrains"

    def owner_plans(self, owner: str) -> str:
        return f"{self.prefix}:owner:{owner}:plans"

    def owner_usage(self, owner: str) -> str:
        return f"{self.prefix}:owner:{owner}:usage"

    def owner_usage_due(self, owner: str) -> str:
        return f"{self.prefix}:owner:{owner}:usage:due"

    def owner_active(self, owner: str) -> str:
        return f"{self.prefix}:owner:{owner}:active"

    def idempotency(self, owner: str, digest: str) -> str:
        return f"{self.prefix}:idem:{owner}:{digest}"

    def rate(self, kind: str, bucket: str, window: int) -> str:
        return f"{self.prefix}:rate:{safe_segment(kind)}:{safe_segment(bucket)}:{window}"

    @property
    def rate_pattern(self) -> str:
        return f"{self.prefix}:rate:*"

    def plan_keys(self, plan_id: str, labels: list[str]) -> list[str]:
        """Every key of one plan (the trajectories of ``labels`` included)."""
        return [
            self.plan(plan_id),
            self.candidates(plan_id),
            self.planning(plan_id),
            self.simulation(plan_id),
            self.samples(plan_id),
            self.operator_paths(plan_id),
            self.result(plan_id),
            self.jobs(plan_id),
            *(self.trajectory(plan_id, label) for label in labels),
        ]

    @property
    def all_pattern(self) -> str:
        return f"{self.prefix}:*"

    @property
    def worker_pattern(self) -> str:
        return f"{self.prefix}:worker:*"
