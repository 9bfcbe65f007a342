"""The in-process chain: plan → simulate each candidate → evaluate → recommend, no Redis.

:func:`run_pipeline` is what ``roverpath plan`` runs: the stages of
:mod:`roverpath.pipeline.stages` one after the other in this process. Its
:class:`PipelineResult` keeps the typed outputs (the tables print them) and converts to the
result document of :mod:`roverpath.pipeline.result`, the one the service's workers store;
:func:`candidate_time_series` gives one run's time series as arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from roverpath.dynamics import DynamicsParams, RunResult
from roverpath.errors import InputError
from roverpath.evaluation import MobilityIndex, Recommendation
from roverpath.evaluation.uncertainty import UncertaintySpec
from roverpath.pipeline import stages
from roverpath.pipeline.result import (
    planning_document,
    result_document,
    simulation_block,
    simulation_settings,
)
from roverpath.planning import PlannerSpec, PlanningResult
from roverpath.rover import Rover
from roverpath.terrain.model import Terrain
from roverpath.terrain.soil_map import SoilMap
from roverpath.terramechanics import SoilParams
from roverpath.terramechanics.soil import resolve_soil


@dataclass(frozen=True, eq=False)
class PipelineResult:
    planning: PlanningResult
    runs: dict[str, RunResult]
    indices: dict[str, MobilityIndex]
    recommendation: Recommendation
    soil_name: str
    params: DynamicsParams
    soil_map: SoilMap | None = None
    uncertainty: UncertaintySpec | None = None
    samples: dict[str, list[dict[str, Any]]] | None = None
    soil: SoilParams | None = None
    #: how the planner's roll/pitch threshold was set (``planner.max_inclination``)
    max_inclination: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The result document (:func:`roverpath.pipeline.result.result_document`)."""
        return result_document(
            planning_document(self.planning, self.max_inclination),
            {label: simulation_block(run, self.indices[label]) for label, run in self.runs.items()},
            self.recommendation,
            soil_name=self.soil_name,
            soil=self.soil,
            settings=simulation_settings(self.soil_name, self.params, self.soil_map),
            uncertainty=self.uncertainty,
            samples=self.samples,
        )


def run_pipeline(
    terrain: Terrain,
    start_m: tuple[float, float],
    goal_m: tuple[float, float],
    rover: Rover | None = None,
    spec: PlannerSpec | None = None,
    *,
    soil: str | SoilParams | None = None,
    params: DynamicsParams | None = None,
    soil_map: SoilMap | None = None,
    uncertainty: UncertaintySpec | None = None,
    max_inclination: dict[str, Any] | None = None,
) -> PipelineResult:
    """Plan the candidates, simulate each, compute the mobility indices and recommend one.

    With ``soil_map`` the planner's costs and every wheel in the simulation use the soil of
    the map's class under them (``soil`` then only names the default in the settings).
    With ``uncertainty``, each candidate is also driven on ``uncertainty.samples`` soils drawn
    around ``soil`` (or around every class's soil of the map:
    :func:`~roverpath.pipeline.stages.monte_carlo_samples`), and the result carries the
    distributions and the risk-aware recommendation beside the deterministic one.
    """
    rover = rover or Rover()
    spec = spec or PlannerSpec()
    soil_params = resolve_soil(soil)  # an unknown soil is refused before planning
    soil_name = soil if isinstance(soil, str) else soil_params.name
    params = _params_for(params, rover)  # the simulated rover is the planned
    planning = stages.plan(terrain, start_m, goal_m, rover, spec, params, soil_map=soil_map)
    runs = {
        cand.label: stages.simulate(
            terrain, cand.smoothed_xyz_m, params, soil_params, soil_map=soil_map
        )
        for cand in planning.candidates
    }
    evaluation = stages.evaluate(runs)
    samples = None
    if uncertainty is not None:
        samples = {
            cand.label: stages.monte_carlo_samples(
                terrain,
                cand.smoothed_xyz_m,
                params,
                soil_params,
                uncertainty,
                range(uncertainty.samples),
                soil_map=soil_map,
            )
            for cand in planning.candidates
        }
    return PipelineResult(
        planning=planning,
        runs=runs,
        indices=evaluation.indices,
        recommendation=evaluation.recommendation,
        soil_name=soil_name,
        params=params,
        soil_map=soil_map,
        uncertainty=uncertainty,
        samples=samples,
        soil=soil_params,
        max_inclination=max_inclination,
    )


def _params_for(params: DynamicsParams | None, rover: Rover) -> DynamicsParams:
    """``params`` for ``rover``: as given when they were built for the same rover (its
    planner threshold and name aside), else the rover's inertias, gravity, drive and steering
    (:meth:`DynamicsParams.for_rover`) with the other groups of ``params`` kept."""
    if params is None:
        return DynamicsParams.for_rover(rover)
    same = replace(params.rover, name=rover.name, max_inclination_deg=rover.max_inclination_deg)
    if same == rover:
        return replace(params, rover=rover)
    return DynamicsParams.for_rover(
        rover,
        contact=params.contact,
        follower=params.follower,
        outcome=params.outcome,
        sim=params.sim,
    )


def candidate_time_series(result: PipelineResult, label: str) -> dict[str, NDArray[np.float64]]:
    """One candidate's recorded time series (≥ 10 Hz) as named arrays (SI units, angles in °)."""
    try:
        run = result.runs[label]
    except KeyError:
        known = ", ".join(result.runs) or "none"
        raise InputError(f"no candidate {label!r}; candidates: {known}.", field="label") from None
    return {name: run.series[:, j].copy() for j, name in enumerate(run.columns)}
