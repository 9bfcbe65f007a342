"""The result document: the one place it is built, for ``roverpath plan --json`` and the service.

A result is the planning result's JSON (:meth:`roverpath.planning.PlanningResult.to_dict`) with
a ``simulation`` block on every candidate (:func:`simulation_block`), the recommendation
(``recommended``, a label or None, and ``recommendation``, the sentence why) and the
comparisons of :func:`roverpath.evaluation.result.add_comparisons` (the Pareto view and, with
soil samples, the uncertainty blocks; docs/comparison.md, docs/uncertainty.md). The CLI adds
``simulation_settings`` (the service's request already says them). :func:`result_document`
assembles it from those parts and :func:`planning_document` the planning part, with the map
frame of a georeferenced DEM (``terrain.crs``, ``terrain.transform``, each candidate's
``path_map``); the in-process chain (:mod:`roverpath.pipeline.run`) and the
evaluation job (:mod:`roverpath.jobs.steps`) both call it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from roverpath.dynamics import DynamicsParams, RunResult
from roverpath.evaluation import MobilityIndex, Recommendation
from roverpath.evaluation.recommend import recommend_summaries
from roverpath.evaluation.result import add_comparisons
from roverpath.evaluation.uncertainty import UncertaintySpec
from roverpath.planning import PlanningResult
from roverpath.planning.operator_path import path_length_xy_m
from roverpath.terrain import Terrain
from roverpath.terrain.frames import geo_transform, map_path
from roverpath.terrain.soil_map import SoilMap
from roverpath.terramechanics.soil import SoilParams, resolve_soil

#: The ``status`` of a candidate whose simulation failed or never reported.
FAILED = "failed"

#: A candidate's ``simulation`` when its job stored none.
MISSING_SIMULATION = {
    "status": FAILED,
    "message": "the simulation job did not report; see the worker's log.",
}


def planning_document(
    result: PlanningResult, max_inclination: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The planning result's JSON with the map frame: ``terrain.crs`` (WKT, None without one)
    and ``terrain.transform`` (the north-up affine in GDAL order, None without a CRS), and on
    a georeferenced DEM each candidate's ``path_map``: its ``path_xyz`` in the DEM's CRS.

    ``planner.max_inclination_deg_used`` is the roll/pitch threshold the planner used and
    ``planner.max_inclination`` how it was set (``max_inclination``, e.g.
    :meth:`~roverpath.pipeline.inputs.PlanningInputs.max_inclination_dict`; by default the
    rover's own, ``mode: given``)."""
    out = result.to_dict()
    used = result.rover.max_inclination_deg
    out["planner"] = {
        **out["planner"],
        "max_inclination_deg_used": used,
        "max_inclination": max_inclination or {"mode": "given", "max_inclination_deg": used},
    }
    terrain = result.terrain
    georeferenced = bool(terrain.crs_wkt)
    out["terrain"] = {
        **out["terrain"],
        "crs": terrain.crs_wkt if georeferenced else None,
        "transform": list(geo_transform(terrain)) if georeferenced else None,
    }
    if georeferenced:
        out["candidates"] = [
            {**c, "path_map": map_path(terrain, c["path_xyz"]).tolist()}
            for c in out.get("candidates", [])
        ]
    return out


def simulation_block(run: RunResult, index: MobilityIndex) -> dict[str, Any]:
    """The ``simulation`` block of one candidate: ``status``, the index values, ``event``, the
    number of recorded ``samples`` and their ``sample_rate_hz``."""
    d = index.to_dict()
    return {
        "status": d.pop("status"),
        **d,
        "event": run.event,
        "samples": int(run.series.shape[0]),
        "sample_rate_hz": run.params.sim.output_hz,
    }


def simulation_settings(
    soil_name: str, params: DynamicsParams, soil_map: SoilMap | None = None
) -> dict[str, Any]:
    """The ``simulation_settings`` block: the soil and the dynamics the runs used."""
    out = {"soil": soil_name, **params.to_dict()}
    if soil_map is not None:
        # each wheel drives on the map's soil; "soil" stays the default the request named
        out["soil_map"] = soil_map.to_dict()
    return out


def recommend_blocks(
    simulations: Mapping[str, Mapping[str, Any]], no_path: Mapping[str, Any] | None
) -> Recommendation:
    """The recommendation from the stored ``simulation`` blocks (the evaluation job's view):
    :func:`roverpath.evaluation.recommend_summaries`, the rule ``roverpath plan`` applies to
    its runs, with a sentence for a plan without candidates."""
    if no_path is not None:
        return Recommendation(
            None, f"nothing to recommend: {no_path.get('reason', 'no path was found')}"
        )
    if not simulations:
        return Recommendation(None, "nothing to recommend: the planner returned no candidate path.")
    return recommend_summaries(simulations)


def result_document(
    planning: Mapping[str, Any],
    simulations: Mapping[str, dict[str, Any]],
    recommendation: Recommendation,
    *,
    soil_name: str,
    soil: SoilParams | None = None,
    settings: dict[str, Any] | None = None,
    uncertainty: UncertaintySpec | None = None,
    samples: Mapping[str, Sequence[Mapping[str, Any]]] | None = None,
) -> dict[str, Any]:
    """The result: ``planning`` with each candidate's block of ``simulations`` (a candidate
    without one gets :data:`MISSING_SIMULATION`), ``settings`` as ``simulation_settings``
    when given, the recommendation, the comparisons (with ``samples``: the uncertainty
    blocks), and ``soil``: the whole soil the runs used (:meth:`SoilParams.to_dict`; the
    rover is in ``planning``'s ``rover``)."""
    out = dict(planning)
    resolved = soil if soil is not None else resolve_soil(soil_name)
    out["soil"] = resolved.to_dict()
    out["candidates"] = [
        {**c, "simulation": simulations.get(c["label"]) or dict(MISSING_SIMULATION)}
        for c in planning.get("candidates", [])
    ]
    if settings is not None:
        out["simulation_settings"] = settings
    out["recommended"] = recommendation.label
    out["recommendation"] = recommendation.explanation  # a sentence
    return add_comparisons(out, samples, uncertainty, soil=resolved)


def operator_path_entry(
    label: str,
    driven: Mapping[str, Any],
    *,
    name: str | None = None,
    status: str | None = None,
    map_origin_m: tuple[float, float] | None = None,
) -> dict[str, Any]:
    """A driven operator path as the result's ``operator_paths`` lists it, the one shape of
    ``roverpath plan --path`` and of the service: ``label``, ``name`` (what it was given, or
    its file's name; None: none), ``source``, ``status`` (the run's outcome; its
    simulation's when not given), ``length_m``, ``smoothed_xyz`` (the path driven, DEM
    frame), ``path_map`` (``smoothed_xyz`` in the DEM's CRS, only with ``map_origin_m``: the
    map-frame origin of a georeferenced terrain) and the ``simulation`` block. ``driven`` is
    :func:`operator_path_document`'s output or a stored path record (no ``trajectory``)."""
    simulation = {k: v for k, v in dict(driven["simulation"]).items() if k != "trajectory"}
    smoothed = [list(p) for p in driven.get("smoothed_xyz") or []]
    out: dict[str, Any] = {
        "label": str(label),
        "name": name,
        "source": "operator",
        "status": status if status is not None else simulation.get("status", FAILED),
        "length_m": driven.get("length_m"),
        "smoothed_xyz": smoothed,
    }
    if map_origin_m is not None:
        ox, oy = float(map_origin_m[0]), float(map_origin_m[1])
        out["path_map"] = [[round(x + ox, 6), round(y + oy, 6), *rest] for x, y, *rest in smoothed]
    out["simulation"] = simulation
    return out


def with_operator_paths(
    result: dict[str, Any],
    paths: Sequence[Mapping[str, Any]],
    *,
    soil: str | SoilParams,
    uncertainty: UncertaintySpec | None = None,
    samples: Mapping[str, Sequence[Mapping[str, Any]]] | None = None,
    map_origin_m: tuple[float, float] | None = None,
) -> dict[str, Any]:
    """``result`` with the driven operator ``paths`` (stored records: ``id``, ``simulation``
    and, when the plan sampled, their own ``samples``) as ``operator_paths``
    (:func:`operator_path_entry`), and the comparisons built again with them
    (:func:`roverpath.evaluation.result.add_comparisons`): they join the Pareto view and
    compete in ``p_least_energy``; ``samples`` are the candidates'. Paths not driven yet (no
    simulation) are left out. In place."""
    driven = [p for p in paths if isinstance(p.get("simulation"), Mapping)]
    if not driven:
        return result
    result["operator_paths"] = [
        operator_path_entry(
            str(p["id"]),
            p,
            name=p.get("name"),
            status=p.get("status"),
            map_origin_m=map_origin_m,
        )
        for p in driven
    ]
    merged = None
    if uncertainty is not None:
        merged = {**(samples or {}), **{str(p["id"]): list(p.get("samples") or []) for p in driven}}
    return add_comparisons(result, merged, uncertainty, soil=soil)


def operator_path_document(
    path_xyz_m: NDArray[np.float64], simulation: dict[str, Any], terrain: Terrain | None = None
) -> dict[str, Any]:
    """An evaluated operator path: ``smoothed_xyz``, ``length_m``, its ``simulation`` and, on
    a georeferenced ``terrain``, ``path_map`` (``smoothed_xyz`` in the DEM's CRS)."""
    smoothed = np.round(path_xyz_m, 6)
    out: dict[str, Any] = {
        "smoothed_xyz": smoothed.tolist(),
        "length_m": round(path_length_xy_m(path_xyz_m), 4),
    }
    if terrain is not None and terrain.crs_wkt:
        out["path_map"] = map_path(terrain, smoothed).tolist()
    out["simulation"] = simulation
    return out
