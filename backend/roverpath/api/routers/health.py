"""/healthz (the process is up), /readyz (Redis reachable and a worker alive) and /metrics
(Prometheus text: this process's requests and the store's figures, roverpath.observability)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, Response

from roverpath import __version__
from roverpath.api.deps import InternalsDep, StoreDep
from roverpath.api.schemas import Health, Ready
from roverpath.observability.metrics import CONTENT_TYPE
from roverpath.services.health import readiness

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health, summary="Liveness: the API process answers")
async def healthz() -> dict[str, Any]:
    return {"status": "ok", "version": __version__}


@router.get(
    "/readyz",
    response_model=Ready,
    summary="Readiness: Redis reachable and at least one worker alive",
    description="With API keys configured, the worker host names and Redis's memory policy are "
    "listed only for a request carrying a valid key (`X-API-Key`); without one, only readiness "
    "and the worker count.",
    response_model_exclude_none=True,
    responses={503: {"model": Ready, "description": "not ready; `detail` says why"}},
)
def readyz(store: StoreDep, internals: InternalsDep) -> Any:
    ready, checks = readiness(store)
    if not internals:  # without a key: ready or not and how many workers, no deployment details
        checks.pop("worker_names", None)
        checks.pop("memory", None)
    body = {"ready": ready, **checks}
    return body if ready else JSONResponse(body, status_code=503)


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    description="Text exposition format: this API process's requests by route template, method "
    "and status with latency histograms, and the service's figures read from the store (plans "
    "by status reached, active plans, job durations by stage, queue length, live workers). "
    "Aggregates only: no ids, keys or names. Like /healthz it needs no key; keep it on the "
    "operators' network.",
    response_class=Response,
    responses={200: {"content": {CONTENT_TYPE.split(";")[0]: {}}}},
)
def metrics(request: Request) -> Response:
    return Response(request.app.state.metrics.exposition(), media_type=CONTENT_TYPE)
