"""``GET /api/v1/plans/{id}`` answered without FastAPI's dependency solving.

The status read is what every client polls. Through FastAPI each request solves the route's
dependency tree (settings, the API key, the rate limit, the plan reads, the store: eleven
nodes, forty-odd parameter extractions) before the route's own work, and that costs about as
much CPU as everything else the request does together. :class:`PlanStatusRoute` sits in front
of the FastAPI route in the router and answers the common requests itself, doing the same
steps as plain calls:

1. the caller from ``X-API-Key`` / ``Authorization`` (:func:`roverpath.api.deps.caller_access`,
   what the ``require_api_key`` dependency calls);
2. the read budget (:func:`roverpath.api.deps.budget_hit`, what ``rate_limited`` counts),
   counted inside the read's first Redis command (:meth:`roverpath.store.plan_reads.PlanReads.
   probe`) instead of one of its own: one round trip a request, not two;
3. :func:`roverpath.services.plans.read_status` with ``If-None-Match`` (the route's own call);
4. the same answer: 200 with the plan's JSON, ``ETag`` and ``Cache-Control: no-cache``, or
   304 with the ETag and no body.

Errors are raised as there (404 :class:`~roverpath.services.errors.NotFoundError`, 401, 429,
Redis errors) and become the same problem documents in the app's exception handlers, and the
route sits inside every middleware, so request ids, access lines, metrics (under the template
``/api/v1/plans/{plan_id}``) and security headers are unchanged.

It takes only what it can answer exactly as the FastAPI route would: ``GET`` with no query or
the query ``result=`` ``true``/``false``/``1``/``0`` and nothing else. Anything else (another
method, other query parameters, a value FastAPI has to validate) does not match it and goes on
to the FastAPI route, which stays the reference and what the OpenAPI document describes
(``tests/service/test_status_route.py`` holds the two to the same answers).
"""

from __future__ import annotations

import re
from functools import partial
from typing import Any

from starlette.datastructures import URLPath
from starlette.routing import BaseRoute, Match, NoMatchFound, get_route_path
from starlette.types import Receive, Scope, Send

from roverpath.api.deps import budget_hit, caller_access, rate_limited_error
from roverpath.services.plans import ReadBudget, read_status

#: the queries this route answers, and whether each includes the result
_RESULT_OF_QUERY = {
    b"": True,
    b"result=true": True,
    b"result=1": True,
    b"result=false": False,
    b"result=0": False,
}


def _first_header(scope: Scope, name: bytes) -> str | None:
    """The first value of header ``name`` (lower case), as Starlette's ``headers.get``."""
    for key, value in scope["headers"]:
        if key == name:
            return value.decode("latin-1")
    return None


class PlanStatusRoute(BaseRoute):
    """A raw ASGI route for ``GET {api_prefix}/plans/{plan_id}``."""

    def __init__(self, api_prefix: str) -> None:
        self.path_format = f"{api_prefix}/plans/{{plan_id}}"
        self.path = self.path_format
        self.name = "get_plan_fast"
        self.include_in_schema = False
        self._regex = re.compile(rf"^{re.escape(api_prefix)}/plans/([^/]+)$")

    def matches(self, scope: Scope) -> tuple[Match, Scope]:
        if (
            scope["type"] != "http"
            or scope["method"] != "GET"
            or scope.get("query_string", b"") not in _RESULT_OF_QUERY
        ):
            return Match.NONE, {}
        match = self._regex.match(get_route_path(scope))
        if match is None:
            return Match.NONE, {}
        return Match.FULL, {"route": self, "path_params": {"plan_id": match.group(1)}}

    def url_path_for(self, name: str, /, **path_params: Any) -> URLPath:
        raise NoMatchFound(name, path_params)  # reversed through the FastAPI route's name

    async def handle(self, scope: Scope, receive: Receive, send: Send) -> None:
        state = scope["app"].state
        settings = state.settings
        access = caller_access(
            settings, _first_header(scope, b"x-api-key"), _first_header(scope, b"authorization")
        )
        client = scope.get("client")
        hit = budget_hit(state.limiter, settings, "GET", access, client[0] if client else "unknown")
        refusal = partial(rate_limited_error, settings, "read")
        answer = await read_status(
            state.plan_reads,
            state.store,
            access,
            scope["path_params"]["plan_id"],
            with_result=_RESULT_OF_QUERY[scope.get("query_string", b"")],
            if_none_match=_first_header(scope, b"if-none-match"),
            budget=None if hit is None else ReadBudget(hit, refusal),
        )
        headers = [(b"etag", answer.etag.encode("latin-1")), (b"cache-control", b"no-cache")]
        if answer.body is None:
            await send({"type": "http.response.start", "status": 304, "headers": headers})
            await send({"type": "http.response.body", "body": b""})
            return
        headers += [
            (b"content-length", str(len(answer.body)).encode("latin-1")),
            (b"content-type", b"application/json"),
        ]
        await send({"type": "http.response.start", "status": 200, "headers": headers})
        await send({"type": "http.response.body", "body": answer.body})
