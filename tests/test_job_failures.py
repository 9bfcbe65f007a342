"""The one failure guard of the jobs (roverpath.jobs.failures) and the soft time limit it holds
(roverpath.jobs.time_limits), without Redis or Celery running."""

from __future__ import annotations

import os
import signal
import time
from typing import Any

import pytest
from celery.exceptions import SoftTimeLimitExceeded

from roverpath.errors import InputError, StopRequestedError
from roverpath.jobs import time_limits
from roverpath.jobs.failures import (
    CRASHED,
    INVALID_INPUT,
    TIMED_OUT,
    Failure,
    fail_plan_on,
    guarded,
)
from roverpath.jobs.stopping import stop_when_inactive
from roverpath.pipeline.work import WorkBudgetError


class FailingPlans:
    """Records the problems a recorder stores (the store's plans repository)."""

    def __init__(self) -> None:
        self.failed: list[tuple[str, dict[str, Any]]] = []

    def fail(self, plan_id: str, error: dict[str, Any]) -> bool:
        self.failed.append((plan_id, error))
        return True


class FailingStore:
    def __init__(self) -> None:
        self.plans = FailingPlans()
        self.failed = self.plans.failed


@pytest.mark.parametrize(
    ("exc", "kind"),
    [
        (SoftTimeLimitExceeded(), TIMED_OUT),
        (InputError("bad soil", field="soil"), INVALID_INPUT),
        (ZeroDivisionError("division by zero"), CRASHED),
    ],
)
def test_each_failure_is_sorted_and_recorded_once(exc: BaseException, kind: str) -> None:
    seen: list[Failure] = []
    with guarded("test job", seen.append) as outcome:
        raise exc
    assert not outcome.ok and not outcome.stopped
    assert outcome.failure is not None and outcome.failure.kind == kind
    assert seen == [outcome.failure] and seen[0].exc is exc


def test_a_requested_stop_is_no_failure_and_a_clean_block_is_ok() -> None:
    seen: list[Failure] = []
    with guarded("test job", seen.append) as stopped:
        raise StopRequestedError
    assert stopped.stopped and stopped.failure is None and not seen
    with guarded("test job", seen.append) as fine:
        pass
    assert fine.ok and not seen


def test_a_plan_recorder_writes_the_problem_of_each_kind() -> None:
    store = FailingStore()
    timeout = {"type": "urn:roverpath:problem:planning-timeout"}
    record = fail_plan_on(store, "p1", "planning", timeout)  # type: ignore[arg-type]
    record(Failure(TIMED_OUT, SoftTimeLimitExceeded()))
    record(Failure(INVALID_INPUT, InputError("the soil is unknown.", field="soil")))
    budget = WorkBudgetError("too much", budget="ROVERPATH_MAX_PLAN_STEPS", limit=1, requested=2)
    record(Failure(INVALID_INPUT, budget))
    record(Failure(CRASHED, ZeroDivisionError("division by zero")))
    docs = [doc for _, doc in store.failed]
    assert docs[0] is timeout
    assert docs[1]["type"] == "urn:roverpath:problem:invalid-input"
    assert docs[1]["field"] == "soil" and docs[1]["detail"] == "the soil is unknown."
    assert docs[2]["type"] == "urn:roverpath:problem:over-work-budget"
    assert docs[2]["budget"] == "ROVERPATH_MAX_PLAN_STEPS" and docs[2]["requested"] == 2
    assert docs[3]["type"] == "urn:roverpath:problem:job-failed"
    assert "the planning job stopped" in docs[3]["detail"]
    assert "ZeroDivisionError: division by zero" in docs[3]["detail"]


def test_without_a_timeout_problem_a_timeout_is_a_crash() -> None:
    store = FailingStore()
    fail_plan_on(store, "p1", "evaluation")(Failure(TIMED_OUT, SoftTimeLimitExceeded()))  # type: ignore[arg-type]
    ((_, doc),) = store.failed
    assert doc["type"] == "urn:roverpath:problem:job-failed"
    assert "the evaluation job stopped" in doc["detail"]


@pytest.fixture
def armed_soft_limit() -> Any:
    """The soft-limit handler installed as a job start installs it; the previous one restored."""
    previous = signal.getsignal(signal.SIGUSR1)
    time_limits.arm()
    yield
    time_limits.arm()  # clear the note for the tests after this one
    signal.signal(signal.SIGUSR1, previous)


def _soft_limit_swallowed() -> None:
    """The pool's SIGUSR1 arriving inside code that catches every Exception."""
    try:
        os.kill(os.getpid(), signal.SIGUSR1)
        time.sleep(0.05)  # the handler runs at the next bytecode: here, inside the try
    except Exception:
        pass


def test_a_soft_limit_whose_exception_was_swallowed_still_times_the_job_out(
    armed_soft_limit: Any,
) -> None:
    recorded: list[Failure] = []
    with guarded("job", recorded.append) as outcome:
        _soft_limit_swallowed()
        finished = True  # the block ran to its end, as if no limit had passed
    assert finished
    assert outcome.failure is not None and outcome.failure.kind == TIMED_OUT
    assert [f.kind for f in recorded] == [TIMED_OUT]


def test_after_a_swallowed_soft_limit_the_next_stop_check_raises(armed_soft_limit: Any) -> None:
    should_stop = stop_when_inactive(object(), "p", period_s=3600.0, clock=lambda: 0.0)
    _soft_limit_swallowed()
    assert time_limits.passed()
    with pytest.raises(SoftTimeLimitExceeded):
        should_stop()


def test_a_new_job_starts_with_the_note_cleared(armed_soft_limit: Any) -> None:
    _soft_limit_swallowed()
    assert time_limits.passed()
    time_limits.arm()
    assert not time_limits.passed()
    with guarded("next job") as outcome:
        pass
    assert outcome.ok
