"""Task names and task ids, shared by the API (which sends and revokes) and the workers.

Task ids are derived from the plan id, so the API can revoke a plan's jobs without asking
anyone which ids they got, and a re-sent job keeps its id.
"""

from __future__ import annotations

PLAN_TASK = "roverpath.plan"
SIMULATE_TASK = "roverpath.simulate"
EVALUATE_TASK = "roverpath.evaluate"
MONTE_CARLO_TASK = "roverpath.monte_carlo"
OPERATOR_PATH_TASK = "roverpath.operator_path"
CRASHED_TASK = "roverpath.job_crashed"


def plan_task_id(plan_id: str) -> str:
    return f"{plan_id}-plan"


def simulate_task_id(plan_id: str, label: str) -> str:
    return f"{plan_id}-simulate-{label}"


#: Soil-uncertainty samples driven by one Monte Carlo job (a job is a few seconds of work on the
#: demo; fixed, so the API and every worker agree on the chunks and their task ids).
MC_CHUNK_SAMPLES = 10


def monte_carlo_chunks(samples: int) -> list[tuple[int, int]]:
    """The (start, stop) sample ranges of the Monte Carlo jobs of one candidate."""
    return [(a, min(a + MC_CHUNK_SAMPLES, samples)) for a in range(0, samples, MC_CHUNK_SAMPLES)]


#: Sensitivity design rows run by one job. A sensitivity chunk goes through the Monte Carlo
#: machinery (task, task id, lease, store, reaper) under the candidate label with this prefix:
#: design row ``i`` of candidate ``A`` is "sample" ``i`` of ``sensitivity.A``.
SENSITIVITY_CHUNK_RUNS = 32
SENSITIVITY_PREFIX = "sensitivity."


def sensitivity_chunks(runs: int) -> list[tuple[int, int]]:
    """The (start, stop) design-row ranges of the sensitivity jobs of one candidate."""
    step = SENSITIVITY_CHUNK_RUNS
    return [(a, min(a + step, runs)) for a in range(0, runs, step)]


def sensitivity_label(label: str) -> str:
    """The Monte Carlo label a candidate's sensitivity chunks run and are stored under."""
    return SENSITIVITY_PREFIX + label


def monte_carlo_task_id(plan_id: str, label: str, start: int) -> str:
    return f"{plan_id}-mc-{label}-{start}"


def operator_path_task_id(plan_id: str, path_id: str) -> str:
    return f"{plan_id}-{path_id}"


def evaluate_task_id(plan_id: str) -> str:
    return f"{plan_id}-evaluate"


def plan_task_ids(
    plan_id: str, labels: list[str], samples: int = 0, sensitivity_runs: int = 0
) -> list[str]:
    return [
        plan_task_id(plan_id),
        *(simulate_task_id(plan_id, label) for label in labels),
        *(
            monte_carlo_task_id(plan_id, label, start)
            for label in labels
            for start, _ in monte_carlo_chunks(samples)
        ),
        *(
            monte_carlo_task_id(plan_id, sensitivity_label(label), start)
            for label in labels
            for start, _ in sensitivity_chunks(sensitivity_runs)
        ),
        evaluate_task_id(plan_id),
    ]
