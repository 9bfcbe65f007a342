"""How the API hands work to the workers: send a plan job, revoke a plan's jobs.

The API never imports the task functions: it sends tasks by name through the Celery app, so
the API process does not load what only the workers need.
"""

from __future__ import annotations

from typing import Protocol

from celery import Celery, signature

from roverpath.jobs.names import (
    CRASHED_TASK,
    OPERATOR_PATH_TASK,
    PLAN_TASK,
    operator_path_task_id,
    plan_task_id,
    plan_task_ids,
)


class JobQueue(Protocol):
    def submit_plan(self, plan_id: str) -> None: ...

    def revoke_plan(self, plan_id: str, labels: list[str], samples: int = 0) -> None: ...

    def submit_operator_path(self, plan_id: str, path_id: str) -> None: ...


class CeleryJobQueue:
    def __init__(self, app: Celery) -> None:
        self.app = app

    def submit_plan(self, plan_id: str) -> None:
        self.app.send_task(
            PLAN_TASK,
            args=(plan_id,),
            task_id=plan_task_id(plan_id),
            link_error=signature(CRASHED_TASK, args=(plan_id, "planning"), app=self.app),
        )

    def submit_operator_path(self, plan_id: str, path_id: str) -> None:
        self.app.send_task(
            OPERATOR_PATH_TASK,
            args=(plan_id, path_id),
            task_id=operator_path_task_id(plan_id, path_id),
        )

    def revoke_plan(self, plan_id: str, labels: list[str], samples: int = 0) -> None:
        # terminate: a job already running is stopped (its process is replaced), not only the
        # queued ones; the plan's record is already "cancelled", so nothing it might still
        # write would land
        self.app.control.revoke(
            plan_task_ids(plan_id, labels, samples), terminate=True, signal="SIGTERM"
        )
