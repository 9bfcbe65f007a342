"""A small typed client of the roverpath HTTP API, for mission-operations scripts: blocking
(:class:`RoverpathClient`, httpx.Client) or asyncio (:class:`AsyncRoverpathClient`,
httpx.AsyncClient), with the same methods.

>>> from roverpath.client import RoverpathClient
>>> with RoverpathClient("http://127.0.0.1:8000") as api:      # doctest: +SKIP
...     terrain = api.upload_terrain("site.tif")
...     plan = api.submit_plan(terrain["id"], start_m=(1, 1), goal_m=(7, 7))
...     done = api.wait(plan["id"], on_progress=lambda p: print(p["progress"]["fraction"]))
...     print(done["result"]["recommended"])

>>> import asyncio
>>> from roverpath.client import AsyncRoverpathClient
>>> async def main() -> None:
...     async with AsyncRoverpathClient("http://127.0.0.1:8000") as api:
...         terrain = await api.upload_terrain("site.tif")
...         plan = await api.submit_plan(terrain["id"], start_m=(1, 1), goal_m=(7, 7))
...         done = await api.wait(plan["id"])
...         print(done["result"]["recommended"])
>>> asyncio.run(main())                                        # doctest: +SKIP

Every error answer (RFC 9457 problem document) raises :class:`ApiError`, whose message is the
server's ``detail`` sentence.

429 and 503 answers are retried, honouring ``Retry-After`` (seconds or an HTTP date), at most
``max_retries`` times and never waiting more than ``max_retry_wait_s`` in all: the API answers
those two statuses only for refusals that changed nothing (a rate limit, the parsers busy, the
store unavailable or full, too many streams), so a retry cannot do anything twice. Past the
bound the last answer raises :class:`ApiError` as any other. ``wait`` follows the plan's event
stream and falls back to polling when the server refuses a stream.

Each call is written once, without I/O (client/operations.py on client/protocol.py); the two
clients (client/sync.py, client/aio.py) only perform its requests, waits and stream reads.
"""

from roverpath.client.aio import AsyncRoverpathClient
from roverpath.client.protocol import (
    BACKOFF_S,
    RETRIED_STATUSES,
    TERMINAL,
    ApiError,
    Event,
    PlanRecord,
    PlanTimeoutError,
    Progress,
    TerrainRecord,
    WaitStoppedError,
    retry_delay_s,
)
from roverpath.client.sync import RoverpathClient

__all__ = [
    "BACKOFF_S",
    "RETRIED_STATUSES",
    "TERMINAL",
    "ApiError",
    "AsyncRoverpathClient",
    "Event",
    "PlanRecord",
    "PlanTimeoutError",
    "Progress",
    "RoverpathClient",
    "TerrainRecord",
    "WaitStoppedError",
    "retry_delay_s",
]
