"""How a running job learns that its plan was cancelled: a ``should_stop`` for the core.

The science core takes a plain ``should_stop: Callable[[], bool]`` and asks it between slices
of its compiled loops (the simulation every few thousand steps, the planner's sweep between
two searches); it knows nothing of Redis. :func:`stop_when_inactive` makes that callable for a
job: it reads the plan's status (one HGET) at most every ``period_s`` and answers True once the
plan has left the active statuses (cancelled, failed or gone), so the job stops within about
``period_s`` plus one slice. The revoke that a cancel sends terminates the jobs running at that
moment as well; this is what stops the ones it misses (a worker that did not hear the
broadcast, a job redelivered after it).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

import redis

from roverpath.jobs import time_limits
from roverpath.store.records import TERMINAL_STATUSES
from roverpath.store.work import plan_status

log = logging.getLogger(__name__)


def stop_when_inactive(
    store: Any, plan_id: str, period_s: float, *, clock: Callable[[], float] = time.monotonic
) -> Callable[[], bool]:
    """A ``should_stop`` that turns True once the plan is no longer active."""
    last = -float("inf")
    stopped = False

    def should_stop() -> bool:
        nonlocal last, stopped
        time_limits.check()  # past the soft time limit: raise again, whatever swallowed it
        if stopped:
            return True
        now = clock()
        if now - last < period_s:
            return False
        last = now
        try:
            status = plan_status(store, plan_id)
        except redis.RedisError as exc:  # Redis away for a moment: keep going, ask again
            log.warning("plan %s: cannot read whether to stop: %s", plan_id, exc)
            return False
        stopped = status is None or status in TERMINAL_STATUSES
        if stopped:
            log.info("plan %s is %s: stopping its job", plan_id, status or "gone")
        return stopped

    return should_stop
