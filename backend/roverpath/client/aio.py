"""The asyncio client: the API's calls (client/operations.py) over ``httpx.AsyncClient``,
each an ``async def`` method of the blocking client's name and parameters (``events`` an
async generator)."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Awaitable, Callable
from types import TracebackType
from typing import Any

import httpx

from roverpath.client.base import ClientBase, perform, stream_request
from roverpath.client.protocol import Emit, Request, Runner, api_error


class AsyncRoverpathClient(
    ClientBase[httpx.AsyncBaseTransport, Callable[[float], Awaitable[None]]]
):
    """The API's calls as coroutines (see :mod:`roverpath.client`); ``sleep`` (the wait before
    a retry) is awaited, ``asyncio.sleep`` by default."""

    def _connect(
        self,
        options: dict[str, Any],
        transport: httpx.AsyncBaseTransport | None,
        sleep: Callable[[float], Awaitable[None]] | None,
    ) -> None:
        self._sleep = sleep or asyncio.sleep
        self._http = httpx.AsyncClient(transport=transport, **options)

    async def __aenter__(self) -> AsyncRoverpathClient:
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.close()

    async def close(self) -> None:
        await self._http.aclose()

    async def _drive(self, runner: Runner[Any]) -> AsyncIterator[Any]:
        """Perform what ``runner`` asks, in order; yields what it emits."""
        async with _Exchange(self._http, self._sleep) as io:
            try:
                for effect in runner:
                    if isinstance(effect, Emit):
                        yield effect.item
                    else:
                        await runner.settle_async(perform(effect, io))
            finally:
                runner.close()


class _Exchange:
    """One call's I/O: its requests, its waits, the event stream it reads (closed at the end
    or when it opens another)."""

    def __init__(self, http: httpx.AsyncClient, sleep: Callable[[float], Awaitable[None]]) -> None:
        self.http = http
        self.sleep = sleep
        self.stream: httpx.Response | None = None
        self.lines: AsyncIterator[str] | None = None

    async def __aenter__(self) -> _Exchange:
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.close()

    async def send(self, request: Request) -> httpx.Response:
        return await self.http.request(**request.arguments())

    async def pause(self, seconds: float, *, backoff: bool) -> None:
        await (self.sleep if backoff else asyncio.sleep)(seconds)

    async def open(self, request: Request, read_timeout_s: float | None) -> None:
        await self.close()
        request_ = stream_request(self.http, request, read_timeout_s)
        response = await self.http.send(request_, stream=True)
        if response.is_error:
            await response.aread()
            await response.aclose()
            raise api_error(response)
        self.stream, self.lines = response, response.aiter_lines()

    async def next_line(self) -> str | None:
        return None if self.lines is None else await anext(self.lines, None)

    async def close(self) -> None:
        if self.stream is not None:
            await self.stream.aclose()
            self.stream, self.lines = None, None
