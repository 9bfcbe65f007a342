"""The records the store reads and writes (plain values, no Redis in them)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

# Plan status (docs/operations.md, "HTTP API") and the stages progress reports inside them.
QUEUED = "queued"
PLANNING = "planning"
SIMULATING = "simulating"
SUCCEEDED = "succeeded"
FAILED = "failed"
CANCELLED = "cancelled"
PLAN_STATUSES = (QUEUED, PLANNING, SIMULATING, SUCCEEDED, FAILED, CANCELLED)
TERMINAL_STATUSES = frozenset({SUCCEEDED, FAILED, CANCELLED})

STAGES = ("queued", "planning", "simulating", "evaluating", "done", "failed", "cancelled")

# Candidate status: queued / running while the job lives, then the run's outcome.
CANDIDATE_QUEUED = "queued"
CANDIDATE_RUNNING = "running"
NOT_SIMULATED = "not_simulated"
CANDIDATE_FAILED = "failed"
CANDIDATE_CANCELLED = "cancelled"
RUN_OUTCOMES = ("reached", "stuck", "rollover", "deviated", "timeout")
CANDIDATE_PENDING = frozenset({CANDIDATE_QUEUED, CANDIDATE_RUNNING})


# Progress: planning runs to 0.30 of the plan, simulating from 0.30 to 0.95 in equal shares
# per candidate, evaluating to 1.0.
PLANNING_DONE_FRACTION = 0.30
SIMULATION_DONE_FRACTION = 0.95


def simulation_fraction(
    candidates: dict[str, str], samples_done: int = 0, samples_total: int = 0
) -> float:
    """The plan's fraction while its candidates are simulated: one share per finished run
    (each candidate's own run and each of its soil-uncertainty samples)."""
    total = max(len(candidates) + samples_total, 1)
    done = sum(1 for status in candidates.values() if status not in CANDIDATE_PENDING)
    done += min(samples_done, samples_total)
    span = SIMULATION_DONE_FRACTION - PLANNING_DONE_FRACTION
    return round(PLANNING_DONE_FRACTION + span * done / total, 4)


@dataclass(frozen=True)
class PlanRecord:
    """A plan as stored: its request, where it stands, and what went wrong if anything."""

    id: str
    status: str
    terrain_id: str
    request: dict[str, Any]
    stage: str
    fraction: float
    message: str
    candidates: dict[str, str]
    error: dict[str, Any] | None
    created_at: float
    updated_at: float
    version: int
    has_result: bool = False
    samples_done: int = 0
    samples_total: int = 0
    owner: str = ""
    recommended: str | None = None
    #: the X-Request-ID of the request that created the plan ("" for plans stored before)
    request_id: str = ""
    #: ISO-8601 UTC time the plan expires (None: kept until its owner deletes it, or unknown)
    expires_at: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def terminal(self) -> bool:
        return self.status in TERMINAL_STATUSES

    @classmethod
    def from_hashes(
        cls, plan_id: str, plan: dict[bytes, bytes], candidates: dict[bytes, bytes]
    ) -> PlanRecord:
        def text(name: str, default: str = "") -> str:
            raw = plan.get(name.encode())
            return raw.decode() if raw is not None else default

        error = text("error")
        labels = sorted(candidates, key=lambda raw: (len(raw), raw))
        statuses = {raw.decode(): candidates[raw].decode() for raw in labels}
        stage = text("stage", "queued")
        fraction = float(text("fraction", "0") or 0.0)
        samples_done = int(text("samples_done", "0") or 0)
        samples_total = int(text("samples_total", "0") or 0)
        if stage == "simulating":  # derived from the candidates: parallel jobs can't disagree
            fraction = max(fraction, simulation_fraction(statuses, samples_done, samples_total))
        return cls(
            id=plan_id,
            status=text("status", QUEUED),
            terrain_id=text("terrain_id"),
            request=json.loads(text("request", "{}")),
            stage=stage,
            fraction=fraction,
            message=text("message"),
            candidates=statuses,
            error=json.loads(error) if error else None,
            created_at=float(text("created_at", "0")),
            updated_at=float(text("updated_at", "0")),
            version=int(text("version", "0")),
            has_result=text("has_result") == "1",
            samples_done=min(samples_done, samples_total),
            samples_total=samples_total,
            owner=text("owner"),
            request_id=text("request_id"),
            recommended=text("recommended") or None,
        )


@dataclass(frozen=True)
class TerrainRecord:
    """The terrain record of the HTTP API: id plus :meth:`Terrain.summary` and a name."""

    id: str
    record: dict[str, Any]
    owner: str = ""
    #: ISO-8601 UTC time the terrain expires (None: kept until its owner deletes it)
    expires_at: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, **self.record, "expires_at": self.expires_at}
