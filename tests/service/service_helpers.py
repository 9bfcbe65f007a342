"""Helpers of the service tests: DEM files in every upload format, polling, problem checks, one
test body for both Python clients, the answered requests of an API process."""

from __future__ import annotations

import asyncio
import inspect
import io
import time
import uuid
from collections.abc import Awaitable, Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar, cast

import httpx
import numpy as np
import redis
from numpy.typing import NDArray
from PIL import Image
from prometheus_client.parser import text_string_to_metric_families

from roverpath.client import AsyncRoverpathClient, RoverpathClient
from roverpath.terrain import Terrain, write_dem
from roverpath.terrain.fractal import FractalSpec, fractal_terrain

T = TypeVar("T")

PROBLEM_JSON = "application/problem+json"
MiB = 1024 * 1024
# the test service's limits: small, so the refusals can be tested with small files
MAX_UPLOAD_BYTES = 16 * MiB
MAX_GRID_CELLS = 1_100_000

# a small map planning finishes on in well under a second: 40×40 cells of 0.16 m
SMALL_SPEC = FractalSpec(size_m=6.4, nodes=40, hurst=0.8, sigma_m=0.12, seed=7)
SMALL_START_M = (1.0, 1.0)
SMALL_GOAL_M = (5.0, 5.0)
#: SMALL_SPEC as the body of POST /api/v1/terrains/fractal
SMALL_FRACTAL_BODY = {
    "size_m": SMALL_SPEC.size_m,
    "nodes": SMALL_SPEC.nodes,
    "hurst": SMALL_SPEC.hurst,
    "sigma_m": SMALL_SPEC.sigma_m,
    "seed": SMALL_SPEC.seed,
}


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


# --- both Python clients, one test body ----------------------------------------------------------
#: the two clients of roverpath.client, as the tests name them
CLIENT_KINDS = ("blocking", "asyncio")


async def settle(answer: T | Awaitable[T]) -> T:
    """A client call's answer: awaited from the asyncio client, as it is from the blocking one,
    so one test body drives either client."""
    if inspect.isawaitable(answer):
        return cast(T, await answer)
    return answer


def make_client(kind: str, base_url: str, **options: Any) -> RoverpathClient | AsyncRoverpathClient:
    """A client of ``kind`` (one of :data:`CLIENT_KINDS`)."""
    if kind == "blocking":
        return RoverpathClient(base_url, **options)
    return AsyncRoverpathClient(base_url, **options)


def run_with_client(
    kind: str,
    base_url: str,
    scenario: Callable[[Any], Awaitable[None]],
    **options: Any,
) -> None:
    """``scenario(api)`` in an event loop of its own with a client of ``kind``, closed after."""

    async def inside() -> None:
        api = make_client(kind, base_url, **options)
        try:
            await scenario(api)
        finally:
            await settle(api.close())

    asyncio.run(inside())


def requests_answered(base_url: str) -> dict[tuple[str, str, str], float]:
    """An API process's answered requests from its /metrics: {(method, route, status): n}."""
    text = httpx.get(f"{base_url}/metrics", timeout=30.0).text
    out: dict[tuple[str, str, str], float] = {}
    for family in text_string_to_metric_families(text):
        for s in family.samples:
            if s.name == "roverpath_http_requests_total":
                key = (s.labels["method"], s.labels["route"], s.labels["status"])
                out[key] = out.get(key, 0.0) + s.value
    return out


def answered(
    counts: dict[tuple[str, str, str], float], method: str, route: str, status: str | None = None
) -> float:
    """How many ``method route`` requests ``counts`` holds (of one ``status``, or all)."""
    return sum(
        n for (m, r, s), n in counts.items() if (m, r) == (method, route) and status in (None, s)
    )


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


def quiet_fingerprint(store: Any, timeout_s: float = 60.0) -> Any:
    """The store's fingerprint once it has stopped changing (two reads 0.5 s apart agree):
    jobs of earlier tests may still be finishing in the session's worker."""
    deadline = time.monotonic() + timeout_s
    before = store.fingerprint()
    while time.monotonic() < deadline:
        time.sleep(0.5)
        now = store.fingerprint()
        if now == before:
            return now
        before = now
    return before
