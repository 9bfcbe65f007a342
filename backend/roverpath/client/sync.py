"""The blocking client: the API's calls (client/operations.py) over ``httpx.Client``.

One instance may serve many threads at once (the viewer's executor): ``httpx.Client`` is
thread-safe and each call has its own :class:`_Exchange`.
"""

from __future__ import annotations

import contextlib
import functools
import time
from collections.abc import Callable, Iterator
from types import TracebackType
from typing import Any

import httpx

from roverpath.client.base import ClientBase, perform, stream_request
from roverpath.client.protocol import Emit, Request, Runner, api_error


class RoverpathClient(ClientBase[httpx.BaseTransport, Callable[[float], None]]):
    """The API's calls as blocking methods (see :mod:`roverpath.client`)."""

    def _connect(
        self,
        options: dict[str, Any],
        transport: httpx.BaseTransport | None,
        sleep: Callable[[float], None] | None,
    ) -> None:
        self._sleep = sleep or time.sleep
        self._http = httpx.Client(transport=transport, **options)

    def __enter__(self) -> RoverpathClient:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    def _drive(self, runner: Runner[Any]) -> Iterator[Any]:
        """Perform what ``runner`` asks, in order; yields what it emits."""
        with contextlib.closing(runner), _Exchange(self._http, self._sleep) as io:
            for effect in runner:
                if isinstance(effect, Emit):
                    yield effect.item
                else:
                    runner.settle(functools.partial(perform, effect, io))


class _Exchange:
    """One call's I/O: its requests, its waits, the event stream it reads (closed at the end
    or when it opens another)."""

    def __init__(self, http: httpx.Client, sleep: Callable[[float], None]) -> None:
        self.http = http
        self.sleep = sleep
        self.stream: httpx.Response | None = None
        self.lines: Iterator[str] = iter(())

    def __enter__(self) -> _Exchange:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def send(self, request: Request) -> httpx.Response:
        return self.http.request(**request.arguments())

    def pause(self, seconds: float, *, backoff: bool) -> None:
        (self.sleep if backoff else time.sleep)(seconds)

    def open(self, request: Request, read_timeout_s: float | None) -> None:
        self.close()
        response = self.http.send(stream_request(self.http, request, read_timeout_s), stream=True)
        if response.is_error:
            response.read()
            response.close()
            raise api_error(response)
        self.stream, self.lines = response, response.iter_lines()

    def next_line(self) -> str | None:
        return next(self.lines, None)

    def close(self) -> None:
        if self.stream is not None:
            self.stream.close()
            self.stream = None
