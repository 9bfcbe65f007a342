"""Client benchmark: what the Python clients add to a call (roverpath/client/: the call's steps
walked by a Runner, its retry policy and decoding) over httpx itself.

On an in-memory transport (``httpx.MockTransport``, no network, no server), ``get_plan`` of
:class:`~roverpath.client.RoverpathClient` against its peer, a plain ``httpx.Client`` GET and
``.json()`` on the same transport; likewise :class:`~roverpath.client.AsyncRoverpathClient`
against a plain ``httpx.AsyncClient``. Median per-call time of 5 rounds of 2,000 calls each,
and the ratio to the peer of the same round. Over a real connection a call takes milliseconds,
so this is the upper bound of the clients' share.

``python -m bench client``.
"""

from __future__ import annotations

import asyncio
import json
import statistics
import time
from collections.abc import Awaitable, Callable
from typing import Any

import httpx

from roverpath.client import AsyncRoverpathClient, RoverpathClient

CALLS = 2000
ROUNDS = 5
PLAN_ID = "a" * 32
BODY = json.dumps({"id": PLAN_ID, "status": "queued", "version": 1, "result": None}).encode()


def _answer(request: httpx.Request) -> httpx.Response:
    return httpx.Response(200, content=BODY, headers={"content-type": "application/json"})


def _per_call_s(call: Callable[[], Any]) -> float:
    call()
    t0 = time.perf_counter()
    for _ in range(CALLS):
        call()
    return (time.perf_counter() - t0) / CALLS


async def _per_call_async_s(call: Callable[[], Awaitable[Any]]) -> float:
    await call()
    t0 = time.perf_counter()
    for _ in range(CALLS):
        await call()
    return (time.perf_counter() - t0) / CALLS


def _blocking_round() -> tuple[float, float]:
    path = f"/api/v1/plans/{PLAN_ID}"
    with (
        httpx.Client(base_url="http://bench", transport=httpx.MockTransport(_answer)) as http,
        RoverpathClient("http://bench", transport=httpx.MockTransport(_answer)) as api,
    ):
        peer = _per_call_s(lambda: http.get(path).json())
        ours = _per_call_s(lambda: api.get_plan(PLAN_ID))
    return ours, peer


async def _async_round() -> tuple[float, float]:
    path = f"/api/v1/plans/{PLAN_ID}"
    transport = httpx.MockTransport(_answer)
    async with (
        httpx.AsyncClient(base_url="http://bench", transport=transport) as http,
        AsyncRoverpathClient("http://bench", transport=httpx.MockTransport(_answer)) as api,
    ):

        async def plain() -> Any:
            return (await http.get(path)).json()

        peer = await _per_call_async_s(plain)
        ours = await _per_call_async_s(lambda: api.get_plan(PLAN_ID))
    return ours, peer


def _report(name: str, rounds: list[tuple[float, float]]) -> None:
    ours = statistics.median(o for o, _ in rounds)
    peer = statistics.median(p for _, p in rounds)
    ratio = statistics.median(o / p for o, p in rounds)
    print(
        f"{name:<22} {ours * 1e6:8.1f} µs/call   plain httpx {peer * 1e6:8.1f} µs/call   "
        f"ratio {ratio:.2f}"
    )


def main() -> None:
    print(f"get_plan on an in-memory transport, median of {ROUNDS} rounds of {CALLS} calls")
    _report("RoverpathClient", [_blocking_round() for _ in range(ROUNDS)])
    _report("AsyncRoverpathClient", [asyncio.run(_async_round()) for _ in range(ROUNDS)])


if __name__ == "__main__":
    main()
