"""How the processes that run jobs give way to the API where both share a machine.

A job is minutes of CPU that nobody waits on interactively; a status read is a millisecond
that a client waits on. On one machine (``make run``, or the compose file on one host) both
want the same cores, and a moderate niceness does not keep reads fast (``normal`` below).

``ROVERPATH_WORKER_CPU_POLICY`` says what each pool process does when it starts, at the niceness
``ROVERPATH_WORKER_NICE`` (19 by default, the lowest):

``batch`` (the default)
    ``SCHED_BATCH``: the job never preempts a woken process, and at niceness 19 it weighs 15
    against a normal process's 1024, so a woken API process takes the core at once. Measured
    (2 API processes, two CPU-bound stand-ins for the workers, 2026-12-17): 3052–3775 reads/s,
    p99 24–31 ms, as with the cores free. Against other CPU-bound normal work the job still
    gets its share of about 1.4 % of a core, so it slows down but is never stopped.
``idle``
    ``SCHED_IDLE``: the job runs only on CPU that no other process wants (3199–3236 reads/s,
    p99 31–34 ms in the same measurement). Against other CPU-bound normal work it weighs 3
    against 1024, which all but stops it until its time limits (wall time) end it: the test
    suite's worker jobs timed out that way on a machine where other simulations held both
    cores.
``normal``
    the ordinary policy at the niceness (0: the API's own priority). At niceness 10, before the
    status read's lean Redis call, that was 1563 reads/s, p99 236 ms against 3641/s, p99 38 ms
    with the cores free: Linux's scheduler (EEVDF since 6.6) let a running job finish its slice
    before a woken API process got the core.

A worker on a machine of its own runs as fast under any of them. A sustained flood of requests
slows jobs down under ``batch`` and ``idle`` (the per-key rate limits bound what one key can
send), and a job's time limits count wall time.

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

    Returns what was applied, in words, for the log (e.g. ``"SCHED_BATCH, nice 19"``)."""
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
