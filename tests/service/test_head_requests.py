"""HEAD is answered as GET without the body (RFC 9110 §9.3.2), and every 405's ``Allow`` lists
it exactly where GET is taken (FastAPI answered a GET route's HEAD 405, without HEAD in
``Allow``)."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from typing import Any

import anyio
import httpx
import pytest
from service_helpers import assert_problem
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import StreamingResponse
from starlette.routing import Route

from roverpath.api.head import HeadAsGet

#: the headers a HEAD must give as its GET does (the date and request id differ per answer)
SAME = ("content-type", "content-length", "etag", "cache-control", "allow")


@pytest.mark.parametrize(
    "path", ["/healthz", "/api/v1/presets", "/api/v1/limits", "/api/v1/plans", "/openapi.json"]
)
def test_head_answers_the_gets_status_and_headers_without_a_body(
    http: httpx.Client, path: str
) -> None:
    get = http.get(path)
    head = http.head(path)
    assert head.status_code == get.status_code == 200
    assert head.content == b""
    for name in SAME:
        assert head.headers.get(name) == get.headers.get(name), name
    assert int(head.headers["content-length"]) == len(get.content)


def test_head_of_a_missing_plan_is_its_gets_404(http: httpx.Client) -> None:
    get = http.get("/api/v1/plans/0123456789abcdef")
    head = http.head("/api/v1/plans/0123456789abcdef")
    assert get.status_code == head.status_code == 404
    assert head.headers["content-type"] == get.headers["content-type"]
    assert head.content == b""


def test_head_of_a_plan_takes_its_etag(http: httpx.Client) -> None:
    spec = {"size_m": 2.0, "nodes": 10, "sigma_m": 0.05, "seed": 1}
    terrain = http.post("/api/v1/terrains/fractal", json=spec).json()
    body = {"terrain_id": terrain["id"], "start_m": [0.2, 0.2], "goal_m": [1.6, 1.6]}
    plan = http.post("/api/v1/plans", json=body).json()
    http.delete(f"/api/v1/plans/{plan['id']}")  # cancelled or finished: its record stays put
    get = http.get(f"/api/v1/plans/{plan['id']}")
    head = http.head(f"/api/v1/plans/{plan['id']}")
    assert head.status_code == 200 and head.content == b""
    assert head.headers["etag"] == get.headers["etag"]
    again = http.head(f"/api/v1/plans/{plan['id']}", headers={"If-None-Match": get.headers["etag"]})
    assert again.status_code == 304
    events = http.head(f"/api/v1/plans/{plan['id']}/events", timeout=10)
    assert events.status_code == 200 and events.content == b""
    assert events.headers["content-type"].startswith("text/event-stream")


def test_head_where_there_is_no_get_is_405_naming_post(http: httpx.Client) -> None:
    r = http.head("/api/v1/plans/p/cancel")
    assert r.status_code == 405 and r.headers["allow"] == "POST" and r.content == b""
    assert_problem(http.request("OPTIONS", "/api/v1/plans/p/cancel"), 405, mentions="POST")
    # where a GET template also fits, HEAD is answered as that GET is (the terrain "fractal"
    # is not found), not refused
    assert http.head("/api/v1/terrains/fractal").status_code == 404
    assert http.get("/api/v1/terrains/fractal").status_code == 404


@pytest.mark.parametrize(
    ("path", "allowed"),
    [("/api/v1/plans", "GET, HEAD, POST"), ("/healthz", "GET, HEAD")],
)
def test_every_allow_lists_head_beside_get(http: httpx.Client, path: str, allowed: str) -> None:
    r = http.put(path)
    assert r.status_code == 405 and r.headers["allow"] == allowed


def test_a_head_of_an_endless_stream_ends_once_the_head_is_sent() -> None:
    """The app is told the client left once the head is sent: a stream that never ends of
    itself (an event stream while the plan runs) stops instead of running on unread."""
    stopped = asyncio.Event()

    async def endless(request: Request) -> StreamingResponse:
        async def chunks() -> AsyncIterator[str]:
            try:
                while True:
                    yield "data: tick\n\n"
                    await asyncio.sleep(0.01)
            finally:
                stopped.set()

        return StreamingResponse(chunks(), media_type="text/event-stream")

    app = HeadAsGet(Starlette(routes=[Route("/stream", endless)]))

    async def run() -> Any:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://t") as client:
            with anyio.fail_after(5):
                r = await client.head("/stream")
                await stopped.wait()
        return r

    r = anyio.run(run)
    assert r.status_code == 200 and r.content == b""
    assert r.headers["content-type"].startswith("text/event-stream")
