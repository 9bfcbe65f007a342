"""How a job's failure is recorded: one guard for every job, and the problem documents.

A job is load → stage → save (:mod:`roverpath.jobs.steps`). :func:`guarded` wraps the part that
may fail and sorts what it raised into one of three kinds: the soft time limit
(:data:`TIMED_OUT`; also a block that ends normally after the limit passed, because something
swallowed its exception: :mod:`roverpath.jobs.time_limits`), a request the core refuses
(:data:`INVALID_INPUT`, an :class:`~roverpath.errors.InputError`) or anything else
(:data:`CRASHED`, logged with its traceback). A stop the job asked for
(:class:`~roverpath.errors.StopRequestedError`: its plan is no longer active) is no failure:
the guard notes it and the job stores nothing. Each job says how a failure is recorded: a
whole plan fails with a problem document (:func:`fail_plan_on`), one candidate, sample chunk or
operator path fails on its own and the plan goes on.

The problem documents are RFC 9457's, as a failed plan's ``error`` holds them
(docs/operations.md, "Failure modes").
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from celery.exceptions import SoftTimeLimitExceeded

from roverpath.errors import InputError, StopRequestedError
from roverpath.jobs import time_limits
from roverpath.pipeline.work import WorkBudgetError
from roverpath.store import Store

log = logging.getLogger(__name__)

TIMED_OUT = "timed_out"
INVALID_INPUT = "invalid_input"
CRASHED = "crashed"


@dataclass(frozen=True)
class Failure:
    """What a guarded block raised, and of which kind."""

    kind: str
    exc: BaseException


@dataclass
class Outcome:
    """How a guarded block ended: ``stopped`` on request, or with ``failure``, or neither."""

    stopped: bool = False
    failure: Failure | None = None

    @property
    def ok(self) -> bool:
        return not self.stopped and self.failure is None


Recorder = Callable[[Failure], None]


@contextmanager
def guarded(what: str, record: Recorder | None = None) -> Iterator[Outcome]:
    """Run the block; on a failure note it in the :class:`Outcome` it yields (and call
    ``record`` with it) instead of raising. ``what`` names the job in the log."""
    outcome = Outcome()
    try:
        yield outcome
        time_limits.check()  # the limit passed and something swallowed its exception
    except StopRequestedError:
        log.info("%s stopped (its plan is no longer active)", what)
        outcome.stopped = True
    except SoftTimeLimitExceeded as exc:
        outcome.failure = Failure(TIMED_OUT, exc)
    except InputError as exc:
        outcome.failure = Failure(INVALID_INPUT, exc)
    except Exception as exc:  # one job's crash is recorded, never lost
        log.exception("%s failed", what)
        outcome.failure = Failure(CRASHED, exc)
    if outcome.failure is not None and record is not None:
        record(outcome.failure)


# --- problem documents ------------------------------------------------------------------------
def problem(title: str, status: int, detail: str, slug: str) -> dict[str, Any]:
    """An RFC 9457 problem document, as stored in a failed plan's ``error``."""
    return {
        "type": f"urn:roverpath:problem:{slug}",
        "title": title,
        "status": status,
        "detail": detail,
    }


def input_problem(exc: InputError) -> dict[str, Any]:
    """The problem of a request the core refused (a work budget's figures joined in)."""
    if isinstance(exc, WorkBudgetError):
        return {**problem(exc.title, exc.status, exc.detail, "over-work-budget"), **exc.extra}
    doc = problem(exc.title, exc.status, exc.detail, "invalid-input")
    if exc.field:
        doc["field"] = exc.field
    return doc


def crashed_problem(stage: str, exc: BaseException | None) -> dict[str, Any]:
    what = f"{type(exc).__name__}: {exc}" if exc is not None else "no error reported"
    return problem(
        "Job failed",
        500,
        f"the {stage} job stopped before it finished ({what}); submit the plan again, and "
        "if it fails the same way raise the time limits (docs/operations.md) or report it.",
        "job-failed",
    )


def job_crashed(store: Store, plan_id: str, stage: str, exc: BaseException | None) -> None:
    """A job died without reporting (hard time limit, lost worker): fail the plan, saying so."""
    store.plans.fail(plan_id, crashed_problem(stage, exc))


def fail_plan_on(
    store: Store, plan_id: str, stage: str, timeout: dict[str, Any] | None = None
) -> Recorder:
    """A recorder that fails the whole plan: ``timeout`` (a problem) past the soft time limit,
    the input problem for a refused request, :func:`job_crashed` for anything else (and for
    the time limit when no ``timeout`` is given)."""

    def record(failure: Failure) -> None:
        if failure.kind == INVALID_INPUT and isinstance(failure.exc, InputError):
            store.plans.fail(plan_id, input_problem(failure.exc))
        elif failure.kind == TIMED_OUT and timeout is not None:
            store.plans.fail(plan_id, timeout)
        else:
            job_crashed(store, plan_id, stage, failure.exc)

    return record
