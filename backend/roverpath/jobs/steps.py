"""What each job does, apart from Celery: load from the store, run a stage, save what it gave.

The Celery tasks in :mod:`roverpath.jobs.tasks` are thin wrappers around these functions; the
stages are :mod:`roverpath.pipeline.stages`, the request is read by
:func:`roverpath.pipeline.inputs.planning_inputs` and the result document is built by
:func:`roverpath.pipeline.result.result_document`, exactly as ``roverpath plan`` does in one
process. Every step is idempotent: it starts by reading the plan, does nothing when the plan is
finished or cancelled (a redelivered or late job), and skips work whose result is already
stored. Every write is conditional on the plan still being active
(:mod:`roverpath.store.plans`).

Failures go through one guard (:func:`roverpath.jobs.failures.guarded`): planning and
evaluation fail the plan with a problem document; a candidate's run, a chunk of soil samples or
an operator path fails on its own and the plan goes on.

Stopping: the planning, simulation and Monte Carlo steps take a ``should_stop`` (see
:mod:`roverpath.jobs.stopping`); when it turns True the core raises
:class:`~roverpath.errors.StopRequestedError` and the step returns None having stored nothing (its
plan is no longer active, so nothing would be stored anyway).

Progress: ``planning`` runs from 0.05 to 0.30 of the plan, ``simulating`` from 0.30 to 0.95 in
equal shares per candidate, ``evaluating`` to 1.0.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from roverpath.dynamics import RunResult
from roverpath.errors import InputError
from roverpath.evaluation.uncertainty import summarise_samples
from roverpath.jobs import time_limits
from roverpath.jobs.failures import (
    CRASHED,
    TIMED_OUT,
    Failure,
    fail_plan_on,
    guarded,
    job_crashed,
    problem,
)
from roverpath.jobs.names import (
    SENSITIVITY_PREFIX,
    monte_carlo_chunks,
    sensitivity_chunks,
    sensitivity_label,
)
from roverpath.pipeline import stages, work
from roverpath.pipeline.corridor import Corridor, corridor_windows, margin_m
from roverpath.pipeline.inputs import PlanningInputs, candidate_path, planning_inputs
from roverpath.pipeline.result import (
    MISSING_SIMULATION,
    planning_document,
    recommend_blocks,
    result_document,
    simulation_settings,
)
from roverpath.pipeline.sensitivity import sensitivity_block, sensitivity_candidate
from roverpath.store import Store
from roverpath.store.records import (
    CANDIDATE_FAILED,
    CANDIDATE_PENDING,
    CANDIDATE_QUEUED,
    CANDIDATE_RUNNING,
    PLANNING,
    PLANNING_DONE_FRACTION,
    RUN_OUTCOMES,
    SIMULATING,
    SIMULATION_DONE_FRACTION,
    PlanRecord,
)
from roverpath.terrain.model import Terrain
from roverpath.terrain.soil_map import SoilMap

__all__ = [
    "job_crashed",
    "monte_carlo_jobs",
    "problem",
    "run_evaluation",
    "run_monte_carlo",
    "run_operator_path",
    "run_planning",
    "run_simulation",
]

log = logging.getLogger(__name__)
R = TypeVar("R")

#: The simulate stage on a candidate's JSON (:func:`roverpath.pipeline.stages.simulate_candidate`)
Simulator = Callable[..., dict[str, Any]]
#: A Monte Carlo chunk (:func:`roverpath.pipeline.stages.monte_carlo_candidate`)
MonteCarloRunner = Callable[..., list[dict[str, Any]]]
#: An operator path (:func:`roverpath.pipeline.stages.evaluate_operator_path`)
OperatorPathRunner = Callable[..., dict[str, Any]]
StopCheck = Callable[[], bool]


@dataclass(frozen=True)
class PlanJob:
    """A job's plan: its record and its request read into typed inputs (once per job)."""

    record: PlanRecord
    inputs: PlanningInputs


def load_plan(store: Store, plan_id: str, *, finished_too: bool = False) -> PlanJob | None:
    """The plan of a job, None when it is gone or (unless ``finished_too``) no longer active
    (a late or redelivered job then does nothing)."""
    record = store.plans.get(plan_id)
    if record is None or (record.terminal and not finished_too):
        return None
    return PlanJob(record, planning_inputs(record.request))


class SoilMapGoneError(InputError):
    status = 410
    title = "Soil map gone"


def load_soil_map(store: Store, terrain_id: str, inputs: PlanningInputs) -> SoilMap | None:
    """The plan's soil map (None when it names none); SoilMapGoneError when it expired."""
    if inputs.soil_map_id is None:
        return None
    soil_map = store.terrains.load_soil_map(terrain_id, inputs.soil_map_id)
    if soil_map is None:
        raise SoilMapGoneError(
            f"the soil map {inputs.soil_map_id} expired or was removed before the job ran; "
            "store it again and submit a new plan.",
            field="soil_map_id",
        )
    return soil_map


def _candidate(store: Store, plan_id: str, label: str) -> dict[str, Any] | None:
    """Candidate ``label`` as the stored planning result holds it."""
    planning = store.plans.get_planning(plan_id)
    return next(
        (c for c in (planning or {}).get("candidates", []) if c.get("label") == label), None
    )


def _soil_map_extra(
    store: Store, record: PlanRecord, inputs: PlanningInputs, should_stop: StopCheck | None
) -> dict[str, Any]:
    """The keyword arguments a stage gets beside the plan's inputs: its soil map, its stop."""
    extra: dict[str, Any] = {}
    soil_map = load_soil_map(store, record.terrain_id, inputs)
    if soil_map is not None:
        extra["soil_map"] = soil_map
    if should_stop is not None:
        extra["should_stop"] = should_stop
    return extra


# --- planning ---------------------------------------------------------------------------------
def planning_timeout(limit_s: float) -> dict[str, Any]:
    """The problem of a planning job stopped at its soft time limit of ``limit_s``."""
    return problem(
        "Planning timed out",
        504,
        f"planning ran past its {limit_s:g} s limit (ROVERPATH_PLAN_SOFT_TIME_LIMIT_S); use a "
        "smaller or coarser DEM, a coarser sweep (planner.w_l_step) or raise the limit.",
        "planning-timeout",
    )


def run_planning(
    store: Store,
    plan_id: str,
    *,
    budget: work.WorkBudget | None = None,
    should_stop: StopCheck | None = None,
    soft_time_limit_s: float | None = None,
) -> list[str] | None:
    """Plan the candidates; the labels still to simulate, or None when there is nothing to do.

    An empty list means the plan has no candidate (no path) and goes straight to evaluation.
    With ``budget``, a plan whose planned candidates need more work than it allows fails
    (the same 422 problem a submit over the budget gets) before any run is queued. Any failure
    fails the plan (:func:`roverpath.jobs.failures.fail_plan_on`; past the soft time limit, a
    ``planning-timeout`` problem naming ``soft_time_limit_s``).
    """
    timeout = planning_timeout(soft_time_limit_s) if soft_time_limit_s is not None else None
    record_failure = fail_plan_on(store, plan_id, "planning", timeout)
    with guarded(f"plan {plan_id}: planning", record_failure) as outcome:
        labels = _plan(store, plan_id, budget, should_stop)
    return labels if outcome.ok else None


def _plan(
    store: Store, plan_id: str, budget: work.WorkBudget | None, should_stop: StopCheck | None
) -> list[str] | None:
    # load
    job = load_plan(store, plan_id)
    if job is None:
        log.info("plan %s: nothing to do (finished, cancelled or gone)", plan_id)
        return None
    record, inputs = job.record, job.inputs
    if store.plans.get_planning(plan_id) is not None:  # redelivered after planning: carry on there
        return [lb for lb, st in record.candidates.items() if st in CANDIDATE_PENDING]
    store.plans.update_progress(
        plan_id, status=PLANNING, stage="planning", fraction=0.05, message="planning candidates"
    )
    terrain = store.terrains.load(record.terrain_id)
    if terrain is None:
        store.plans.fail(
            plan_id,
            problem(
                "Terrain gone",
                410,
                f"the terrain {record.terrain_id} expired or was removed before the plan ran; "
                "upload it again and submit a new plan.",
                "terrain-gone",
            ),
        )
        return None
    soil_map = load_soil_map(store, record.terrain_id, inputs)
    if soil_map is not None:  # an auto threshold follows the soils the map uses
        inputs = inputs.on_soils(soil_map.soils_in_use)
    params = inputs.dynamics_params()
    # stage
    result = stages.plan(
        terrain,
        inputs.start_m,
        inputs.goal_m,
        inputs.rover,
        inputs.spec,
        params,
        soil_map=soil_map,
        should_stop=should_stop,
    )
    if budget is not None:
        lengths = [c.length_m for c in result.candidates]
        runs = inputs.samples + inputs.sensitivity_runs
        work.check(work.planned(params, lengths, runs), budget, params)
    time_limits.check()  # nothing is saved past the soft time limit
    # save
    labels = [c.label for c in result.candidates]
    message = (
        f"{len(labels)} candidates planned; simulating them"
        if labels
        else "no candidate path; evaluating"
    )
    saved = store.plans.save_planning(
        plan_id,
        planning_document(result, inputs.max_inclination_dict()),
        status=SIMULATING,
        stage="simulating" if labels else "evaluating",
        fraction=PLANNING_DONE_FRACTION,
        message=message,
        candidates={label: CANDIDATE_QUEUED for label in labels},
        samples_total=(inputs.samples + inputs.sensitivity_runs) * len(labels),
    )
    return labels if saved else None


def monte_carlo_jobs(store: Store, plan_id: str, labels: list[str]) -> list[tuple[str, int, int]]:
    """The (label, start, stop) Monte Carlo jobs of a plan whose request asks for them, those
    already stored left out (a redelivered planning job queues only what is missing)."""
    job = load_plan(store, plan_id)
    if job is None:
        return []
    # chunk-major: the candidates' jobs for the same draws follow each other, so a pool
    # process that takes two of them drives both on the force tables of those draws' soils,
    # filled once (roverpath.terramechanics.table keeps a process's last tables)
    chunks = [(label, a, b) for a, b in monte_carlo_chunks(job.inputs.samples) for label in labels]
    # the sensitivity design's rows ride the same machinery, under their own labels
    chunks += [
        (sensitivity_label(label), a, b)
        for label in labels
        for a, b in sensitivity_chunks(job.inputs.sensitivity_runs)
    ]
    return [(lb, a, b) for lb, a, b in chunks if not store.plans.has_samples(plan_id, lb, a)]


# --- soil uncertainty -------------------------------------------------------------------------
def _failed_samples(indices: range, why: str) -> list[dict[str, Any]]:
    return [{"index": i, "status": CANDIDATE_FAILED, "message": why} for i in indices]


def _samples_failure(failure: Failure) -> str:
    if failure.kind == TIMED_OUT:
        return "the samples ran past the simulation time limit and were stopped"
    if failure.kind == CRASHED:
        return f"the simulation failed with an internal error ({type(failure.exc).__name__})"
    return str(getattr(failure.exc, "detail", failure.exc))


def run_monte_carlo(
    store: Store,
    plan_id: str,
    label: str,
    start: int,
    stop: int,
    *,
    runner: MonteCarloRunner = stages.monte_carlo_candidate,
    should_stop: StopCheck | None = None,
) -> int | None:
    """Drive one candidate on soil samples ``start``..``stop - 1``; the count stored, or None
    when there was nothing to do (plan finished, chunk already stored) or it was stopped.
    A chunk that fails stores its samples as failed, with why. A label ``sensitivity.A`` is a
    chunk of candidate A's sensitivity design rows (:func:`run_sensitivity_chunk`)."""
    if label.startswith(SENSITIVITY_PREFIX):
        return run_sensitivity_chunk(store, plan_id, label, start, stop, should_stop=should_stop)
    # load
    job = load_plan(store, plan_id)
    if job is None or store.plans.has_samples(plan_id, label, start):
        return None
    record, inputs = job.record, job.inputs
    candidate = _candidate(store, plan_id, label)
    if candidate is None:
        return None
    spec = inputs.uncertainty
    if spec is None:
        return None
    terrain, corridor = load_corridor(store, record.terrain_id, candidate, inputs)
    indices = range(start, stop)
    if terrain is None:
        records = _failed_samples(indices, "the terrain expired before the samples ran")
    else:
        # stage: on the candidate's corridor, a draw that leaves it again on the whole map
        what = f"plan {plan_id}: Monte Carlo of {label}"
        with guarded(what) as outcome:
            extra = _soil_map_extra(store, record, inputs, should_stop)
            records = _drive_in_corridor(
                store,
                record.terrain_id,
                terrain,
                corridor,
                lambda on: runner(
                    on,
                    candidate,
                    inputs.rover_ref,
                    inputs.soil_ref,
                    inputs.simulation_options,
                    spec.to_dict(),
                    indices,
                    rerun_on=_rerun_outside(store, record.terrain_id, corridor, what)
                    if on is terrain
                    else None,
                    **extra,
                ),
                what,
                trajectory_of=None,
            )
        if outcome.stopped:
            return None
        if outcome.failure is not None:
            records = _failed_samples(indices, _samples_failure(outcome.failure))
    # save
    store.plans.save_samples(
        plan_id, label, start, records, message=f"candidate {label}: samples {start}–{stop - 1}"
    )
    return len(records)


def run_sensitivity_chunk(
    store: Store,
    plan_id: str,
    label: str,
    start: int,
    stop: int,
    *,
    runner: MonteCarloRunner = sensitivity_candidate,
    should_stop: StopCheck | None = None,
) -> int | None:
    """Drive one candidate (``label`` = ``sensitivity.`` + its label) on design rows
    ``start``..``stop - 1``, stored as that label's samples; as :func:`run_monte_carlo`."""
    job = load_plan(store, plan_id)
    if job is None or store.plans.has_samples(plan_id, label, start):
        return None
    record, inputs = job.record, job.inputs
    candidate = _candidate(store, plan_id, label.removeprefix(SENSITIVITY_PREFIX))
    if candidate is None or inputs.sensitivity is None:
        return None
    terrain = store.terrains.load(record.terrain_id)
    indices = range(start, stop)
    if terrain is None:
        records = _failed_samples(indices, "the terrain expired before the design rows ran")
    else:
        with guarded(f"plan {plan_id}: sensitivity of {label}") as outcome:
            records = runner(
                terrain,
                candidate,
                inputs.rover_ref,
                inputs.soil_ref,
                inputs.simulation_options,
                inputs.sensitivity.to_dict(),
                indices,
                should_stop=should_stop,
            )
        if outcome.stopped:
            return None
        if outcome.failure is not None:
            records = _failed_samples(indices, _samples_failure(outcome.failure))
    store.plans.save_samples(
        plan_id, label, start, records, message=f"{label}: design rows {start}–{stop - 1}"
    )
    return len(records)


# --- simulation -------------------------------------------------------------------------------
def load_corridor(
    store: Store,
    terrain_id: str,
    candidate: dict[str, Any],
    inputs: PlanningInputs,
    *,
    path_of: Callable[[dict[str, Any]], Any] = candidate_path,
) -> tuple[Terrain | None, Corridor | None]:
    """The terrain a candidate's run needs: its corridor's tiles only, in the terrain's own
    frame (:mod:`roverpath.pipeline.corridor`), with the corridor to check the run against;
    the whole terrain (no corridor) when the candidate has no usable path (the stage then
    refuses it); (None, None) when the terrain is gone. ``path_of`` reads the path (x, y
    first) from ``candidate``: its ``smoothed_xyz``, or an operator path's waypoints."""
    grid = store.terrains.grid(terrain_id)
    if grid is None:
        return None, None
    try:
        params = inputs.dynamics_params()
        path = np.asarray(path_of(candidate), dtype=np.float64)
        if path.ndim != 2 or path.shape[1] < 2 or not np.isfinite(path[:, :2]).all():
            raise ValueError("not a path of points")
        d = float(grid["resolution_m"])
        windows = corridor_windows(path, int(grid["rows"]), d, margin_m(params, d))
    except (InputError, KeyError, TypeError, ValueError):
        return store.terrains.load(terrain_id), None
    loaded = store.terrains.load_in_frame(terrain_id, windows)
    if loaded is None:
        return None, None
    terrain, filled = loaded
    return terrain, Corridor.of(params, terrain.rows, terrain.cols, terrain.resolution_m, filled)


def _simulation_failure(failure: Failure) -> str:
    if failure.kind == TIMED_OUT:
        return (
            "the simulation ran past its time limit (ROVERPATH_SIMULATE_SOFT_TIME_LIMIT_S) and "
            "was stopped; raise the limit or shorten the path."
        )
    if failure.kind == CRASHED:
        exc = failure.exc
        return (
            f"the simulation failed with an internal error ({type(exc).__name__}: {exc}); the "
            "other candidates are unaffected."
        )
    return str(getattr(failure.exc, "detail", failure.exc))


def _drive_in_corridor(
    store: Store,
    terrain_id: str,
    terrain: Terrain,
    corridor: Corridor | None,
    run: Callable[[Terrain], R],
    what: str,
    *,
    trajectory_of: Callable[[Any], Any] | None = lambda summary: summary.get("trajectory"),
) -> R:
    """``run`` on the corridor's terrain; again on the whole terrain when the recorded run
    (``trajectory_of`` its result; None: ``run`` checks its runs itself, :func:`_rerun_outside`)
    left the corridor, or became numerically unstable on it (the cells outside it read 0.0,
    which the whole map would not show: :mod:`roverpath.pipeline.corridor`)."""
    try:
        out: R | None = run(terrain)
    except RuntimeError:
        if corridor is None:
            raise
        out = None
    if out is not None and (
        corridor is None or trajectory_of is None or corridor.holds(trajectory_of(out))
    ):
        return out
    log.warning("%s: the run left its corridor; running it again on the whole map", what)
    return run(_whole_terrain(store, terrain_id))


def _whole_terrain(store: Store, terrain_id: str) -> Terrain:
    whole = store.terrains.load(terrain_id)
    if whole is None:
        raise InputError("the terrain expired while the simulation ran; submit a new plan.")
    return whole


def _rerun_outside(
    store: Store, terrain_id: str, corridor: Corridor | None, what: str
) -> Callable[[RunResult], Terrain | None] | None:
    """For a batch of runs on a corridor's cells (``rerun_on`` of
    :func:`~roverpath.pipeline.stages.monte_carlo_samples`): None for a run that stayed inside
    the corridor, the whole terrain (read once) for one that left it."""
    if corridor is None:
        return None
    whole: list[Terrain] = []

    def rerun_on(run: RunResult) -> Terrain | None:
        if corridor.holds({"x_m": run.column("x_m"), "y_m": run.column("y_m")}):
            return None
        if not whole:
            log.warning("%s: a run left its corridor; running it again on the whole map", what)
            whole.append(_whole_terrain(store, terrain_id))
        return whole[0]

    return rerun_on


def run_simulation(
    store: Store,
    plan_id: str,
    label: str,
    *,
    simulator: Simulator = stages.simulate_candidate,
    should_stop: StopCheck | None = None,
) -> str | None:
    """Drive one candidate; its status, or None when there was nothing to do or it was
    stopped. A run that fails fails its candidate only, with why."""
    # load
    job = load_plan(store, plan_id)
    if job is None:
        return None
    record, inputs = job.record, job.inputs
    current = record.candidates.get(label)
    if current is None or current not in CANDIDATE_PENDING:  # unknown, or done already
        return current
    candidate = _candidate(store, plan_id, label)
    if candidate is None:
        return None
    store.plans.update_progress(
        plan_id, candidates={label: CANDIDATE_RUNNING}, message=f"simulating {label}"
    )
    terrain, corridor = load_corridor(store, record.terrain_id, candidate, inputs)
    trajectory: Any | None = None
    if terrain is None:
        summary: dict[str, Any] = {
            "status": CANDIDATE_FAILED,
            "message": "the terrain expired before the simulation ran; submit a new plan.",
        }
    else:
        # stage
        with guarded(f"plan {plan_id}: simulation of {label}") as outcome:
            extra = _soil_map_extra(store, record, inputs, should_stop)
            args = (candidate, inputs.rover_ref, inputs.soil_ref, inputs.simulation_options)
            summary = _drive_in_corridor(
                store,
                record.terrain_id,
                terrain,
                corridor,
                lambda on: dict(simulator(on, *args, **extra)),
                f"plan {plan_id}: {label}",
            )
        if outcome.stopped:
            return None
        if outcome.failure is not None:
            summary = {
                "status": CANDIDATE_FAILED,
                "message": _simulation_failure(outcome.failure),
            }
        else:
            trajectory = summary.pop("trajectory", None)
            if summary.get("status") not in RUN_OUTCOMES:
                summary["message"] = (
                    f"the simulation returned the unknown outcome {summary.get('status')!r}; "
                    f"expected one of {', '.join(RUN_OUTCOMES)}."
                )
                summary["status"] = CANDIDATE_FAILED
    # save
    status = str(summary.get("status", CANDIDATE_FAILED))
    store.plans.save_simulation(
        plan_id,
        label,
        summary,
        trajectory,
        candidate_status=status,
        message=f"candidate {label}: {status}",
    )
    return status


# --- operator paths ---------------------------------------------------------------------------
def _operator_path_failure(failure: Failure) -> str:
    if failure.kind == TIMED_OUT:
        return "the simulation ran past its time limit and was stopped."
    if failure.kind == CRASHED:
        return f"the simulation failed with an internal error ({type(failure.exc).__name__})."
    return str(getattr(failure.exc, "detail", failure.exc))


def run_operator_path(
    store: Store,
    plan_id: str,
    path_id: str,
    *,
    runner: OperatorPathRunner = stages.evaluate_operator_path,
    mc_runner: MonteCarloRunner = stages.monte_carlo_candidate,
) -> str | None:
    """Drive an operator path of a plan; its status, or None when there was nothing to do.

    When the plan asks for uncertainty, the path is also driven on the plan's draws (same
    seed, same indices as the candidates', in the chunks of
    :func:`~roverpath.jobs.names.monte_carlo_chunks`), and its record keeps the ``samples``
    and their ``uncertainty`` summary; a chunk that fails records its samples as failed."""
    # load
    job = load_plan(store, plan_id, finished_too=True)  # paths are added to finished plans
    path = store.operator_paths.get(plan_id, path_id)
    if job is None or path is None:
        return None
    record, inputs = job.record, job.inputs
    if path.get("status") not in CANDIDATE_PENDING:  # a repeat delivery: done already
        return str(path.get("status"))
    store.operator_paths.update(plan_id, path_id, {"status": CANDIDATE_RUNNING})
    # the cells within the corridor of its waypoints only, as a candidate's run reads
    terrain, corridor = load_corridor(
        store, record.terrain_id, path, inputs, path_of=lambda p: p["waypoints_m"]
    )
    if terrain is None:
        store.operator_paths.update(
            plan_id,
            path_id,
            {
                "status": CANDIDATE_FAILED,
                "message": "the plan's terrain expired before the path ran; upload it again.",
            },
        )
        return CANDIDATE_FAILED
    # stage
    what = f"plan {plan_id}: operator path {path_id}"
    with guarded(what) as outcome:
        out = _drive_in_corridor(
            store,
            record.terrain_id,
            terrain,
            corridor,
            lambda on: runner(
                on,
                path["waypoints_m"],
                inputs.rover_ref,
                inputs.soil_ref,
                inputs.simulation_options,
                **_soil_map_extra(store, record, inputs, None),
            ),
            what,
            trajectory_of=lambda o: o["simulation"].get("trajectory"),
        )
    if not outcome.ok:  # a failure (no stop check is handed to this stage)
        why = _operator_path_failure(outcome.failure) if outcome.failure else "stopped"
        store.operator_paths.update(plan_id, path_id, {"status": CANDIDATE_FAILED, "message": why})
        return CANDIDATE_FAILED
    # save
    simulation = dict(out["simulation"])
    trajectory = simulation.pop("trajectory", None)
    status = str(simulation.get("status", CANDIDATE_FAILED))
    changes: dict[str, Any] = {
        "status": status,
        "smoothed_xyz": out["smoothed_xyz"],
        "length_m": out["length_m"],
        "simulation": simulation,
    }
    spec = inputs.uncertainty
    if spec is not None:
        records: list[dict[str, Any]] = []
        extra = _soil_map_extra(store, record, inputs, None)
        rerun = _rerun_outside(store, record.terrain_id, corridor, what)

        def samples(indices: range) -> Callable[[Terrain], list[dict[str, Any]]]:
            def run(on: Terrain) -> list[dict[str, Any]]:
                return mc_runner(
                    on,
                    {"smoothed_xyz": out["smoothed_xyz"]},
                    inputs.rover_ref,
                    inputs.soil_ref,
                    inputs.simulation_options,
                    spec.to_dict(),
                    indices,
                    rerun_on=rerun if on is terrain else None,
                    **extra,
                )

            return run

        timed_out: str | None = None  # past the soft limit: the rest fail, the path is stored
        for a, b in monte_carlo_chunks(spec.samples):
            indices = range(a, b)
            if timed_out is not None:
                records += _failed_samples(indices, timed_out)
                continue
            with guarded(f"{what}: Monte Carlo") as mc:
                chunk = _drive_in_corridor(
                    store, record.terrain_id, terrain, corridor, samples(indices), what,
                    trajectory_of=None,
                )  # fmt: skip
            if not mc.ok:
                why = _samples_failure(mc.failure) if mc.failure else "stopped"
                chunk = _failed_samples(indices, why)
                if mc.failure is not None and mc.failure.kind == TIMED_OUT:
                    timed_out = why
            records += chunk
        changes["samples"] = records
        changes["uncertainty"] = summarise_samples(records, spec.energy_percentile)
    store.operator_paths.update(plan_id, path_id, changes, trajectory)
    return status


# --- evaluation -------------------------------------------------------------------------------
def run_evaluation(store: Store, plan_id: str) -> bool:
    """Merge the runs into the result, recommend, mark the plan succeeded; any failure fails
    the plan (``job-failed``)."""
    record_failure = fail_plan_on(store, plan_id, "evaluation")
    with guarded(f"plan {plan_id}: evaluation", record_failure) as outcome:
        done = _evaluate(store, plan_id)
    return done if outcome.ok else False


def _evaluate(store: Store, plan_id: str) -> bool:
    # load
    job = load_plan(store, plan_id)
    if job is None:
        return False
    inputs = job.inputs
    planning = store.plans.get_planning(plan_id)
    if planning is None:
        return False
    store.plans.update_progress(
        plan_id,
        stage="evaluating",
        fraction=SIMULATION_DONE_FRACTION,
        message="evaluating the runs",
    )
    simulations = store.plans.get_simulations(plan_id)
    stored = (
        store.plans.get_samples(plan_id)
        if inputs.uncertainty is not None or inputs.sensitivity is not None
        else {}
    )
    samples = (
        {k: v for k, v in stored.items() if not k.startswith(SENSITIVITY_PREFIX)}
        if inputs.uncertainty is not None
        else None
    )
    # stage: the recommendation from what the runs stored, the document as the CLI builds it
    blocks = {
        c["label"]: simulations.get(c["label"]) or dict(MISSING_SIMULATION)
        for c in planning.get("candidates", [])
    }
    recommendation = recommend_blocks(blocks, planning.get("no_path"))
    result = result_document(
        planning,
        blocks,
        recommendation,
        soil_name=inputs.soil_name,
        soil=inputs.soil,
        settings=simulation_settings(inputs.soil_name, inputs.dynamics_params()),
        uncertainty=inputs.uncertainty,
        samples=samples,
    )
    if inputs.sensitivity is not None and blocks:
        result["sensitivity"] = sensitivity_block(
            inputs.sensitivity,
            inputs.rover_ref,
            inputs.soil_ref,
            inputs.simulation_options,
            {lb: stored.get(sensitivity_label(lb), []) for lb in blocks},
            blocks,
        )
    time_limits.check()
    # save
    return store.plans.finish(plan_id, result, message=recommendation.explanation)
