"""Dependencies of the routes, as ``Annotated`` aliases.

The app's lifespan puts one :class:`Store`, one job queue and one :class:`RateLimiter` on
``app.state``; the services are built per request from them for the caller (:class:`Access`).
The dependencies are ``async`` because they never block: FastAPI would run a plain ``def`` one
in its thread pool, a thread hop per dependency per request. The rate limiter's Redis client is
the asyncio one for that reason.

Every /api/v1 route depends on :func:`rate_limited`, which first authenticates
(:func:`require_api_key`) and then counts the request against the caller's budget; FastAPI
caches a dependency per request, so a route that also asks for :data:`AccessDep` gets the same
:class:`Access` without a second check.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Header, Request
from starlette.exceptions import HTTPException

from roverpath.api.problems import UNAUTHORIZED_DETAIL, UNAUTHORIZED_HEADERS, RateLimitedError
from roverpath.api.proxies import address_bucket
from roverpath.jobs.dispatch import JobQueue
from roverpath.services.access import (
    SHARED,
    Access,
    key_from_headers,
    key_is_valid,
    owner_of_key,
)
from roverpath.services.exports import ExportService
from roverpath.services.images import ImageService
from roverpath.services.operator_paths import OperatorPathService
from roverpath.services.plans import PlanLimits, PlanService
from roverpath.services.soil_maps import SoilMapService
from roverpath.services.terrains import TerrainService
from roverpath.settings import Settings
from roverpath.store import RateDecision, RateLimiter, Store
from roverpath.store.events import PlanEvents
from roverpath.store.plan_reads import PlanReads
from roverpath.store.ratelimit import PendingHit

#: the header a client sends to make a creating POST safe to repeat
IDEMPOTENCY_HEADER = "Idempotency-Key"
IdempotencyKey = Annotated[
    str | None,
    Header(
        alias=IDEMPOTENCY_HEADER,
        min_length=1,
        max_length=255,
        pattern=r"^[\x21-\x7e]+$",
        description="any 1–255 printable ASCII characters, new for each new request; a repeat "
        "with the same key and body gets the first answer (ROVERPATH_IDEMPOTENCY_TTL_S)",
    ),
]


async def _settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


SettingsDep = Annotated[Settings, Depends(_settings)]


async def _store(request: Request) -> Store:
    store: Store = request.app.state.store
    return store


StoreDep = Annotated[Store, Depends(_store)]


async def _jobs(request: Request) -> JobQueue:
    jobs: JobQueue = request.app.state.jobs
    return jobs


JobsDep = Annotated[JobQueue, Depends(_jobs)]


async def require_api_key(
    settings: SettingsDep,
    x_api_key: Annotated[str | None, Header(description="an API key, when keys are set")] = None,
    authorization: Annotated[str | None, Header(include_in_schema=False)] = None,
) -> Access:
    """With ``ROVERPATH_API_KEYS`` set, every /api/v1 request needs one of the keys; the
    caller is then the owner of that key."""
    return caller_access(settings, x_api_key, authorization)


def caller_access(settings: Settings, x_api_key: str | None, authorization: str | None) -> Access:
    """The caller of a request with these headers (:func:`require_api_key`, and the status
    read's own route in api/status_route.py): 401 without a valid key when keys are set."""
    if not settings.api_keys:
        return SHARED
    given = key_from_headers(x_api_key, authorization)
    if given is not None and key_is_valid(given, settings.api_keys):
        return Access(owner=owner_of_key(given), enforced=True)
    # the AuthGate middleware (api/guards.py) refuses these before the body is read; this is
    # the same answer for an app mounted without it
    raise HTTPException(
        status_code=401, detail=UNAUTHORIZED_DETAIL, headers=dict(UNAUTHORIZED_HEADERS)
    )


async def caller_bucket(
    request: Request, access: Annotated[Access, Depends(require_api_key)]
) -> str:
    """The name the caller's budgets count under: its key's owner id, or without keys its
    address (hashed, :func:`~roverpath.api.proxies.address_bucket`)."""
    return access.owner if access.enforced else address_bucket(_client_host(request))


async def may_see_internals(settings: SettingsDep, request: Request) -> bool:
    """True when the caller may see deployment details (worker host names): without keys
    everyone; with keys only a request carrying a valid one."""
    if not settings.api_keys:
        return True
    given = key_from_headers(request.headers.get("x-api-key"), request.headers.get("authorization"))
    return key_is_valid(given, settings.api_keys)


READ_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


async def rate_limited(
    request: Request,
    settings: SettingsDep,
    access: Annotated[Access, Depends(require_api_key)],
) -> Access:
    """Count the request against the caller's budget of reads or writes per window: 429 with
    ``Retry-After`` once it is spent. The budget is the API key's (its owner id) or, without
    keys, the client address's."""
    limiter: RateLimiter = request.app.state.limiter
    await charge_budget(limiter, settings, request.method, access, _client_host(request))
    return access


async def charge_budget(
    limiter: RateLimiter, settings: Settings, method: str, access: Access, client_host: str
) -> None:
    """One request of ``method`` by ``access`` (from ``client_host``) against its budget
    (:func:`rate_limited`): :class:`RateLimitedError` once it is spent."""
    hit = budget_hit(limiter, settings, method, access, client_host)
    if hit is None:
        return
    decision = await limiter.count(hit)
    if not decision.allowed:
        raise rate_limited_error(settings, hit.kind, decision)


def budget_hit(
    limiter: RateLimiter, settings: Settings, method: str, access: Access, client_host: str
) -> PendingHit | None:
    """The hit one request of ``method`` makes on its caller's budget of reads or writes
    (the API key's owner id or, without keys, the client address's); None when that budget
    is unlimited."""
    kind = "read" if method in READ_METHODS else "write"
    limit = settings.rate_limit_reads if kind == "read" else settings.rate_limit_writes
    if limit <= 0:
        return None
    bucket = access.owner if access.enforced else address_bucket(client_host)
    return limiter.pending(kind, bucket, limit)


def rate_limited_error(settings: Settings, kind: str, decision: RateDecision) -> RateLimitedError:
    return RateLimitedError(kind, decision, settings.rate_limit_window_s)


def _client_host(request: Request) -> str:
    return request.client.host if request.client is not None else "unknown"


AccessDep = Annotated[Access, Depends(rate_limited)]
CallerBucketDep = Annotated[str, Depends(caller_bucket)]
InternalsDep = Annotated[bool, Depends(may_see_internals)]


async def _plan_events(request: Request) -> PlanEvents:
    events: PlanEvents = request.app.state.plan_events
    return events


PlanEventsDep = Annotated[PlanEvents, Depends(_plan_events)]


async def _plan_reads(request: Request) -> PlanReads:
    reads: PlanReads = request.app.state.plan_reads
    return reads


PlanReadsDep = Annotated[PlanReads, Depends(_plan_reads)]


async def _terrain_service(
    request: Request, store: StoreDep, settings: SettingsDep, access: AccessDep
) -> TerrainService:
    return TerrainService(
        store,
        max_grid_cells=settings.max_grid_cells,
        access=access,
        idempotency_ttl_s=settings.idempotency_ttl_s,
        parser=request.app.state.parser,
    )


TerrainServiceDep = Annotated[TerrainService, Depends(_terrain_service)]


async def _plan_service(
    store: StoreDep, jobs: JobsDep, settings: SettingsDep, access: AccessDep
) -> PlanService:
    return PlanService(
        store,
        jobs,
        redis_url=settings.redis_url,
        key_prefix=settings.key_prefix,
        access=access,
        limits=PlanLimits.from_settings(settings),
        idempotency_ttl_s=settings.idempotency_ttl_s,
    )


PlanServiceDep = Annotated[PlanService, Depends(_plan_service)]


async def _soil_map_service(terrains: TerrainServiceDep) -> SoilMapService:
    return SoilMapService(terrains)


SoilMapServiceDep = Annotated[SoilMapService, Depends(_soil_map_service)]


async def _image_service(terrains: TerrainServiceDep) -> ImageService:
    return ImageService(terrains)


ImageServiceDep = Annotated[ImageService, Depends(_image_service)]


async def _operator_path_service(plans: PlanServiceDep) -> OperatorPathService:
    return OperatorPathService(plans)


OperatorPathServiceDep = Annotated[OperatorPathService, Depends(_operator_path_service)]


async def _export_service(plans: PlanServiceDep) -> ExportService:
    return ExportService(plans)


ExportServiceDep = Annotated[ExportService, Depends(_export_service)]
