"""The FastAPI application: ``create_app()`` builds it from :class:`~roverpath.settings.Settings`.

Run it with ``roverpath serve`` or ``uvicorn roverpath.api.app:create_app --factory``.
Everything under ``/api/v1`` needs an API key when ``ROVERPATH_API_KEYS`` is set; ``/healthz``,
``/readyz``, ``/docs`` and ``/openapi.json`` never do.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import Depends, FastAPI
from fastapi.middleware.cors import CORSMiddleware

from roverpath import __version__
from roverpath.api.deps import require_api_key
from roverpath.api.limits import BodySizeLimit
from roverpath.api.problems import install_problem_handlers
from roverpath.api.routers import health, plans, presets, terrains
from roverpath.jobs.celery_app import create_celery_app
from roverpath.jobs.dispatch import CeleryJobQueue
from roverpath.settings import Settings, get_settings
from roverpath.store import Store

API_PREFIX = "/api/v1"

DESCRIPTION = """
Plans rover paths on an uploaded DEM and judges them by simulation (DESIGN.md §2).

1. `POST /api/v1/terrains` (multipart `file`) or `POST /api/v1/terrains/fractal` → terrain id.
2. `POST /api/v1/plans` with `terrain_id`, `start_m`, `goal_m` → `202` and a `Location`.
3. Follow `GET /api/v1/plans/{id}` or `GET /api/v1/plans/{id}/events` until `succeeded`.

Coordinates are metres in the DEM frame: origin at the centre of the lower-left cell, x east,
y north. Errors are RFC 9457 `application/problem+json`.
"""

TAGS = [
    {"name": "terrains", "description": "DEM uploads and generated terrains"},
    {"name": "plans", "description": "Planning, simulation and evaluation jobs"},
    {"name": "presets", "description": "Rovers and soils"},
    {"name": "health", "description": "Liveness and readiness"},
]


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.store = Store.from_url(
            settings.redis_url,
            key_prefix=settings.key_prefix,
            terrain_ttl_s=settings.terrain_ttl_s,
            plan_ttl_s=settings.plan_ttl_s,
        )
        app.state.jobs = CeleryJobQueue(create_celery_app(settings))
        try:
            yield
        finally:
            app.state.store.close()

    app = FastAPI(
        title="roverpath",
        version=__version__,
        description=DESCRIPTION,
        openapi_tags=TAGS,
        lifespan=lifespan,
    )
    app.state.settings = settings
    install_problem_handlers(app)

    secured = [Depends(require_api_key)]
    app.include_router(terrains.router, prefix=API_PREFIX, dependencies=secured)
    app.include_router(plans.router, prefix=API_PREFIX, dependencies=secured)
    app.include_router(presets.router, prefix=API_PREFIX, dependencies=secured)
    app.include_router(health.router)

    app.add_middleware(
        BodySizeLimit,
        upload_paths=frozenset({f"{API_PREFIX}/terrains"}),
        # soil-class rasters beside a DEM are as large as it (one byte a cell)
        upload_suffixes=("/soil-maps",),
        upload_limit_bytes=settings.max_upload_bytes,
        default_limit_bytes=settings.max_json_bytes,
    )
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST", "DELETE"],
            allow_headers=["Content-Type", "X-API-Key", "Authorization", "Last-Event-ID"],
            expose_headers=["Location"],
        )
    return app
