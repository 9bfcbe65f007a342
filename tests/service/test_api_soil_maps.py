"""Soil maps beside a terrain through the real API and workers: store, read, plan on them."""

from __future__ import annotations

import io
import uuid
from collections.abc import Iterator
from typing import Any

import httpx
import numpy as np
import pytest
from service_helpers import assert_problem, upload, wait_for_plan

from roverpath.errors import InputError
from roverpath.pipeline import run_pipeline
from roverpath.planning import PlannerSpec
from roverpath.services.soil_maps import SoilMapService
from roverpath.services.terrains import TerrainService, UploadParser
from roverpath.store import Store
from roverpath.terrain.model import make_terrain
from roverpath.terrain.soil_map import make_soil_map

FIRM, LOOSE = "lete-sand", "lunar-regolith-simulant"
CELL_M, COLS, ROWS, CENTRE_Y_M = 0.1, 81, 61, 3.0
START_M, GOAL_M = (1.0, CENTRE_Y_M), (7.0, CENTRE_Y_M)
LEGEND = f"0={FIRM},1={LOOSE}"


def mound() -> np.ndarray:
    """The mirror-symmetric mound scene of tests/planning/test_soil_planning.py."""
    x = np.arange(COLS) * CELL_M
    y = (ROWS - 1 - np.arange(ROWS)) * CELL_M
    X, Y = np.meshgrid(x, y)
    return 0.8 * np.exp(-((X - 4.0) ** 2 + (Y - CENTRE_Y_M) ** 2) / (2 * 0.5**2))


def loose_north() -> np.ndarray:
    y = (ROWS - 1 - np.arange(ROWS))[:, None] * CELL_M * np.ones((1, COLS))
    return (y >= CENTRE_Y_M - 1e-9).astype(np.uint8)


def npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


@pytest.fixture(scope="module")
def terrain_id(stack: Any) -> str:
    with stack.client() as http:
        r = upload(http, "mound.npy", npy(mound()), {"resolution_m": repr(CELL_M)})
        assert r.status_code == 201, r.text
        return str(r.json()["id"])


def post_map(http: httpx.Client, tid: str, classes: np.ndarray, legend: str) -> httpx.Response:
    return http.post(
        f"/api/v1/terrains/{tid}/soil-maps",
        files={"file": ("soil.npy", npy(classes), "application/octet-stream")},
        data={"legend": legend},
    )


def test_a_stored_soil_map_reads_back_cell_for_cell(http: httpx.Client, terrain_id: str) -> None:
    classes = loose_north()
    r = post_map(http, terrain_id, classes, LEGEND)
    assert r.status_code == 201, r.text
    record = r.json()
    assert r.headers["location"] == f"/api/v1/terrains/{terrain_id}/soil-maps/{record['id']}"
    assert record["legend"] == {"0": FIRM, "1": LOOSE}
    assert record["class_counts"] == {
        "0": int((classes == 0).sum()),
        "1": int((classes == 1).sum()),
    }
    full = http.get(f"/api/v1/terrains/{terrain_id}/soil-maps/{record['id']}?classes=true").json()
    assert np.array_equal(np.array(full["classes"]), classes)
    listed = http.get(f"/api/v1/terrains/{terrain_id}/soil-maps").json()
    assert record["id"] in [m["id"] for m in listed]


def test_painted_regions_cover_the_cells_inside(http: httpx.Client, terrain_id: str) -> None:
    body = {
        "default_soil": LOOSE,
        "regions": [{"polygon_m": [[-1, -1], [9, -1], [9, 2.95], [-1, 2.95]], "soil": FIRM}],
    }
    r = http.post(f"/api/v1/terrains/{terrain_id}/soil-maps/regions", json=body)
    assert r.status_code == 201, r.text
    sid = r.json()["id"]
    grid = np.array(
        http.get(f"/api/v1/terrains/{terrain_id}/soil-maps/{sid}?classes=true").json()["classes"]
    )
    legend = {int(k): v for k, v in r.json()["legend"].items()}
    names = np.vectorize(legend.get)(grid)
    assert (names[31:] == FIRM).all() and (names[:31] == LOOSE).all()  # rows below y = 2.95 m


@pytest.mark.parametrize(
    ("classes", "legend", "status", "mentions"),
    [
        (np.zeros((10, 10), dtype=np.uint8), LEGEND, 422, "61×81"),
        (loose_north(), "0=lete-sand,1=quicksand", 422, "quicksand"),
        (loose_north() * 2, LEGEND, 422, "legend"),
        (loose_north(), "nonsense", 422, ""),
    ],
)
def test_bad_soil_maps_are_refused_and_nothing_is_stored(
    http: httpx.Client,
    terrain_id: str,
    classes: np.ndarray,
    legend: str,
    status: int,
    mentions: str,
) -> None:
    before = http.get(f"/api/v1/terrains/{terrain_id}/soil-maps").json()
    assert_problem(post_map(http, terrain_id, classes, legend), status, mentions=mentions)
    assert http.get(f"/api/v1/terrains/{terrain_id}/soil-maps").json() == before


def test_soil_maps_of_unknown_terrains_and_ids_are_404(http: httpx.Client, terrain_id: str) -> None:
    assert_problem(post_map(http, "0" * 32, loose_north(), LEGEND), 404)
    assert_problem(http.get(f"/api/v1/terrains/{terrain_id}/soil-maps/{'1' * 32}"), 404)
    body = {
        "terrain_id": terrain_id,
        "start_m": list(START_M),
        "goal_m": list(GOAL_M),
        "soil_map_id": "1" * 32,
    }
    assert_problem(http.post("/api/v1/plans", json=body), 404, mentions="soil map")


def test_a_plan_on_a_half_loose_map_takes_the_firm_side_as_in_process(
    http: httpx.Client, terrain_id: str
) -> None:
    sid = post_map(http, terrain_id, loose_north(), LEGEND).json()["id"]
    body = {
        "terrain_id": terrain_id,
        "start_m": list(START_M),
        "goal_m": list(GOAL_M),
        "soil_map_id": sid,
        "planner": {"max_candidates": 4},
    }
    r = http.post("/api/v1/plans", json=body)
    assert r.status_code == 202, r.text
    plan = wait_for_plan(http, r.json()["id"], timeout_s=240)
    assert plan["status"] == "succeeded", plan
    result = plan["result"]
    centre_row = (ROWS - 1) // 2
    for cand in result["candidates"]:
        rows = {r for r, _ in cand["nodes"] if r != centre_row}
        assert rows and min(rows) > centre_row, cand["label"]  # south of the centre line
    terrain = make_terrain(mound(), CELL_M, "npy")
    soil_map = make_soil_map(loose_north(), {0: FIRM, 1: LOOSE}, terrain)
    local = run_pipeline(
        terrain, START_M, GOAL_M, spec=PlannerSpec(max_candidates=4), soil_map=soil_map
    ).to_dict()
    assert result["recommended"] == local["recommended"]
    for remote, mine in zip(result["candidates"], local["candidates"], strict=True):
        assert remote["nodes"] == mine["nodes"]
        assert remote["simulation"]["energy_wh"] == mine["simulation"]["energy_wh"]


def test_the_python_client_paints_a_map_and_submits_on_it_once(stack: Any, terrain_id: str) -> None:
    from roverpath.client import RoverpathClient

    with RoverpathClient(stack.base_url) as api:
        record = api.paint_soil_map(
            terrain_id,
            LOOSE,
            [{"polygon_m": [[-1, -1], [9, -1], [9, 2.95], [-1, 2.95]], "soil": FIRM}],
        )
        kwargs: dict[str, Any] = {"soil_map_id": record["id"], "idempotency_key": "soil-run-1"}
        first = api.submit_plan(terrain_id, START_M, GOAL_M, **kwargs)
        again = api.submit_plan(terrain_id, START_M, GOAL_M, **kwargs)
        assert again["id"] == first["id"]  # a retried call made no second plan
        assert first["id"] in [p["id"] for p in api.list_plans()]
        api.cancel_plan(first["id"])


class ChunkedOnly(io.BytesIO):
    """An upload stream that refuses to be read whole: every read names a size (the label
    check's bounded head, the confined reader's 1 MiB copies), none is ``read()``."""

    def __init__(self, data: bytes) -> None:
        super().__init__(data)
        self.sizes: list[int] = []

    def read(self, size: int | None = -1) -> bytes:
        assert size is not None and size > 0, f"read({size}): the whole upload at once"
        self.sizes.append(size)
        return super().read(size)


@pytest.fixture()
def soil_maps(redis_url: str) -> Iterator[SoilMapService]:
    store = Store.from_url(redis_url, key_prefix=f"soil-maps-{uuid.uuid4().hex[:12]}")
    store.terrains.tile_cells = 16  # 4 × 6 tiles for the 61×81 mound
    try:
        yield SoilMapService(TerrainService(store, max_grid_cells=1 << 20, parser=UploadParser()))
    finally:
        store.purge()
        store.close()


def test_an_upload_reads_no_elevation_and_the_file_in_chunks(soil_maps: SoilMapService) -> None:
    """The soil map needs the terrain's grid, not its elevations (the whole terrain was
    decoded before) and streams the file to the reader (it was read whole into memory)."""
    store = soil_maps.store
    tid = store.terrains.save(make_terrain(mound(), CELL_M, "npy")).id
    before = store.terrains.tiles_fetched
    stream = ChunkedOnly(npy(loose_north()))
    record = soil_maps.upload(tid, stream, "soil.npy", LEGEND)
    assert store.terrains.tiles_fetched == before  # no elevation tile read
    assert 1 << 20 in stream.sizes  # copied to the confined reader in 1 MiB pieces
    stored = store.terrains.load_soil_map(tid, record["id"])
    assert stored is not None
    np.testing.assert_array_equal(stored.classes, loose_north())
    # the same refusals, from the grid alone
    with pytest.raises(InputError, match="61×81"):
        soil_maps.upload(tid, ChunkedOnly(npy(np.zeros((10, 10), np.uint8))), "s.npy", LEGEND)
    with pytest.raises(InputError, match="empty"):
        soil_maps.upload(tid, ChunkedOnly(b""), "s.npy", LEGEND)
    painted = soil_maps.from_regions(tid, FIRM, [], None)
    assert painted["class_counts"] == {"0": ROWS * COLS}
    assert store.terrains.tiles_fetched == before
