"""Soil uncertainty, Pareto, operator paths and exports through the real API and workers."""

from __future__ import annotations

import csv
import io
from dataclasses import replace
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from rasterio.crs import CRS
from service_helpers import (
    SMALL_GOAL_M,
    SMALL_START_M,
    assert_problem,
    small_terrain,
    upload,
    wait_for_plan,
)

from roverpath.evaluation.uncertainty import UncertaintySpec
from roverpath.pipeline import run_pipeline
from roverpath.terrain import read_dem_bytes, write_dem

UTM_WKT = CRS.from_epsg(32633).to_wkt()  # WGS 84 / UTM zone 33N


def post_small_terrain(http: httpx.Client, tmp_path: Path, *, georeferenced: bool) -> str:
    terrain = small_terrain()
    if georeferenced:
        terrain = replace(terrain, origin_m=(500_000.0, 4_000_000.0), crs_wkt=UTM_WKT)
    path = tmp_path / "small.tif"
    write_dem(terrain, path)
    r = upload(http, "small.tif", path.read_bytes())
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def small_geotiff_terrain(tmp_path: Path) -> Any:
    """The small terrain as the service holds it after a GeoTIFF round trip (float32)."""
    path = tmp_path / "small.tif"
    write_dem(small_terrain(), path)
    return read_dem_bytes(path.read_bytes(), "small.tif")


def submit(http: httpx.Client, terrain_id: str, **extra: Any) -> str:
    body = {
        "terrain_id": terrain_id,
        "start_m": list(SMALL_START_M),
        "goal_m": list(SMALL_GOAL_M),
        **extra,
    }
    r = http.post("/api/v1/plans", json=body)
    assert r.status_code == 202, r.text
    return str(r.json()["id"])


@pytest.fixture(scope="module")
def georeferenced_plan(stack: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A plan with 12 soil samples per candidate (two Monte Carlo jobs each) on a GeoTIFF."""
    with stack.client() as http:
        tid = post_small_terrain(http, tmp_path_factory.mktemp("geo"), georeferenced=True)
        pid = submit(http, tid, uncertainty={"samples": 12, "seed": 3})
        plan = wait_for_plan(http, pid, timeout_s=240)
    assert plan["status"] == "succeeded", plan
    return plan


def test_monte_carlo_through_the_workers_equals_the_in_process_run(
    georeferenced_plan: dict[str, Any], tmp_path: Path
) -> None:
    result = georeferenced_plan["result"]
    terrain = small_geotiff_terrain(tmp_path)
    local = run_pipeline(
        terrain, SMALL_START_M, SMALL_GOAL_M, uncertainty=UncertaintySpec(12, seed=3)
    ).to_dict()
    assert [c["label"] for c in result["candidates"]] == [c["label"] for c in local["candidates"]]
    for remote, mine in zip(result["candidates"], local["candidates"], strict=True):
        assert remote["uncertainty"] == mine["uncertainty"], remote["label"]
        assert remote["uncertainty"]["samples"] == 12
    assert result["uncertainty"]["recommended"] == local["uncertainty"]["recommended"]
    assert result["uncertainty"]["recommendation"] == local["uncertainty"]["recommendation"]
    assert result["pareto"] == local["pareto"]
    progress = georeferenced_plan["progress"]
    n = len(result["candidates"])
    assert progress["samples"] == {"done": 12 * n, "total": 12 * n}


@pytest.mark.parametrize(
    ("uncertainty", "mentions"),
    [
        ({"samples": 0}, "samples"),
        ({"samples": 5, "spreads": {"cohesion": {"std": 0.1}}}, "unknown soil or model parameter"),
        ({"samples": 5, "spreads": {"gear_efficiency": {"std": 0.1}}}, "gear_efficiency"),
        ({"samples": 5, "spreads": {"cohesion_pa": {"distribution": "beta", "std": 1}}}, ""),
        ({"samples": 5, "energy_percentile": 0}, "energy_percentile"),
        ({"seed": 1}, "samples"),
    ],
)
def test_bad_uncertainty_requests_are_422(
    http: httpx.Client, tmp_path: Path, uncertainty: dict[str, Any], mentions: str
) -> None:
    tid = post_small_terrain(http, tmp_path, georeferenced=False)
    body = {
        "terrain_id": tid,
        "start_m": list(SMALL_START_M),
        "goal_m": list(SMALL_GOAL_M),
        "uncertainty": uncertainty,
    }
    assert_problem(http.post("/api/v1/plans", json=body), 422, mentions=mentions)


def test_an_operator_path_equal_to_a_candidate_gets_its_index(
    http: httpx.Client, georeferenced_plan: dict[str, Any]
) -> None:
    pid = georeferenced_plan["id"]
    cand = georeferenced_plan["result"]["candidates"][0]
    r = http.post(
        f"/api/v1/plans/{pid}/paths",
        json={"name": "copy of A", "waypoints_m": [p[:2] for p in cand["smoothed_xyz"]]},
    )
    assert r.status_code == 202, r.text
    path = r.json()
    assert r.headers["location"] == f"/api/v1/plans/{pid}/paths/{path['id']}"
    assert path["status"] in ("queued", "running")
    done = wait_for_path(http, pid, path["id"])
    assert done["simulation"] == cand["simulation"]
    assert done["status"] == cand["simulation"]["status"]
    listed = http.get(f"/api/v1/plans/{pid}/paths").json()
    assert path["id"] in [p["id"] for p in listed]
    traj = http.get(f"/api/v1/plans/{pid}/paths/{path['id']}/trajectory").json()
    own = http.get(f"/api/v1/plans/{pid}/candidates/{cand['label']}/trajectory").json()
    assert traj["columns"] == own["columns"]


def test_an_operator_path_is_driven_on_the_plans_draws_and_joins_the_comparisons(
    http: httpx.Client, georeferenced_plan: dict[str, Any]
) -> None:
    pid = georeferenced_plan["id"]
    before = georeferenced_plan["result"]
    cand = before["candidates"][0]
    etag = http.get(f"/api/v1/plans/{pid}").headers["ETag"]
    r = http.post(
        f"/api/v1/plans/{pid}/paths",
        json={"name": "A again", "waypoints_m": [p[:2] for p in cand["smoothed_xyz"]]},
    )
    assert r.status_code == 202, r.text
    done = wait_for_path(http, pid, r.json()["id"])
    # the result merges the driven path: a client holding the old ETag is answered anew
    fresh = http.get(f"/api/v1/plans/{pid}", headers={"If-None-Match": etag})
    assert fresh.status_code == 200 and fresh.headers["ETag"] != etag
    again = http.get(f"/api/v1/plans/{pid}", headers={"If-None-Match": fresh.headers["ETag"]})
    assert again.status_code == 304
    op = done["id"]
    # the same path on the same draws: the candidate's distribution, summarised the same way
    own = {
        k: v
        for k, v in cand["uncertainty"].items()
        if k not in ("p_least_energy", "least_energy_draws")
    }
    assert done["uncertainty"] == own
    assert "samples" not in done  # the summary, not every run
    result = http.get(f"/api/v1/plans/{pid}").json()["result"]
    merged = {p["label"]: p for p in result["operator_paths"]}
    assert merged[op]["source"] == "operator"
    assert op in result["pareto"]["operator_paths"]
    # equal runs do not dominate each other: the copy stands where its candidate stands
    assert merged[op]["pareto_optimal"] == cand["pareto_optimal"]
    # ties go to the candidate: the copy never wins a draw, and the candidates keep theirs
    assert merged[op]["uncertainty"]["least_energy_draws"] == 0
    for old, new in zip(before["candidates"], result["candidates"], strict=True):
        assert new["uncertainty"]["p_least_energy"] == old["uncertainty"]["p_least_energy"]
    counts = [p["uncertainty"]["least_energy_draws"] for p in result["candidates"]]
    counts += [p["uncertainty"]["least_energy_draws"] for p in result["operator_paths"]]
    assert sum(counts) == result["uncertainty"]["any_reached_draws"]
    stability = before["uncertainty"]["recommendation_stability"]
    assert result["uncertainty"]["recommendation_stability"] == stability


def wait_for_path(http: httpx.Client, pid: str, path_id: str) -> dict[str, Any]:
    import time

    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        body = dict(http.get(f"/api/v1/plans/{pid}/paths/{path_id}").json())
        if body["status"] not in ("queued", "running"):
            return body
        time.sleep(0.1)
    raise AssertionError(f"operator path {path_id} did not finish")


def test_an_uploaded_csv_path_is_driven(
    http: httpx.Client, georeferenced_plan: dict[str, Any]
) -> None:
    pid = georeferenced_plan["id"]
    text = "x_m,y_m\n1.0,1.0\n3.0,1.5\n5.0,5.0\n"
    r = http.post(
        f"/api/v1/plans/{pid}/paths/upload",
        files={"file": ("route.csv", text.encode(), "text/csv")},
        data={"name": "dog-leg"},
    )
    assert r.status_code == 202, r.text
    done = wait_for_path(http, pid, r.json()["id"])
    assert done["name"] == "dog-leg"
    assert done["waypoints_m"] == [[1.0, 1.0], [3.0, 1.5], [5.0, 5.0]]  # as given
    assert len(done["smoothed_xyz"]) == done["path_point_count"] > 3  # densified to drive
    assert done["simulation"]["status"] in ("reached", "stuck", "rollover", "deviated", "timeout")
    assert done["length_m"] == pytest.approx(
        np.hypot(2, 0.5) + np.hypot(2, 3.5), abs=1e-4
    )  # stored to 0.1 mm


@pytest.mark.parametrize(
    ("body", "status", "mentions"),
    [
        ({"waypoints_m": [[1, 1], [99, 1]]}, 422, "outside the map"),
        ({"waypoints_m": [[1, 1]]}, 422, ""),
        ({"waypoints_m": [[1, 1], [1, 1]]}, 422, "two distinct"),
    ],
)
def test_bad_operator_paths_are_refused(
    http: httpx.Client,
    georeferenced_plan: dict[str, Any],
    body: dict[str, Any],
    status: int,
    mentions: str,
) -> None:
    pid = georeferenced_plan["id"]
    before = http.get(f"/api/v1/plans/{pid}/paths").json()
    assert_problem(http.post(f"/api/v1/plans/{pid}/paths", json=body), status, mentions=mentions)
    assert http.get(f"/api/v1/plans/{pid}/paths").json() == before  # nothing stored


def test_operator_paths_of_an_unknown_plan_are_404(http: httpx.Client) -> None:
    body = {"waypoints_m": [[1, 1], [2, 2]]}
    assert_problem(http.post(f"/api/v1/plans/{'0' * 32}/paths", json=body), 404)
    assert_problem(http.get(f"/api/v1/plans/{'0' * 32}/paths/op-1"), 404)


def test_geojson_of_a_georeferenced_plan_is_in_map_coordinates(
    http: httpx.Client, georeferenced_plan: dict[str, Any]
) -> None:
    pid = georeferenced_plan["id"]
    r = http.get(f"/api/v1/plans/{pid}/paths.geojson")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("application/geo+json")
    doc = r.json()
    result = georeferenced_plan["result"]
    features = {f["properties"]["label"]: f for f in doc["features"]}
    for cand in result["candidates"]:
        coords = np.array(features[cand["label"]]["geometry"]["coordinates"])
        xyz = np.array(cand["smoothed_xyz"])
        assert np.allclose(coords[:, 0] - 500_000.0, xyz[:, 0], atol=1e-3)
        assert np.allclose(coords[:, 1] - 4_000_000.0, xyz[:, 1], atol=1e-3)
        assert features[cand["label"]]["properties"]["recommended"] == (
            cand["label"] == result["recommended"]
        )
    assert CRS.from_wkt(doc["crs"]["properties"]["name"]).to_epsg() == 32633


def test_geojson_of_a_terrain_without_a_crs_is_422(http: httpx.Client, tmp_path: Path) -> None:
    tid = post_small_terrain(http, tmp_path, georeferenced=False)
    pid = submit(http, tid)
    assert wait_for_plan(http, pid, timeout_s=120)["status"] == "succeeded"
    assert_problem(
        http.get(f"/api/v1/plans/{pid}/paths.geojson"), 422, mentions="not georeferenced"
    )


def test_waypoint_lists_follow_the_candidate(
    http: httpx.Client, georeferenced_plan: dict[str, Any]
) -> None:
    pid = georeferenced_plan["id"]
    cand = georeferenced_plan["result"]["candidates"][-1]
    label = cand["label"]
    rows = http.get(f"/api/v1/plans/{pid}/candidates/{label}/waypoints?spacing_m=0.25").json()
    xyz = np.array(cand["smoothed_xyz"])
    assert rows[0]["x_m"] == pytest.approx(xyz[0, 0], abs=1e-4)
    assert (rows[-1]["x_m"], rows[-1]["y_m"]) == pytest.approx(tuple(xyz[-1, :2]), abs=1e-4)
    assert rows[-1]["speed_m_s"] == 0.0 and rows[0]["speed_m_s"] == pytest.approx(0.06)
    gaps = np.diff([r["distance_m"] for r in rows])
    assert np.allclose(gaps, gaps[0], atol=2e-4) and gaps[0] <= 0.25
    text = http.get(f"/api/v1/plans/{pid}/candidates/{label}/waypoints.csv?spacing_m=0.25").text
    assert len(list(csv.DictReader(io.StringIO(text)))) == len(rows)
    assert_problem(http.get(f"/api/v1/plans/{pid}/candidates/ZZ/waypoints"), 404)
    r = http.get(f"/api/v1/plans/{pid}/candidates/{label}/waypoints?spacing_m=-1")
    assert_problem(r, 422)


def test_every_finished_plan_carries_the_pareto_view(
    georeferenced_plan: dict[str, Any],
) -> None:
    result = georeferenced_plan["result"]
    front = result["pareto"]["front"]
    assert front
    for cand in result["candidates"]:
        assert cand["pareto_optimal"] == (cand["label"] in front)


def test_the_python_client_covers_paths_and_exports(
    stack: Any, georeferenced_plan: dict[str, Any], tmp_path: Path
) -> None:
    from roverpath.client import ApiError, RoverpathClient

    pid = georeferenced_plan["id"]
    route = tmp_path / "route.geojson"
    route.write_text(
        '{"type": "LineString", "coordinates": '
        "[[500001.0, 4000001.0], [500003.0, 4000002.0], [500005.0, 4000005.0]]}"
    )
    with RoverpathClient(stack.base_url) as api:
        queued = api.upload_path(pid, route, name="geo route")
        done = api.wait_path(pid, queued["id"], timeout_s=120)
        # GeoJSON in map coordinates lands in the DEM frame (origin 500000, 4000000)
        assert done["waypoints_m"][0] == [1.0, 1.0]
        assert done["waypoints_m"][-1] == [5.0, 5.0]
        assert any(p["id"] == done["id"] for p in api.paths(pid))
        rows = api.waypoints(pid, done["id"], spacing_m=1.0)
        assert rows[-1]["speed_m_s"] == 0.0
        doc = api.paths_geojson(pid)
        assert done["id"] in {f["properties"]["label"] for f in doc["features"]}
        with pytest.raises(ApiError) as err:
            api.submit_path(pid, [(1.0, 1.0), (80.0, 1.0)])
        assert err.value.status == 422
