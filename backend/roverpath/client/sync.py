"""The blocking client: the API's calls (client/operations.py) over ``httpx.Client``.

One instance may serve many threads at once (the viewer's executor): ``httpx.Client`` is
thread-safe and each call keeps its own stream.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from types import TracebackType
from typing import Any

import httpx

from roverpath.client.base import ClientBase, stream_timeout
from roverpath.client.protocol import Emit, NextLine, Open, Pause, Runner, Send, api_error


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
        stream: httpx.Response | None = None
        lines: Iterator[str] = iter(())
        try:
            for effect in runner:
                if isinstance(effect, Emit):
                    yield effect.item
                    continue
                try:
                    if isinstance(effect, Send):
                        request = effect.request
                        runner.answer(
                            self._http.request(request.method, request.path, **request.arguments())
                        )
                    elif isinstance(effect, Pause):
                        (self._sleep if effect.backoff else time.sleep)(effect.seconds)
                    elif isinstance(effect, Open):
                        if stream is not None:
                            stream.close()
                        stream = self._open(effect)
                        lines = stream.iter_lines()
                    elif isinstance(effect, NextLine):
                        runner.answer(next(lines, None))
                except Exception as exc:  # raised in the steps, where they asked for this
                    runner.fail(exc)
        finally:
            runner.close()
            if stream is not None:
                stream.close()

    def _open(self, effect: Open) -> httpx.Response:
        request = effect.request
        response = self._http.send(
            self._http.build_request(
                request.method,
                request.path,
                **request.arguments(),
                timeout=stream_timeout(self._http, effect.read_timeout_s),
            ),
            stream=True,
        )
        if response.status_code >= 400:
            response.read()
            response.close()
            raise api_error(response)
        return response
