"""How the API hands work to the workers: send a plan job, revoke a plan's jobs.

The API never imports the task functions: it sends tasks by name through the Celery app, so
the API process does not load what only the workers need.

Priorities (:mod:`roverpath.jobs.fairness`): ``priority`` and ``backlog`` are None when fair
queueing is off, and every message then goes at the transport's default level.
"""

from __future__ import annotations

from typing import Protocol

from celery import Celery, chord, signature

from roverpath.jobs.fairness import batch_priorities, rank_priority
from roverpath.jobs.names import (
    CRASHED_TASK,
    EVALUATE_TASK,
    MONTE_CARLO_TASK,
    OPERATOR_PATH_TASK,
    PLAN_TASK,
    SIMULATE_TASK,
    evaluate_task_id,
    monte_carlo_task_id,
    operator_path_task_id,
    plan_task_id,
    plan_task_ids,
    simulate_task_id,
)


class JobQueue(Protocol):
    def submit_plan(self, plan_id: str, priority: int | None = None) -> None: ...

    def revoke_plan(
        self, plan_id: str, labels: list[str], samples: int = 0, *, sensitivity_runs: int = 0
    ) -> None: ...

    def submit_operator_path(self, plan_id: str, path_id: str) -> None: ...

    def resume_plan(
        self,
        plan_id: str,
        pending_labels: list[str] | None,
        pending_chunks: list[tuple[str, int, int]] | None = None,
        backlog: int | None = None,
    ) -> None: ...


class CeleryJobQueue:
    def __init__(self, app: Celery) -> None:
        self.app = app

    def submit_plan(self, plan_id: str, priority: int | None = None) -> None:
        self.app.send_task(
            PLAN_TASK,
            args=(plan_id,),
            task_id=plan_task_id(plan_id),
            link_error=signature(CRASHED_TASK, args=(plan_id, "planning"), app=self.app),
            priority=priority,
        )

    def submit_operator_path(self, plan_id: str, path_id: str) -> None:
        self.app.send_task(
            OPERATOR_PATH_TASK,
            args=(plan_id, path_id),
            task_id=operator_path_task_id(plan_id, path_id),
        )

    def revoke_plan(
        self, plan_id: str, labels: list[str], samples: int = 0, *, sensitivity_runs: int = 0
    ) -> None:
        # terminate: a job already running is stopped (its process is replaced), not only the
        # queued ones; the plan's record is already "cancelled", so nothing it might still
        # write would land
        self.app.control.revoke(
            plan_task_ids(plan_id, labels, samples, sensitivity_runs),
            terminate=True,
            signal="SIGTERM",
        )

    def resume_plan(
        self,
        plan_id: str,
        pending_labels: list[str] | None,
        pending_chunks: list[tuple[str, int, int]] | None = None,
        backlog: int | None = None,
    ) -> None:
        """Queue a plan's remaining work again (the reaper, after a job was lost): planning when
        ``pending_labels`` is None, else the simulations and soil-uncertainty chunks still
        pending and the evaluation; behind ``backlog`` jobs of the plan's owner."""
        first = None if backlog is None else rank_priority(backlog)
        if pending_labels is None:
            self.submit_plan(plan_id, first)
            return
        body = signature(EVALUATE_TASK, args=(plan_id,), app=self.app, immutable=True).set(
            task_id=evaluate_task_id(plan_id), priority=first
        )
        body.link_error(signature(CRASHED_TASK, args=(plan_id, "evaluation"), app=self.app))
        chunks = pending_chunks or []
        if not pending_labels and not chunks:
            body.apply_async()
            return
        header = [
            signature(SIMULATE_TASK, args=(plan_id, label), app=self.app, immutable=True).set(
                task_id=simulate_task_id(plan_id, label)
            )
            for label in pending_labels
        ]
        header += [
            signature(
                MONTE_CARLO_TASK, args=(plan_id, label, a, b), app=self.app, immutable=True
            ).set(task_id=monte_carlo_task_id(plan_id, label, a))
            for label, a, b in chunks
        ]
        if backlog is not None:
            for sig, pri in zip(header, batch_priorities(backlog, len(header)), strict=True):
                sig.set(priority=pri)
        chord(header, app=self.app)(body)
