"""Orthoimages beside a terrain (POST/GET /terrains/{id}/images) and the coarser elevation grid
(GET /terrains/{id}/elevation?max_side=N), through the real API."""

from __future__ import annotations

import io
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
import rasterio
from PIL import Image
from rasterio.crs import CRS
from rasterio.transform import from_origin
from service_helpers import assert_problem, quiet_fingerprint, upload

from roverpath.terrain import make_terrain, write_dem
from roverpath.terrain.decimate import decimate
from roverpath.terrain.orthoimage import ImageGrid, fit_rgba, read_orthoimage_at

ROWS, COLS, D = 30, 36, 0.5
WEST, SOUTH = 500_000.0, 4_000_000.0
UTM = CRS.from_epsg(32633)


def _z() -> np.ndarray:
    r, c = np.mgrid[0:ROWS, 0:COLS].astype(float)
    z = 0.1 * np.sin(c / 3.0) + 0.05 * r
    z[0:3, 0:4] = np.nan  # a hole in the north-west
    return z


def geotiff(path: Path, data: np.ndarray, crs: Any, transform: Any, **kw: Any) -> bytes:
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        height=data.shape[1],
        width=data.shape[2],
        count=data.shape[0],
        dtype=data.dtype,
        crs=crs,
        transform=transform,
        **kw,
    ) as dst:
        dst.write(data)
    return path.read_bytes()


def rgb_image(tmp: Path, crs: Any = UTM, west: float = WEST) -> tuple[Path, bytes]:
    """An RGB image at 0.25 m over the terrain's west two thirds: red grows to the east."""
    h, w = 2 * ROWS, 48
    cols = np.arange(w)[None, :].repeat(h, 0)
    data = np.stack([cols * 5, np.full((h, w), 90), np.full((h, w), 20)]).astype(np.uint8)
    path = tmp / "ortho.tif"
    return path, geotiff(path, data, crs, from_origin(west, SOUTH + ROWS * D, 0.25, 0.25))


@pytest.fixture(scope="module")
def utm_terrain(stack: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    terrain = make_terrain(
        _z(), D, "geotiff", origin_m=(WEST + D / 2, SOUTH + D / 2), crs_wkt=UTM.to_wkt()
    )
    path = tmp_path_factory.mktemp("utm") / "utm.tif"
    write_dem(terrain, path)
    with stack.client() as http:
        r = upload(http, "utm.tif", path.read_bytes())
    assert r.status_code == 201, r.text
    return dict(r.json())


@pytest.fixture()
def unchanged(stack: Any) -> Iterator[None]:
    before = quiet_fingerprint(stack.store)
    yield
    assert stack.store.fingerprint() == before, "a refused request changed the store"


def test_elevation_at_most_max_side_is_the_block_means(
    http: httpx.Client, utm_terrain: dict[str, Any]
) -> None:
    tid = utm_terrain["id"]
    full = np.load(io.BytesIO(http.get(f"/api/v1/terrains/{tid}/elevation?format=npy").content))
    expected = decimate(full, D, 8)
    r = http.get(f"/api/v1/terrains/{tid}/elevation", params={"format": "npy", "max_side": 8})
    assert r.status_code == 200, r.text
    np.testing.assert_array_equal(np.load(io.BytesIO(r.content)), expected.elevation_m)
    assert r.headers["x-elevation-step"] == "5"
    assert float(r.headers["x-elevation-resolution-m"]) == 2.5
    assert r.headers["x-elevation-offset-m"] == "1.0,1.0"
    body = http.get(f"/api/v1/terrains/{tid}/elevation", params={"max_side": 8}).json()
    assert (body["rows"], body["cols"], body["step"]) == (6, 8, 5)
    assert body["offset_m"] == [1.0, 1.0] and body["resolution_m"] == 2.5
    json_grid = np.array([[np.nan if v is None else v for v in row] for row in body["elevation_m"]])
    np.testing.assert_allclose(json_grid, expected.elevation_m, atol=1e-6)
    bad = http.get(f"/api/v1/terrains/{tid}/elevation", params={"max_side": 1})
    assert bad.status_code == 422


def test_an_orthoimage_is_stored_on_the_terrain_grid(
    http: httpx.Client, utm_terrain: dict[str, Any], tmp_path: Path
) -> None:
    tid = utm_terrain["id"]
    before = http.get("/api/v1/usage").json()
    used_before = int(before["used_bytes"])
    path, content = rgb_image(tmp_path)
    r = http.post(
        f"/api/v1/terrains/{tid}/images", files={"file": ("ortho.tif", content, "image/tiff")}
    )
    assert r.status_code == 201, r.text
    record = r.json()
    assert r.headers["location"] == record["links"]["self"]
    assert (record["rows"], record["cols"]) == (ROWS, COLS)
    assert record["coverage"] == pytest.approx(24 / 36)  # 12 m of the terrain's 18 m
    assert record["source"]["source_crs"] == "EPSG:32633"
    after = http.get("/api/v1/usage").json()
    assert int(after["used_bytes"]) > used_before
    assert after["counts"]["images"] == before["counts"]["images"] + 1
    listed = http.get(f"/api/v1/terrains/{tid}/images").json()
    assert record["id"] in [i["id"] for i in listed]
    assert http.get(record["links"]["self"]).json()["id"] == record["id"]
    # the pixels equal the in-process reader's, on the grid and on the coarser grid
    grid = ImageGrid(ROWS, COLS, D, (WEST + D / 2, SOUTH + D / 2), UTM.to_wkt())
    reference = read_orthoimage_at(path, "ortho.tif", grid).rgba
    got = np.load(io.BytesIO(http.get(record["links"]["npy"]).content))
    np.testing.assert_array_equal(got, reference)
    assert (got[:, :24, 3] == 255).all() and (got[:, 24:, 3] == 0).all()
    assert np.all(np.diff(got[0, :24, 0].astype(int)) > 0)  # red grows to the east
    coarse = http.get(record["links"]["npy"] + "&max_side=8")
    assert coarse.headers["x-image-step"] == "5"
    np.testing.assert_array_equal(np.load(io.BytesIO(coarse.content)), fit_rgba(reference, 5))
    png = http.get(record["links"]["png"])
    assert png.headers["content-type"] == "image/png"
    np.testing.assert_array_equal(np.asarray(Image.open(io.BytesIO(png.content))), reference)


def test_an_image_in_another_crs_is_reprojected(
    http: httpx.Client, utm_terrain: dict[str, Any], tmp_path: Path
) -> None:
    tid = utm_terrain["id"]
    lon_lat = CRS.from_epsg(4326)
    west, south, east, north = rasterio.warp.transform_bounds(
        UTM, lon_lat, WEST - 5, SOUTH - 5, WEST + 25, SOUTH + 20
    )
    grey = np.linspace(0, 4000, 100 * 100, dtype=np.float32).reshape(1, 100, 100)
    content = geotiff(
        tmp_path / "ll.tif",
        grey,
        lon_lat,
        from_origin(west, north, (east - west) / 100, (north - south) / 100),
    )
    r = http.post(f"/api/v1/terrains/{tid}/images", files={"file": ("ll.tif", content)})
    assert r.status_code == 201, r.text
    assert r.json()["coverage"] == 1.0 and r.json()["source"]["reprojected"] is True
    rgba = np.load(io.BytesIO(http.get(r.json()["links"]["npy"]).content))
    assert (rgba[..., 0] == rgba[..., 1]).all() and (rgba[..., 1] == rgba[..., 2]).all()
    assert np.all(
        np.diff(rgba[:, 0, 0].astype(int)) >= 0
    )  # the ramp grows southward, as in the file
    assert rgba[0, 0, 0] < rgba[-1, 0, 0]


@pytest.mark.parametrize(
    "case",
    ["text", "five-bands", "no-crs", "far-away", "too-many-pixels", "empty"],
)
def test_refused_images_are_422_and_store_nothing(
    http: httpx.Client, utm_terrain: dict[str, Any], tmp_path: Path, case: str, unchanged: None
) -> None:
    tid = utm_terrain["id"]
    t = from_origin(WEST, SOUTH + ROWS * D, 0.25, 0.25)
    mentions = {
        "text": "not a raster image",
        "five-bands": "5 bands",
        "no-crs": "has no CRS",
        "far-away": "does not overlap",
        "too-many-pixels": "more than",
        "empty": "empty",
    }[case]
    if case == "text":
        content = b"just some notes\n" * 40
    elif case == "five-bands":
        content = geotiff(tmp_path / "f.tif", np.zeros((5, 8, 8), np.uint8), UTM, t)
    elif case == "no-crs":
        content = geotiff(tmp_path / "n.tif", np.zeros((3, 8, 8), np.uint8), None, t)
    elif case == "far-away":
        content = rgb_image(tmp_path, west=WEST + 10_000)[1]
    elif case == "too-many-pixels":  # a sparse file: a header of 20 000² pixels, no data
        with rasterio.open(
            tmp_path / "huge.tif",
            "w",
            driver="GTiff",
            height=20_000,
            width=20_000,
            count=1,
            dtype="uint8",
            crs=UTM,
            transform=t,
            tiled=True,
            sparse_ok=True,
            compress="deflate",
        ):
            pass
        content = (tmp_path / "huge.tif").read_bytes()
    else:
        content = b""
    r = http.post(f"/api/v1/terrains/{tid}/images", files={"file": ("img.tif", content)})
    assert_problem(r, 422, mentions=mentions)


def test_an_image_needs_no_crs_on_a_terrain_without_one_and_refuses_one_with(
    http: httpx.Client, tmp_path: Path
) -> None:
    buffer = io.BytesIO()
    np.save(buffer, np.zeros((ROWS, COLS)))
    r = upload(http, "flat.npy", buffer.getvalue(), {"resolution_m": repr(D)})
    tid = r.json()["id"]
    plain = np.full((3, 10, 12), 200, np.uint8)
    content = geotiff(tmp_path / "p.tif", plain, None, rasterio.Affine.identity())
    ok = http.post(f"/api/v1/terrains/{tid}/images", files={"file": ("p.tif", content)})
    assert ok.status_code == 201, ok.text
    assert ok.json()["coverage"] == 1.0
    content = rgb_image(tmp_path)[1]
    refused = http.post(f"/api/v1/terrains/{tid}/images", files={"file": ("o.tif", content)})
    assert_problem(refused, 422, mentions="has none")
    # deleting the terrain deletes its image and frees its storage (the other tests share
    # the owner, but none of them runs meanwhile)
    used = int(http.get("/api/v1/usage").json()["used_bytes"])
    assert http.delete(f"/api/v1/terrains/{tid}").status_code == 204
    assert http.get(ok.json()["links"]["self"]).status_code == 404
    freed = used - int(http.get("/api/v1/usage").json()["used_bytes"])
    assert freed > 0


def test_an_upload_reads_the_terrains_grid_and_none_of_its_tiles(
    stack: Any, utm_terrain: dict[str, Any], tmp_path: Path
) -> None:
    # in process, on the stack's store, whose repository counts the tiles it fetches
    from roverpath.services.images import ImageService
    from roverpath.services.terrains import TerrainService

    service = ImageService(TerrainService(stack.store, max_grid_cells=10**8))
    before = stack.store.terrains.tiles_fetched
    record = service.upload(utm_terrain["id"], rgb_image(tmp_path)[1], "ortho.tif")
    assert stack.store.terrains.tiles_fetched == before
    assert (record["rows"], record["cols"]) == (ROWS, COLS)
    assert record["coverage"] == pytest.approx(24 / 36)
