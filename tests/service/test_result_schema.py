"""Real results of the service hold to the typed ``Plan.result`` schema
(roverpath/api/results.py) with nothing extra: validated with ``extra="forbid"``, so a field
the result gains without its model fails here. The demo result is held to it by
tests/service/test_generated_client.py; here a plan with everything optional at once
(georeferenced, Monte Carlo and Pareto, sensitivity, an ``auto`` inclination limit, the
hierarchical planner, and a driven operator path), a plan on a soil map and a
plan with no path. The answers beside a result are held the same way: the presets, a
candidate's and an operator path's time series, and the operator path's record (its
simulation and uncertainty blocks)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from pydantic import ValidationError
from service_helpers import upload, wait_for_plan
from test_api_beyond_paper import post_small_terrain, submit, wait_for_path

from roverpath.api.app import create_app
from roverpath.api.results import PlanResult
from roverpath.api.schemas import OperatorPath, Presets, Trajectory
from roverpath.rover import Rover
from roverpath.settings import Settings
from roverpath.terramechanics.climb import climb_limit
from roverpath.terramechanics.soil import SOIL_PRESETS

# the cheap settings of tests/service/test_api_sensitivity.py: 2 Morris trajectories of 2 parameters
SENSITIVITY = {"samples": 2, "seed": 4, "method": "morris", "parameters": ["kphi", "kc"]}


def strict(result: dict[str, Any]) -> PlanResult:
    return PlanResult.model_validate(result, extra="forbid")


@pytest.fixture(scope="module")
def rich_plan(stack: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The plan with every optional block (module docstring), before and after its operator
    path was driven."""
    with stack.client() as http:
        tid = post_small_terrain(http, tmp_path_factory.mktemp("rich"), georeferenced=True)
        pid = submit(
            http,
            tid,
            uncertainty={"samples": 2, "seed": 3},
            sensitivity=SENSITIVITY,
            planner={"mode": "hierarchical", "max_inclination_deg": "auto"},
        )
        before = wait_for_plan(http, pid, timeout_s=240)
        assert before["status"] == "succeeded", before
        cand = before["result"]["candidates"][0]
        r = http.post(
            f"/api/v1/plans/{pid}/paths",
            json={"name": "first again", "waypoints_m": [p[:2] for p in cand["smoothed_xyz"]]},
        )
        assert r.status_code == 202, r.text
        path_id = r.json()["id"]
        path = wait_for_path(http, pid, path_id)
        after = http.get(f"/api/v1/plans/{pid}").json()
        label = cand["label"]
        series = {
            "candidate": http.get(f"/api/v1/plans/{pid}/candidates/{label}/trajectory").json(),
            "operator": http.get(f"/api/v1/plans/{pid}/paths/{path_id}/trajectory").json(),
        }
    return {"before": before["result"], "after": after["result"], "path": path, **series}


def test_a_result_with_every_optional_block_validates(rich_plan: dict[str, Any]) -> None:
    for result in (rich_plan["before"], rich_plan["after"]):
        model = strict(result)
        assert model.terrain.crs and model.terrain.transform is not None
        assert model.uncertainty is not None and model.sensitivity is not None
        assert model.planner.max_inclination.mode == "auto"
        assert model.planner.mode_requested == "hierarchical"
        assert model.planner.mode == "hierarchical" and model.planner.coarse_factor
        for c in model.candidates:
            assert c.path_map is not None and len(c.path_map) == len(c.path_xyz)
            assert c.uncertainty is not None and 0 <= c.uncertainty.p_least_energy <= 1
    merged = strict(rich_plan["after"])
    assert merged.operator_paths is not None and len(merged.operator_paths) == 1
    assert merged.operator_paths[0].uncertainty is not None
    assert merged.pareto.operator_paths == [merged.operator_paths[0].label]


def test_a_field_the_schema_does_not_name_fails(rich_plan: dict[str, Any]) -> None:
    """The check this module rests on: an unknown field anywhere is refused, and a block the
    schema requires cannot go missing."""
    result = rich_plan["after"]
    grown = {**result, "candidates": [{**result["candidates"][0], "surprise": 1}]}
    with pytest.raises(ValidationError, match=r"candidates\.0\.surprise"):
        strict(grown)
    event = {**result["candidates"][0]["simulation"]["event"], "extra_m": 0.0}
    sim = {**result["candidates"][0]["simulation"], "event": event}
    nested = {**result, "candidates": [{**result["candidates"][0], "simulation": sim}]}
    with pytest.raises(ValidationError, match=r"event\.extra_m"):
        strict(nested)
    with pytest.raises(ValidationError, match="pareto"):
        strict({k: v for k, v in result.items() if k != "pareto"})
    # the service itself lets an unknown field through: the schema documents, never filters
    assert "surprise" in PlanResult.model_validate(grown).candidates[0].model_dump()


def test_a_plan_on_a_soil_map_validates(http: httpx.Client, tmp_path: Path) -> None:
    tid = post_small_terrain(http, tmp_path, georeferenced=False)
    body = {
        "default_soil": "lunar-regolith-simulant",
        "regions": [{"polygon_m": [[-1, 3], [8, 3], [8, 8], [-1, 8]], "soil": "dry-sand"}],
    }
    r = http.post(f"/api/v1/terrains/{tid}/soil-maps/regions", json=body)
    assert r.status_code == 201, r.text
    done = wait_for_plan(
        http,
        submit(
            http,
            tid,
            soil_map_id=r.json()["id"],
            planner={"max_candidates": 1, "max_inclination_deg": "auto"},
        ),
        timeout_s=240,
    )
    assert done["status"] == "succeeded", done
    model = strict(done["result"])
    assert model.planner.soil is not None
    assert set(model.planner.soil.costs) == {"lunar-regolith-simulant", "dry-sand"}
    # auto follows the map's soils, the weakest of them (it took the request's soil before)
    limit = model.planner.max_inclination
    each = {
        n: climb_limit(Rover(), SOIL_PRESETS[n]) for n in ("lunar-regolith-simulant", "dry-sand")
    }
    assert limit.mode == "auto" and limit.soil == "dry-sand"
    assert limit.soils == {n: c.max_inclination_deg for n, c in each.items()}
    assert limit.max_inclination_deg == pytest.approx(each["dry-sand"].max_inclination_deg)
    assert done["result"]["planner"]["max_inclination_deg_used"] == limit.max_inclination_deg


def test_a_plan_without_a_path_validates(http: httpx.Client) -> None:
    z = np.zeros((30, 30))
    z[:, 15] = np.nan  # a wall of nodata between start and goal
    buffer = io.BytesIO()
    np.save(buffer, z)
    r = upload(http, "wall.npy", buffer.getvalue(), {"resolution_m": "0.2"})
    assert r.status_code == 201, r.text
    body = {"terrain_id": r.json()["id"], "start_m": [1, 3], "goal_m": [5, 3]}
    r = http.post("/api/v1/plans", json=body)
    assert r.status_code == 202, r.text
    done = wait_for_plan(http, r.json()["id"])
    assert done["status"] == "succeeded", done
    model = strict(done["result"])
    assert model.candidates == [] and model.recommended is None
    assert model.no_path is not None and "no path" in model.no_path.reason
    assert model.no_path.start_region_cells is not None


def untyped(node: Any, where: str = "") -> list[str]:
    """Where a schema says nothing of what it holds: an object with no properties and any
    value allowed (``dict[str, Any]``), or an array of anything (``list[Any]``)."""
    found = []
    if isinstance(node, dict):
        anything = node.get("additionalProperties", True) in (True, {})
        if node.get("type") == "object" and "properties" not in node and anything:
            found.append(where or "/")
        if node.get("type") == "array" and node.get("items", {}) == {}:
            found.append(where or "/")
        for key, value in node.items():
            found += untyped(value, f"{where}/{key}")
    elif isinstance(node, list):
        for i, value in enumerate(node):
            found += untyped(value, f"{where}/{i}")
    return found


@pytest.mark.parametrize(
    "name",
    ["Presets", "Trajectory", "TrajectoryColumns", "OperatorPath", "SampleSummary", "Bodies"],
)
def test_the_presets_series_and_operator_path_schemas_are_typed(name: str) -> None:
    """They were untyped objects (``dict[str, Any]``) in /openapi.json."""
    schemas = create_app(Settings()).openapi()["components"]["schemas"]
    assert untyped(schemas[name]) == []
    for ref in ("ResultRover", "ResultSoil", "Simulation"):
        assert untyped(schemas[ref]) == []


def test_the_presets_validate(http: httpx.Client) -> None:
    presets = Presets.model_validate(http.get("/api/v1/presets").json(), extra="forbid")
    assert {r.name for r in presets.rovers} >= {"default"}
    assert presets.bodies.gravity_m_s2.moon == pytest.approx(1.62)
    assert presets.soil_uncertainty.default_spreads["kc"].distribution == "lognormal"


def test_the_time_series_and_the_operator_path_record_validate(
    rich_plan: dict[str, Any],
) -> None:
    for which in ("candidate", "operator"):
        series = Trajectory.model_validate(rich_plan[which], extra="forbid")
        columns = series.columns.model_dump(exclude_none=True)
        assert {"x_map", "y_map", "t_s", "energy_wh", "fz_n_3"} <= set(columns)  # georeferenced
        assert len({len(v) for v in columns.values()}) == 1, "columns of unequal length"
    path = OperatorPath.model_validate(rich_plan["path"], extra="forbid")
    assert path.simulation is not None and path.simulation.status == path.status
    assert path.uncertainty is not None and path.uncertainty.samples == 2
