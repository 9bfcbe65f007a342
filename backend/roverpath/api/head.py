"""HEAD answered as GET is, without the body (RFC 9110 §9.3.2).

FastAPI routes a GET route's HEAD nowhere (405), although HEAD is one of the two methods a
general-purpose server must support. :class:`HeadAsGet` hands the app a HEAD request as a GET
(so every route, dependency and check it passes is the GET's: key gate, rate limits, 404s, the
ETag and its 304) and sends the client the GET's status and headers, ``Content-Length``
included, with an empty body. Once the head is sent the app is told the client left, so a
streaming answer (the plan's event stream) ends at once instead of running on unread.

A HEAD on a path without GET is refused as its GET would be: 405, whose ``Allow``
(api/contract.py :func:`~roverpath.api.contract.allowed_methods`) lists HEAD wherever it lists
GET; :func:`requested_method` gives the method the client sent, for the refusal's text.
HEAD is not an operation of the OpenAPI document (it would double every GET operation of a
generated client); the document's description says the API takes it.
"""

from __future__ import annotations

from typing import Any

import anyio
from starlette.requests import Request
from starlette.types import ASGIApp, Message, Receive, Scope, Send

#: the scope key that marks a HEAD handed on as GET
HEAD_SCOPE_KEY = "roverpath.head_as_get"
_DISCONNECT: Message = {"type": "http.disconnect"}


def requested_method(request: Request) -> str:
    """The method the client sent (``HEAD`` where :class:`HeadAsGet` made it a GET)."""
    return "HEAD" if request.scope.get(HEAD_SCOPE_KEY) else request.method


class HeadAsGet:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] != "HEAD":
            await self.app(scope, receive, send)
            return
        as_get: dict[str, Any] = {**scope, "method": "GET", HEAD_SCOPE_KEY: True}
        head_sent = anyio.Event()

        async def head_only(message: Message) -> None:
            if head_sent.is_set():
                return  # the GET's body (or the rest of it): not sent
            if message["type"] == "http.response.start":
                await send(message)
                await send({"type": "http.response.body", "body": b"", "more_body": False})
                head_sent.set()
            # a body before the start does not happen; anything else passes
            elif message["type"] != "http.response.body":
                await send(message)

        async def until_head_sent() -> Message:
            """The client's next message, or a disconnect once the head is sent."""
            if head_sent.is_set():
                return _DISCONNECT
            received: Message | None = None
            async with anyio.create_task_group() as group:

                async def client() -> None:
                    nonlocal received
                    received = await receive()
                    group.cancel_scope.cancel()

                async def head() -> None:
                    await head_sent.wait()
                    group.cancel_scope.cancel()

                group.start_soon(client)
                group.start_soon(head)
            return received if received is not None else _DISCONNECT

        await self.app(as_get, until_head_sent, head_only)
