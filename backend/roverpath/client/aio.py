"""The asyncio client: the API's calls (client/operations.py) over ``httpx.AsyncClient``,
each an ``async def`` method of the blocking client's name and parameters (``events`` an
async generator)."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Awaitable, Callable
from types import TracebackType
from typing import Any

import httpx

from roverpath.client.base import ClientBase, stream_timeout
from roverpath.client.protocol import Emit, NextLine, Open, Pause, Runner, Send, api_error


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
        stream: httpx.Response | None = None
        lines: AsyncIterator[str] | None = None
        try:
            for effect in runner:
                if isinstance(effect, Emit):
                    yield effect.item
                    continue
                try:
                    if isinstance(effect, Send):
                        request = effect.request
                        runner.answer(
                            await self._http.request(
                                request.method, request.path, **request.arguments()
                            )
                        )
                    elif isinstance(effect, Pause):
                        await (self._sleep if effect.backoff else asyncio.sleep)(effect.seconds)
                    elif isinstance(effect, Open):
                        if stream is not None:
                            await stream.aclose()
                        stream = await self._open(effect)
                        lines = stream.aiter_lines()
                    elif isinstance(effect, NextLine):
                        runner.answer(None if lines is None else await anext(lines, None))
                except Exception as exc:  # raised in the steps, where they asked for this
                    runner.fail(exc)
        finally:
            runner.close()
            if stream is not None:
                await stream.aclose()

    async def _open(self, effect: Open) -> httpx.Response:
        request = effect.request
        response = await self._http.send(
            self._http.build_request(
                request.method,
                request.path,
                **request.arguments(),
                timeout=stream_timeout(self._http, effect.read_timeout_s),
            ),
            stream=True,
        )
        if response.status_code >= 400:
            await response.aread()
            await response.aclose()
            raise api_error(response)
        return response
