"""Helpers of the service tests: DEM files in every upload format, polling, problem checks."""

from __future__ import annotations

import io
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import redis
from numpy.typing import NDArray
from PIL import Image

from roverpath.terrain import Terrain, write_dem
from roverpath.terrain.fractal import FractalSpec, fractal_terrain

PROBLEM_JSON = "application/problem+json"
MiB = 1024 * 1024
# the test service's limits: small, so the refusals can be tested with small files
MAX_UPLOAD_BYTES = 16 * MiB
MAX_GRID_CELLS = 1_100_000

# a small map planning finishes on in well under a second: 40×40 cells of 0.16 m
SMALL_SPEC = FractalSpec(size_m=6.4, nodes=40, hurst=0.8, sigma_m=0.12, seed=7)
SMALL_START_M = (1.0, 1.0)
SMALL_GOAL_M = (5.0, 5.0)


def small_terrain() -> Terrain:
    return fractal_terrain(SMALL_SPEC)


def dem_file(fmt: str, terrain: Terrain, tmp_path: Path) -> tuple[str, bytes, dict[str, str]]:
    """(file name, bytes, form fields) of ``terrain`` in one upload format."""
    z: NDArray[np.float64] = np.asarray(terrain.elevation_m)
    d = terrain.resolution_m
    rows, cols = z.shape
    if fmt == "geotiff":
        path = tmp_path / "dem.tif"
        write_dem(terrain, path)
        return "dem.tif", path.read_bytes(), {}
    if fmt == "npy":
        buffer = io.BytesIO()
        np.save(buffer, z)
        return "dem.npy", buffer.getvalue(), {"resolution_m": repr(d)}
    if fmt == "asc":
        header = (
            f"ncols {cols}\nnrows {rows}\nxllcenter 0\nyllcenter 0\ncellsize {d!r}\n"
            "NODATA_value -9999\n"
        )
        body = "\n".join(" ".join(repr(float(v)) for v in row) for row in z)
        return "dem.asc", (header + body + "\n").encode(), {}
    if fmt == "csv":
        body = "\n".join(",".join(repr(float(v)) for v in row) for row in z)
        return "dem.csv", (body + "\n").encode(), {"resolution_m": repr(d)}
    if fmt == "png":
        # 16-bit grey levels of 1 mm above the map's minimum
        levels = np.round((z - np.nanmin(z)) / 0.001).astype(np.uint16)
        buffer = io.BytesIO()
        Image.fromarray(levels).save(buffer, format="PNG")
        return "dem.png", buffer.getvalue(), {"resolution_m": repr(d), "z_scale_m": "0.001"}
    raise ValueError(fmt)


def upload(
    http: httpx.Client, name: str, content: bytes, fields: dict[str, str] | None = None
) -> httpx.Response:
    return http.post(
        "/api/v1/terrains",
        files={"file": (name, content, "application/octet-stream")},
        data=fields or {},
    )


def wait_for_plan(
    http: httpx.Client, plan_id: str, *, timeout_s: float = 60.0, until: tuple[str, ...] = ()
) -> dict[str, Any]:
    """Poll GET /plans/{id} until it finished (or reached one of ``until``)."""
    stop = until or ("succeeded", "failed", "cancelled")
    deadline = time.monotonic() + timeout_s
    while True:
        body = http.get(f"/api/v1/plans/{plan_id}").json()
        if body["status"] in stop:
            return dict(body)
        if time.monotonic() > deadline:
            raise AssertionError(f"plan {plan_id} still {body['status']} after {timeout_s} s")
        time.sleep(0.05)


def assert_problem(response: httpx.Response, status: int, *, mentions: str = "") -> dict[str, Any]:
    """An RFC 9457 answer with the status, a title, and a detail sentence a person can act on."""
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith(PROBLEM_JSON), response.headers
    body = dict(response.json())
    for key in ("type", "title", "status", "detail"):
        assert key in body, body
    assert body["status"] == status
    detail = body["detail"]
    assert isinstance(detail, str) and len(detail) > 30 and detail.rstrip().endswith("."), detail
    if mentions:
        assert mentions.lower() in detail.lower(), detail
    return body


@contextmanager
def scratch_prefix(redis_url: str, kind: str) -> Iterator[str]:
    """A Redis key prefix of one test's own (``roverpath-test-{kind}-…``); its keys are deleted
    afterwards."""
    name = f"roverpath-test-{kind}-{uuid.uuid4().hex[:8]}"
    yield name
    client = redis.Redis.from_url(redis_url)
    for key in client.scan_iter(match=f"{name}:*", count=500):
        client.delete(key)
    client.close()
