"""/api/v1/plans: submit (202 + Location), follow (GET, server-sent events), cancel, delete,
results."""

from __future__ import annotations

import json
from typing import Annotated, Any

from fastapi import APIRouter, File, Form, Header, Query, Response, UploadFile
from starlette.concurrency import run_in_threadpool

from roverpath.api.deps import (
    AccessDep,
    CallerBucketDep,
    ExportServiceDep,
    IdempotencyKey,
    OperatorPathServiceDep,
    PlanEventsDep,
    PlanReadsDep,
    PlanServiceDep,
    SettingsDep,
    StoreDep,
)
from roverpath.api.routers.terrains import IDEMPOTENCY_TEXT, ListLimit
from roverpath.api.schemas import (
    OperatorPath,
    OperatorPathRequest,
    Plan,
    PlanList,
    PlanRequest,
    Problem,
    Trajectory,
    Waypoint,
)
from roverpath.api.streams import EventStreamResponse, plan_event_stream
from roverpath.exports import trajectory_csv, waypoints_csv
from roverpath.services.plans import read_status

router = APIRouter(prefix="/plans", tags=["plans"])

_PROBLEM = {"model": Problem, "content": {"application/problem+json": {}}}


@router.post(
    "",
    status_code=202,
    response_model=Plan,
    summary="Submit a plan",
    description="Queues planning on the terrain, one simulation per candidate path, then the "
    "evaluation. Answers 202 with `Location: /api/v1/plans/{id}`; follow it with GET or "
    "`/events`. Start and goal are checked against the map first (422 when off the map or on "
    "nodata), and every planner and simulation setting against its bounds (422 naming the "
    "field and its range). A plan whose results would not fit the caller's storage quota "
    "(GET /api/v1/usage) is refused with 429 (413 when larger than the whole quota)."
    + IDEMPOTENCY_TEXT,
    responses={404: _PROBLEM, 409: _PROBLEM, 413: _PROBLEM, 422: _PROBLEM, 429: _PROBLEM},
)
def submit_plan(
    service: PlanServiceDep,
    response: Response,
    body: PlanRequest,
    idempotency_key: IdempotencyKey = None,
) -> dict[str, Any]:
    request = body.model_dump(mode="json", exclude_none=True)
    record, replayed = service.submit(request, idempotency_key=idempotency_key)
    response.headers["Location"] = f"/api/v1/plans/{record.id}"
    if replayed:
        response.headers["Idempotent-Replayed"] = "true"
    return service.view(record)


@router.get(
    "",
    response_model=PlanList,
    summary="The caller's plans",
    description="The plans this API key submitted (all plans when the service runs without "
    "keys), newest first, as summaries without results; deleted (and expired) ones drop out.",
)
def list_plans(service: PlanServiceDep, limit: ListLimit = 50) -> dict[str, Any]:
    items = service.owned(limit)
    return {"items": items, "count": len(items), "limit": limit}


@router.get(
    "/{plan_id}",
    response_model=Plan,
    summary="A plan and its progress",
    description="Answers carry an `ETag` (the plan's id and version; every change bumps the "
    "version; a succeeded plan with operator paths adds their write count, its result merging "
    "the driven ones): send it back as `If-None-Match` and an unchanged plan answers `304 Not "
    "Modified` without a body. `result=false` leaves the result out (`null`) for a cheap "
    "status read.",
    responses={
        404: _PROBLEM,
        304: {"description": "unchanged since the ETag given in If-None-Match"},
    },
)
async def get_plan(
    access: AccessDep,
    reads: PlanReadsDep,
    store: StoreDep,
    plan_id: str,
    if_none_match: Annotated[str | None, Header()] = None,
    result: Annotated[bool, Query(description="include the result (default true)")] = True,
) -> Response:
    # awaited on the event loop, not in the thread pool: the endpoint every client polls
    answer = await read_status(
        reads, store, access, plan_id, with_result=result, if_none_match=if_none_match
    )
    headers = {"ETag": answer.etag, "Cache-Control": "no-cache"}
    if answer.body is None:
        return Response(status_code=304, headers=headers)
    return Response(answer.body, media_type="application/json", headers=headers)


@router.delete(
    "/{plan_id}",
    response_model=Plan,
    summary="Cancel an active plan, or delete a finished one",
    description="DELETE cancels an active plan; DELETE a finished plan to remove it; POST "
    "`/api/v1/plans/{id}/cancel` only cancels. An active plan (queued, planning or simulating) "
    "has its jobs stopped (running ones are terminated, queued ones never run), is marked "
    "cancelled and is answered (200), as before. A finished plan (succeeded, failed or "
    "cancelled) is removed with everything it owns: its result, trajectories, soil samples, "
    "operator paths and their time series, and its storage is freed (GET /api/v1/usage); the "
    "answer is 204 and a second DELETE is 404. Its terrain and soil map stay.",
    responses={
        200: {"description": "the plan was active: it is cancelled (it is kept)"},
        204: {"description": "the plan had finished: it and all it owns are deleted"},
        404: _PROBLEM,
        409: _PROBLEM,
    },
)
def delete_plan(service: PlanServiceDep, plan_id: str) -> Any:
    record = service.delete(plan_id)
    if record is None:
        return Response(status_code=204)
    return service.view(record)


@router.post(
    "/{plan_id}/cancel",
    response_model=Plan,
    summary="Cancel a plan (never deletes)",
    description="Stops the plan's jobs (running ones are terminated, queued ones never run) "
    "and marks it cancelled; the plan and its progress are kept. Cancelling a cancelled plan "
    "answers the same; a plan that succeeded or failed answers 409.",
    responses={404: _PROBLEM, 409: _PROBLEM},
)
def cancel_plan(service: PlanServiceDep, plan_id: str) -> dict[str, Any]:
    return service.view(service.cancel(plan_id))


@router.get(
    "/{plan_id}/events",
    summary="Progress as server-sent events",
    description="`event: progress` with the plan (without its result) each time it changes, "
    "`id:` its version; `event: end` when it has finished; `: keep-alive` comments in between. "
    "A key may hold `ROVERPATH_MAX_STREAMS_PER_KEY` streams at once (429 past it).",
    responses={
        200: {"content": {"text/event-stream": {}}},
        404: _PROBLEM,
        429: _PROBLEM,
        503: _PROBLEM,
    },
    response_class=Response,  # an EventStreamResponse; only text/event-stream documented
)
async def plan_events(
    service: PlanServiceDep,
    events: PlanEventsDep,
    bucket: CallerBucketDep,
    settings: SettingsDep,
    plan_id: str,
) -> EventStreamResponse:
    await run_in_threadpool(service.get, plan_id)  # 404 before the stream starts
    return await plan_event_stream(
        service, events, plan_id, bucket=bucket, keepalive_s=settings.stream_keepalive_s
    )


@router.get(
    "/{plan_id}/candidates/{label}/trajectory",
    response_model=Trajectory,
    summary="A candidate's simulated time series (JSON)",
    responses={404: _PROBLEM},
)
def get_trajectory(service: PlanServiceDep, plan_id: str, label: str) -> Response:
    return _series(plan_id, label, service.trajectory(plan_id, label))


def _series(plan_id: str, label: str, columns: dict[str, list[Any]]) -> Response:
    """A time series as stored, not validated with :class:`Trajectory` (which documents it:
    api/documents.py); tens of thousands of numbers need no second pass."""
    body = {"plan_id": plan_id, "label": label, "columns": columns}
    return Response(
        json.dumps(body, separators=(",", ":"), allow_nan=False), media_type="application/json"
    )


@router.get(
    "/{plan_id}/candidates/{label}/trajectory.csv",
    summary="A candidate's simulated time series (CSV)",
    responses={200: {"content": {"text/csv": {}}}, 404: _PROBLEM},
    response_class=Response,
)
def get_trajectory_csv(service: PlanServiceDep, plan_id: str, label: str) -> Response:
    return _csv(trajectory_csv(service.trajectory(plan_id, label)), f"{plan_id}-{label}.csv")


def _csv(text: str, filename: str) -> Response:
    return Response(
        text,
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )


SPACING = Query(0.5, gt=0.01, le=100.0, description="waypoint spacing along the path, metres")


@router.get(
    "/{plan_id}/candidates/{label}/waypoints",
    response_model=list[Waypoint],
    summary="A candidate as a waypoint list for rover operations",
    description="The candidate's reference path every `spacing_m` with the heading to drive "
    "(degrees clockwise from grid north) and the commanded speed; the goal has speed 0.",
    responses={404: _PROBLEM, 409: _PROBLEM},
)
def get_waypoints(
    service: ExportServiceDep, plan_id: str, label: str, spacing_m: float = SPACING
) -> list[dict[str, float]]:
    return service.waypoints(plan_id, label, spacing_m)


@router.get(
    "/{plan_id}/candidates/{label}/waypoints.csv",
    summary="A candidate's waypoint list (CSV)",
    responses={200: {"content": {"text/csv": {}}}, 404: _PROBLEM, 409: _PROBLEM},
    response_class=Response,
)
def get_waypoints_csv(
    service: ExportServiceDep, plan_id: str, label: str, spacing_m: float = SPACING
) -> Response:
    rows = service.waypoints(plan_id, label, spacing_m)
    return _csv(waypoints_csv(rows), f"{plan_id}-{label}-waypoints.csv")


@router.get(
    "/{plan_id}/paths.geojson",
    summary="Every path of a finished plan as GeoJSON",
    description="Candidates and driven operator paths as LineString features in the DEM's map "
    "coordinates, its CRS named in a `crs` member (planetary CRSs are not WGS 84); 422 for a "
    "terrain without georeferencing, 409 before the plan has succeeded.",
    responses={
        200: {"content": {"application/geo+json": {}}},
        409: _PROBLEM,
        404: _PROBLEM,
        422: _PROBLEM,
    },
    response_class=Response,
)
def get_paths_geojson(service: ExportServiceDep, plan_id: str) -> Response:
    doc = service.geojson(plan_id)
    return Response(
        json.dumps(doc, separators=(",", ":")),
        media_type="application/geo+json",
        headers={"Content-Disposition": f'attachment; filename="{plan_id}-paths.geojson"'},
    )


@router.post(
    "/{plan_id}/paths",
    status_code=202,
    response_model=OperatorPath,
    summary="Evaluate an operator path",
    description="Drives the waypoints with the plan's rover, soil and simulation settings on "
    "its terrain, with the same model and mobility index as the candidates. Answers 202 with "
    "`Location`; the path's `status` becomes its run's outcome. 422 when a waypoint lies off "
    "the map or the path crosses nodata.",
    responses={404: _PROBLEM, 409: _PROBLEM, 422: _PROBLEM},
)
def submit_operator_path(
    service: OperatorPathServiceDep, response: Response, plan_id: str, body: OperatorPathRequest
) -> dict[str, Any]:
    path = service.submit(plan_id, body.name, [list(p) for p in body.waypoints_m])
    response.headers["Location"] = path["links"]["self"]
    return service.with_expiry(plan_id, path)


@router.post(
    "/{plan_id}/paths/upload",
    status_code=202,
    response_model=OperatorPath,
    summary="Evaluate an operator path from a file",
    description="Multipart `file`: CSV with `x_m,y_m` columns (DEM frame) or GeoJSON "
    "LineString (the DEM's map coordinates); optional `name`.",
    responses={404: _PROBLEM, 409: _PROBLEM, 413: _PROBLEM, 422: _PROBLEM},
)
async def upload_operator_path(
    service: OperatorPathServiceDep,
    response: Response,
    plan_id: str,
    file: UploadFile = File(...),  # noqa: B008
    name: str | None = Form(None, max_length=100),
) -> dict[str, Any]:
    data = await file.read()
    path = await run_in_threadpool(service.submit_file, plan_id, name, data, file.filename or "")
    response.headers["Location"] = path["links"]["self"]
    return path


@router.get(
    "/{plan_id}/paths",
    response_model=list[OperatorPath],
    summary="The plan's operator paths",
    responses={404: _PROBLEM},
)
def list_operator_paths(service: OperatorPathServiceDep, plan_id: str) -> list[dict[str, Any]]:
    return service.list_paths(plan_id)


@router.get(
    "/{plan_id}/paths/{path_id}",
    response_model=OperatorPath,
    summary="One operator path and its run",
    responses={404: _PROBLEM},
)
def get_operator_path(
    service: OperatorPathServiceDep, plan_id: str, path_id: str
) -> dict[str, Any]:
    return service.with_expiry(plan_id, service.view(service.get(plan_id, path_id)))


@router.delete(
    "/{plan_id}/paths/{path_id}",
    status_code=204,
    summary="Delete an operator path",
    description="Deletes the operator path and its time series and frees their storage (GET "
    "/api/v1/usage). A path still queued or running answers 409: delete it once its status is "
    "an outcome. The plan stays.",
    responses={404: _PROBLEM, 409: _PROBLEM},
    response_class=Response,
)
def delete_operator_path(service: OperatorPathServiceDep, plan_id: str, path_id: str) -> Response:
    service.delete(plan_id, path_id)
    return Response(status_code=204)


@router.get(
    "/{plan_id}/paths/{path_id}/trajectory",
    response_model=Trajectory,
    summary="An operator path's simulated time series (JSON)",
    responses={404: _PROBLEM},
)
def get_operator_trajectory(
    service: OperatorPathServiceDep, plan_id: str, path_id: str
) -> Response:
    return _series(plan_id, path_id, service.trajectory(plan_id, path_id))


@router.get(
    "/{plan_id}/paths/{path_id}/trajectory.csv",
    summary="An operator path's simulated time series (CSV)",
    responses={200: {"content": {"text/csv": {}}}, 404: _PROBLEM},
    response_class=Response,
)
def get_operator_trajectory_csv(
    service: OperatorPathServiceDep, plan_id: str, path_id: str
) -> Response:
    columns = service.trajectory(plan_id, path_id)
    return _csv(trajectory_csv(columns), f"{plan_id}-{path_id}.csv")


@router.get(
    "/{plan_id}/paths/{path_id}/waypoints",
    response_model=list[Waypoint],
    summary="An operator path as a waypoint list",
    responses={404: _PROBLEM, 409: _PROBLEM},
)
def get_operator_waypoints(
    service: ExportServiceDep, plan_id: str, path_id: str, spacing_m: float = SPACING
) -> list[dict[str, float]]:
    return service.waypoints(plan_id, path_id, spacing_m)
