"""Which job a running task is, for the worker's lease keeper (roverpath.jobs.lease.job_of)."""

from __future__ import annotations

import pytest

from roverpath.jobs.lease import job_of, monte_carlo_job
from roverpath.jobs.names import (
    EVALUATE_TASK,
    MONTE_CARLO_TASK,
    OPERATOR_PATH_TASK,
    PLAN_TASK,
    SIMULATE_TASK,
)

PID = "0123456789abcdef0123456789abcdef"


@pytest.mark.parametrize(
    ("task", "args", "job"),
    [
        (PLAN_TASK, (PID,), "plan"),
        (SIMULATE_TASK, (PID, "B"), "simulate-B"),
        (EVALUATE_TASK, (PID,), "evaluate"),
        (MONTE_CARLO_TASK, (PID, "C", 20, 30), "mc-C-20"),
    ],
)
def test_every_plan_job_is_known_to_the_lease_keeper(task: str, args: tuple, job: str) -> None:
    assert job_of(task, args) == (PID, job)


def test_monte_carlo_leases_are_renewed_under_the_name_the_task_takes() -> None:
    # a fixed bug: the keeper did not know Monte Carlo jobs, so their leases ran out while
    # they ran and the reaper took them for lost
    assert job_of(MONTE_CARLO_TASK, [PID, "A", "10", "20"]) == (PID, monte_carlo_job("A", 10))


def test_other_tasks_and_bad_arguments_are_not_plan_jobs() -> None:
    assert job_of(OPERATOR_PATH_TASK, (PID, "op-1")) is None  # written whatever the plan status
    assert job_of("celery.chord_unlock", ()) is None
    assert job_of(SIMULATE_TASK, ()) is None
    assert job_of(MONTE_CARLO_TASK, (PID, "A", "x")) is None
