"""Terrains stored as tiles (roverpath.store.tiles, store/terrains.py), on the session's Redis
under a key prefix of this module's: bit-exact round trips, window reads that fetch only the
tiles they touch (counted by the repository), atomic saves and deletes, the worker cache of
tiles, and terrains stored whole by the version before tiles."""

from __future__ import annotations

import io
import uuid
from collections.abc import Iterator
from dataclasses import replace

import httpx
import numpy as np
import pytest
from stack_launcher import ServiceStack

from roverpath.dynamics import DynamicsParams
from roverpath.errors import PlacementError
from roverpath.jobs import steps
from roverpath.pipeline import stages
from roverpath.pipeline.corridor import Corridor, corridor_windows, margin_m
from roverpath.services.plans import PlanService
from roverpath.store import Store, codec
from roverpath.store import terrains as terrains_module
from roverpath.store.tiles import TileGrid, decode_tile, encode_tile
from roverpath.terrain.fractal import FractalSpec, fbm_surface, fractal_terrain
from roverpath.terrain.frames import map_xy_of_dem
from roverpath.terrain.model import Terrain, make_terrain
from roverpath.terrain.sampling import bilinear_elevation

UTM = 'PROJCS["WGS 84 / UTM zone 33N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563]],PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],PARAMETER["latitude_of_origin",0],PARAMETER["central_meridian",15],PARAMETER["scale_factor",0.9996],PARAMETER["false_easting",500000],PARAMETER["false_northing",0],UNIT["metre",1]]'  # noqa: E501
TILE = 16


def _store(redis_url: str, cache_bytes: int = 0) -> Store:
    s = Store.from_url(
        redis_url, key_prefix=f"tiles-{uuid.uuid4().hex[:12]}", cache_bytes=cache_bytes
    )
    s.terrains.tile_cells = TILE
    return s


@pytest.fixture()
def store(redis_url: str) -> Iterator[Store]:
    s = _store(redis_url)
    try:
        yield s
    finally:
        s.purge()
        s.close()


def _terrain(rows: int = 53, cols: int = 41, *, float32: bool = False) -> Terrain:
    """An fBm terrain of a shape no tile size divides, with a nodata hole, on a UTM origin."""
    z = 12.5 * fbm_surface(max(rows, cols), 0.8, seed=3)[:rows, :cols] + 1234.0
    if float32:
        z = z.astype(np.float32).astype(np.float64)
    z[5:9, 30:33] = np.nan
    return make_terrain(
        z, 0.25, "geotiff", origin_m=(500_000.0, 4_000_000.0), crs_wkt=UTM, max_cells=z.size
    )


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def _legacy_save(store: Store, terrain: Terrain, owner: str = "public") -> str:
    """A terrain as the version before tiles stored it: one hash with one ``elevation``."""
    tid = uuid.uuid4().hex
    key = store.keys.terrain(tid)
    store.redis.hset(
        key,
        mapping={
            "record": codec.dumps_json({**terrain.summary(), "name": None, "created_at": 0.0}),
            "grid": codec.dumps_json(codec.terrain_grid(terrain)),
            "elevation": codec.pack_elevation(terrain.elevation_m),
            "owner": owner,
        },
    )
    store.redis.expire(key, 600)
    return tid


@pytest.mark.parametrize("float32", [False, True])
def test_tile_bytes_round_trip_bit_exact(float32: bool) -> None:
    z = _terrain(float32=float32).elevation_m
    dtype = "float32" if float32 else "float64"
    back = decode_tile(encode_tile(z, dtype), z.shape, dtype)
    assert np.array_equal(_bits(back), _bits(z))
    with pytest.raises(ValueError, match="values"):
        decode_tile(encode_tile(z[:-1], dtype), z.shape, dtype)


@pytest.mark.parametrize("float32", [False, True])
def test_saved_terrain_reads_back_bit_identical(store: Store, float32: bool) -> None:
    terrain = _terrain(float32=float32)
    record = store.terrains.save(terrain, name="site")
    key = store.keys.terrain(record.id)
    fields = {k.decode() for k in store.redis.hkeys(key)}
    tiles = TileGrid(terrain.rows, terrain.cols, TILE)
    assert fields == {"record", "grid", "owner"} | {
        f"tile:{ti}:{tj}" for ti, tj in tiles.all_tiles()
    }
    grid = store.terrains.grid(record.id)
    assert grid is not None
    assert (grid["rows"], grid["cols"], grid["tile_cells"]) == (53, 41, TILE)
    assert grid["dtype"] == ("float32" if float32 else "float64")
    assert grid["crs_wkt"] == UTM and grid["transform"][0] == 500_000.0 - 0.125
    back = store.terrains.load(record.id)
    assert back is not None
    assert np.array_equal(_bits(back.elevation_m), _bits(terrain.elevation_m))
    assert (back.origin_m, back.crs_wkt, back.resolution_m) == (
        terrain.origin_m,
        UTM,
        terrain.resolution_m,
    )
    assert store.terrains.tiles_fetched == tiles.count
    assert not store.redis.exists(store.keys.terrain_staging(record.id))


def test_window_reads_only_its_tiles_and_keeps_the_map_frame(store: Store) -> None:
    terrain = _terrain()
    tid = store.terrains.save(terrain).id
    before = store.terrains.tiles_fetched
    # rows 17–33 and cols 3–18 touch tile rows 1–2 and tile cols 0–1: four tiles
    window = store.terrains.load_window(tid, 17, 34, 3, 19)
    assert window is not None
    assert store.terrains.tiles_fetched - before == 4
    assert np.array_equal(_bits(window.elevation_m), _bits(terrain.elevation_m[17:34, 3:19]))
    # the window's lower-left cell is cell [33, 3] of the terrain: same map point
    assert window.origin_m == map_xy_of_dem(terrain, *terrain.node_xy_m(33, 3))
    assert window.metadata["window_rc"] == [17, 34, 3, 19]
    strided = store.terrains.load_window(tid, 0, 53, 0, 41, step=4)
    assert strided is not None
    assert np.array_equal(_bits(strided.elevation_m), _bits(terrain.elevation_m[::4, ::4]))
    assert strided.resolution_m == 1.0
    assert strided.origin_m == map_xy_of_dem(terrain, *terrain.node_xy_m(52, 0))
    with pytest.raises(ValueError, match="not inside"):
        store.terrains.load_window(tid, 40, 60, 0, 5)


def test_in_frame_load_fills_only_the_tiles_asked_for(store: Store) -> None:
    terrain = _terrain()
    tid = store.terrains.save(terrain).id
    before = store.terrains.tiles_fetched
    loaded = store.terrains.load_in_frame(tid, [(20, 22, 20, 22), (50, 51, 0, 1)])
    assert loaded is not None
    partial, filled = loaded
    assert store.terrains.tiles_fetched - before == 2
    assert filled == [(16, 32, 16, 32), (48, 53, 0, 16)]
    assert partial.shape == terrain.shape and partial.origin_m == terrain.origin_m
    for r0, r1, c0, c1 in filled:
        assert np.array_equal(
            _bits(partial.elevation_m[r0:r1, c0:c1]), _bits(terrain.elevation_m[r0:r1, c0:c1])
        )
    assert float(partial.elevation_m[0, 40]) == 0.0  # never read


def test_elevation_npy_is_the_saved_grid(store: Store) -> None:
    terrain = _terrain()
    tid = store.terrains.save(terrain).id
    pieces = store.terrains.elevation_npy(tid)
    assert pieces is not None
    array = np.load(io.BytesIO(b"".join(pieces)), allow_pickle=False)
    assert array.dtype == np.float64
    assert np.array_equal(_bits(array), _bits(terrain.elevation_m))
    assert store.terrains.elevation_npy(uuid.uuid4().hex) is None


def test_a_save_that_fails_midway_leaves_nothing(
    store: Store, monkeypatch: pytest.MonkeyPatch
) -> None:
    store.terrains.save(_terrain(20, 20))  # something stored before, to see it kept intact
    before = store.fingerprint()
    used = store.quota.used("public")
    monkeypatch.setattr(terrains_module, "STAGING_BATCH_BYTES", 1)  # one tile per command
    calls = {"n": 0}
    real = store.terrains._write_batch

    def failing(staging: str, batch: dict[str, bytes], first: bool) -> None:
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError("the connection dropped")
        real(staging, batch, first)

    monkeypatch.setattr(store.terrains, "_write_batch", failing)
    with pytest.raises(OSError):
        store.terrains.save(_terrain())
    assert store.fingerprint() == before
    assert store.quota.used("public") == used


def test_delete_removes_every_tile_and_the_cached_ones(redis_url: str) -> None:
    store = _store(redis_url, cache_bytes=1 << 20)
    try:
        terrain = _terrain()
        tid = store.terrains.save(terrain).id
        assert store.terrains.load_window(tid, 0, 10, 0, 10) is not None
        assert store.context.cache is not None and len(store.context.cache) == 1
        fetched = store.terrains.tiles_fetched
        assert store.terrains.load_window(tid, 2, 12, 1, 9) is not None  # the cached tile
        assert store.terrains.tiles_fetched == fetched
        assert store.terrains.delete(tid)
        assert not store.redis.exists(store.keys.terrain(tid))
        assert len(store.context.cache) == 0
        assert store.terrains.load_window(tid, 0, 10, 0, 10) is None
        assert store.quota.used("public") == 0
    finally:
        store.purge()
        store.close()


def test_terrain_stored_before_tiles_still_loads(store: Store) -> None:
    terrain = _terrain()
    tid = _legacy_save(store, terrain)
    whole = store.terrains.load(tid)
    assert whole is not None
    assert np.array_equal(_bits(whole.elevation_m), _bits(terrain.elevation_m))
    window = store.terrains.load_window(tid, 10, 20, 5, 9)
    assert window is not None
    assert np.array_equal(_bits(window.elevation_m), _bits(terrain.elevation_m[10:20, 5:9]))
    loaded = store.terrains.load_in_frame(tid, [(0, 1, 0, 1)])
    assert loaded is not None
    assert np.array_equal(_bits(loaded[0].elevation_m), _bits(terrain.elevation_m))
    pieces = store.terrains.elevation_npy(tid)
    assert pieces is not None
    array = np.load(io.BytesIO(b"".join(pieces)))
    assert np.array_equal(_bits(array), _bits(terrain.elevation_m))
    assert store.terrains.delete(tid)
    assert store.terrains.load(tid) is None


class _RecordingQueue:
    """Stands in for the Celery queue: these tests look at what the store read, not at jobs."""

    def __init__(self) -> None:
        self.plans: list[str] = []

    def submit_plan(self, plan_id: str, priority: int | None = None) -> None:
        self.plans.append(plan_id)

    def revoke_plan(self, plan_id: str, labels: list[str], samples: int = 0) -> None:
        pass


def _plan_service(store: Store, redis_url: str) -> PlanService:
    return PlanService(store, _RecordingQueue(), redis_url=redis_url, key_prefix=store.keys.prefix)


def test_plan_submit_reads_only_the_tiles_of_start_and_goal(store: Store, redis_url: str) -> None:
    terrain = _terrain(64, 64)  # 4 × 4 tiles of 16 cells; the hole is in tile (0, 1) and (0, 2)
    tid = store.terrains.save(terrain).id
    service = _plan_service(store, redis_url)
    before = store.terrains.tiles_fetched
    # start in tile (3, 0) (rows 48–63), goal in tile (1, 2) (rows 16–31, cols 32–47)
    record, _ = service.submit({"terrain_id": tid, "start_m": [1.0, 1.0], "goal_m": [9.0, 9.0]})
    assert store.terrains.tiles_fetched - before == 2
    assert record.request["start_m"] == [1.0, 1.0]
    # the same plan with start and goal in the map frame: the same two tiles
    before = store.terrains.tiles_fetched
    service.submit(
        {
            "terrain_id": tid,
            "start_map": [500_001.0, 4_000_001.0],
            "goal_map": [500_009.0, 4_000_009.0],
        }
    )
    assert store.terrains.tiles_fetched - before == 2


def test_plan_on_nodata_is_refused_from_its_tile(store: Store, redis_url: str) -> None:
    terrain = _terrain(64, 64)
    tid = store.terrains.save(terrain).id
    service = _plan_service(store, redis_url)
    before = store.fingerprint()
    x, y = terrain.node_xy_m(6, 31)  # in the nodata hole
    with pytest.raises(PlacementError, match="nodata"):
        service.submit({"terrain_id": tid, "start_m": [1.0, 1.0], "goal_m": [float(x), float(y)]})
    with pytest.raises(PlacementError, match="start_map"):
        service.submit(
            {
                "terrain_id": tid,
                "start_map": [500_000.0 + float(x), 4_000_000.0 + float(y)],
                "goal_map": [500_001.0, 4_000_001.0],
            }
        )
    assert store.fingerprint() == before


def test_simulation_on_its_corridor_is_bit_identical_to_the_whole_map(store: Store) -> None:
    store.terrains.tile_cells = 24  # 96² cells: 4 × 4 tiles
    terrain = fractal_terrain(FractalSpec(size_m=15.36, nodes=96, hurst=0.8, sigma_m=0.1, seed=5))
    tid = store.terrains.save(terrain).id
    t = np.linspace(0.0, 1.0, 60)
    x, y = 2.0 + 3.0 * t, 2.0 + 1.5 * t + 0.3 * np.sin(np.pi * t)
    z = bilinear_elevation(terrain.elevation_m, terrain.resolution_m, x, y)
    path = np.column_stack([x, y, z])
    params = DynamicsParams()
    d = terrain.resolution_m
    whole = stages.simulate(terrain, path, params)
    before = store.terrains.tiles_fetched
    windows = corridor_windows(path, terrain.rows, d, margin_m(params, d))
    loaded = store.terrains.load_in_frame(tid, windows)
    assert loaded is not None
    part, filled = loaded
    assert 0 < store.terrains.tiles_fetched - before < 16
    run = stages.simulate(part, path, params)
    assert run.status == whole.status and len(run.series) == len(whole.series) > 100
    for a, b in ((run.series, whole.series), (run.summary, whole.summary)):
        assert np.array_equal(_bits(a), _bits(b))
    assert np.array_equal(_bits(run.final_state), _bits(whole.final_state))
    # no height the run asked for lay outside the corridor: with NaN there, the same run
    guarded = np.full(terrain.shape, np.nan)
    for r0, r1, c0, c1 in filled:
        guarded[r0:r1, c0:c1] = terrain.elevation_m[r0:r1, c0:c1]
    fenced = stages.simulate(replace(part, elevation_m=guarded), path, params)
    assert np.array_equal(_bits(fenced.series), _bits(whole.series))
    corridor = Corridor.of(params, terrain.rows, terrain.cols, d, filled)
    assert corridor.holds(run.series_dict())
    # the check bites: against one tile of the corridor, the run is not inside
    assert not Corridor.of(params, terrain.rows, terrain.cols, d, filled[:1]).holds(
        run.series_dict()
    )


def test_tiled_terrain_over_http_npy_is_bit_exact_and_delete_takes_every_tile(
    http: httpx.Client, stack: ServiceStack
) -> None:
    spec = {"size_m": 96.0, "nodes": 600, "hurst": 0.8, "sigma_m": 0.3, "seed": 11}
    made = http.post("/api/v1/terrains/fractal", json=spec)
    assert made.status_code == 201, made.text
    tid = made.json()["id"]
    key = stack.store.keys.terrain(tid)
    tiles = [k for k in stack.store.redis.hkeys(key) if k.startswith(b"tile:")]
    assert len(tiles) == 4  # 600² cells in tiles of 512²
    r = http.get(f"/api/v1/terrains/{tid}/elevation", params={"format": "npy"})
    assert r.status_code == 200 and r.headers["content-type"] == "application/x-npy"
    served = np.load(io.BytesIO(r.content), allow_pickle=False)
    expected = fractal_terrain(FractalSpec(**spec), max_cells=600 * 600).elevation_m
    assert np.array_equal(_bits(served), _bits(expected))
    assert http.delete(f"/api/v1/terrains/{tid}").status_code == 204
    assert not stack.store.redis.exists(key)
    gone = http.get(f"/api/v1/terrains/{tid}/elevation", params={"format": "npy"})
    assert gone.status_code == 404
    assert gone.headers["content-type"].startswith("application/problem+json")


def test_a_run_that_leaves_its_corridor_runs_again_on_the_whole_map(store: Store) -> None:
    store.terrains.tile_cells = 24
    terrain = fractal_terrain(FractalSpec(size_m=15.36, nodes=96, hurst=0.8, sigma_m=0.1, seed=5))
    tid = store.terrains.save(terrain).id
    x = np.linspace(2.0, 5.0, 40)
    y = np.full_like(x, 3.0)
    z = bilinear_elevation(terrain.elevation_m, terrain.resolution_m, x, y)
    candidate = {"smoothed_xyz": np.column_stack([x, y, z]).tolist()}
    params = DynamicsParams()
    loaded = store.terrains.load_in_frame(tid, [(0, 1, 0, 1)])  # one corner tile: too little
    assert loaded is not None
    part, filled = loaded
    narrow = Corridor.of(params, terrain.rows, terrain.cols, terrain.resolution_m, filled)
    before = store.terrains.tiles_fetched
    summary = steps._drive_in_corridor(
        store, tid, part, narrow, lambda on: stages.simulate_candidate(on, candidate), "test"
    )
    assert store.terrains.tiles_fetched - before == 16  # the whole map, read again
    assert summary == stages.simulate_candidate(terrain, candidate)


def test_plan_on_a_terrain_stored_before_tiles_is_checked_and_stored(
    store: Store, redis_url: str
) -> None:
    terrain = _terrain(64, 64)
    tid = _legacy_save(store, terrain)
    record, _ = _plan_service(store, redis_url).submit(
        {"terrain_id": tid, "start_m": [1.0, 1.0], "goal_m": [9.0, 9.0]}
    )
    assert store.terrains.tiles_fetched == 1  # the one blob, decoded once
    assert store.plans.get(record.id) is not None


def test_block_means_from_the_tiles_are_the_whole_grid_ones_one_tile_row_at_a_time(
    store: Store, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``max_side`` decimation (GET …/elevation?max_side=N) from the stored tiles: the same
    block means bit for bit as the whole-array reference (partial blocks, an all-nodata
    block), each tile fetched once, and never more than one row of tiles decoded at once."""
    from roverpath.terrain.decimate import block_mean

    terrain = _terrain()
    tid = store.terrains.save(terrain).id
    grid = TileGrid(terrain.rows, terrain.cols, TILE)
    reads: list[tuple[int, int, int, int]] = []
    fill = store.terrains._fill

    def counted(key, grid_meta, owner, out, window, cache_tiles):  # type: ignore[no-untyped-def]
        reads.append(window)
        return fill(key, grid_meta, owner, out, window, cache_tiles)

    monkeypatch.setattr(store.terrains, "_fill", counted)
    for step in (2, 3, 4, 7, 16, 53):
        reads.clear()
        before = store.terrains.tiles_fetched
        got = store.terrains.block_mean(tid, step)
        assert got is not None
        expected = block_mean(terrain.elevation_m, step)
        assert np.array_equal(_bits(got), _bits(expected)), step
        assert store.terrains.tiles_fetched - before == grid.count
        bands = [(*grid.bounds(ti, 0)[:2], 0, terrain.cols) for ti in range(grid.tile_rows)]
        assert reads == bands
    halves = store.terrains.block_mean(tid, 2)
    assert halves is not None and np.isnan(halves).any()  # the nodata hole's blocks
    assert store.terrains.block_mean(uuid.uuid4().hex, 2) is None


def test_block_means_of_a_terrain_deleted_midway_are_none(store: Store) -> None:
    terrain = _terrain()
    tid = store.terrains.save(terrain).id
    key = store.terrains.ctx.keys.terrain(tid)
    store.terrains.ctx.redis.hdel(key, "tile:2:0")  # as if it expired between two bands
    assert store.terrains.block_mean(tid, 4) is None


def _corridor_case(store: Store):  # type: ignore[no-untyped-def]
    """The 96² fBm terrain in 4 × 4 tiles and a candidate across it (as above)."""
    store.terrains.tile_cells = 24
    terrain = fractal_terrain(FractalSpec(size_m=15.36, nodes=96, hurst=0.8, sigma_m=0.1, seed=5))
    tid = store.terrains.save(terrain).id
    t = np.linspace(0.0, 1.0, 60)
    x, y = 2.0 + 3.0 * t, 2.0 + 1.5 * t + 0.3 * np.sin(np.pi * t)
    z = bilinear_elevation(terrain.elevation_m, terrain.resolution_m, x, y)
    return terrain, tid, {"smoothed_xyz": np.column_stack([x, y, z]).tolist()}


def test_monte_carlo_on_its_corridor_is_bit_identical_and_reruns_what_leaves_it(
    store: Store,
) -> None:
    """A Monte Carlo chunk reads its candidate's corridor, as the simulation job does: the
    records are the whole map's bit for bit; against a corridor too small for the runs, each
    draw that leaves it is driven again on the whole map, with the same records."""
    import json

    from roverpath.evaluation.uncertainty import UncertaintySpec

    terrain, tid, candidate = _corridor_case(store)
    spec = UncertaintySpec(samples=8, seed=2).to_dict()
    indices = range(2, 6)
    args = ("default", None, None, spec, indices)
    whole = json.dumps(stages.monte_carlo_candidate(terrain, candidate, *args))
    params = DynamicsParams()
    d = terrain.resolution_m
    path = np.asarray(candidate["smoothed_xyz"])
    for windows, fetched in (
        (corridor_windows(path, terrain.rows, d, margin_m(params, d)), range(1, 16)),
        ([(0, 1, 0, 1)], range(17, 18)),  # one corner tile; then the whole map, 16 tiles
    ):
        before = store.terrains.tiles_fetched
        loaded = store.terrains.load_in_frame(tid, windows)
        assert loaded is not None
        part, filled = loaded
        corridor = Corridor.of(params, terrain.rows, terrain.cols, d, filled)
        records = steps._drive_in_corridor(
            store,
            tid,
            part,
            corridor,
            lambda on, c=corridor, p=part: stages.monte_carlo_candidate(
                on,
                candidate,
                *args,
                rerun_on=steps._rerun_outside(store, tid, c, "test") if on is p else None,
            ),
            "test",
            trajectory_of=None,
        )
        assert json.dumps(records) == whole
        assert store.terrains.tiles_fetched - before in fetched


def test_operator_path_on_its_corridor_is_bit_identical_to_the_whole_map(store: Store) -> None:
    """An operator path's job reads the corridor of its waypoints: the same document (path,
    run, trajectory) as on the whole map; with too small a corridor, run again on the whole."""
    import json

    terrain, tid, _ = _corridor_case(store)
    waypoints = [[2.0, 2.0], [3.5, 3.4], [5.0, 3.5]]
    whole = json.dumps(stages.evaluate_operator_path(terrain, waypoints))
    params = DynamicsParams()
    d = terrain.resolution_m
    for windows, fetched in (
        (
            corridor_windows(np.asarray(waypoints), terrain.rows, d, margin_m(params, d)),
            range(1, 16),
        ),
        ([(0, 1, 0, 1)], range(17, 18)),
    ):
        before = store.terrains.tiles_fetched
        loaded = store.terrains.load_in_frame(tid, windows)
        assert loaded is not None
        part, filled = loaded
        corridor = Corridor.of(params, terrain.rows, terrain.cols, d, filled)
        out = steps._drive_in_corridor(
            store,
            tid,
            part,
            corridor,
            lambda on: stages.evaluate_operator_path(on, waypoints),
            "test",
            trajectory_of=lambda o: o["simulation"].get("trajectory"),
        )
        assert json.dumps(out) == whole
        assert store.terrains.tiles_fetched - before in fetched
