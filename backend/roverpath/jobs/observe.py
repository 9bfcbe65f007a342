"""What a worker tells its operators: its log set-up, and each job's ids, log lines and duration.

Connected to Celery's signals when the Celery app is imported:

- ``setup_logging``: the worker's logging is roverpath's (:func:`roverpath.observability.logs.
  configure_logging` with ``component="worker"``; the level from ``--loglevel``), not Celery's.
- ``task_prerun`` / ``task_postrun``: around each job of a plan, its plan id and the request id
  that created the plan (stored with the plan) are set for every log line the job writes; the
  job's duration goes into the store's stage histogram (:mod:`roverpath.store.metrics`), which
  ``/metrics`` of any API process reports.
"""

from __future__ import annotations

import logging
import time
from contextvars import Token
from typing import Any

from celery.signals import setup_logging, task_postrun, task_prerun

from roverpath.jobs.context import get_store
from roverpath.jobs.names import (
    EVALUATE_TASK,
    MONTE_CARLO_TASK,
    OPERATOR_PATH_TASK,
    PLAN_TASK,
    SIMULATE_TASK,
)
from roverpath.observability.context import plan_id_var, request_id_var
from roverpath.observability.logs import configure_logging

log = logging.getLogger("roverpath.jobs")

#: task name → the stage its duration counts under
STAGE_OF_TASK = {
    PLAN_TASK: "planning",
    SIMULATE_TASK: "simulation",
    MONTE_CARLO_TASK: "monte_carlo",
    OPERATOR_PATH_TASK: "operator_path",
    EVALUATE_TASK: "evaluation",
}

#: task id → (started, plan-id token, request-id token) of the jobs this process runs
_running: dict[str, tuple[float, Token[str | None], Token[str | None]]] = {}


@setup_logging.connect
def _configure(loglevel: Any = None, **_: Any) -> None:
    configure_logging("worker")
    if loglevel:
        logging.getLogger().setLevel(loglevel if isinstance(loglevel, int) else str(loglevel))


@task_prerun.connect
def _job_started(task_id: str = "", task: Any = None, args: Any = None, **_: Any) -> None:
    stage = STAGE_OF_TASK.get(getattr(task, "name", ""))
    if stage is None or not args:
        return
    plan_id = str(args[0])
    try:
        request_id = get_store().plans.request_id(plan_id)
    except Exception:  # the ids are for the log: never let reading them stop the job
        request_id = ""
    _running[task_id] = (
        time.perf_counter(),
        plan_id_var.set(plan_id),
        request_id_var.set(request_id or None),
    )
    log.info("%s job started (%s)", stage, ", ".join(str(a) for a in args[1:]) or "whole plan")


@task_postrun.connect
def _job_finished(task_id: str = "", task: Any = None, state: Any = None, **_: Any) -> None:
    entry = _running.pop(task_id, None)
    if entry is None:
        return
    started, plan_token, request_token = entry
    stage = STAGE_OF_TASK[task.name]
    elapsed_s = time.perf_counter() - started
    log.info("%s job ended (%s) after %.2f s", stage, state, elapsed_s)
    try:
        get_store().metrics.record_stage(stage, elapsed_s)
    except Exception as exc:  # a figure lost, not the job
        log.warning("%s job: its duration was not recorded (%s)", stage, exc)
    finally:
        request_id_var.reset(request_token)
        plan_id_var.reset(plan_token)
