"""The outermost middleware: a request id for every request, its metrics and its log line.

:class:`RequestContext` takes ``X-Request-ID`` from the request when it is plausible
(:func:`roverpath.observability.context.accepted_request_id`), makes one otherwise, and:

- sets it for everything that runs for the request (problem documents carry it as
  ``request_id``, log lines as ``req=…``, a plan it creates stores it for its jobs);
- returns it on the answer, whichever middleware or route answered (a 401 of the key gate, a
  413 of the body limit, a 500);
- counts the answer and its latency by route template, method and status
  (:class:`roverpath.observability.metrics.ApiMetrics`);
- writes one access line (``roverpath.api.access``: method, path, status, milliseconds) at INFO,
  at DEBUG for the probes (``/healthz``, ``/readyz``, ``/metrics``).
"""

from __future__ import annotations

import logging
import time

from starlette.datastructures import MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from roverpath.observability.context import REQUEST_ID_HEADER, accepted_request_id, request_id_var
from roverpath.observability.metrics import UNMATCHED, ApiMetrics

access_log = logging.getLogger("roverpath.api.access")
_PROBES = ("/healthz", "/readyz", "/metrics")
_HEADER = REQUEST_ID_HEADER.lower().encode("latin-1")


def route_template(scope: Scope) -> str:
    """The matched route's path template with its router prefix (``/api/v1/plans/{plan_id}``),
    or :data:`UNMATCHED`. FastAPI keeps the prefixed route of an included router in
    ``scope["fastapi"]["effective_route_context"]``; ``scope["route"]`` holds the route as its
    router declared it (no prefix), which is what a route added to the app itself has."""
    effective = (scope.get("fastapi") or {}).get("effective_route_context")
    for route in (effective, scope.get("route")):
        template = getattr(route, "path_format", None) or getattr(route, "path", None)
        if isinstance(template, str) and template:
            return template
    return UNMATCHED


class RequestContext:
    def __init__(self, app: ASGIApp, metrics: ApiMetrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        given = next((v.decode("latin-1") for k, v in scope["headers"] if k == _HEADER), None)
        request_id = accepted_request_id(given)
        token = request_id_var.set(request_id)
        started = time.perf_counter()
        status = 500

        async def send_with_id(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = int(message["status"])
                MutableHeaders(scope=message)[REQUEST_ID_HEADER] = request_id
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        finally:
            elapsed_s = time.perf_counter() - started
            template = route_template(scope)
            method = str(scope.get("method", ""))
            self.metrics.observe(template, method, status, elapsed_s)
            path = str(scope.get("path", ""))
            access_log.log(
                logging.DEBUG if path in _PROBES else logging.INFO,
                "%s %s %d %.1f ms",
                method,
                path,
                status,
                1000 * elapsed_s,
            )
            request_id_var.reset(token)
