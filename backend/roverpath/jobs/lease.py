"""A running job's lease: how the reaper tells a job that runs from one that died.

While a job runs, a daemon thread in its process re-takes ``P:plan:{pid}:lease:{job}`` every
``worker_heartbeat_s`` with a lifetime of three periods and notes the time in
``P:plan:{pid}:jobs``. A job that ends (whatever its outcome) drops both. A process killed
outright (SIGKILL, out of memory, the machine gone) drops nothing: its lease runs out within three
periods while its entry stays, which is what :mod:`roverpath.jobs.reaper` looks for.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import threading
from collections.abc import Iterator

import redis

from roverpath.store import Store

log = logging.getLogger(__name__)


@contextlib.contextmanager
def holding_lease(store: Store, plan_id: str, job: str, period_s: float) -> Iterator[None]:
    info = {"job": job, "pid": os.getpid(), "host": socket.gethostname()}
    ttl_s = 3 * period_s
    stop = threading.Event()

    def renew() -> None:
        while not stop.wait(period_s):
            try:
                store.job_alive(plan_id, job, ttl_s, info)
            except redis.RedisError as exc:  # Redis away for a moment: next period
                log.warning("plan %s: lease of %s not renewed: %s", plan_id, job, exc)

    try:
        store.job_alive(plan_id, job, ttl_s, info)
    except redis.RedisError as exc:
        log.warning("plan %s: lease of %s not taken: %s", plan_id, job, exc)
    thread = threading.Thread(target=renew, name=f"roverpath-lease-{job}", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=2.0)
        with contextlib.suppress(redis.RedisError):
            store.job_finished(plan_id, job)
