"""The stages of the chain plan → simulate → evaluate, each a plain function with no Redis.

Typed stages, for the in-process chain (:mod:`roverpath.pipeline.run`):

* :func:`plan` — the candidate paths (:func:`roverpath.planning.plan_candidates`);
* :func:`simulate` — one run of a path (:func:`roverpath.dynamics.simulate_path`);
* :func:`monte_carlo_samples` — one path driven on a range of soil samples;
* :func:`operator_path` — an operator's waypoints resampled onto the terrain and driven;
* :func:`evaluate` — the mobility index of every run and the recommendation.

The same stages on a candidate as the planning JSON holds it (what a job reads back from the
store), each returning its piece of the result document (:mod:`roverpath.pipeline.result`):
:func:`simulate_candidate`, :func:`monte_carlo_candidate` and :func:`evaluate_operator_path`.
The job steps (:mod:`roverpath.jobs.steps`) call these; every one takes the ``should_stop``
the core asks between slices of its loops, so a cancelled plan's job stops early.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from roverpath.dynamics import DynamicsParams, RunResult, simulate_batch, simulate_path
from roverpath.errors import InputError
from roverpath.evaluation import MobilityIndex, Recommendation, mobility_index, recommend
from roverpath.evaluation.draws import run_distribution_from_dict, sample_run
from roverpath.evaluation.uncertainty import UncertaintySpec, sample_record
from roverpath.pipeline.inputs import candidate_path, simulation_params
from roverpath.pipeline.result import operator_path_document, simulation_block
from roverpath.planning import PlannerSpec, PlanningResult, plan_candidates
from roverpath.planning.operator_path import prepare_operator_path
from roverpath.rover import Rover, rover_preset
from roverpath.terrain.model import Terrain
from roverpath.terrain.soil_map import SoilMap
from roverpath.terramechanics import SoilParams
from roverpath.terramechanics.soil import resolve_soil
from roverpath.terramechanics.uncertainty import sample_soil, varied_values

StopCheck = Callable[[], bool]


# --- typed stages -----------------------------------------------------------------------------
def plan(
    terrain: Terrain,
    start_m: tuple[float, float],
    goal_m: tuple[float, float],
    rover: Rover,
    spec: PlannerSpec,
    params: DynamicsParams,
    *,
    soil_map: SoilMap | None = None,
    should_stop: StopCheck | None = None,
) -> PlanningResult:
    """The candidate paths from start to goal (``params``: the dynamics the soil costs use)."""
    return plan_candidates(
        terrain,
        start_m,
        goal_m,
        rover,
        spec,
        soil_map=soil_map,
        dynamics_params=params,
        should_stop=should_stop,
    )


def simulate(
    terrain: Terrain,
    path_xyz_m: NDArray[np.float64],
    params: DynamicsParams,
    soil: str | SoilParams | None = None,
    *,
    soil_map: SoilMap | None = None,
    should_stop: StopCheck | None = None,
) -> RunResult:
    """One run along ``path_xyz_m`` on ``soil`` (a preset name or a soil; default: the default
    soil), or with ``soil_map`` on the soil of the map's class under each wheel."""
    soil_params = resolve_soil(soil)
    return simulate_path(
        terrain, path_xyz_m, params, soil_params, soil_map=soil_map, should_stop=should_stop
    )


def monte_carlo_samples(
    terrain: Terrain,
    path_xyz_m: NDArray[np.float64],
    params: DynamicsParams,
    soil: str | SoilParams,
    uncertainty: UncertaintySpec,
    indices: range | list[int],
    *,
    soil_map: SoilMap | None = None,
    should_stop: StopCheck | None = None,
    rerun_on: Callable[[RunResult], Terrain | None] | None = None,
) -> list[dict[str, Any]]:
    """Drive ``path_xyz_m`` once on each draw ``indices`` of ``uncertainty.seed``.

    A draw is a soil and a set of model parameters (:func:`roverpath.evaluation.draws.
    sample_run`). Returns a :func:`roverpath.evaluation.uncertainty.sample_record` per draw,
    holding the drawn soil and model values. Draw ``i`` is the same whichever worker draws it
    and whichever path it drives. With a soil map, draw ``i`` of every class's soil uses the
    same standard normals around its own preset: the whole site is firmer or weaker together
    (the record holds the drawn values of the soil under the start); the model values are
    the draw's, one set for the whole site. ``should_stop`` is handed to every run
    (:func:`simulate_path`).

    ``rerun_on`` (a job driving on its corridor's cells only, :mod:`roverpath.pipeline.
    corridor`) is shown every run, time series recorded; where it answers a terrain, that
    draw is driven again on it (the whole map) and its record is that run's.
    """
    names = soil_map.soils_in_use if soil_map is not None else ()
    dists = {n: run_distribution_from_dict(n, uncertainty.spreads) for n in names}
    dist = run_distribution_from_dict(soil, uncertainty.spreads)
    # the draws first: (soil, the soils by class or None, dynamics, the record's values)
    draws = []
    for i in indices:
        if not 0 <= i < uncertainty.samples:
            raise InputError(f"sample index {i} is outside 0..{uncertainty.samples - 1}.")
        draw = sample_run(dist, params, uncertainty.seed, i)
        soils = None
        recorded = draw.soil
        if soil_map is not None:
            soils = {n: sample_soil(d.soil, uncertainty.seed, i) for n, d in dists.items()}
            start_xy = (float(path_xyz_m[0, 0]), float(path_xyz_m[0, 1]))
            recorded = soils[soil_map.soil_name_at_xy(*start_xy)]
        draws.append((i, draw.soil, soils, draw.params, recorded, draw.model_values))
    # then the runs, all through one batch (simulate_batch: each run as simulate_path's)
    runs = simulate_batch(
        terrain,
        path_xyz_m,
        [d[3] for d in draws],
        [d[1] if d[2] is None else d[2] for d in draws],
        soil_map=soil_map,
        should_stop=should_stop,
        record_series=rerun_on is not None,
    )
    if rerun_on is not None:
        again = [(k, on) for k, run in enumerate(runs) if (on := rerun_on(run)) is not None]
        if again:
            redo = simulate_batch(
                again[0][1],
                path_xyz_m,
                [draws[k][3] for k, _ in again],
                [draws[k][1] if draws[k][2] is None else draws[k][2] for k, _ in again],
                soil_map=soil_map,
                should_stop=should_stop,
            )
            for (k, _), run in zip(again, redo, strict=True):
                runs[k] = run
    return [
        sample_record(i, mobility_index(run).to_dict(), varied_values(recorded), model)
        for (i, _, _, _, recorded, model), run in zip(draws, runs, strict=True)
    ]


@dataclass(frozen=True, eq=False)
class OperatorRun:
    """An operator's path as driven: the resampled path and its run."""

    path_xyz_m: NDArray[np.float64]
    run: RunResult


def operator_path(
    terrain: Terrain,
    waypoints_m: Any,
    params: DynamicsParams,
    soil: str | SoilParams | None = None,
    *,
    spacing_m: float | None = None,
    soil_map: SoilMap | None = None,
) -> OperatorRun:
    """Resample an operator's waypoints onto the terrain and drive them with the same model
    as the candidates (docs/comparison.md, "Operator paths")."""
    path = prepare_operator_path(terrain, waypoints_m, spacing_m)
    return OperatorRun(path, simulate(terrain, path, params, soil, soil_map=soil_map))


@dataclass(frozen=True)
class Evaluation:
    """The mobility index of every run and the least-energy recommendation (paper §4)."""

    indices: dict[str, MobilityIndex]
    recommendation: Recommendation


def evaluate(runs: dict[str, RunResult]) -> Evaluation:
    indices = {label: mobility_index(run) for label, run in runs.items()}
    return Evaluation(indices, recommend(indices))


# --- the stages on the planning JSON (what a job holds) -------------------------------------
def _rover(rover: str | Rover) -> Rover:
    return rover if isinstance(rover, Rover) else rover_preset(rover)


def simulate_candidate(
    terrain: Terrain,
    candidate: dict[str, Any],
    rover: str | Rover = "default",
    soil: str | SoilParams | None = None,
    options: dict[str, Any] | None = None,
    soil_map: SoilMap | None = None,
    should_stop: StopCheck | None = None,
) -> dict[str, Any]:
    """Simulate one candidate of a planning result's JSON (its ``smoothed_xyz``).

    Returns its ``simulation`` block (:func:`roverpath.pipeline.result.simulation_block`)
    plus ``trajectory``: the time series as a dict of lists (column name → values).
    """
    params = simulation_params(_rover(rover), options)
    run = simulate(
        terrain,
        candidate_path(candidate),
        params,
        soil,
        soil_map=soil_map,
        should_stop=should_stop,
    )
    return _with_trajectory(run)


def _with_trajectory(run: RunResult) -> dict[str, Any]:
    out = simulation_block(run, mobility_index(run))
    out["trajectory"] = run.series_dict()
    return out


def monte_carlo_candidate(
    terrain: Terrain,
    candidate: dict[str, Any],
    rover: str | Rover,
    soil: str | SoilParams | None,
    options: dict[str, Any] | None,
    uncertainty: dict[str, Any],
    indices: range | list[int],
    soil_map: SoilMap | None = None,
    should_stop: StopCheck | None = None,
    rerun_on: Callable[[RunResult], Terrain | None] | None = None,
) -> list[dict[str, Any]]:
    """:func:`monte_carlo_samples` for one candidate of a planning result's JSON (one call per
    chunk of samples)."""
    return monte_carlo_samples(
        terrain,
        candidate_path(candidate),
        simulation_params(_rover(rover), options),
        resolve_soil(soil),
        UncertaintySpec.from_dict(uncertainty),
        indices,
        soil_map=soil_map,
        should_stop=should_stop,
        rerun_on=rerun_on,
    )


def evaluate_operator_path(
    terrain: Terrain,
    waypoints_m: Any,
    rover: str | Rover = "default",
    soil: str | SoilParams | None = None,
    options: dict[str, Any] | None = None,
    spacing_m: float | None = None,
    soil_map: SoilMap | None = None,
) -> dict[str, Any]:
    """Simulate an operator's path with the same model and index as the candidates.

    Returns ``{"smoothed_xyz", "length_m", "simulation"}`` with the simulation block of
    :func:`simulate_candidate` (``trajectory`` inside it, as there).
    """
    params = simulation_params(_rover(rover), options)
    driven = operator_path(
        terrain, waypoints_m, params, soil, spacing_m=spacing_m, soil_map=soil_map
    )
    return operator_path_document(driven.path_xyz_m, _with_trajectory(driven.run), terrain)
