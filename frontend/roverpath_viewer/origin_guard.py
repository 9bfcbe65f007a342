"""The viewer's websocket accepts only pages of allowed origins.

A browser sends ``Origin`` with every websocket handshake, and any web page may open a websocket
to any address, the viewer's on 127.0.0.1 included: without a check, a page on another site
open in the same browser could drive the viewer (and through it the API, with the viewer's key).
viser 1.1.1 starts its server with ``websockets.asyncio.server.serve(..., process_request=...)``
and no ``origins=``, and has no hook for one. :func:`origin_checked_serve` is a context manager
to hold while constructing the ``viser.ViserServer``: for that moment
``websockets.asyncio.server.serve`` is replaced by a wrapper that puts :class:`OriginCheck` in
front of viser's own ``process_request``; a handshake whose ``Origin`` is not allowed is answered
403 before viser sees it. Plain HTTP requests (the page and its assets) pass unchanged, and so
does a handshake without ``Origin`` (no browser sends one; a non-browser client could send any).

The wrapper fails closed: the viewer refuses to start when viser is not the pinned version
(:data:`PINNED_VISER`) or did not start its server through the wrapped call.
"""

from __future__ import annotations

import contextlib
import http
import socket
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import Any
from urllib.parse import urlsplit

import viser
import websockets.asyncio.server
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

from roverpath_viewer import plan_links

#: the viser release whose start-up this module was written against
PINNED_VISER = "1.1.1"

if viser.__version__ != PINNED_VISER:  # checked at import: the patch below depends on it
    raise ImportError(
        f"roverpath_viewer needs viser {PINNED_VISER} (its websocket origin check wraps how that "
        f"release starts its server); found {viser.__version__}. Install the pinned version: "
        "`pip install -e .` (pyproject.toml)."
    )

_patch_lock = threading.Lock()


def normalise_origin(origin: str) -> str:
    """``scheme://host[:port]`` in lower case, default ports dropped: how browsers send it."""
    parts = urlsplit(origin.strip())
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise ValueError(f"an origin is http(s)://host[:port], got {origin!r}")
    host = parts.hostname.lower()
    if ":" in host:
        host = f"[{host}]"
    port = parts.port
    default = {"http": 80, "https": 443}[parts.scheme]
    return f"{parts.scheme}://{host}" + ("" if port in (None, default) else f":{port}")


def own_origins(host: str, port: int) -> set[str]:
    """The origins of the viewer's own page when it listens on ``host``:``port``."""
    names = {host}
    if host in ("127.0.0.1", "localhost", "::1", "0.0.0.0", "::", ""):
        names |= {"127.0.0.1", "localhost", "::1"}
    if host in ("0.0.0.0", "::", ""):  # every interface: the machine's own names too
        hostname = socket.gethostname()
        names |= {hostname, socket.getfqdn()}
        with contextlib.suppress(OSError):
            names |= set(socket.gethostbyname_ex(hostname)[2])
    names.discard("0.0.0.0")
    names.discard("::")
    names.discard("")
    out = set()
    for name in names:
        shown = f"[{name}]" if ":" in name else name
        out.add(normalise_origin(f"http://{shown}:{port}"))
    return out


class OriginCheck:
    """``allowed()`` gives the allowed origins at handshake time (the port is only known once
    the server is bound); ``extra`` are the ``--allow-origin`` values."""

    def __init__(self, allowed: Callable[[], set[str]]) -> None:
        self.allowed = allowed
        self.installed = False

    def refuse(self, request: Request) -> Response | None:
        if request.headers.get("Upgrade", "").lower() != "websocket":
            return None
        origin = request.headers.get("Origin")
        if origin is None:
            return None
        try:
            ok = normalise_origin(origin) in self.allowed()
        except ValueError:
            ok = False
        if ok:
            return None
        body = (
            f"websocket from origin {origin} refused: this viewer accepts its own page and the "
            "origins given with --allow-origin.\n"
        ).encode()
        headers = Headers(
            [("Content-Type", "text/plain; charset=utf-8"), ("Content-Length", str(len(body)))]
        )
        return Response(http.HTTPStatus.FORBIDDEN.value, "Forbidden", headers, body)

    def wrap(self, process_request: Callable[..., Any] | None) -> Callable[..., Any]:
        async def checked(connection: Any, request: Request) -> Response | None:
            refused = self.refuse(request)
            if refused is not None:
                return refused
            routed = plan_links.route(request)  # /plan/ID links (plan_links.py)
            if isinstance(routed, Response):
                return routed
            request = routed
            if process_request is None:
                return None
            result = process_request(connection, request)
            if hasattr(result, "__await__"):
                result = await result
            return result

        return checked


@contextlib.contextmanager
def origin_checked_serve(check: OriginCheck) -> Iterator[None]:
    """Hold while constructing the viser server: its ``serve`` call gets ``check`` in front."""
    original = websockets.asyncio.server.serve

    def serve(*args: Any, **kwargs: Any) -> Any:
        kwargs["process_request"] = check.wrap(kwargs.get("process_request"))
        check.installed = True
        return original(*args, **kwargs)

    with _patch_lock:
        websockets.asyncio.server.serve = serve  # type: ignore[assignment, misc]
        try:
            yield
        finally:
            websockets.asyncio.server.serve = original  # type: ignore[misc]
    if not check.installed:
        raise RuntimeError(
            "viser started its websocket server without the origin check; refusing to run a "
            "viewer any web page could drive (is viser the pinned version?)."
        )


def allowed_origins(host: str, port_of: Callable[[], int], extra: Iterable[str]) -> OriginCheck:
    """The check for a viewer on ``host`` (its port from ``port_of``) plus ``extra``."""
    extra_set = {normalise_origin(o) for o in extra}
    cache: dict[int, set[str]] = {}

    def allowed() -> set[str]:
        port = port_of()
        if port not in cache:  # name look-ups once, not per handshake
            cache[port] = own_origins(host, port) | extra_set
        return cache[port]

    return OriginCheck(allowed)
