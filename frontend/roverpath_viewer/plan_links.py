"""Links to one plan: ``/plan/ID`` (and ``/?plan=ID``) open the viewer on that plan.

viser's page opens its websocket on the page's own path but drops the query, so a plan id can
only reach the server through the path:

* ``GET /?plan=ID`` answers ``302 Found`` to ``/plan/ID``;
* ``GET /plan/ID`` is served viser's page (``/``), whose websocket then connects to
  ``/plan/ID``;
* the new tab's session reads the plan id off its websocket's handshake path
  (:func:`plan_of_client`) and opens that plan instead of the newest.

Only 32-hex-digit ids are taken (the API's plan ids); anything else under ``/plan/`` is left to
viser, which answers 404. :func:`route` runs in front of viser's own request handler, from the
same wrapper as the websocket origin check (:mod:`roverpath_viewer.origin_guard`).
"""

from __future__ import annotations

import dataclasses
import http
import re
from typing import Any
from urllib.parse import parse_qs, urlsplit

from websockets.datastructures import Headers
from websockets.http11 import Request, Response

PLAN_ID = re.compile(r"[0-9a-f]{32}")
_PLAN_PATH = re.compile(r"/plan/([0-9a-f]{32})/?")


def plan_link(plan_id: str) -> str:
    """The path of the link to ``plan_id`` (relative to the viewer's address)."""
    return f"/plan/{plan_id}"


def plan_of_path(path: str) -> str | None:
    """The plan id of a ``/plan/ID`` path (query ignored), else None."""
    match = _PLAN_PATH.fullmatch(urlsplit(path).path)
    return match.group(1) if match else None


def route(request: Request) -> Request | Response:
    """The request viser should see (``/plan/ID`` becomes ``/``), or the redirect of
    ``/?plan=ID``. Websocket handshakes pass unchanged."""
    if request.headers.get("Upgrade", "").lower() == "websocket":
        return request
    parts = urlsplit(request.path)
    if parts.path in ("", "/") and parts.query:
        wanted = parse_qs(parts.query).get("plan", [])
        if len(wanted) == 1 and PLAN_ID.fullmatch(wanted[0]):
            headers = Headers([("Location", plan_link(wanted[0])), ("Content-Length", "0")])
            return Response(http.HTTPStatus.FOUND.value, "Found", headers, b"")
    if plan_of_path(request.path) is not None:
        return dataclasses.replace(request, path="/")
    return request


def plan_of_client(server: Any, client_id: int) -> str | None:
    """The plan id in the path of the websocket of ``client_id``, if the tab was opened on a
    plan link. Reads viser 1.1.1's live connection table (the version origin_guard pins); on
    any other layout it answers None and the tab opens as usual."""
    connections = getattr(getattr(server, "_websock_server", None), "_live_connections", None)
    connection = connections.get(client_id) if isinstance(connections, dict) else None
    request = getattr(connection, "request", None)
    path = getattr(request, "path", None)
    return plan_of_path(path) if isinstance(path, str) else None
