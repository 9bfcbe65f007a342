"""Dependencies of the routes, as ``Annotated`` aliases.

The app's lifespan puts one :class:`Store` and one job queue on ``app.state``; the services are
built per request from them (they hold no state of their own). The dependencies are ``async``
because they never block: FastAPI would run a plain ``def`` one in its thread pool, a thread
hop per dependency per request.
"""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, Header, Request
from starlette.exceptions import HTTPException

from roverpath.jobs.dispatch import JobQueue
from roverpath.services.exports import ExportService
from roverpath.services.operator_paths import OperatorPathService
from roverpath.services.plans import PlanService
from roverpath.services.soil_maps import SoilMapService
from roverpath.services.terrains import TerrainService
from roverpath.settings import Settings
from roverpath.store import Store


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


async def _terrain_service(store: StoreDep, settings: SettingsDep) -> TerrainService:
    return TerrainService(store, max_grid_cells=settings.max_grid_cells)


TerrainServiceDep = Annotated[TerrainService, Depends(_terrain_service)]


async def _soil_map_service(terrains: TerrainServiceDep) -> SoilMapService:
    return SoilMapService(terrains)


SoilMapServiceDep = Annotated[SoilMapService, Depends(_soil_map_service)]


async def _plan_service(store: StoreDep, jobs: JobsDep, settings: SettingsDep) -> PlanService:
    return PlanService(store, jobs, redis_url=settings.redis_url, key_prefix=settings.key_prefix)


PlanServiceDep = Annotated[PlanService, Depends(_plan_service)]


async def _operator_path_service(plans: PlanServiceDep) -> OperatorPathService:
    return OperatorPathService(plans)


OperatorPathServiceDep = Annotated[OperatorPathService, Depends(_operator_path_service)]


async def _export_service(plans: PlanServiceDep) -> ExportService:
    return ExportService(plans)


ExportServiceDep = Annotated[ExportService, Depends(_export_service)]


async def require_api_key(
    settings: SettingsDep,
    x_api_key: Annotated[str | None, Header(description="an API key, when keys are set")] = None,
    authorization: Annotated[str | None, Header(include_in_schema=False)] = None,
) -> None:
    """With ``ROVERPATH_API_KEYS`` set, every /api/v1 request needs one of the keys."""
    if not settings.api_keys:
        return
    given = x_api_key
    if given is None and authorization and authorization.lower().startswith("bearer "):
        given = authorization[7:].strip()
    if given is not None and any(
        hmac.compare_digest(given.encode(), key.encode()) for key in settings.api_keys
    ):
        return
    raise HTTPException(
        status_code=401,
        detail="this API needs a key: send it in the X-API-Key header (or as "
        "Authorization: Bearer KEY); ask the operator for one.",
        headers={"WWW-Authenticate": 'Bearer realm="roverpath"'},
    )


ApiKeyDep = Annotated[None, Depends(require_api_key)]
