"""Every Redis key and channel name the store uses, in one place.

``P`` is the ``key_prefix`` setting (default ``roverpath``). Ids are 32 lowercase hex digits
(uuid4), labels are ``A``, ``B``, ... (DESIGN.md §2).

=========================================  ======  ===============================================
key                                        type    holds
=========================================  ======  ===============================================
``P:terrain:{tid}``                        hash    ``record`` (JSON terrain record),
                                                   ``grid`` (JSON: resolution, origin, CRS ...),
                                                   ``elevation`` (zlib-compressed ``.npy`` bytes
                                                   of the float64 elevations, NaN = nodata)
``P:plan:{pid}``                           hash    ``status``, ``terrain_id``, ``request`` (JSON),
                                                   ``stage``, ``fraction``, ``message``, ``error``
                                                   (JSON problem or empty), ``created_at``,
                                                   ``updated_at`` (Unix s), ``version`` (counter)
``P:plan:{pid}:candidates``                hash    label → candidate status (``queued``,
                                                   ``running``, ``reached``, ``stuck`` ...,
                                                   ``not_simulated``, ``failed``)
``P:plan:{pid}:planning``                  string  zlib JSON of ``PlanningResult.to_dict()``
``P:plan:{pid}:simulation``                hash    label → JSON summary of that candidate's run
``P:plan:{pid}:trajectory:{label}``        string  zlib JSON time series of that run
``P:plan:{pid}:result``                    string  zlib JSON of the finished plan's result
``P:plan:{pid}:jobs``                      hash    job (``plan``, ``simulate-A``, ``evaluate``)
                                                   → last time it was seen alive, while it runs
``P:plan:{pid}:lease:{job}``               string  a running job's lease (TTL three heartbeats)
``P:plans:active``                         zset    ids of the plans not finished, by creation
``P:reaper:lock``                          string  held by the process sweeping (short TTL)
``P:worker:{hostname}``                    string  JSON heartbeat of a live worker (short TTL)
=========================================  ======  ===============================================

Channel ``P:plan:{pid}:events`` (pub/sub, not a key) carries the plan's ``version`` after every
change; the events stream re-reads the record when it hears one.

Celery keeps its own keys beside these (``celery-task-meta-*``, ``_kombu.*``, ``unacked*`` and
the queue list named by the ``queue`` setting); roverpath code never reads or writes them.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

ID_PATTERN = re.compile(r"^[0-9a-f]{32}$")
LABEL_PATTERN = re.compile(r"^[A-Z]{1,2}$")


@dataclass(frozen=True)
class KeyLayout:
    prefix: str = "roverpath"

    def terrain(self, terrain_id: str) -> str:
        return f"{self.prefix}:terrain:{terrain_id}"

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
    def reaper_lock(self) -> str:
        return f"{self.prefix}:reaper:lock"

    def worker(self, hostname: str) -> str:
        return f"{self.prefix}:worker:{hostname}"

    def plan_keys(self, plan_id: str, labels: list[str]) -> list[str]:
        """Every key of one plan (the trajectories of ``labels`` included)."""
        return [
            self.plan(plan_id),
            self.candidates(plan_id),
            self.planning(plan_id),
            self.simulation(plan_id),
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
