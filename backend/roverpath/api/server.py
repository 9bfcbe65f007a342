"""How uvicorn serves the API: the connection-level limits on slow and abusive clients.

:func:`uvicorn_options` is what ``roverpath serve`` (and so ``make run``, the containers and the
service tests) passes to uvicorn:

- the httptools HTTP implementation through :class:`GuardedHttpToolsProtocol`: uvicorn's own
  takes request heads of any size, this one answers a request head (request line and headers)
  larger than ``ROVERPATH_MAX_HEADER_BYTES`` with 431 and closes the connection. httptools
  (llhttp, in C) costs a few hundred microseconds less a request than h11 (pure Python), which
  is most of what the HTTP layer cost a status read; :class:`GuardedH11Protocol` is the same
  guard on h11 (``ROVERPATH_HTTP_PARSER=h11``), and ``tests/service/test_edges_http.py`` runs
  the edge cases against both;
- a head timeout (``ROVERPATH_HEADER_TIMEOUT_S``): a connection that does not complete its
  request head that long after it connected, or after it began the head of its next request, is
  closed (408 when part of a head had arrived). uvicorn itself only times out idle keep-alive
  connections, not a client trickling its headers;
- ``timeout_keep_alive`` = ``ROVERPATH_KEEPALIVE_TIMEOUT_S``;
- ``limit_concurrency`` = ``ROVERPATH_MAX_CONNECTIONS`` (503 past it);
- ``proxy_headers=False``: uvicorn's own forwarded-header handling trusts 127.0.0.1 by default;
  :mod:`roverpath.api.proxies` does it instead, only for ``ROVERPATH_TRUSTED_PROXIES``.

The body of a request is timed in the app (:class:`roverpath.api.guards.BodyReadTimeout`), which
knows when it is waiting for one.
"""

from __future__ import annotations

import asyncio
import json
from typing import Any

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from roverpath.api.problems import PROBLEM_JSON, problem_type
from roverpath.settings import Settings, get_settings

PROTOCOLS = {
    "httptools": "roverpath.api.server:GuardedHttpToolsProtocol",
    "h11": "roverpath.api.server:GuardedH11Protocol",
}


def uvicorn_options(settings: Settings) -> dict[str, Any]:
    """The keyword arguments of ``uvicorn.run`` / ``uvicorn.Config`` for these settings."""
    return {
        "http": PROTOCOLS[settings.http_parser],
        "h11_max_incomplete_event_size": settings.max_header_bytes,
        "timeout_keep_alive": settings.keepalive_timeout_s,
        "limit_concurrency": settings.max_connections or None,
        "proxy_headers": False,
        "server_header": False,
        # the API writes its own access line, with the request id (api/observe.py)
        "access_log": False,
    }


def _head_too_large(max_head_bytes: int) -> bytes:
    return _raw_problem(
        431,
        "Request Header Fields Too Large",
        "headers-too-large",
        f"the request line and headers are larger than {max_head_bytes} bytes "
        "(ROVERPATH_MAX_HEADER_BYTES); send fewer or shorter headers.",
    )


def _head_timed_out(head_timeout_s: float) -> bytes:
    return _raw_problem(
        408,
        "Request Timeout",
        "request-timeout",
        f"the request head did not arrive within {head_timeout_s:g} s "
        "(ROVERPATH_HEADER_TIMEOUT_S); the connection is closed.",
    )


def _raw_problem(status: int, reason: str, slug: str, detail: str) -> bytes:
    body = json.dumps(
        {"type": problem_type(slug), "title": reason, "status": status, "detail": detail}
    ).encode()
    head = (
        f"HTTP/1.1 {status} {reason}\r\ncontent-type: {PROBLEM_JSON}\r\n"
        f"content-length: {len(body)}\r\nconnection: close\r\n"
        "x-content-type-options: nosniff\r\n\r\n"
    )
    return head.encode("ascii") + body


class _HeadGuard:
    """The head deadline and size limit both protocols keep, read from the settings."""

    loop: asyncio.AbstractEventLoop
    transport: asyncio.Transport

    def _init_head_guard(self) -> None:
        settings = get_settings()
        self._head_timeout_s = settings.header_timeout_s
        self._max_head_bytes = settings.max_header_bytes
        self._head_timer: asyncio.TimerHandle | None = None

    def _awaiting_head(self) -> bool:
        """No request is in progress: the connection owes the server a head."""
        raise NotImplementedError

    def _head_started(self) -> bool:
        """Part of a head has arrived."""
        raise NotImplementedError

    def _arm_head_timer(self) -> None:
        self._cancel_head_timer()
        self._head_timer = self.loop.call_later(self._head_timeout_s, self._head_timed_out)

    def _cancel_head_timer(self) -> None:
        if self._head_timer is not None:
            self._head_timer.cancel()
            self._head_timer = None

    def _head_timed_out(self) -> None:
        self._head_timer = None
        if self.transport.is_closing() or not self._awaiting_head():
            return
        if self._head_started():
            self.transport.write(_head_timed_out(self._head_timeout_s))
        self.transport.close()


class GuardedH11Protocol(_HeadGuard, H11Protocol):
    """uvicorn's h11 protocol with a deadline on request heads and a 431 problem for heads over
    the size limit (the settings are read from the environment, as the app's are)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._init_head_guard()

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm_head_timer()

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_head_timer()
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        if self.conn.their_state is h11.IDLE and self._head_timer is None:
            self._arm_head_timer()  # the head of a next request on a kept-alive connection
        super().data_received(data)
        if self.conn.their_state is not h11.IDLE:
            self._cancel_head_timer()

    def send_400_response(self, msg: str) -> None:
        pending, _ = self.conn.trailing_data
        if len(pending) <= self._max_head_bytes:
            super().send_400_response(msg)
            return
        self._cancel_head_timer()
        self.transport.write(_head_too_large(self._max_head_bytes))
        self.transport.close()

    def _awaiting_head(self) -> bool:
        return self.conn.their_state is h11.IDLE

    def _head_started(self) -> bool:
        return bool(self.conn.trailing_data[0])


class _HeadTooLargeError(Exception):
    """Raised in a parser callback to stop parsing a head over the size limit."""


class GuardedHttpToolsProtocol(_HeadGuard, HttpToolsProtocol):
    """uvicorn's httptools protocol with :class:`GuardedH11Protocol`'s guards: a deadline on
    request heads and a 431 problem for heads over the size limit.

    A head is the bytes from the first of a request (``on_message_begin``) to the end of its
    headers (``on_headers_complete``). While one is incomplete the bytes received are counted
    (llhttp keeps an unfinished header in memory, so this bounds what a client can make the
    server hold); once it is complete its exact size (request line, each header line) is
    checked before the request reaches the app. An exception raised in a parser callback
    comes out of ``feed_data`` as an ``HttpParserError``, which uvicorn answers through
    :meth:`send_400_response`: that answers 431 instead when the head was too large.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._init_head_guard()
        self._in_head = False
        self._head_bytes = 0
        self._head_too_large = False

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm_head_timer()

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_head_timer()
        super().connection_lost(exc)

    def _between_requests(self) -> bool:
        return not self._in_head and (self.cycle is None or self.cycle.response_complete)

    def data_received(self, data: bytes) -> None:
        if self._head_timer is None and self._between_requests():
            self._arm_head_timer()  # the head of a next request on a kept-alive connection
        super().data_received(data)
        if self._in_head and not self.transport.is_closing():
            self._head_bytes += len(data)
            if self._head_bytes > self._max_head_bytes:
                self._head_too_large = True
                self.send_400_response("head too large")

    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._in_head = True
        self._head_bytes = 0

    def on_headers_complete(self) -> None:
        self._in_head = False
        self._cancel_head_timer()
        size = len(self.url) + 14  # "GET " ... " HTTP/1.1\r\n" and the blank line
        for name, value in self.headers:
            size += len(name) + len(value) + 4
        if size > self._max_head_bytes:
            self._head_too_large = True
            raise _HeadTooLargeError
        super().on_headers_complete()

    def send_400_response(self, msg: str) -> None:
        if not self._head_too_large:
            super().send_400_response(msg)
            return
        self._cancel_head_timer()
        if not self.transport.is_closing():
            self.transport.write(_head_too_large(self._max_head_bytes))
            self.transport.close()

    def _awaiting_head(self) -> bool:
        return self._in_head or self._between_requests()

    def _head_started(self) -> bool:
        return self._in_head
