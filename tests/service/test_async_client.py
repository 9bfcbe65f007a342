"""The asyncio client against the running service: the blocking client's methods, the same
answers for the same plan, a refused event stream answered by polling, the same errors.

(tests/service/test_client_retries.py runs its retry and ``wait`` tests with both clients.)
"""

from __future__ import annotations

import asyncio
import inspect
import uuid
from collections.abc import AsyncIterator, Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from edge_helpers import EdgeApi, serve_api
from service_helpers import (
    CLIENT_KINDS,
    SMALL_FRACTAL_BODY,
    SMALL_GOAL_M,
    SMALL_START_M,
    answered,
    requests_answered,
    run_with_client,
    settle,
)

from roverpath.client import ApiError, AsyncRoverpathClient, Event, RoverpathClient
from roverpath.terrain import write_dem
from roverpath.terrain.fractal import (
    DEFAULT_DEMO_GOAL_M,
    DEFAULT_DEMO_START_M,
    default_demo_terrain,
)

PLAN = "/api/v1/plans/{plan_id}"
EVENTS = "/api/v1/plans/{plan_id}/events"


def _public_methods(cls: type) -> set[str]:
    return {name for name in dir(cls) if not name.startswith("_")}


def test_the_two_clients_have_the_same_methods() -> None:
    blocking, awaiting = RoverpathClient(), AsyncRoverpathClient()  # nothing is sent yet
    try:
        names = _public_methods(RoverpathClient)
        assert names == _public_methods(AsyncRoverpathClient)
        for name in names - {"max_retries", "max_retry_wait_s"}:
            plain, coroutine = getattr(blocking, name), getattr(awaiting, name)
            signature, async_signature = inspect.signature(plain), inspect.signature(coroutine)
            assert signature.parameters == async_signature.parameters, name
            assert plain.__doc__ == coroutine.__doc__, name
            if name == "events":  # an iterator of events, an async one
                assert inspect.isgeneratorfunction(plain) and inspect.isasyncgenfunction(coroutine)
                assert signature.return_annotation == Iterator[Event]
                assert async_signature.return_annotation == AsyncIterator[Event]
            else:  # a result, and a coroutine of that result
                assert signature.return_annotation == async_signature.return_annotation, name
                assert inspect.iscoroutinefunction(coroutine), name
                assert not inspect.iscoroutinefunction(plain), name
                assert not inspect.isgeneratorfunction(plain), name
        # the options too, and each is its own kind of context manager
        options = inspect.signature(RoverpathClient).parameters
        assert list(options) == list(inspect.signature(AsyncRoverpathClient).parameters)
        assert "sleep" in options and "transport" in options
        assert hasattr(RoverpathClient, "__enter__") and hasattr(AsyncRoverpathClient, "__aenter__")
        # a sample of what the viewer and the CLI call, so the set above is not empty by mistake
        assert {"upload_terrain", "submit_plan", "wait", "events", "elevation_npy"} <= names
    finally:
        blocking.close()
        asyncio.run(awaiting.close())


def test_the_async_client_plans_the_demo_as_the_blocking_one_reads_it(
    stack: Any, tmp_path: Path
) -> None:
    demo = default_demo_terrain()
    path = tmp_path / "demo.tif"
    write_dem(demo, path)
    seen: list[str] = []

    async def plan_the_demo() -> dict[str, Any]:
        async with AsyncRoverpathClient(stack.base_url) as api:
            terrain = await api.upload_terrain(path)
            plan = await api.submit_plan(terrain["id"], DEFAULT_DEMO_START_M, DEFAULT_DEMO_GOAL_M)
            before = requests_answered(stack.base_url)
            done = await api.wait(
                plan["id"], on_progress=lambda p: seen.append(p["progress"]["stage"])
            )
            after = requests_answered(stack.base_url)
            # on the event stream: one read of the result at its end, no polling
            assert answered(after, "GET", EVENTS) - answered(before, "GET", EVENTS) >= 1
            assert answered(after, "GET", PLAN) - answered(before, "GET", PLAN) == 1
            return {
                "terrain": terrain,
                "plan": done,
                "events": [event async for event in api.events(plan["id"])],
                "npy": await api.elevation_npy(terrain["id"]),
                "grid": await api.elevation_array(terrain["id"]),
            }

    got = asyncio.run(plan_the_demo())
    done, terrain = got["plan"], got["terrain"]
    assert done["status"] == "succeeded" and seen[-1] == "done"
    labels = [c["label"] for c in done["result"]["candidates"]]
    assert labels and done["result"]["recommended"] in labels
    # the binary elevation is the uploaded DEM (GeoTIFF float32: 1e-5 m on a 0.5 m relief)
    assert got["grid"].shape == (demo.rows, demo.cols) == (terrain["rows"], terrain["cols"])
    assert np.allclose(got["grid"], demo.elevation_m, atol=1e-5)
    with RoverpathClient(stack.base_url) as api:
        assert api.get_terrain(terrain["id"]) == terrain
        again = api.get_plan(done["id"])
        assert again["result"] == done["result"] and again["status"] == done["status"]
        assert api.wait(done["id"], stream=False)["result"] == done["result"]
        assert list(api.events(done["id"])) == got["events"]
        assert got["events"][-1] == ("end", {"id": done["id"], "status": "succeeded"})
        npy, headers = api.elevation_npy(terrain["id"])
        assert npy == got["npy"][0]
        step = {k: v for k, v in headers.items() if k.startswith("x-elevation-")}
        assert step and step == {k: got["npy"][1][k] for k in step}
        assert np.array_equal(api.elevation_array(terrain["id"]), got["grid"])


# --- an API process that holds one stream per client ----------------------------------------------
@pytest.fixture(scope="module")
def one_stream_api(stack: Any, tmp_path_factory: pytest.TempPathFactory) -> Iterator[EdgeApi]:
    """``roverpath serve`` on the stack's Redis and key prefix (it sees the stack's plans) with
    one event stream per client address, and a queue of its own that no worker takes from:
    its own plans stay queued."""
    env = {**stack.env, "ROVERPATH_QUEUE": f"roverpath-test-idle-{uuid.uuid4().hex[:8]}"}
    with serve_api(
        env,
        tmp_path_factory.mktemp("one-stream-api"),
        max_streams_per_key="1",
        max_streams="5",
        stream_keepalive_s="60",
    ) as api:
        yield api


@pytest.fixture()
def idle_plan(one_stream_api: EdgeApi) -> Iterator[str]:
    """A plan that stays queued (cancelled at the end)."""
    with RoverpathClient(one_stream_api.url) as api:
        terrain = api.fractal_terrain(**SMALL_FRACTAL_BODY)
        plan_id = api.submit_plan(terrain["id"], SMALL_START_M, SMALL_GOAL_M)["id"]
        yield plan_id
        api.cancel_plan(plan_id)


def _stack_plan(stack: Any) -> str:
    """A small plan the stack's worker runs."""
    with RoverpathClient(stack.base_url) as api:
        terrain = api.fractal_terrain(**SMALL_FRACTAL_BODY)
        plan = api.submit_plan(
            terrain["id"], SMALL_START_M, SMALL_GOAL_M, planner={"max_candidates": 2}
        )
        return plan["id"]


@pytest.mark.parametrize("kind", CLIENT_KINDS)
def test_a_refused_stream_falls_back_to_polling(
    stack: Any, one_stream_api: EdgeApi, idle_plan: str, kind: str
) -> None:
    plan_id = _stack_plan(stack)
    url = one_stream_api.url
    seen: list[str] = []
    results: list[Any] = []

    async def scenario(api: Any) -> None:
        before = requests_answered(url)
        done = await settle(
            api.wait(plan_id, poll_s=0.05, on_progress=lambda p: seen.append(p["status"]))
        )
        after = requests_answered(url)
        assert done["status"] == "succeeded" and done["result"]["candidates"]
        assert seen[-1] == "succeeded"
        # the stream was refused once (429: the address holds its one stream), then polls
        assert answered(after, "GET", EVENTS, "429") - answered(before, "GET", EVENTS, "429") == 1
        assert answered(after, "GET", EVENTS, "200") == answered(before, "GET", EVENTS, "200")
        assert answered(after, "GET", PLAN) - answered(before, "GET", PLAN) >= 2
        results.append(done["result"])

    # the one stream this address may hold, on a plan that stays queued
    with (
        httpx.Client(base_url=url, timeout=30.0) as holder,
        holder.stream("GET", f"/api/v1/plans/{idle_plan}/events") as held,
    ):
        assert held.status_code == 200
        run_with_client(kind, url, scenario)
    with RoverpathClient(stack.base_url) as api:
        assert results == [api.get_plan(plan_id)["result"]]  # the plan the stack ran


# --- errors ---------------------------------------------------------------------------------------
async def _errors(api: Any, terrain_id: str, plan_id: str) -> list[tuple[str, Any]]:
    """What each bad call raises: the exception's type and its status and problem document (an
    ApiError, less its request id) or its message."""
    calls = [
        lambda: api.get_plan("0" * 32),
        lambda: api.delete_terrain("0" * 32),
        lambda: api.submit_plan(terrain_id, (99.0, 1.0), SMALL_GOAL_M),
        lambda: api.trajectory(plan_id, "Z"),
        lambda: api.export_csv(plan_id, "A", "everything"),
        lambda: api.wait(plan_id, timeout_s=0, stream=False),
        lambda: api.wait(plan_id, stop=lambda: True),
        lambda: api.wait(plan_id, stream=False, stop=lambda: True),
    ]
    out: list[tuple[str, Any]] = []
    for call in calls:
        with pytest.raises(Exception) as info:
            await settle(call())
        exc = info.value
        if isinstance(exc, ApiError):
            # each answer has its own request id; the rest of the document is the same
            problem = dict(exc.problem)
            assert len(problem.pop("request_id")) == 32
            out.append((type(exc).__name__, (exc.status, problem)))
        else:
            out.append((type(exc).__name__, str(exc)))
    return out


def test_the_two_clients_raise_the_same_errors(one_stream_api: EdgeApi, idle_plan: str) -> None:
    with RoverpathClient(one_stream_api.url) as api:
        terrain_id = api.get_plan(idle_plan)["terrain_id"]
    raised: dict[str, list[tuple[str, Any]]] = {}
    for kind in CLIENT_KINDS:

        async def scenario(api: Any, kind: str = kind) -> None:
            raised[kind] = await _errors(api, terrain_id, idle_plan)

        run_with_client(kind, one_stream_api.url, scenario)
    assert raised["blocking"] == raised["asyncio"]
    kinds = [name for name, _ in raised["asyncio"]]
    assert kinds == [
        "ApiError",
        "ApiError",
        "ApiError",
        "ApiError",
        "ValueError",
        "PlanTimeoutError",
        "WaitStoppedError",
        "WaitStoppedError",
    ]
    (_, (status, problem)), _, (_, (placement, bad)) = raised["asyncio"][:3]
    assert status == 404 and problem["status"] == 404 and problem["detail"]
    assert placement == 422 and "outside the map" in bad["detail"] and bad["field"] == "start_m"
