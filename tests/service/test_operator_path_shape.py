"""A driven operator path has one shape in a result, whether ``roverpath plan --path`` drove it
or the service did (both from :func:`roverpath.pipeline.result.operator_path_entry`): the CLI's
entries had ``smoothed_xyz`` and ``path_map`` but no ``name`` or ``status``, the service's the
other way round."""

from __future__ import annotations

import json
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from service_helpers import SMALL_GOAL_M, SMALL_START_M, small_terrain, upload, wait_for_plan
from test_api_beyond_paper import UTM_WKT, submit, wait_for_path

from roverpath import cli
from roverpath.api.results import PlanResult
from roverpath.pipeline.result import operator_path_entry
from roverpath.terrain import write_dem

ROUTE = "x_m,y_m\n1.0,1.0\n3.0,1.5\n5.0,5.0\n"
SAMPLES = {"samples": 2, "seed": 3}


def _keys(entry: dict[str, Any]) -> dict[str, Any]:
    """The entry's keys, and those of its blocks."""
    return {
        "entry": sorted(entry),
        "simulation": sorted(entry["simulation"]),
        "event": sorted(entry["simulation"].get("event", {})),
        "uncertainty": sorted(entry.get("uncertainty", {})),
    }


@pytest.fixture(scope="module")
def both(stack: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The same route on the same georeferenced GeoTIFF, through the CLI and the service."""
    tmp = tmp_path_factory.mktemp("shape")
    dem = tmp / "small.tif"
    write_dem(replace(small_terrain(), origin_m=(500_000.0, 4_000_000.0), crs_wkt=UTM_WKT), dem)
    route = tmp / "route.csv"
    route.write_text(ROUTE)
    common = ["--max-candidates", "1", "--samples", "2", "--seed", "3"]
    start, goal = (",".join(str(v) for v in p) for p in (SMALL_START_M, SMALL_GOAL_M))
    argv = ["plan", "--dem", str(dem), "--start", start, "--goal", goal, *common]
    out = tmp / "cli.json"
    assert cli.main([*argv, "--path", str(route), "--out", str(out)]) == 0
    from_cli = json.loads(out.read_text())
    with stack.client() as http:
        r = upload(http, "small.tif", dem.read_bytes())
        assert r.status_code == 201, r.text
        pid = submit(http, r.json()["id"], planner={"max_candidates": 1}, uncertainty=SAMPLES)
        assert wait_for_plan(http, pid, timeout_s=240)["status"] == "succeeded"
        files = {"file": ("route.csv", ROUTE.encode(), "text/csv")}
        r = http.post(f"/api/v1/plans/{pid}/paths/upload", files=files)
        assert r.status_code == 202, r.text
        wait_for_path(http, pid, r.json()["id"])
        from_api = http.get(f"/api/v1/plans/{pid}").json()["result"]
    return {"cli": from_cli, "api": from_api}


def test_the_cli_and_the_service_give_an_operator_path_the_same_keys(
    both: dict[str, Any],
) -> None:
    (cli_entry,) = both["cli"]["operator_paths"]
    (api_entry,) = both["api"]["operator_paths"]
    assert _keys(cli_entry) == _keys(api_entry)
    assert {"name", "status", "smoothed_xyz", "path_map", "uncertainty"} <= set(api_entry)
    # named as the file was, in both
    assert cli_entry["name"] == api_entry["name"] == "route.csv"
    assert cli_entry["label"] == "route" and api_entry["label"] == "op-1"
    assert cli_entry["status"] == cli_entry["simulation"]["status"]
    # the same path driven, placed on the map the same way
    np.testing.assert_allclose(cli_entry["smoothed_xyz"], api_entry["smoothed_xyz"], atol=1e-5)
    np.testing.assert_allclose(cli_entry["path_map"], api_entry["path_map"], atol=1e-5)
    offset = np.subtract(api_entry["path_map"], api_entry["smoothed_xyz"])
    np.testing.assert_allclose(offset, [[500_000.0, 4_000_000.0, 0.0]] * len(offset), atol=1e-5)
    for result in both.values():
        PlanResult.model_validate(result, extra="forbid")


def test_an_entry_without_a_map_frame_has_no_path_map() -> None:
    driven = {
        "smoothed_xyz": [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]],
        "length_m": 1.0,
        "simulation": {"status": "reached", "trajectory": {"t_s": [0.0]}},
    }
    entry = operator_path_entry("op-1", driven)
    assert "path_map" not in entry and "trajectory" not in entry["simulation"]
    assert entry["status"] == "reached" and entry["name"] is None
    placed = operator_path_entry("op-1", driven, map_origin_m=(10.0, 20.0), status="stuck")
    assert placed["path_map"] == [[10.0, 20.0, 1.0], [11.0, 20.0, 1.0]]
    assert placed["status"] == "stuck"
