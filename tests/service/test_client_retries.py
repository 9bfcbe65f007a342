"""The Python client's retries of 429/503 (the app's real rate limiter on the real Redis, its
clock moved by the client's waits, so nothing sleeps), and ``wait`` on the event stream of the
running service."""

from __future__ import annotations

import time
import uuid
import warnings
from collections.abc import Iterator
from datetime import UTC, datetime
from email.utils import format_datetime
from typing import Any

import numpy as np
import pytest
import redis
from prometheus_client.parser import text_string_to_metric_families
from service_helpers import SMALL_GOAL_M, SMALL_START_M, dem_file, small_terrain

from roverpath.api.app import create_app
from roverpath.client import (
    BACKOFF_S,
    ApiError,
    RoverpathClient,
    WaitStoppedError,
    retry_delay_s,
)
from roverpath.settings import Settings

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

WINDOW_S = 60


@pytest.fixture()
def limited(redis_url: str) -> Iterator[tuple[TestClient, list[float], list[float]]]:
    """The app with 2 reads and 1 write per minute, its limiter on a clock that only the
    client's sleeps move; yields (app client, clock, the sleeps the client asked for)."""
    prefix = f"roverpath-test-retries-{uuid.uuid4().hex[:8]}"
    settings = Settings(
        redis_url=redis_url,
        key_prefix=prefix,
        rate_limit_window_s=WINDOW_S,
        rate_limit_reads=2,
        rate_limit_writes=1,
    )
    clock = [(int(time.time() // WINDOW_S) + 2) * WINDOW_S + 1.0]
    sleeps: list[float] = []
    with TestClient(create_app(settings)) as client:
        client.app.state.limiter.clock = lambda: clock[0]  # type: ignore[attr-defined]
        yield client, clock, sleeps
    r = redis.Redis.from_url(redis_url)
    for key in r.scan_iter(match=f"{prefix}:*", count=500):
        r.delete(key)
    r.close()


def _api(client: TestClient, clock: list[float], sleeps: list[float], **kw: Any) -> RoverpathClient:
    def sleep(seconds: float) -> None:
        sleeps.append(seconds)
        clock[0] += seconds

    return RoverpathClient("http://testserver", transport=client._transport, sleep=sleep, **kw)


def test_a_429_is_retried_after_its_retry_after(limited: Any) -> None:
    client, clock, sleeps = limited
    api = _api(client, clock, sleeps)
    for _ in range(2):
        api.presets()  # the budget of reads
    assert sleeps == []
    assert "default_soil" in api.presets()  # the third waits for the next window, then passes
    assert len(sleeps) == 1 and 0 < sleeps[0] <= WINDOW_S


def test_the_retries_are_bounded_by_count_and_by_total_wait(limited: Any) -> None:
    client, clock, sleeps = limited
    api = _api(client, clock, sleeps, max_retries=0)
    api.presets()
    api.presets()
    with pytest.raises(ApiError) as info:
        api.presets()
    assert info.value.status == 429 and sleeps == []
    patient = _api(client, clock, sleeps, max_retry_wait_s=1.0)  # less than the window's rest
    with pytest.raises(ApiError) as info:
        patient.presets()
    assert info.value.status == 429 and sleeps == []


def test_an_uploaded_file_is_sent_whole_again_on_a_retry(limited: Any, tmp_path: Any) -> None:
    client, clock, sleeps = limited
    api = _api(client, clock, sleeps)
    name, content, _ = dem_file("geotiff", small_terrain(), tmp_path)
    path = tmp_path / name
    path.write_bytes(content)
    first = api.upload_terrain(path)  # the write budget
    second = api.upload_terrain(path)  # 429, then the same handle from its start
    assert len(sleeps) == 1
    assert (second["rows"], second["cols"]) == (first["rows"], first["cols"]) == (40, 40)


def test_retry_after_in_seconds_or_as_a_date() -> None:
    now = 1_800_000_000.0
    assert retry_delay_s("7", 0) == 7.0
    date = format_datetime(datetime.fromtimestamp(now + 12, UTC), usegmt=True)
    assert retry_delay_s(date, 0, now=now) == pytest.approx(12.0)
    assert retry_delay_s(format_datetime(datetime.fromtimestamp(now - 5, UTC)), 0, now=now) == 0
    for attempt in range(3):  # none, or one that does not parse: doubling back-off
        assert retry_delay_s(None, attempt) == BACKOFF_S * 2**attempt
        assert retry_delay_s("soon", attempt) == BACKOFF_S * 2**attempt


def _requests_by_route(stack: Any) -> dict[tuple[str, str], float]:
    with stack.client() as http:
        text = http.get("/metrics").text
    out: dict[tuple[str, str], float] = {}
    for family in text_string_to_metric_families(text):
        for s in family.samples:
            if s.name == "roverpath_http_requests_total":
                key = (s.labels["method"], s.labels["route"])
                out[key] = out.get(key, 0.0) + s.value
    return out


def test_wait_follows_the_event_stream(stack: Any, tmp_path: Any) -> None:
    name, content, _ = dem_file("geotiff", small_terrain(), tmp_path)
    seen: list[str] = []
    with RoverpathClient(stack.base_url) as api:
        terrain = api.upload_terrain_bytes(content, name)
        plan = api.submit_plan(
            terrain["id"], SMALL_START_M, SMALL_GOAL_M, planner={"max_candidates": 2}
        )
        before = _requests_by_route(stack)
        done = api.wait(plan["id"], on_progress=lambda p: seen.append(p["progress"]["stage"]))
        after = _requests_by_route(stack)
        assert done["status"] == "succeeded" and done["result"]["candidates"]
        assert seen[-1] == "done" and len(seen) >= 2  # the changes, as they came
        get = ("GET", "/api/v1/plans/{plan_id}")
        events = ("GET", "/api/v1/plans/{plan_id}/events")
        assert after.get(events, 0) - before.get(events, 0) >= 1
        assert after.get(get, 0) - before.get(get, 0) == 1  # one read of the result, no polling
        # polling, on request, gives the same plan
        assert api.wait(plan["id"], stream=False)["result"] == done["result"]
        # a wait told to stop ends at the first thing it hears, and the plan goes on
        again = api.submit_plan(
            terrain["id"], SMALL_START_M, SMALL_GOAL_M, planner={"max_candidates": 2}
        )
        for streaming in (True, False):
            with pytest.raises(WaitStoppedError, match="goes on on the server"):
                api.wait(again["id"], stream=streaming, stop=lambda: True)
        assert api.wait(again["id"])["status"] == "succeeded"
        # the elevation, binary, equals the JSON grid
        grid = api.elevation_array(terrain["id"])
        rows = api.elevation(terrain["id"])["elevation_m"]
        assert grid.shape == (40, 40) and grid.dtype.kind == "f"
        assert np.allclose(grid, np.array(rows, dtype=float), atol=1e-6, equal_nan=True)
