"""The sensitivity analysis run: the candidates planned once, each driven on every design row.

:func:`drive_design` is the one loop that drives a path on design rows (the values of
:func:`roverpath.evaluation.sensitivity.design` put into the nominal soil and dynamics by
:func:`roverpath.evaluation.model_parameters.apply_values`), through
:func:`~roverpath.dynamics.simulate_batch` without time series (each run the one
``simulate_path`` gives, bit for bit); :func:`drive_rows` drives several paths row by row, so
that the candidates of one row share its soil's static sinkage and force table.
:func:`sensitivity_candidate` is the same for one candidate of a planning result's JSON and a
range of row indices (a job's chunk: row ``i`` is like Monte Carlo sample ``i``, the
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

from roverpath.dynamics import DynamicsParams, simulate_batch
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
    draws = [apply_values(soil, params, row) for row in rows]
    runs = simulate_batch(
        terrain,
        path_xyz_m,
        [p for _, p in draws],
        [s for s, _ in draws],
        should_stop=should_stop,
    )
    out = []
    for run in runs:
        m = mobility_index(run).to_dict()
        out.append({k: m.get(k) for k in RUN_FIELDS})
    return out


def drive_rows(
    terrain: Terrain,
    paths: Mapping[str, NDArray[np.float64]],
    soil: SoilParams,
    params: DynamicsParams,
    rows: Sequence[Mapping[str, float]],
) -> dict[str, list[dict[str, Any]]]:
    """:func:`drive_design` of every path in ``paths`` on ``rows``, row by row: the paths of
    one row run one after the other, so its soil's static sinkage and force table (cached in
    the process, :mod:`roverpath.terramechanics.table`) are computed once for all of them.
    The records are those of :func:`drive_design` path by path (the order changes no run)."""
    out: dict[str, list[dict[str, Any]]] = {k: [] for k in paths}
    for row in rows:
        for k, p in paths.items():
            out[k] += drive_design(terrain, p, soil, params, [row])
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
    args: tuple[
        Terrain,
        dict[str, NDArray[np.float64]],
        SoilParams,
        DynamicsParams,
        list[dict[str, float]],
    ],
) -> dict[str, list[dict[str, Any]]]:
    return drive_rows(*args)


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

    ``processes`` > 1 drives chunks of rows in that many worker processes, every candidate on
    each row of a chunk (:func:`drive_rows`; each run is the serial run's: the result does not
    depend on it).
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
    if processes <= 1:
        runs = drive_rows(terrain, paths, soil_params, params, rows)
    else:
        size = max(1, -(-len(rows) // (8 * processes)))
        jobs = [
            (terrain, paths, soil_params, params, rows[a : a + size])
            for a in range(0, len(rows), size)
        ]
        runs = {k: [] for k in paths}
        with ProcessPoolExecutor(processes) as pool:
            for done in pool.map(_drive_chunk, jobs):
                for k, recs in done.items():
                    runs[k].extend(recs)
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
