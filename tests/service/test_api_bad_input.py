"""Every bad input gets the right status, a problem+json a person can act on, and changes
nothing stored (the store's keys and values are the same before and after)."""

from __future__ import annotations

import io
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from service_helpers import (
    MAX_GRID_CELLS,
    MAX_UPLOAD_BYTES,
    assert_problem,
    dem_file,
    small_terrain,
    upload,
)

from roverpath.terrain import make_terrain, write_dem


@pytest.fixture()
def unchanged(stack: Any) -> Iterator[None]:
    """Fails the test when the store changed while it ran."""
    before = stack.store.fingerprint()
    yield
    assert stack.store.fingerprint() == before, "a refused request changed the store"


@pytest.fixture(scope="module")
def terrain_with_nodata(stack: Any) -> dict[str, Any]:
    z = np.array(small_terrain().elevation_m)
    z[:10, 30:] = np.nan  # the north-east corner has no data
    terrain = make_terrain(z, 0.16, "npy")
    buffer = io.BytesIO()
    np.save(buffer, np.asarray(terrain.elevation_m))
    with stack.client() as http:
        r = upload(http, "holes.npy", buffer.getvalue(), {"resolution_m": "0.16"})
    assert r.status_code == 201, r.text
    return dict(r.json())


def test_text_file_is_415(http: httpx.Client, unchanged: None) -> None:
    r = upload(http, "notes.txt", b"these are my notes, not a DEM\n" * 20)
    body = assert_problem(r, 415, mentions="supported formats")
    assert body["type"] == "urn:roverpath:problem:unreadable-terrain"
    assert body["field"] == "file"


def test_corrupt_geotiff_is_415(http: httpx.Client, tmp_path: Path, unchanged: None) -> None:
    path = tmp_path / "dem.tif"
    write_dem(small_terrain(), path)
    content = path.read_bytes()
    r = upload(http, "dem.tif", content[: len(content) // 2])
    assert_problem(r, 415)


def test_wrong_extension_for_content_is_refused(http: httpx.Client, unchanged: None) -> None:
    r = upload(http, "dem.tif", b"ncols 3\nnrows 3\n")
    assert r.status_code in (415, 422)
    assert_problem(r, r.status_code)


def test_npy_without_resolution_is_422(http: httpx.Client, tmp_path: Path, unchanged: None) -> None:
    name, content, _ = dem_file("npy", small_terrain(), tmp_path)
    body = assert_problem(upload(http, name, content), 422, mentions="resolution_m")
    assert body["field"] == "resolution_m"


def test_empty_upload_is_422(http: httpx.Client, unchanged: None) -> None:
    assert_problem(upload(http, "dem.tif", b""), 422, mentions="empty")


def test_missing_file_field_is_422(http: httpx.Client, unchanged: None) -> None:
    r = http.post("/api/v1/terrains", data={"resolution_m": "1"})
    body = assert_problem(r, 422, mentions="file")
    assert body["errors"]


def test_huge_declared_upload_is_413_before_the_body_is_read(
    http: httpx.Client, unchanged: None
) -> None:
    total = 50 * MAX_UPLOAD_BYTES
    sent = 0

    def body() -> Iterator[bytes]:
        nonlocal sent
        chunk = b"\0" * (1 << 16)
        while sent < total:
            sent += len(chunk)
            yield chunk

    r = http.post(
        "/api/v1/terrains",
        content=body(),
        headers={
            "content-type": "multipart/form-data; boundary=x",
            "content-length": str(total),
        },
    )
    assert_problem(r, 413, mentions="limit")
    assert sent < total // 10, f"the client had to send {sent} of {total} bytes"


def test_huge_streamed_upload_is_413_once_past_the_limit(
    http: httpx.Client, unchanged: None
) -> None:
    total = 50 * MAX_UPLOAD_BYTES
    sent = 0

    def body() -> Iterator[bytes]:
        nonlocal sent
        yield (
            b'--x\r\nContent-Disposition: form-data; name="file"; filename="big.npy"\r\n'
            b"Content-Type: application/octet-stream\r\n\r\n"
        )
        chunk = b"\0" * (1 << 16)
        while sent < total:
            sent += len(chunk)
            yield chunk
        yield b"\r\n--x--\r\n"

    # no Content-Length: chunked, so the server can only count as it reads
    r = http.post(
        "/api/v1/terrains",
        content=body(),
        headers={"content-type": "multipart/form-data; boundary=x"},
    )
    body_ = assert_problem(r, 413, mentions="ROVERPATH_MAX_UPLOAD_BYTES")
    assert body_["type"] == "urn:roverpath:problem:too-large"
    assert sent < total // 4, f"the client had to send {sent} of {total} bytes"


def test_dem_over_the_cell_limit_is_413(http: httpx.Client, unchanged: None) -> None:
    side = int(MAX_GRID_CELLS**0.5) + 10
    buffer = io.BytesIO()
    np.save(buffer, np.zeros((side, side), dtype=np.float32))
    assert len(buffer.getvalue()) < MAX_UPLOAD_BYTES
    r = upload(http, "large.npy", buffer.getvalue(), {"resolution_m": "1"})
    body = assert_problem(r, 413, mentions="crop or downsample")
    assert body["type"] == "urn:roverpath:problem:terrain-too-large"


def test_fractal_over_the_cell_limit_is_413(http: httpx.Client, unchanged: None) -> None:
    assert_problem(http.post("/api/v1/terrains/fractal", json={"nodes": 2000}), 413)


def test_start_outside_the_map_is_422(
    http: httpx.Client, terrain_with_nodata: dict[str, Any], unchanged: None
) -> None:
    r = http.post(
        "/api/v1/plans",
        json={"terrain_id": terrain_with_nodata["id"], "start_m": [9, 9], "goal_m": [3, 3]},
    )
    body = assert_problem(r, 422, mentions="outside the map")
    assert body["field"] == "start_m"


def test_goal_on_nodata_is_422(
    http: httpx.Client, terrain_with_nodata: dict[str, Any], unchanged: None
) -> None:
    r = http.post(
        "/api/v1/plans",
        json={"terrain_id": terrain_with_nodata["id"], "start_m": [1, 1], "goal_m": [6.0, 6.0]},
    )
    body = assert_problem(r, 422, mentions="nodata")
    assert body["field"] == "goal_m"


def test_start_and_goal_on_one_cell_is_422(
    http: httpx.Client, terrain_with_nodata: dict[str, Any], unchanged: None
) -> None:
    r = http.post(
        "/api/v1/plans",
        json={"terrain_id": terrain_with_nodata["id"], "start_m": [1, 1], "goal_m": [1.01, 1]},
    )
    assert_problem(r, 422, mentions="same cell")


@pytest.mark.parametrize(
    ("change", "mentions"),
    [
        ({"rover": "curiosity"}, "unknown rover"),
        ({"soil": "cheese"}, "unknown soil"),
        ({"planner": {"w_l_min": 0.5, "w_l_max": 0.1}}, "w_l"),
    ],
)
def test_unknown_presets_and_bad_planner_settings_are_422(
    http: httpx.Client,
    terrain_with_nodata: dict[str, Any],
    change: dict[str, Any],
    mentions: str,
    unchanged: None,
) -> None:
    body = {"terrain_id": terrain_with_nodata["id"], "start_m": [1, 1], "goal_m": [3, 3]}
    assert_problem(http.post("/api/v1/plans", json={**body, **change}), 422, mentions=mentions)


def test_unknown_terrain_in_a_plan_is_404(http: httpx.Client, unchanged: None) -> None:
    r = http.post(
        "/api/v1/plans",
        json={"terrain_id": "0" * 32, "start_m": [1, 1], "goal_m": [3, 3]},
    )
    assert_problem(r, 404, mentions="POST /api/v1/terrains")


@pytest.mark.parametrize(
    "path",
    [
        "/api/v1/terrains/" + "0" * 32,
        "/api/v1/terrains/not-an-id",
        "/api/v1/terrains/" + "0" * 32 + "/elevation",
        "/api/v1/plans/" + "0" * 32,
        "/api/v1/plans/" + "0" * 32 + "/events",
        "/api/v1/plans/" + "0" * 32 + "/candidates/A/trajectory",
        "/api/v1/plans/" + "0" * 32 + "/candidates/A/trajectory.csv",
        "/api/v1/no-such-thing",
        "/nowhere",
    ],
)
def test_unknown_ids_and_routes_are_404(http: httpx.Client, path: str, unchanged: None) -> None:
    assert_problem(http.get(path), 404)


def test_cancel_unknown_plan_is_404(http: httpx.Client, unchanged: None) -> None:
    assert_problem(http.delete("/api/v1/plans/" + "0" * 32), 404)


def test_malformed_json_is_422(http: httpx.Client, unchanged: None) -> None:
    r = http.post(
        "/api/v1/plans",
        content=b'{"terrain_id": "abc", "start_m": [1,',
        headers={"content-type": "application/json"},
    )
    assert_problem(r, 422, mentions="not valid JSON")


@pytest.mark.parametrize(
    ("body", "mentions"),
    [
        ({"terrain_id": "abc", "start_m": [1], "goal_m": [1, 2]}, "start_m"),
        ({"terrain_id": "abc", "start_m": ["a", 2], "goal_m": [1, 2]}, "start_m"),
        ({"terrain_id": "abc", "start_m": [1, 2], "goal_m": [1, 2], "colour": "red"}, "colour"),
    ],
)
def test_body_not_matching_the_schema_is_422(
    http: httpx.Client, body: dict[str, Any], mentions: str, unchanged: None
) -> None:
    problem = assert_problem(http.post("/api/v1/plans", json=body), 422, mentions=mentions)
    assert problem["errors"]


def test_a_goal_without_a_start_is_422_naming_the_start(
    http: httpx.Client, unchanged: None
) -> None:
    # checked before the terrain is looked up: start and goal may come in any one frame
    r = http.post("/api/v1/plans", json={"terrain_id": "abc", "goal_m": [1, 2]})
    assert assert_problem(r, 422, mentions="start_m")["field"] == "start_m"


@pytest.mark.parametrize("coordinate", [True, "1.5", None])
def test_a_coordinate_that_is_no_json_number_is_422(
    http: httpx.Client, unchanged: None, coordinate: Any
) -> None:
    """The schema says number: a boolean or a numeric string is not read as one (schemathesis
    found a polygon vertex ``[false, 0]`` accepted as (0, 0))."""
    body = {"terrain_id": "abc", "start_m": [coordinate, 1.0], "goal_m": [1, 2]}
    assert_problem(http.post("/api/v1/plans", json=body), 422, mentions="start_m")


def test_wrong_method_is_405(http: httpx.Client, unchanged: None) -> None:
    assert_problem(http.put("/api/v1/plans"), 405, mentions="allowed")


@pytest.mark.parametrize(
    ("path", "allowed"),
    [
        ("/api/v1/plans", "GET, HEAD, POST"),
        ("/api/v1/plans/0123", "GET, HEAD, DELETE"),
        ("/api/v1/terrains/0123/soil-maps", "GET, HEAD, POST"),
        ("/healthz", "GET, HEAD"),
    ],
)
def test_a_405_allows_every_method_of_the_path(
    http: httpx.Client, unchanged: None, path: str, allowed: str
) -> None:
    """Starlette's 405 named only the methods of the first route on the path."""
    r = http.request("OPTIONS", path)
    assert_problem(r, 405, mentions=allowed)
    assert r.headers["allow"] == allowed


def test_oversized_json_body_is_413(http: httpx.Client, unchanged: None) -> None:
    r = http.post(
        "/api/v1/plans",
        content=b"[" + b"1," * (1 << 20) + b"1]",
        headers={"content-type": "application/json"},
    )
    assert_problem(r, 413, mentions="ROVERPATH_MAX_JSON_BYTES")
