"""The soft time limit, held even where a library swallows the exception that carries it.

Celery's prefork pool signals a job past its soft time limit (SIGUSR1), and the handler raises
:class:`~celery.exceptions.SoftTimeLimitExceeded` wherever the job's main thread happens to be.
Code that catches every ``Exception`` — a logging handler's ``emit``, a best-effort read in a
signal receiver, a library's fallback — can swallow it there, and the job then runs on to the
end as if no limit had passed. So the handler also notes that the limit passed:
:func:`check` raises again at the next point that asks (every ``should_stop`` of
:mod:`roverpath.jobs.stopping`, and each job before it saves), and the guard of
:mod:`roverpath.jobs.failures` records a time-out for a block that ended normally after the
limit. :func:`arm` installs the handler and clears the note at the start of every job.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType
from typing import Any

from celery.exceptions import SoftTimeLimitExceeded
from celery.signals import task_prerun

_SIGNAL = getattr(signal, "SIGUSR1", None)
_passed = False


def _on_soft_limit(signum: int, frame: FrameType | None) -> None:
    global _passed
    _passed = True
    raise SoftTimeLimitExceeded()


def arm() -> None:
    """Clear the note and install the noting handler (in the process's main thread only: a
    thread pool's jobs get no signal, and their limits are not enforced there anyway)."""
    global _passed
    _passed = False
    if _SIGNAL is not None and threading.current_thread() is threading.main_thread():
        signal.signal(_SIGNAL, _on_soft_limit)


def passed() -> bool:
    """Whether the running job's soft time limit has passed."""
    return _passed


def check() -> None:
    """Raise :class:`SoftTimeLimitExceeded` if the running job's soft time limit has passed."""
    if _passed:
        raise SoftTimeLimitExceeded("the soft time limit passed earlier in this job")


@task_prerun.connect
def _arm_for_job(**_: Any) -> None:
    arm()
