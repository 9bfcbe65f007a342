"""RFC 9457 problem documents for every error the API returns.

Each answer is ``application/problem+json`` with ``type`` (a URN naming the kind of problem,
or ``about:blank`` for plain HTTP errors such as an unknown route), ``title``, ``status``,
``detail`` (a sentence a person can act on) and ``instance`` (the request path); input
problems add ``field``, validation problems add ``errors``.
"""

from __future__ import annotations

import logging
from typing import Any

import redis
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from kombu.exceptions import OperationalError as QueueUnavailableError
from starlette.exceptions import HTTPException as StarletteHTTPException

from roverpath.api.contract import allowed_methods
from roverpath.api.head import requested_method
from roverpath.api.schemas import FIELD_RANGES, UNION_TAGS
from roverpath.errors import InputError, PlacementError, TerrainFormatError, TerrainTooLargeError
from roverpath.observability.context import current_request_id
from roverpath.pipeline.work import WorkBudgetError
from roverpath.services.errors import ServiceError
from roverpath.store import RateDecision
from roverpath.store.events import StreamLimitError
from roverpath.store.memory import STORE_FULL_DETAIL
from roverpath.store.quota import QuotaExceededError

log = logging.getLogger(__name__)

PROBLEM_JSON = "application/problem+json"

_INPUT_SLUGS: list[tuple[type[InputError], str]] = [
    (TerrainFormatError, "unreadable-terrain"),
    (TerrainTooLargeError, "terrain-too-large"),
    (PlacementError, "bad-placement"),
    (WorkBudgetError, "over-work-budget"),
    (InputError, "invalid-input"),
]


def problem_type(slug: str) -> str:
    return f"urn:roverpath:problem:{slug}"


def problem_response(
    request: Request | None,
    status: int,
    title: str,
    detail: str,
    *,
    slug: str | None = None,
    headers: dict[str, str] | None = None,
    **extra: Any,
) -> JSONResponse:
    body: dict[str, Any] = {
        "type": problem_type(slug) if slug else "about:blank",
        "title": title,
        "status": status,
        "detail": detail,
    }
    if request is not None:
        body["instance"] = request.url.path
    body.update({k: v for k, v in extra.items() if v is not None})
    if (request_id := current_request_id()) is not None:
        body["request_id"] = request_id
    return JSONResponse(body, status_code=status, media_type=PROBLEM_JSON, headers=headers)


RETRY_AFTER_S = 5
#: Retry-After of a refused event stream: streams end when plans finish or clients leave
STREAM_RETRY_AFTER_S = 10

UNAUTHORIZED_DETAIL = (
    "this API needs a key: send it in the X-API-Key header (or as Authorization: Bearer KEY); "
    "ask the operator for one."
)
UNAUTHORIZED_HEADERS = {"WWW-Authenticate": 'Bearer realm="roverpath"'}


class BodyReadTimeoutError(StarletteHTTPException):
    """The client stopped sending its request body (408; the connection is closed)."""

    def __init__(self, timeout_s: float) -> None:
        super().__init__(
            status_code=408,
            detail=f"the request body stopped arriving: nothing came for {timeout_s:g} s "
            "(ROVERPATH_BODY_READ_TIMEOUT_S); send it again over a faster link.",
            headers={"Connection": "close"},
        )


def store_unavailable(request: Request | None) -> JSONResponse:
    """503 while Redis (the store and the job queue) does not answer; nothing was changed."""
    return problem_response(
        request,
        503,
        "Store unavailable",
        "the service cannot reach its Redis store right now, so nothing was stored or queued; "
        f"try again in {RETRY_AFTER_S} s (Retry-After), and if it persists check REDIS_URL and "
        "that Redis is running.",
        slug="store-unavailable",
        headers={"Retry-After": str(RETRY_AFTER_S)},
    )


#: how soon a client may try again after the store refused a write for want of memory
STORE_FULL_RETRY_AFTER_S = 60


def store_full(request: Request | None) -> JSONResponse:
    """503 when Redis refused a write because it is full (noeviction); nothing was stored."""
    return problem_response(
        request,
        503,
        "Store full",
        STORE_FULL_DETAIL + f" Try again in {STORE_FULL_RETRY_AFTER_S} s (Retry-After).",
        slug="store-full",
        headers={"Retry-After": str(STORE_FULL_RETRY_AFTER_S)},
    )


def quota_exceeded(request: Request | None, exc: QuotaExceededError) -> JSONResponse:
    """413 when what was sent is larger than the whole quota (no wait helps: make it
    smaller), 429 with Retry-After when it fits once the owner's records are deleted or expire
    (the owner's own earlier requests used the space, as with a rate limit)."""
    retry = exc.retry_after_s
    return problem_response(
        request,
        exc.status,
        "Storage quota exceeded",
        exc.detail,
        slug="storage-quota-exceeded",
        headers={"Retry-After": str(retry)} if retry is not None and exc.status == 429 else None,
        quota_bytes=exc.quota,
        used_bytes=exc.used,
        requested_bytes=exc.needed,
        setting="ROVERPATH_STORAGE_QUOTA_BYTES",
    )


class BodyTooLargeError(StarletteHTTPException):
    """Raised while a request body streams in, as soon as it passes the limit (413)."""

    def __init__(self, limit_bytes: int, what: str) -> None:
        # Connection: close makes the server drop the connection after the answer instead of
        # draining the rest of the body
        super().__init__(
            status_code=413,
            detail=body_too_large_detail(limit_bytes, what),
            headers={"Connection": "close"},
        )


class RateLimitedError(Exception):
    """The caller has spent its budget of reads or writes for this window (429)."""

    def __init__(self, kind: str, decision: RateDecision, window_s: int) -> None:
        super().__init__(kind)
        self.kind = kind
        self.decision = decision
        self.window_s = window_s

    @property
    def detail(self) -> str:
        what = "reads (GET)" if self.kind == "read" else "writes (POST, DELETE)"
        setting = (
            "ROVERPATH_RATE_LIMIT_READS" if self.kind == "read" else ("ROVERPATH_RATE_LIMIT_WRITES")
        )
        return (
            f"too many {what}: this key may make {self.decision.limit} per "
            f"{self.window_s} s ({setting}); wait {self.decision.reset_s} s (Retry-After) "
            "and try again."
        )

    @property
    def headers(self) -> dict[str, str]:
        reset = str(self.decision.reset_s)
        return {
            "Retry-After": reset,
            "RateLimit-Limit": str(self.decision.limit),
            "RateLimit-Remaining": "0",
            "RateLimit-Reset": reset,
            "RateLimit-Policy": f"{self.decision.limit};w={self.window_s}",
        }


def body_too_large_detail(limit_bytes: int, what: str) -> str:
    return (
        f"the {what} is larger than the limit of {_size(limit_bytes)}; send a smaller file "
        "(crop or downsample the DEM, or compress it as a GeoTIFF) or raise "
        "ROVERPATH_MAX_UPLOAD_BYTES on the server."
        if what == "upload"
        else f"the request body is larger than the limit of {_size(limit_bytes)} for this "
        "endpoint (ROVERPATH_MAX_JSON_BYTES)."
    )


def _size(n: int) -> str:
    for unit, scale in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= scale:
            return f"{n / scale:g} {unit}"
    return f"{n} bytes"


_BOUND_ERRORS = frozenset(
    {"greater_than", "greater_than_equal", "less_than", "less_than_equal", "finite_number"}
)


def _where(error: dict[str, Any]) -> str:
    """The dotted location of a validation error without its part (body, query ...)."""
    loc = [str(p) for p in error.get("loc", ())[1:]] if error.get("loc") else []
    return ".".join(p for p in loc if p not in UNION_TAGS) or "body"


def _validation_detail(errors: list[dict[str, Any]]) -> str:
    if any(e.get("type") == "json_invalid" for e in errors):
        err = next(e for e in errors if e.get("type") == "json_invalid")
        reason = (err.get("ctx") or {}).get("error", "malformed")
        pos = err.get("loc", ("body", "?"))[-1]
        return (
            f"the request body is not valid JSON ({reason} at character {pos}); send a JSON "
            "object with Content-Type: application/json."
        )
    parts = []
    for e in errors[:5]:
        where = _where(e)
        allowed = FIELD_RANGES.get(where) if e.get("type") in _BOUND_ERRORS else None
        parts.append(
            f"{where}: {e.get('msg', 'invalid')}" + (f" (allowed: {allowed})" if allowed else "")
        )
    more = f" (and {len(errors) - 5} more)" if len(errors) > 5 else ""
    return "the request does not match the schema: " + "; ".join(parts) + more + "; see /docs."


def install_problem_handlers(app: FastAPI) -> None:
    @app.exception_handler(InputError)
    async def _input(request: Request, exc: InputError) -> JSONResponse:
        slug = next(s for cls, s in _INPUT_SLUGS if isinstance(exc, cls))
        return problem_response(
            request,
            exc.status,
            exc.title,
            exc.detail,
            slug=slug,
            field=exc.field,
            **getattr(exc, "extra", {}),
        )

    @app.exception_handler(ServiceError)
    async def _service(request: Request, exc: ServiceError) -> JSONResponse:
        headers = getattr(exc, "headers", None)
        if headers is None and exc.retry_after_s is not None:
            headers = {"Retry-After": str(exc.retry_after_s)}
        return problem_response(
            request, exc.status, exc.title, exc.detail, slug=exc.slug, headers=headers
        )

    @app.exception_handler(RateLimitedError)
    async def _rate_limited(request: Request, exc: RateLimitedError) -> JSONResponse:
        return problem_response(
            request,
            429,
            "Too many requests",
            exc.detail,
            slug="rate-limited",
            headers=exc.headers,
        )

    @app.exception_handler(StreamLimitError)
    async def _stream_limited(request: Request, exc: StreamLimitError) -> JSONResponse:
        if exc.per_key:
            return problem_response(
                request,
                429,
                "Too many event streams",
                f"this key already holds {exc.limit} open event streams "
                "(ROVERPATH_MAX_STREAMS_PER_KEY); close one, or poll GET /api/v1/plans/{id}, "
                f"and try again in {STREAM_RETRY_AFTER_S} s (Retry-After).",
                slug="too-many-streams",
                headers={"Retry-After": str(STREAM_RETRY_AFTER_S)},
            )
        return problem_response(
            request,
            503,
            "Too many event streams",
            f"the server holds as many event streams as it may ({exc.limit}, "
            "ROVERPATH_MAX_STREAMS); poll GET /api/v1/plans/{id} instead, or try again in "
            f"{STREAM_RETRY_AFTER_S} s (Retry-After).",
            slug="too-many-streams",
            headers={"Retry-After": str(STREAM_RETRY_AFTER_S)},
        )

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = [
            {"loc": list(e.get("loc", ())), "msg": e.get("msg"), "type": e.get("type")}
            for e in exc.errors()
        ]
        return problem_response(
            request,
            422,
            "Invalid request",
            _validation_detail(list(exc.errors())),
            slug="invalid-request",
            field=_where(exc.errors()[0]) if exc.errors() else None,
            errors=errors,
        )

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        headers = dict(exc.headers or {})
        if isinstance(exc, BodyTooLargeError):
            return problem_response(
                request,
                413,
                "Request too large",
                str(exc.detail),
                slug="too-large",
                headers=headers,
            )
        if exc.status_code == 404:
            detail = (
                f"there is no resource at {request.url.path}; the API lives under /api/v1 "
                "(the list is at /docs)."
            )
            if exc.detail and exc.detail != "Not Found":
                detail = str(exc.detail)
            return problem_response(request, 404, "Not found", detail, headers=headers)
        if exc.status_code == 405:
            # Starlette names the methods of the first route whose path matched only; FastAPI
            # makes one route per method, so GET beside DELETE would advertise one of them
            documented = allowed_methods(request.app.openapi(), request.url.path)
            if documented:
                headers = {k: v for k, v in headers.items() if k.lower() != "allow"}
                headers["Allow"] = ", ".join(documented)
            allowed = next((v for k, v in headers.items() if k.lower() == "allow"), "")
            return problem_response(
                request,
                405,
                "Method not allowed",
                f"{requested_method(request)} is not allowed on {request.url.path}; allowed: "
                f"{allowed or 'see /docs'}.",
                headers=headers,
            )
        if isinstance(exc, BodyReadTimeoutError):
            return problem_response(
                request,
                408,
                "Request timeout",
                str(exc.detail),
                slug="request-timeout",
                headers=headers,
            )
        title = {400: "Bad request", 401: "Unauthorized", 413: "Request too large"}.get(
            exc.status_code, "HTTP error"
        )
        return problem_response(request, exc.status_code, title, str(exc.detail), headers=headers)

    @app.exception_handler(QuotaExceededError)
    async def _quota(request: Request, exc: QuotaExceededError) -> JSONResponse:
        return quota_exceeded(request, exc)

    # Redis full (maxmemory reached, noeviction): a write was refused, nothing half-written
    @app.exception_handler(redis.exceptions.OutOfMemoryError)
    async def _full(request: Request, exc: Exception) -> JSONResponse:
        log.error("Redis is full on %s: %s", request.url.path, exc)
        return store_full(request)

    # Redis down, restarting (loading its data) or timing out; the job queue is the same Redis
    @app.exception_handler(redis.RedisError)
    @app.exception_handler(QueueUnavailableError)
    async def _redis(request: Request, exc: Exception) -> JSONResponse:
        log.error("Redis unavailable on %s: %s", request.url.path, exc)
        return store_unavailable(request)

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception) -> JSONResponse:
        log.exception("internal error on %s %s", request.method, request.url.path)
        return problem_response(
            request,
            500,
            "Internal error",
            f"the server failed while handling this request ({type(exc).__name__}); try "
            "again, and if it happens again report it with the time and the request path.",
            slug="internal-error",
        )
