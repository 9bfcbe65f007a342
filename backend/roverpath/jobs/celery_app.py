"""The Celery application: Redis as broker and result store, settings from the environment.

Start a worker with ``roverpath worker`` or ``celery -A roverpath.jobs.celery_app:app worker``.

Delivery: tasks acknowledge late (after they ran) and are re-queued when their worker process
dies, so a killed worker's job runs again elsewhere; the steps are idempotent for that reason
(:mod:`roverpath.jobs.steps`). Each worker process takes one task at a time (prefetch 1), since
jobs are long and uneven. The Redis visibility timeout is longer than the longest hard time
limit, so a job still running is never handed to a second worker.

Redis outages: every connection has bounded connect and socket timeouts (the API's publish
gives up after a few seconds and answers 503); a worker reconnects to the broker for as long as
it takes (no retry limit) and its store rides out ``redis_outage_tolerance_s``. The worker's main
process also runs the heartbeat and the reaper (:mod:`roverpath.jobs.reaper`).
"""

from __future__ import annotations

import logging
import os
from typing import Any

from celery import Celery
from celery.signals import worker_process_init, worker_ready, worker_shutdown

from roverpath.settings import Settings, get_settings

TASK_MODULE = "roverpath.jobs.tasks"


def create_celery_app(settings: Settings) -> Celery:
    app = Celery(
        "roverpath", broker=settings.redis_url, backend=settings.redis_url, include=[TASK_MODULE]
    )
    app.conf.update(
        task_default_queue=settings.queue,
        task_serializer="json",
        result_serializer="json",
        accept_content=["json"],
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        task_track_started=True,
        result_expires=24 * 3600,
        broker_connection_retry_on_startup=True,
        broker_connection_retry=True,
        broker_connection_max_retries=None,  # a worker waits for Redis as long as it is away
        broker_connection_timeout=settings.redis_connect_timeout_s,
        broker_transport_options={
            "visibility_timeout": int(2 * settings.longest_time_limit_s + 60),
            "socket_connect_timeout": settings.redis_connect_timeout_s,
            "socket_timeout": settings.redis_socket_timeout_s,
            "retry_on_timeout": True,
            # one list per message priority, 0 (taken first) to 9: roverpath.jobs.fairness
            "priority_steps": list(range(10)),
        },
        # publishing (the API sending a plan): a few quick tries, then the error (→ 503)
        task_publish_retry_policy={
            "max_retries": 2,
            "interval_start": 0.2,
            "interval_step": 0.5,
            "interval_max": 1.0,
        },
        redis_socket_connect_timeout=settings.redis_connect_timeout_s,
        redis_socket_timeout=settings.redis_socket_timeout_s,
        redis_retry_on_timeout=True,
        result_backend_always_retry=True,
        result_backend_max_retries=max(3, int(settings.redis_outage_tolerance_s)),
        result_backend_transport_options={
            "retry_policy": {"timeout": max(5.0, settings.redis_outage_tolerance_s)}
        },
        worker_hijack_root_logger=False,
        # task events (received, started, succeeded, failed), so Flower and `celery events`
        # can follow the workers; sent-events for the time a job waited in the queue
        worker_send_task_events=True,
        task_send_sent_event=True,
        # the store, not Celery's result backend, keeps results: don't keep return values long
        task_ignore_result=False,
    )
    return app


app = create_celery_app(get_settings())
celery_app = app

# each job's soft time limit, noted before anything else runs in it (roverpath.jobs.time_limits),
# then the workers' log set-up and each job's ids and duration (Celery signals, in this order)
import roverpath.jobs.time_limits  # noqa: E402, I001
import roverpath.jobs.observe  # noqa: E402,F401

_reaper: Any = None
_leases: Any = None


def _active_jobs() -> list[tuple[str, Any, int | None]]:
    """(task name, args, pool pid) of each job this worker's pool runs now."""
    from celery.worker import state

    return [(r.name, r.args, r.worker_pid) for r in list(state.active_requests)]


@worker_ready.connect
def _start_heartbeat(sender: Any = None, **_: Any) -> None:
    global _reaper, _leases
    from roverpath.jobs.context import get_store
    from roverpath.jobs.dispatch import CeleryJobQueue
    from roverpath.jobs.heartbeat import start_heartbeat
    from roverpath.jobs.lease import LeaseKeeper
    from roverpath.jobs.reaper import Reaper, ReaperThread

    start_heartbeat(getattr(sender, "hostname", None) or "worker")
    settings = get_settings()
    _leases = LeaseKeeper(get_store, _active_jobs, settings.worker_heartbeat_s)
    _leases.start()
    _reaper = ReaperThread(
        lambda: Reaper(get_store(), CeleryJobQueue(app), settings), settings.reaper_interval_s
    )
    _reaper.start()


@worker_shutdown.connect
def _stop_heartbeat(sender: Any = None, **_: Any) -> None:
    from roverpath.jobs.heartbeat import stop_heartbeat

    if _reaper is not None:
        _reaper.stop()
    if _leases is not None:
        _leases.stop()
    stop_heartbeat()


@worker_process_init.connect
def _lower_priority(**_: Any) -> None:
    # each pool process that runs jobs: below the API's priority where both share a machine
    from roverpath.jobs.priority import lower_job_priority

    settings = get_settings()
    applied = lower_job_priority(settings.worker_cpu_policy, settings.worker_nice)
    logging.getLogger(__name__).info("job process %d runs under %s", os.getpid(), applied)
