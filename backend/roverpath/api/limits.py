"""Request body limits, enforced while the body streams in.

A declared ``Content-Length`` over the limit is refused with 413 before a byte of the body is
read. A body without one (chunked) is counted as it arrives and refused as soon as it passes the
limit, so a huge upload is never read whole, neither into memory nor onto disk. DEM uploads
(``POST /api/v1/terrains``) get ``max_upload_bytes``; every other request ``max_json_bytes``.
"""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from roverpath.api.problems import BodyTooLargeError, body_too_large_detail, problem_response


class BodySizeLimit:
    def __init__(
        self,
        app: ASGIApp,
        *,
        upload_paths: frozenset[str],
        upload_limit_bytes: int,
        default_limit_bytes: int,
        upload_suffixes: tuple[str, ...] = (),
    ) -> None:
        self.app = app
        self.upload_paths = upload_paths
        self.upload_suffixes = upload_suffixes
        self.upload_limit_bytes = upload_limit_bytes
        self.default_limit_bytes = default_limit_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path = scope["path"].rstrip("/")
        is_upload = path in self.upload_paths or path.endswith(self.upload_suffixes)
        limit = self.upload_limit_bytes if is_upload else self.default_limit_bytes
        what = "upload" if is_upload else "request body"
        declared = _content_length(scope)
        if declared is not None and declared > limit:
            response = problem_response(
                None,
                413,
                "Request too large",
                body_too_large_detail(limit, what),
                slug="too-large",
                instance=scope["path"],
                headers={"Connection": "close"},
            )
            await response(scope, receive, send)
            return
        received = 0

        async def limited_receive() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise BodyTooLargeError(limit, what)
            return message

        await self.app(scope, limited_receive, send)


def _content_length(scope: Scope) -> int | None:
    for name, value in scope.get("headers", []):
        if name == b"content-length":
            try:
                return int(value)
            except ValueError:
                return None
    return None
