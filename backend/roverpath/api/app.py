"""The FastAPI application: ``create_app()`` builds it from :class:`~roverpath.settings.Settings`.

Run it with ``roverpath serve`` or ``uvicorn roverpath.api.app:create_app --factory``.
Everything under ``/api/v1`` needs an API key when ``ROVERPATH_API_KEYS`` is set (and each key
sees only what it made) and counts against the caller's rate limits; ``/healthz``, ``/readyz``,
``/metrics``, ``/docs`` and ``/openapi.json`` never do.

The middleware, outermost first: the request id, metrics and access log (api/observe.py),
security headers (api/guards.py), HEAD as GET without the body (api/head.py), CORS when
configured,
trusted proxies (api/proxies.py), the header-count limit, the API-key gate (before the body is
read), the body-read timeout, the body-size limit (api/limits.py). Connection-level limits
(head size and time, keep-alive, concurrency) are uvicorn's, set by api/server.py.
"""

from __future__ import annotations

import os
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import Depends, FastAPI
from fastapi.middleware.cors import CORSMiddleware

from roverpath import __version__
from roverpath.api.contract import install_contract, operation_id
from roverpath.api.deps import rate_limited
from roverpath.api.docs import install_docs
from roverpath.api.guards import AuthGate, BodyReadTimeout, HeaderCountLimit, SecurityHeaders
from roverpath.api.head import HeadAsGet
from roverpath.api.limits import BodySizeLimit
from roverpath.api.observe import RequestContext
from roverpath.api.problems import install_problem_handlers
from roverpath.api.proxies import TrustedProxies
from roverpath.api.routers import health, plans, presets, terrains, usage
from roverpath.api.status_route import PlanStatusRoute
from roverpath.jobs.celery_app import create_celery_app
from roverpath.jobs.dispatch import CeleryJobQueue
from roverpath.jobs.reaper import Reaper, ReaperThread
from roverpath.observability.logs import configure_logging
from roverpath.observability.metrics import ApiMetrics
from roverpath.services.health import warn_if_redis_evicts
from roverpath.services.terrains import UploadParser
from roverpath.settings import Settings, get_settings
from roverpath.store import RateLimiter, Store
from roverpath.store.events import PlanEvents
from roverpath.store.plan_reads import PlanReads

API_PREFIX = "/api/v1"

DESCRIPTION = """
Plans rover paths on an uploaded DEM and judges them by simulation.

1. `POST /api/v1/terrains` (multipart `file`) or `POST /api/v1/terrains/fractal` → terrain id.
2. `POST /api/v1/plans` with `terrain_id`, `start_m`, `goal_m` → `202` and a `Location`.
3. Follow `GET /api/v1/plans/{id}` or `GET /api/v1/plans/{id}/events` until `succeeded`.

`GET /api/v1/plans` and `GET /api/v1/terrains` list the caller's own records, newest first.
With API keys configured (`X-API-Key`), each key sees only the terrains and plans it made.
The creating POSTs take an `Idempotency-Key` header; every key has a budget of reads and
writes per minute (429 with `Retry-After` past it).

Coordinates are metres in the DEM frame: origin at the centre of the lower-left cell, x east,
y north. Errors are RFC 9457 `application/problem+json`.

## Refusals the schema cannot express

A request that fits this document can still be refused, for what only the server knows:

- **Idempotency-Key** reused with another body or on another endpoint: 422 (`field`
  `Idempotency-Key`); the first request with that key still being handled: 409.
- **The data**: a start, goal or waypoint off the map or on nodata, a soil map or orthoimage
  that does not fit its terrain, or a start and goal not given as exactly one pair
  (`start_m`/`goal_m`, `start_map`/`goal_map`, `start_lonlat`/`goal_lonlat`; the last two need
  a georeferenced terrain): 422. A file that is no DEM roverpath reads: 415; one it reads but
  cannot plan on (fewer than 3×3 cells, a bad `bbox`): 422; a grid over
  `ROVERPATH_MAX_GRID_CELLS`: 413. GeoJSON of a plan whose terrain has no CRS: 422.
- **Budgets**: a sweep over `ROVERPATH_MAX_SWEEP_POINTS` or a plan over the work budget: 422;
  a body over the size limit (`GET /api/v1/limits`): 413.
- **Quota and fairness**: over the storage quota (`GET /api/v1/usage`): 429 with
  `Retry-After` (413 when larger than the whole quota); more active plans than
  `ROVERPATH_MAX_ACTIVE_PLANS_PER_KEY`, more event streams than
  `ROVERPATH_MAX_STREAMS_PER_KEY`, or past the key's reads or writes per minute: 429 with
  `Retry-After` (more streams than the process holds, `ROVERPATH_MAX_STREAMS`: 503); too many
  requests with a wrong key from one address: 429 for the rest of the window.
- **State**: a plan that has not succeeded has no exports (409); cancelling a plan that
  succeeded or failed, deleting a terrain or soil map a running plan uses, or an operator path
  still running: 409.

A method a path does not take is 405 with `Allow` listing the ones it does. Every `GET` also
answers `HEAD` (the same status and headers, no body), so `Allow` lists `HEAD` beside `GET`.
"""

TAGS = [
    {"name": "terrains", "description": "DEM uploads and generated terrains"},
    {"name": "plans", "description": "Planning, simulation and evaluation jobs"},
    {"name": "presets", "description": "Rovers and soils"},
    {"name": "usage", "description": "The caller's storage and its quota"},
    {"name": "health", "description": "Liveness and readiness"},
]


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()
    configure_logging("api")

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        name = redis_client_name(settings)
        # no retries here: while Redis is down a request answers 503 at once (api/problems.py)
        app.state.store = Store.from_url(
            settings.redis_url,
            key_prefix=settings.key_prefix,
            terrain_ttl_s=settings.terrain_ttl_s,
            plan_ttl_s=settings.plan_ttl_s,
            connect_timeout_s=settings.redis_connect_timeout_s,
            socket_timeout_s=settings.redis_socket_timeout_s,
            storage_quota_bytes=settings.storage_quota_bytes,
        )
        # its connections are made lazily from these keyword arguments: name them too
        app.state.store.redis.connection_pool.connection_kwargs["client_name"] = name
        warn_if_redis_evicts(app.state.store)
        app.state.jobs = CeleryJobQueue(create_celery_app(settings))
        app.state.limiter = RateLimiter.from_url(
            settings.redis_url,
            key_prefix=settings.key_prefix,
            window_s=settings.rate_limit_window_s,
            client_name=name,
        )
        app.state.plan_reads = PlanReads.from_url(
            settings.redis_url,
            key_prefix=settings.key_prefix,
            connect_timeout_s=settings.redis_connect_timeout_s,
            socket_timeout_s=settings.redis_socket_timeout_s,
            client_name=f"{name}:reads",
            body_cache_bytes=settings.status_cache_bytes,
        )
        app.state.plan_events = PlanEvents(
            settings.redis_url,
            key_prefix=settings.key_prefix,
            max_streams_per_key=settings.max_streams_per_key,
            max_streams=settings.max_streams,
            client_name=f"{name}:events",
            connect_timeout_s=settings.redis_connect_timeout_s,
            socket_timeout_s=settings.redis_socket_timeout_s,
        )
        # the API sweeps too, so plans are reaped while any API or worker process lives
        reaper = ReaperThread(
            lambda: Reaper(app.state.store, app.state.jobs, settings), settings.reaper_interval_s
        )
        reaper.start()
        try:
            yield
        finally:
            reaper.stop()
            await app.state.plan_events.aclose()
            await app.state.plan_reads.aclose()
            await app.state.limiter.aclose()
            app.state.store.close()

    app = FastAPI(
        title="roverpath",
        version=__version__,
        description=DESCRIPTION,
        openapi_tags=TAGS,
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
        generate_unique_id_function=operation_id,
    )
    app.state.settings = settings
    app.state.metrics = ApiMetrics(lambda: app.state.store, settings.queue)
    # one set of parse slots per API process, shared by every upload and fractal request
    app.state.parser = UploadParser.from_settings(settings)
    install_problem_handlers(app)

    secured = [Depends(rate_limited)]
    app.include_router(terrains.router, prefix=API_PREFIX, dependencies=secured)
    app.include_router(plans.router, prefix=API_PREFIX, dependencies=secured)
    app.include_router(presets.router, prefix=API_PREFIX, dependencies=secured)
    app.include_router(usage.router, prefix=API_PREFIX, dependencies=secured)
    app.include_router(health.router)
    # ahead of the FastAPI route: the status read every client polls, without dependency
    # solving (api/status_route.py); what it does not take goes on to the FastAPI route
    app.router.routes.insert(0, PlanStatusRoute(API_PREFIX))
    install_contract(app, API_PREFIX)
    install_docs(app)

    app.add_middleware(
        BodySizeLimit,
        upload_paths=frozenset({f"{API_PREFIX}/terrains"}),
        # soil-class rasters beside a DEM are as large as it (one byte a cell)
        upload_suffixes=("/soil-maps",),
        upload_limit_bytes=settings.max_upload_bytes,
        default_limit_bytes=settings.max_json_bytes,
    )
    app.add_middleware(BodyReadTimeout, timeout_s=settings.body_read_timeout_s)
    app.add_middleware(AuthGate, settings=settings, api_prefix=API_PREFIX)
    app.add_middleware(HeaderCountLimit, max_count=settings.max_header_count)
    app.add_middleware(TrustedProxies, trusted=settings.trusted_proxies)
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST", "DELETE"],
            allow_headers=[
                "Content-Type",
                "X-API-Key",
                "Authorization",
                "Last-Event-ID",
                "Idempotency-Key",
            ],
            expose_headers=[
                "Location",
                "Idempotent-Replayed",
                "Retry-After",
                "RateLimit-Limit",
                "RateLimit-Remaining",
                "RateLimit-Reset",
            ],
        )
    # outside CORS, the gates and the routes: each of them sees a HEAD as its GET
    app.add_middleware(HeadAsGet)
    app.add_middleware(SecurityHeaders)
    # outermost: every answer, whichever layer gives it, has a request id and is counted
    app.add_middleware(RequestContext, metrics=app.state.metrics)
    return app


def redis_client_name(settings: Settings) -> str:
    """The name (CLIENT SETNAME) of every Redis connection this API process opens for its
    store and limiter, so ``CLIENT LIST`` tells them apart; the event streams' connections add
    ``:events``."""
    return f"{settings.key_prefix}:api:{os.getpid()}"
