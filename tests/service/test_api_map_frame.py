"""Start and goal in the map frame or in lon/lat, through the real HTTP API and worker: the
same plan as in the DEM frame, ``path_map`` and the terrain's CRS and transform in the result
(as ``roverpath plan`` builds them), and every refusal a 422 naming the field, nothing stored."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import httpx
import numpy as np
import pytest
from pyproj import Transformer
from service_helpers import assert_problem, dem_file, small_terrain, upload, wait_for_plan

from frame_helpers import UTM_ORIGIN_M, utm_dem
from roverpath.cli import main
from roverpath.client import ApiError, RoverpathClient
from roverpath.pipeline import run_pipeline
from roverpath.terrain import read_dem

START_M = (1.0, 1.0)
GOAL_M = (4.0, 4.0)
OX, OY = UTM_ORIGIN_M


@pytest.fixture(scope="module")
def utm(stack: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    path = utm_dem(tmp_path_factory.mktemp("utm"))
    with stack.client() as http:
        r = upload(http, "utm.tif", path.read_bytes())
    assert r.status_code == 201, r.text
    return {"record": r.json(), "path": path}


@pytest.fixture()
def unchanged(stack: Any) -> Iterator[None]:
    before = stack.store.fingerprint()
    yield
    assert stack.store.fingerprint() == before, "a refused request changed the store"


def _run(http: httpx.Client, body: dict[str, Any]) -> dict[str, Any]:
    r = http.post("/api/v1/plans", json=body)
    assert r.status_code == 202, r.text
    done = wait_for_plan(http, r.json()["id"], timeout_s=240)
    assert done["status"] == "succeeded", done
    return done


def test_start_map_plans_the_same_as_start_m_with_path_map(
    http: httpx.Client, utm: dict[str, Any]
) -> None:
    terrain_id = utm["record"]["id"]
    assert utm["record"]["origin_m"] == [OX, OY]
    in_dem = _run(
        http, {"terrain_id": terrain_id, "start_m": list(START_M), "goal_m": list(GOAL_M)}
    )["result"]
    start_map = [OX + START_M[0], OY + START_M[1]]
    goal_map = [OX + GOAL_M[0], OY + GOAL_M[1]]
    done = _run(http, {"terrain_id": terrain_id, "start_map": start_map, "goal_map": goal_map})
    assert done["request"]["start_m"] == list(START_M)
    assert done["request"]["endpoints_given"] == {"start_map": start_map, "goal_map": goal_map}
    in_map = done["result"]
    assert [c["label"] for c in in_map["candidates"]] == [c["label"] for c in in_dem["candidates"]]
    for got, want in zip(in_map["candidates"], in_dem["candidates"], strict=True):
        assert got["nodes"] == want["nodes"] and got["path_xyz"] == want["path_xyz"]
        xyz = np.asarray(got["path_xyz"])
        assert np.array_equal(np.asarray(got["path_map"]), xyz + np.array([OX, OY, 0.0]))

    # the in-process chain (roverpath plan) builds the same map-frame blocks
    expected = run_pipeline(read_dem(str(utm["path"])), START_M, GOAL_M).to_dict()
    assert in_map["terrain"] == expected["terrain"]
    assert in_map["terrain"]["transform"] == [OX - 0.125, 0.25, 0.0, OY + 9.875, 0.0, -0.25]
    assert [c["path_map"] for c in in_map["candidates"]] == [
        c["path_map"] for c in expected["candidates"]
    ]

    # the waypoint exports carry the map frame beside the DEM frame
    rows = http.get(f"/api/v1/plans/{done['id']}/candidates/A/waypoints").json()
    assert rows[0]["x_map"] == pytest.approx(OX + rows[0]["x_m"], abs=1e-4)
    assert rows[-1]["y_map"] == pytest.approx(OY + rows[-1]["y_m"], abs=1e-4)
    csv_text = http.get(f"/api/v1/plans/{done['id']}/candidates/A/waypoints.csv").text
    assert csv_text.splitlines()[0].endswith(",x_map,y_map")

    # so do the trajectories: x_map/y_map right after y_m, the DEM frame shifted by the origin
    columns = http.get(f"/api/v1/plans/{done['id']}/candidates/A/trajectory").json()["columns"]
    names = list(columns)
    assert names[names.index("y_m") + 1 : names.index("y_m") + 3] == ["x_map", "y_map"]
    assert np.allclose(np.asarray(columns["x_map"]), np.asarray(columns["x_m"]) + OX, atol=1e-4)
    assert np.allclose(np.asarray(columns["y_map"]), np.asarray(columns["y_m"]) + OY, atol=1e-4)
    header = http.get(f"/api/v1/plans/{done['id']}/candidates/A/trajectory.csv").text
    assert ",y_m,x_map,y_map," in header.splitlines()[0]


def test_start_lonlat_is_converted_on_the_dems_body(
    http: httpx.Client, utm: dict[str, Any]
) -> None:
    to_lonlat = Transformer.from_crs("EPSG:32633", "EPSG:4326", always_xy=True)
    start = list(to_lonlat.transform(OX + START_M[0], OY + START_M[1]))
    goal = list(to_lonlat.transform(OX + GOAL_M[0], OY + GOAL_M[1]))
    r = http.post(
        "/api/v1/plans",
        json={"terrain_id": utm["record"]["id"], "start_lonlat": start, "goal_lonlat": goal},
    )
    assert r.status_code == 202, r.text
    request = r.json()["request"]
    assert request["start_m"] == pytest.approx(list(START_M), abs=1e-6)
    assert request["goal_m"] == pytest.approx(list(GOAL_M), abs=1e-6)
    assert http.delete(f"/api/v1/plans/{r.json()['id']}").status_code in (200, 409)


@pytest.fixture(scope="module")
def plain(stack: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    name, content, fields = dem_file("npy", small_terrain(), tmp_path_factory.mktemp("plain"))
    with stack.client() as http:
        r = upload(http, name, content, fields)
    assert r.status_code == 201, r.text
    return dict(r.json())


@pytest.mark.parametrize(
    ("body", "field", "mentions"),
    [
        ({"start_m": [1, 1], "goal_map": [OX + 4, OY + 4]}, "start_m, goal_map", "one frame"),
        ({}, "start_m, goal_m", "give the start and goal"),
        ({"start_map": [OX + 1, OY + 1]}, "goal_map", "missing"),
        ({"start_lonlat": [15.0, 36.1], "goal_lonlat": [15.0, 36.2]}, "start_lonlat", "outside"),
    ],
)
def test_bad_frames_are_422_naming_the_field(
    http: httpx.Client,
    utm: dict[str, Any],
    unchanged: None,
    body: dict[str, Any],
    field: str,
    mentions: str,
) -> None:
    r = http.post("/api/v1/plans", json={"terrain_id": utm["record"]["id"], **body})
    problem = assert_problem(r, 422, mentions=mentions)
    assert problem["field"] == field


@pytest.mark.parametrize("frame", ["map", "lonlat"])
def test_map_or_lonlat_on_a_dem_without_crs_is_422(
    http: httpx.Client, plain: dict[str, Any], unchanged: None, frame: str
) -> None:
    r = http.post(
        "/api/v1/plans",
        json={"terrain_id": plain["id"], f"start_{frame}": [1, 1], f"goal_{frame}": [5, 5]},
    )
    problem = assert_problem(r, 422, mentions="not georeferenced")
    assert problem["field"] == f"start_{frame}"


def test_a_latitude_past_the_pole_is_refused_by_the_schema(
    http: httpx.Client, utm: dict[str, Any], unchanged: None
) -> None:
    body = {"terrain_id": utm["record"]["id"], "start_lonlat": [15, 95], "goal_lonlat": [15, 36]}
    assert_problem(http.post("/api/v1/plans", json=body), 422)


def test_client_and_submit_cli_take_map_and_lonlat_frames(
    stack: Any, utm: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    terrain_id = utm["record"]["id"]
    with RoverpathClient(stack.base_url) as api:
        plan = api.submit_plan(
            terrain_id, start_map=(OX + START_M[0], OY + START_M[1]), goal_map=(OX + 4, OY + 4)
        )
        assert plan["request"]["start_m"] == list(START_M)
        assert plan["request"]["goal_m"] == [4.0, 4.0]
        api.cancel_plan(plan["id"])
        with pytest.raises(ApiError) as info:  # a mix of frames is the API's 422
            api.submit_plan(terrain_id, START_M, goal_map=(OX + 4, OY + 4))
        assert info.value.status == 422 and "one frame" in str(info.value)

    base = ["submit", "--api", stack.base_url, "--terrain-id", terrain_id, "--no-wait"]
    assert main([*base, f"--start-map={OX + 1},{OY + 1}", f"--goal-map={OX + 4},{OY + 4}"]) == 0
    plan_id = capsys.readouterr().out.strip()
    with RoverpathClient(stack.base_url) as api:
        assert api.get_plan(plan_id)["request"]["endpoints_given"] == {
            "start_map": [OX + 1, OY + 1],
            "goal_map": [OX + 4, OY + 4],
        }
        api.cancel_plan(plan_id)
    # a mix is refused with the API's sentence, exit 2
    assert main([*base, "--start=1,1", f"--goal-map={OX + 4},{OY + 4}"]) == 2
    assert "one frame" in capsys.readouterr().err
