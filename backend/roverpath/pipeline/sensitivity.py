"""The sensitivity analysis run: the candidates planned once, each driven on every design row.

:func:`drive_design` is the one loop that drives a path on design rows (the values of
:func:`roverpath.evaluation.sensitivity.design` put into the nominal soil and dynamics by
:func:`roverpath.evaluation.model_parameters.apply_values`); a batch simulation can replace its
body. :func:`sensitivity_candidate` is the same for one candidate of a planning result's JSON
and a range of row indices (a job's chunk: row ``i`` is like Monte Carlo sample ``i``, the
design being rebuilt identically from the spec by every worker). :func:`run_sensitivity` is
what ``roverpath sensitivity`` runs in one process.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from roverpath.dynamics import DynamicsParams, simulate_path
from roverpath.errors import InputError
from roverpath.evaluation import mobility_index
from roverpath.evaluation.model_parameters import apply_values, nominal_values
from roverpath.evaluation.sensitivity import SensitivitySpec, design, summarise
from roverpath.pipeline import stages
from roverpath.pipeline.inputs import candidate_path, simulation_params
from roverpath.planning import PlannerSpec, PlanningResult
from roverpath.rover import Rover, rover_preset
from roverpath.terrain.model import Terrain
from roverpath.terramechanics import SoilParams
from roverpath.terramechanics.soil import resolve_soil

StopCheck = Callable[[], bool]

#: What each design run keeps (the sensitivity's outputs need status and energy).
RUN_FIELDS = ("status", "energy_wh", "elapsed_s")


def drive_design(
    terrain: Terrain,
    path_xyz_m: NDArray[np.float64],
    soil: SoilParams,
    params: DynamicsParams,
    rows: Sequence[Mapping[str, float]],
    *,
    should_stop: StopCheck | None = None,
) -> list[dict[str, Any]]:
    """Drive ``path_xyz_m`` once per design row: ``{"status", "energy_wh", "elapsed_s"}`` each."""
    out = []
    for row in rows:
        run_soil, run_params = apply_values(soil, params, row)
        run = simulate_path(terrain, path_xyz_m, run_params, run_soil, should_stop=should_stop)
        m = mobility_index(run).to_dict()
        out.append({k: m.get(k) for k in RUN_FIELDS})
    return out


def design_of(
    spec: SensitivitySpec, soil: SoilParams, params: DynamicsParams
) -> list[dict[str, float]]:
    """The design of ``spec`` around the nominal ``soil`` and ``params``."""
    return design(spec, nominal_values(soil, params))


def sensitivity_candidate(
    terrain: Terrain,
    candidate: dict[str, Any],
    rover: str | Rover,
    soil: str | SoilParams | None,
    options: dict[str, Any] | None,
    sensitivity: dict[str, Any],
    indices: range | list[int],
    should_stop: StopCheck | None = None,
) -> list[dict[str, Any]]:
    """Design rows ``indices`` for one candidate of a planning result's JSON; each record
    carries its row's ``index``."""
    spec = SensitivitySpec.from_dict(sensitivity)
    soil_params = resolve_soil(soil)
    params = simulation_params(rover if isinstance(rover, Rover) else rover_preset(rover), options)
    rows = design_of(spec, soil_params, params)
    for i in indices:
        if not 0 <= i < len(rows):
            raise InputError(f"design row {i} is outside 0..{len(rows) - 1}.")
    records = drive_design(
        terrain,
        candidate_path(candidate),
        soil_params,
        params,
        [rows[i] for i in indices],
        should_stop=should_stop,
    )
    return [{"index": i, **r} for i, r in zip(indices, records, strict=True)]


@dataclass(frozen=True, eq=False)
class SensitivityRun:
    """The candidates, their nominal runs, every design run and the analysis."""

    planning: PlanningResult
    nominal: dict[str, dict[str, Any]]
    runs: dict[str, list[dict[str, Any]]]
    sensitivity: dict[str, Any]


def _drive_chunk(
    args: tuple[Terrain, NDArray[np.float64], SoilParams, DynamicsParams, list[dict[str, float]]],
) -> list[dict[str, Any]]:
    return drive_design(*args)


def run_sensitivity(
    terrain: Terrain,
    start_m: tuple[float, float],
    goal_m: tuple[float, float],
    spec: SensitivitySpec,
    rover: Rover | None = None,
    planner: PlannerSpec | None = None,
    *,
    soil: str | SoilParams | None = None,
    params: DynamicsParams | None = None,
    processes: int = 1,
) -> SensitivityRun:
    """Plan once, drive every candidate nominally and on every design row, analyse.

    ``processes`` > 1 drives chunks of rows in that many worker processes (each chunk the same
    rows in the same order as a serial run: the result does not depend on it).
    """
    rover = rover or Rover()
    soil_params = resolve_soil(soil)
    params = replace(params or DynamicsParams(), rover=rover)
    nominal = nominal_values(soil_params, params)
    rows = design(spec, nominal)  # bad specs refused before planning
    planning = stages.plan(terrain, start_m, goal_m, rover, planner or PlannerSpec(), params)
    paths = {c.label: c.smoothed_xyz_m for c in planning.candidates}
    nominal_runs = {
        k: drive_design(terrain, p, soil_params, params, [{}])[0] for k, p in paths.items()
    }
    runs: dict[str, list[dict[str, Any]]] = {}
    if processes <= 1:
        for k, p in paths.items():
            runs[k] = drive_design(terrain, p, soil_params, params, rows)
    else:
        size = max(1, -(-len(rows) // (4 * processes)))
        jobs = [
            (k, (terrain, p, soil_params, params, rows[a : a + size]))
            for k, p in paths.items()
            for a in range(0, len(rows), size)
        ]
        with ProcessPoolExecutor(processes) as pool:
            done = list(pool.map(_drive_chunk, [j for _, j in jobs]))
        for (k, _), recs in zip(jobs, done, strict=True):
            runs.setdefault(k, []).extend(recs)
    block = summarise(spec, nominal, rows, runs, nominal_runs)
    return SensitivityRun(planning, nominal_runs, runs, block)


def sensitivity_block(
    spec: SensitivitySpec,
    rover: str | Rover,
    soil: str | SoilParams | None,
    options: dict[str, Any] | None,
    records: Mapping[str, Sequence[Mapping[str, Any]]],
    nominal_runs: Mapping[str, Mapping[str, Any]],
) -> dict[str, Any]:
    """The result's ``sensitivity`` block from the stored design runs (label → records with
    ``index``, any order; a row no job stored counts as a run that did not reach, status
    ``missing``) and the candidates' nominal ``simulation`` blocks."""
    soil_params = resolve_soil(soil)
    params = simulation_params(rover if isinstance(rover, Rover) else rover_preset(rover), options)
    nominal = nominal_values(soil_params, params)
    rows = design(spec, nominal)
    runs: dict[str, list[dict[str, Any]]] = {}
    for label in nominal_runs:
        by_index = {int(r["index"]): r for r in records.get(label, [])}
        runs[label] = [
            dict(by_index.get(i, {"status": "missing", "energy_wh": None}))
            for i in range(len(rows))
        ]
    return summarise(spec, nominal, rows, runs, nominal_runs)
