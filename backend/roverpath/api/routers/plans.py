"""/api/v1/plans: submit (202 + Location), follow (GET, server-sent events), cancel, results."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import AsyncIterator
from typing import Any

from fastapi import APIRouter, Response
from fastapi.responses import StreamingResponse
from starlette.concurrency import run_in_threadpool

from roverpath.api.deps import IdempotencyKey, PlanServiceDep
from roverpath.api.routers.terrains import IDEMPOTENCY_TEXT, ListLimit
from roverpath.api.schemas import Plan, PlanList, PlanRequest, Problem, Trajectory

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
    "field and its range)." + IDEMPOTENCY_TEXT,
    responses={404: _PROBLEM, 409: _PROBLEM, 422: _PROBLEM},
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
    "keys), newest first, as summaries without results; expired ones drop out.",
)
def list_plans(service: PlanServiceDep, limit: ListLimit = 50) -> dict[str, Any]:
    items = service.owned(limit)
    return {"items": items, "count": len(items), "limit": limit}


@router.get(
    "/{plan_id}", response_model=Plan, summary="A plan and its progress", responses={404: _PROBLEM}
)
def get_plan(service: PlanServiceDep, plan_id: str) -> Response:
    return Response(service.view_json(service.get(plan_id)), media_type="application/json")


@router.delete(
    "/{plan_id}",
    response_model=Plan,
    summary="Cancel a plan",
    description="Stops the plan's jobs (running ones are terminated, queued ones never run) "
    "and marks it cancelled. Cancelling a cancelled plan answers the same; a finished plan "
    "answers 409.",
    responses={404: _PROBLEM, 409: _PROBLEM},
)
def cancel_plan(service: PlanServiceDep, plan_id: str) -> dict[str, Any]:
    return service.view(service.cancel(plan_id))


@router.get(
    "/{plan_id}/events",
    summary="Progress as server-sent events",
    description="`event: progress` with the plan (without its result) each time it changes, "
    "`id:` its version; `event: end` when it has finished; `: keep-alive` comments in between.",
    responses={200: {"content": {"text/event-stream": {}}}, 404: _PROBLEM},
)
async def plan_events(service: PlanServiceDep, plan_id: str) -> StreamingResponse:
    await run_in_threadpool(service.get, plan_id)  # 404 before the stream starts

    async def stream() -> AsyncIterator[str]:
        async for view in service.events(plan_id):
            if view is None:
                yield ": keep-alive\n\n"
                continue
            data = json.dumps(view, separators=(",", ":"))
            yield f"event: progress\nid: {view['version']}\n"
            yield f"data: {data}\n\n"
            if view["status"] in ("succeeded", "failed", "cancelled"):
                end = json.dumps({"id": plan_id, "status": view["status"]})
                yield f"event: end\ndata: {end}\n\n"

    return StreamingResponse(
        stream(),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
    )


@router.get(
    "/{plan_id}/candidates/{label}/trajectory",
    response_model=Trajectory,
    summary="A candidate's simulated time series (JSON)",
    responses={404: _PROBLEM},
)
def get_trajectory(service: PlanServiceDep, plan_id: str, label: str) -> dict[str, Any]:
    return {"plan_id": plan_id, "label": label, "columns": service.trajectory(plan_id, label)}


@router.get(
    "/{plan_id}/candidates/{label}/trajectory.csv",
    summary="A candidate's simulated time series (CSV)",
    responses={200: {"content": {"text/csv": {}}}, 404: _PROBLEM},
    response_class=Response,
)
def get_trajectory_csv(service: PlanServiceDep, plan_id: str, label: str) -> Response:
    columns = service.trajectory(plan_id, label)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    names = list(columns)
    writer.writerow(names)
    length = max((len(v) for v in columns.values()), default=0)
    for i in range(length):
        writer.writerow(["" if (v := columns[n][i]) is None else v for n in names])
    return Response(
        out.getvalue(),
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="{plan_id}-{label}.csv"'},
    )
