"""How the processes that run jobs give way to the API where both share a machine.

A job is minutes of CPU that nobody waits on interactively; a status read is a millisecond
that a client waits on. On one machine (``make run``, or the compose file on one host) both
want the same cores, and niceness alone does not keep reads fast: Linux's scheduler (EEVDF
since 6.6) lets a running job finish its slice before a woken API process gets the core, so
with two busy workers a read waits behind them (``python -m bench.bench_service
--status-stored``: 2 API processes, 1563 reads/s, p99 236 ms with workers at niceness 10,
against 3641/s, p99 38 ms with the cores free).

``ROVERPATH_WORKER_CPU_POLICY`` says what each pool process does when it starts:

``idle`` (the default)
    ``SCHED_IDLE``: the process runs only on CPU that no normal process wants, and a woken
    normal process (the API, Redis, the worker's own main process with its heartbeat and
    leases) takes the core at once. Workers then run at full speed whenever requests leave the
    cores free, which is nearly always; a sustained flood of requests slows jobs down (the
    per-key rate limits bound what one key can send), and a job's time limits count wall time,
    so a machine kept busy by other normal-priority work makes jobs time out sooner.
``batch``
    ``SCHED_BATCH`` at ``ROVERPATH_WORKER_NICE``: no wakeup preemption by the job, a share
    of the CPU by niceness.
``normal``
    the ordinary policy at ``ROVERPATH_WORKER_NICE`` (0: the API's own priority). For a worker
    on a machine of its own any policy runs as fast; ``normal`` is what a machine with other
    normal-priority work of its own should use.

Where the policy cannot be set (not Linux, or refused), the process keeps the ordinary policy
at its niceness and says so in the log.
"""

from __future__ import annotations

import logging
import os
from typing import Literal

CpuPolicy = Literal["idle", "batch", "normal"]

log = logging.getLogger(__name__)


def _scheduler_of(policy: CpuPolicy) -> int | None:
    """The ``os.SCHED_*`` constant of ``policy`` (None: the ordinary one)."""
    if policy == "idle":
        return getattr(os, "SCHED_IDLE", None)
    if policy == "batch":
        return getattr(os, "SCHED_BATCH", None)
    return None


def lower_job_priority(policy: CpuPolicy, nice: int) -> str:
    """Put the calling process under ``policy`` and raise its niceness by ``nice``.

    Returns what was applied, in words, for the log (e.g. ``"SCHED_IDLE, nice 10"``)."""
    if nice:
        os.nice(nice)
    niceness = os.nice(0)
    if policy == "normal":
        return f"SCHED_OTHER, nice {niceness}"
    scheduler = _scheduler_of(policy)
    name = f"SCHED_{policy.upper()}"
    if scheduler is None or not hasattr(os, "sched_setscheduler"):
        log.warning("CPU policy %s is not available; jobs run at nice %d", policy, niceness)
        return f"SCHED_OTHER, nice {niceness} ({name} not available)"
    try:
        os.sched_setscheduler(0, scheduler, os.sched_param(0))
    except OSError as exc:
        log.warning("CPU policy %s refused (%s); jobs run at nice %d", policy, exc, niceness)
        return f"SCHED_OTHER, nice {niceness} ({name} refused)"
    return f"{name}, nice {niceness}"
