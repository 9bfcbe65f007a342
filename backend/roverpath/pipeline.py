"""The in-process chain of DESIGN.md §1: plan → simulate each candidate → evaluate → recommend.

:func:`run_pipeline` is what ``roverpath plan`` runs and what the job workers will call: it needs
no Redis. Its :class:`PipelineResult` converts to the JSON of DESIGN.md §2 (the planning result
of :meth:`PlanningResult.to_dict` with a ``simulation`` block per candidate, ``recommended``
and ``recommendation``); :func:`candidate_time_series` gives one run's time series as arrays.

:func:`simulate_candidate` is the per-candidate entry point of the job workers (one Celery task
per candidate): it takes a candidate as the planning JSON holds it and returns the
``simulation`` block with the run's ``trajectory`` (the time series as lists) beside it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from roverpath.dynamics import DynamicsParams, RunResult, simulate_path
from roverpath.errors import InputError
from roverpath.evaluation import MobilityIndex, Recommendation, mobility_index, recommend
from roverpath.planning import PlannerSpec, PlanningResult, plan_candidates
from roverpath.rover import Rover, rover_preset
from roverpath.terrain.model import Terrain
from roverpath.terrain.soil_map import SoilMap
from roverpath.terramechanics import DEFAULT_SOIL_NAME, soil_preset


@dataclass(frozen=True, eq=False)
class PipelineResult:
    planning: PlanningResult
    runs: dict[str, RunResult]
    indices: dict[str, MobilityIndex]
    recommendation: Recommendation
    soil_name: str
    params: DynamicsParams
    soil_map: SoilMap | None = None

    def to_dict(self) -> dict[str, Any]:
        out = self.planning.to_dict()
        for cand in out["candidates"]:
            label = cand["label"]
            if label in self.runs:
                cand["simulation"] = simulation_dict(self.runs[label], self.indices[label])
        out["simulation_settings"] = {"soil": self.soil_name, **self.params.to_dict()}
        if self.soil_map is not None:
            # each wheel drives on the map's soil; "soil" stays the default the request named
            out["simulation_settings"]["soil_map"] = self.soil_map.to_dict()
        out["recommended"] = self.recommendation.label
        out["recommendation"] = self.recommendation.explanation
        return out


def simulation_dict(run: RunResult, index: MobilityIndex) -> dict[str, Any]:
    """The ``simulation`` block of one candidate (DESIGN.md §2)."""
    d = index.to_dict()
    return {
        "status": d.pop("status"),
        **d,
        "event": run.event,
        "samples": int(run.series.shape[0]),
        "sample_rate_hz": run.params.sim.output_hz,
    }


def run_pipeline(
    terrain: Terrain,
    start_m: tuple[float, float],
    goal_m: tuple[float, float],
    rover: Rover | None = None,
    spec: PlannerSpec | None = None,
    *,
    soil: str | None = None,
    params: DynamicsParams | None = None,
    soil_map: SoilMap | None = None,
) -> PipelineResult:
    """Plan the candidates, simulate each, compute the mobility indices and recommend one.

    With ``soil_map`` the planner's costs and every wheel in the simulation use the soil of
    the map's class under them (``soil`` then only names the default in the settings).
    """
    rover = rover or Rover()
    spec = spec or PlannerSpec()
    soil_name = soil or DEFAULT_SOIL_NAME
    soil_params = soil_preset(soil_name)
    params = params or DynamicsParams()
    params = replace(params, rover=rover)  # the simulated rover is the planned one
    planning = plan_candidates(
        terrain, start_m, goal_m, rover, spec, soil_map=soil_map, dynamics_params=params
    )
    runs: dict[str, RunResult] = {}
    for cand in planning.candidates:
        runs[cand.label] = simulate_path(
            terrain, cand.smoothed_xyz_m, params, soil_params, soil_map=soil_map
        )
    indices = {label: mobility_index(run) for label, run in runs.items()}
    return PipelineResult(
        planning=planning,
        runs=runs,
        indices=indices,
        recommendation=recommend(indices),
        soil_name=soil_name,
        params=params,
        soil_map=soil_map,
    )


def candidate_time_series(result: PipelineResult, label: str) -> dict[str, NDArray[np.float64]]:
    """One candidate's recorded time series (≥ 10 Hz) as named arrays (SI units, angles in °)."""
    try:
        run = result.runs[label]
    except KeyError:
        known = ", ".join(result.runs) or "none"
        raise InputError(f"no candidate {label!r}; candidates: {known}.", field="label") from None
    return {name: run.series[:, j].copy() for j, name in enumerate(run.columns)}


#: Options :func:`simulate_candidate` accepts, with the parameter each sets.
SIMULATION_OPTIONS = {
    "dt_s": "sim.dt_s",
    "output_hz": "sim.output_hz",
    "speed_m_s": "follower.speed_m_s",
    "max_drive_s": "sim.max_drive_s",
}


def simulation_params(rover: Rover, options: dict[str, Any] | None = None) -> DynamicsParams:
    """The default dynamics for ``rover`` with the allowed ``options`` applied."""
    params = DynamicsParams(rover=rover)
    options = dict(options or {})
    unknown = sorted(set(options) - set(SIMULATION_OPTIONS))
    if unknown:
        known = ", ".join(sorted(SIMULATION_OPTIONS))
        raise InputError(
            f"unknown simulation option(s) {', '.join(unknown)}; known: {known}.",
            field="simulation",
        )
    for key, value in options.items():
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(f"simulation option {key} must be a number, got {value!r}.")
        group, name = SIMULATION_OPTIONS[key].split(".")
        params = replace(params, **{group: replace(getattr(params, group), **{name: value})})
    return params


def simulate_candidate(
    terrain: Terrain,
    candidate: dict[str, Any],
    rover: str | Rover = "default",
    soil: str | None = None,
    options: dict[str, Any] | None = None,
    soil_map: SoilMap | None = None,
) -> dict[str, Any]:
    """Simulate one candidate of a planning result's JSON (its ``smoothed_xyz``).

    With ``soil_map`` each wheel uses the soil of the map's class under it.

    Returns the ``simulation`` block of DESIGN.md §2 (``status``, the index values, ``event``)
    plus ``trajectory``: the time series as a dict of lists (column name → values).
    """
    rover_obj = rover if isinstance(rover, Rover) else rover_preset(rover)
    params = simulation_params(rover_obj, options)
    try:
        path = np.asarray(candidate["smoothed_xyz"], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        raise InputError(
            "the candidate has no usable smoothed_xyz path to simulate.", field="candidate"
        ) from None
    if path.ndim != 2 or path.shape[1] < 2:
        raise InputError("the candidate's smoothed_xyz must be a list of [x, y, z].")
    soil_params = soil_preset(soil or DEFAULT_SOIL_NAME)
    run = simulate_path(terrain, path, params, soil_params, soil_map=soil_map)
    out = simulation_dict(run, mobility_index(run))
    out["trajectory"] = run.series_dict()
    return out
