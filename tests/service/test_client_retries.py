"""The Python clients' retries of 429/503 (the app's real rate limiter on the real Redis, its
clock moved by the client's waits, so nothing sleeps), and ``wait`` on the event stream of the
running service. Each test runs with the blocking and with the asyncio client: the app in
process through TestClient's transport for the one, through httpx.ASGITransport in the test's
own event loop (lifespan included) for the other."""

from __future__ import annotations

import asyncio
import time
import uuid
import warnings
from collections.abc import Awaitable, Callable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from email.utils import format_datetime
from typing import Any

import httpx
import numpy as np
import pytest
import redis
from service_helpers import (
    CLIENT_KINDS,
    SMALL_GOAL_M,
    SMALL_START_M,
    answered,
    dem_file,
    requests_answered,
    run_with_client,
    settle,
    small_terrain,
)

from roverpath.api.app import create_app
from roverpath.client import (
    BACKOFF_S,
    ApiError,
    AsyncRoverpathClient,
    RoverpathClient,
    WaitStoppedError,
    retry_delay_s,
)
from roverpath.settings import Settings

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

WINDOW_S = 60

Scenario = Callable[[Callable[..., Any]], Awaitable[None]]


@dataclass
class Limited:
    """The app with 2 reads and 1 write per minute, its limiter on ``clock``, which only the
    client's sleeps move (they are kept in ``sleeps``)."""

    kind: str
    settings: Settings
    clock: list[float]
    sleeps: list[float] = field(default_factory=list)

    def _wait(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.clock[0] += seconds

    async def _await_wait(self, seconds: float) -> None:
        self._wait(seconds)

    def run(self, scenario: Scenario) -> None:
        """``scenario(make_client)``: ``make_client(**options)`` gives a client of the app."""
        clients: list[Any] = []

        async def inside(make: Callable[..., Any]) -> None:
            try:
                await scenario(make)
            finally:
                for api in clients:
                    await settle(api.close())

        if self.kind == "blocking":
            with TestClient(create_app(self.settings)) as app_client:
                app_client.app.state.limiter.clock = lambda: self.clock[0]  # type: ignore[attr-defined]

                def blocking(**options: Any) -> RoverpathClient:
                    api = RoverpathClient(
                        "http://testserver",
                        transport=app_client._transport,
                        sleep=self._wait,
                        **options,
                    )
                    clients.append(api)
                    return api

                asyncio.run(inside(blocking))
            return

        async def in_loop() -> None:
            app = create_app(self.settings)
            async with app.router.lifespan_context(app):
                app.state.limiter.clock = lambda: self.clock[0]

                def awaiting(**options: Any) -> AsyncRoverpathClient:
                    api = AsyncRoverpathClient(
                        "http://testserver",
                        transport=httpx.ASGITransport(app=app),
                        sleep=self._await_wait,
                        **options,
                    )
                    clients.append(api)
                    return api

                await inside(awaiting)

        asyncio.run(in_loop())


@pytest.fixture(params=CLIENT_KINDS)
def limited(request: pytest.FixtureRequest, redis_url: str) -> Iterator[Limited]:
    prefix = f"roverpath-test-retries-{uuid.uuid4().hex[:8]}"
    settings = Settings(
        redis_url=redis_url,
        key_prefix=prefix,
        rate_limit_window_s=WINDOW_S,
        rate_limit_reads=2,
        rate_limit_writes=1,
    )
    clock = [(int(time.time() // WINDOW_S) + 2) * WINDOW_S + 1.0]
    yield Limited(request.param, settings, clock)
    r = redis.Redis.from_url(redis_url)
    for key in r.scan_iter(match=f"{prefix}:*", count=500):
        r.delete(key)
    r.close()


def test_a_429_is_retried_after_its_retry_after(limited: Limited) -> None:
    async def scenario(make: Callable[..., Any]) -> None:
        api = make()
        for _ in range(2):
            await settle(api.presets())  # the budget of reads
        assert limited.sleeps == []
        # the third waits for the next window, then passes
        assert "default_soil" in await settle(api.presets())
        assert len(limited.sleeps) == 1 and 0 < limited.sleeps[0] <= WINDOW_S

    limited.run(scenario)


def test_the_retries_are_bounded_by_count_and_by_total_wait(limited: Limited) -> None:
    async def scenario(make: Callable[..., Any]) -> None:
        api = make(max_retries=0)
        await settle(api.presets())
        await settle(api.presets())
        with pytest.raises(ApiError) as info:
            await settle(api.presets())
        assert info.value.status == 429 and limited.sleeps == []
        assert info.value.problem["status"] == 429
        assert "ROVERPATH_RATE_LIMIT_READS" in str(info.value)  # the problem's detail
        patient = make(max_retry_wait_s=1.0)  # less than the window's rest
        with pytest.raises(ApiError) as info:
            await settle(patient.presets())
        assert info.value.status == 429 and limited.sleeps == []

    limited.run(scenario)


def test_an_uploaded_file_is_sent_whole_again_on_a_retry(limited: Limited, tmp_path: Any) -> None:
    name, content, _ = dem_file("geotiff", small_terrain(), tmp_path)
    path = tmp_path / name
    path.write_bytes(content)

    async def scenario(make: Callable[..., Any]) -> None:
        api = make()
        first = await settle(api.upload_terrain(path))  # the write budget
        second = await settle(api.upload_terrain(path))  # 429, then the same handle from its start
        assert len(limited.sleeps) == 1
        assert (second["rows"], second["cols"]) == (first["rows"], first["cols"]) == (40, 40)

    limited.run(scenario)


def test_retry_after_in_seconds_or_as_a_date() -> None:
    now = 1_800_000_000.0
    assert retry_delay_s("7", 0) == 7.0
    date = format_datetime(datetime.fromtimestamp(now + 12, UTC), usegmt=True)
    assert retry_delay_s(date, 0, now=now) == pytest.approx(12.0)
    assert retry_delay_s(format_datetime(datetime.fromtimestamp(now - 5, UTC)), 0, now=now) == 0
    for attempt in range(3):  # none, or one that does not parse: doubling back-off
        assert retry_delay_s(None, attempt) == BACKOFF_S * 2**attempt
        assert retry_delay_s("soon", attempt) == BACKOFF_S * 2**attempt


@pytest.mark.parametrize("kind", CLIENT_KINDS)
def test_wait_follows_the_event_stream(stack: Any, tmp_path: Any, kind: str) -> None:
    name, content, _ = dem_file("geotiff", small_terrain(), tmp_path)
    get = ("GET", "/api/v1/plans/{plan_id}")
    events = ("GET", "/api/v1/plans/{plan_id}/events")

    async def scenario(api: Any) -> None:
        seen: list[str] = []
        terrain = await settle(api.upload_terrain_bytes(content, name))
        plan = await settle(
            api.submit_plan(
                terrain["id"], SMALL_START_M, SMALL_GOAL_M, planner={"max_candidates": 2}
            )
        )
        before = requests_answered(stack.base_url)
        done = await settle(
            api.wait(plan["id"], on_progress=lambda p: seen.append(p["progress"]["stage"]))
        )
        after = requests_answered(stack.base_url)
        assert done["status"] == "succeeded" and done["result"]["candidates"]
        assert seen[-1] == "done" and len(seen) >= 2  # the changes, as they came
        assert answered(after, *events) - answered(before, *events) >= 1
        # one read of the result, no polling
        assert answered(after, *get) - answered(before, *get) == 1
        # polling, on request, gives the same plan
        assert (await settle(api.wait(plan["id"], stream=False)))["result"] == done["result"]
        # a wait told to stop ends at the first thing it hears, and the plan goes on
        again = await settle(
            api.submit_plan(
                terrain["id"], SMALL_START_M, SMALL_GOAL_M, planner={"max_candidates": 2}
            )
        )
        for streaming in (True, False):
            with pytest.raises(WaitStoppedError, match="goes on on the server"):
                await settle(api.wait(again["id"], stream=streaming, stop=lambda: True))
        assert (await settle(api.wait(again["id"])))["status"] == "succeeded"
        # the elevation, binary, equals the JSON grid
        grid = await settle(api.elevation_array(terrain["id"]))
        rows = (await settle(api.elevation(terrain["id"])))["elevation_m"]
        assert grid.shape == (40, 40) and grid.dtype.kind == "f"
        assert np.allclose(grid, np.array(rows, dtype=float), atol=1e-6, equal_nan=True)

    run_with_client(kind, stack.base_url, scenario)
