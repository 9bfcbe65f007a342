"""How uvicorn serves the API: the connection-level limits on slow and abusive clients.

:func:`uvicorn_options` is what ``roverpath serve`` (and so ``make run``, the containers and the
service tests) passes to uvicorn:

- the h11 HTTP implementation through :class:`GuardedH11Protocol` (the default httptools one
  takes request heads of any size);
- ``h11_max_incomplete_event_size`` = ``ROVERPATH_MAX_HEADER_BYTES``: a request head (request
  line and headers) larger than that is answered 431 and the connection closed;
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

from roverpath.api.problems import PROBLEM_JSON, problem_type
from roverpath.settings import Settings, get_settings

PROTOCOL = "roverpath.api.server:GuardedH11Protocol"


def uvicorn_options(settings: Settings) -> dict[str, Any]:
    """The keyword arguments of ``uvicorn.run`` / ``uvicorn.Config`` for these settings."""
    return {
        "http": PROTOCOL,
        "h11_max_incomplete_event_size": settings.max_header_bytes,
        "timeout_keep_alive": settings.keepalive_timeout_s,
        "limit_concurrency": settings.max_connections or None,
        "proxy_headers": False,
        "server_header": False,
        # the API writes its own access line, with the request id (api/observe.py)
        "access_log": False,
    }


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


class GuardedH11Protocol(H11Protocol):
    """uvicorn's h11 protocol with a deadline on request heads and a 431 problem for heads over
    the size limit (the settings are read from the environment, as the app's are)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        settings = get_settings()
        self._head_timeout_s = settings.header_timeout_s
        self._max_head_bytes = settings.max_header_bytes
        self._head_timer: asyncio.TimerHandle | None = None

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
        self.transport.write(
            _raw_problem(
                431,
                "Request Header Fields Too Large",
                "headers-too-large",
                f"the request line and headers are larger than {self._max_head_bytes} bytes "
                "(ROVERPATH_MAX_HEADER_BYTES); send fewer or shorter headers.",
            )
        )
        self.transport.close()

    def _arm_head_timer(self) -> None:
        self._cancel_head_timer()
        self._head_timer = self.loop.call_later(self._head_timeout_s, self._head_timed_out)

    def _cancel_head_timer(self) -> None:
        if self._head_timer is not None:
            self._head_timer.cancel()
            self._head_timer = None

    def _head_timed_out(self) -> None:
        self._head_timer = None
        if self.transport.is_closing() or self.conn.their_state is not h11.IDLE:
            return
        pending, _ = self.conn.trailing_data
        if pending:
            self.transport.write(
                _raw_problem(
                    408,
                    "Request Timeout",
                    "request-timeout",
                    f"the request head did not arrive within {self._head_timeout_s:g} s "
                    "(ROVERPATH_HEADER_TIMEOUT_S); the connection is closed.",
                )
            )
        self.transport.close()
