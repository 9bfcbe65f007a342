"""The service's figures kept in Redis, so that every API process reports for every worker.

* plans by the status they reached: ``submitted`` when stored, then ``succeeded``, ``failed``
  or ``cancelled`` — counted in the same transaction that writes the status
  (:mod:`roverpath.store.plans`), so each plan counts once;
* job durations by stage (planning, simulation, monte_carlo, operator_path, evaluation) as a
  cumulative histogram, written by the worker after each job (:func:`record_stage`);
* the queue length (the broker's lists, one per message priority) and the live workers (their
  heartbeats, :mod:`roverpath.jobs.heartbeat`), read when asked.

The keys (``{prefix}:metrics:*``) are housekeeping: not a user's data, not in the store's
fingerprint, never charged to a quota.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from roverpath.store.context import StoreContext, as_str

#: Upper bounds (seconds) of the stage-duration buckets; +Inf is the count.
STAGE_BUCKETS_S = (0.1, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 120.0, 300.0, 600.0, 1800.0)
STAGES = ("planning", "simulation", "monte_carlo", "operator_path", "evaluation")
#: Celery's separator between a queue's name and a message priority in the Redis transport
PRIORITY_SEPARATOR = "\x06\x16"


@dataclass(frozen=True)
class StageHistogram:
    stage: str
    #: (upper bound in seconds, jobs at most that long), ascending, cumulative
    buckets: tuple[tuple[float, int], ...]
    sum_s: float
    count: int


class MetricsRepository:
    def __init__(self, ctx: StoreContext) -> None:
        self.ctx = ctx

    def record_stage(self, stage: str, duration_s: float) -> None:
        """One job of ``stage`` took ``duration_s``."""
        if not math.isfinite(duration_s) or duration_s < 0:
            return
        key = self.ctx.keys.stage_durations(stage)
        with self.ctx.redis.pipeline(transaction=True) as pipe:
            for bound in STAGE_BUCKETS_S:
                if duration_s <= bound:
                    pipe.hincrby(key, repr(bound), 1)
            pipe.hincrby(key, "count", 1)
            pipe.hincrbyfloat(key, "sum", duration_s)
            pipe.execute()

    def plan_counts(self) -> dict[str, int]:
        raw = self.ctx.redis.hgetall(self.ctx.keys.plan_counts)
        return {as_str(k): int(v) for k, v in raw.items()}

    def active_plans(self) -> int:
        return int(self.ctx.redis.zcard(self.ctx.keys.active_plans))

    def stage_histograms(self) -> list[StageHistogram]:
        with self.ctx.redis.pipeline(transaction=False) as pipe:
            for stage in STAGES:
                pipe.hgetall(self.ctx.keys.stage_durations(stage))
            answers = pipe.execute()
        out = []
        for stage, raw in zip(STAGES, answers, strict=True):
            fields = {as_str(k): as_str(v) for k, v in raw.items()}
            buckets = tuple((b, int(fields.get(repr(b), 0))) for b in STAGE_BUCKETS_S)
            out.append(
                StageHistogram(
                    stage, buckets, float(fields.get("sum", 0.0)), int(fields.get("count", 0))
                )
            )
        return out

    def queue_length(self, queue: str) -> int:
        """Messages waiting in the broker's lists of ``queue`` (all ten priorities)."""
        names = [queue] + [f"{queue}{PRIORITY_SEPARATOR}{p}" for p in range(1, 10)]
        with self.ctx.redis.pipeline(transaction=False) as pipe:
            for name in names:
                pipe.llen(name)
            return sum(int(n) for n in pipe.execute())
