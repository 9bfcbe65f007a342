"""The API's calls, each written once as steps (client/protocol.py): what it sends, how it
reads the answer into a typed result. Both clients have each of these as a method of the same
name and parameters (client/base.py); the docstrings are theirs."""

from __future__ import annotations

import io
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import httpx

from roverpath.client.protocol import (
    RETRIED_STATUSES,
    TERMINAL,
    ApiError,
    Call,
    Emit,
    EventParser,
    Open,
    Pause,
    PlanRecord,
    PlanTimeoutError,
    Request,
    Steps,
    TerrainRecord,
    WaitStoppedError,
    next_event,
)


def send(request: Request, *, checked: bool = True) -> Steps[httpx.Response]:
    return cast(httpx.Response, (yield Call(request, checked)))


def send_json(request: Request) -> Steps[Any]:
    return (yield from send(request)).json()


# --- terrains -----------------------------------------------------------------------------------
def upload_terrain(
    path: str | Path,
    *,
    resolution_m: float | None = None,
    z_scale_m: float | None = None,
    bbox: tuple[float, float, float, float] | None = None,
    resample_m: float | None = None,
) -> Steps[TerrainRecord]:
    """Upload a DEM file (GeoTIFF, .npy, .asc, .csv, PNG, PDS3, ISIS3); ``bbox``
    (xmin, ymin, xmax, ymax: map coordinates of the DEM's CRS, DEM frame without one) and
    ``resample_m`` have the server read only that window, at that coarser cell size."""
    file = Path(path)
    data = _upload_fields(resolution_m, z_scale_m, bbox, resample_m)
    with file.open("rb") as handle:
        files = {"file": (file.name, handle, "application/octet-stream")}
        body = yield from send_json(Request("POST", "/api/v1/terrains", files=files, data=data))
    return cast(TerrainRecord, body)


def upload_terrain_bytes(
    content: bytes,
    filename: str,
    *,
    resolution_m: float | None = None,
    z_scale_m: float | None = None,
    bbox: tuple[float, float, float, float] | None = None,
    resample_m: float | None = None,
) -> Steps[TerrainRecord]:
    data = _upload_fields(resolution_m, z_scale_m, bbox, resample_m)
    files = {"file": (filename, content, "application/octet-stream")}
    body = yield from send_json(Request("POST", "/api/v1/terrains", files=files, data=data))
    return cast(TerrainRecord, body)


def fractal_terrain(*, demo: bool = False, **spec: Any) -> Steps[TerrainRecord]:
    """A fractal terrain; ``demo=True`` gives the default demo (``spec`` overrides it)."""
    body = {"demo": demo, **spec}
    answer = yield from send_json(Request("POST", "/api/v1/terrains/fractal", json=body))
    return cast(TerrainRecord, answer)


def get_terrain(terrain_id: str) -> Steps[TerrainRecord]:
    return cast(TerrainRecord, (yield from send_json(Request("GET", _terrain(terrain_id)))))


def elevation(terrain_id: str) -> Steps[dict[str, Any]]:
    """The elevation grid as JSON rows (null = nodata); ``elevation_array`` is the compact
    form."""
    return dict((yield from send_json(Request("GET", f"{_terrain(terrain_id)}/elevation"))))


def elevation_array(terrain_id: str, **query: Any) -> Steps[Any]:
    """The elevation grid as a numpy array (row 0 the northern edge, NaN = nodata), read
    from the API's binary ``.npy`` answer; ``query`` adds the endpoint's other parameters."""
    import numpy as np

    params = {**query, "format": "npy"}
    response = yield from send(Request("GET", f"{_terrain(terrain_id)}/elevation", params=params))
    return np.load(io.BytesIO(response.content), allow_pickle=False)


def elevation_npy(
    terrain_id: str, *, max_side: int | None = None
) -> Steps[tuple[bytes, dict[str, str]]]:
    """The elevation grid as ``.npy`` bytes (float64, NaN nodata), at most ``max_side``
    cells a side when given, and the answer's headers (``x-elevation-step``,
    ``x-elevation-resolution-m``, ``x-elevation-offset-m``)."""
    return (yield from _npy(f"{_terrain(terrain_id)}/elevation", max_side))


# --- orthoimages --------------------------------------------------------------------------------
def upload_image_bytes(terrain_id: str, content: bytes, filename: str) -> Steps[dict[str, Any]]:
    """An orthoimage (GeoTIFF, 1–4 bands) beside a terrain."""
    files = {"file": (filename, content, "image/tiff")}
    request = Request("POST", f"{_terrain(terrain_id)}/images", files=files)
    return dict((yield from send_json(request)))


def images(terrain_id: str) -> Steps[list[dict[str, Any]]]:
    return list((yield from send_json(Request("GET", f"{_terrain(terrain_id)}/images"))))


def image_npy(
    terrain_id: str, image_id: str, *, max_side: int | None = None
) -> Steps[tuple[bytes, dict[str, str]]]:
    """An orthoimage's RGBA pixels on the terrain's grid (or the coarser grid of
    ``max_side``, as ``elevation_npy``) as ``.npy`` bytes, and the headers."""
    return (yield from _npy(f"{_terrain(terrain_id)}/images/{image_id}/pixels", max_side))


# --- soil maps ----------------------------------------------------------------------------------
def upload_soil_map_bytes(
    terrain_id: str, content: bytes, filename: str, legend: str
) -> Steps[dict[str, Any]]:
    """A soil-class raster of the DEM's shape with its legend (``0=lete-sand,1=…``)."""
    files = {"file": (filename, content, "application/octet-stream")}
    request = Request(
        "POST", f"{_terrain(terrain_id)}/soil-maps", files=files, data={"legend": legend}
    )
    return dict((yield from send_json(request)))


def upload_soil_map(
    terrain_id: str, path: str | Path, legend: dict[int, str] | str
) -> Steps[dict[str, Any]]:
    """Store a soil-class raster file beside a terrain; ``legend`` maps class id → preset."""
    p = Path(path)
    text = legend if isinstance(legend, str) else ",".join(f"{k}={v}" for k, v in legend.items())
    return (yield from upload_soil_map_bytes(terrain_id, p.read_bytes(), p.name, text))


def paint_soil_map(
    terrain_id: str,
    default_soil: str,
    regions: list[dict[str, Any]],
    *,
    name: str | None = None,
) -> Steps[dict[str, Any]]:
    """A soil map from polygons: ``regions`` = ``[{"polygon_m": [[x, y], …], "soil": …}]``."""
    body: dict[str, Any] = {"default_soil": default_soil, "regions": regions}
    if name:
        body["name"] = name
    request = Request("POST", f"{_terrain(terrain_id)}/soil-maps/regions", json=body)
    return dict((yield from send_json(request)))


def soil_map(terrain_id: str, soil_map_id: str, *, classes: bool = False) -> Steps[dict[str, Any]]:
    request = Request(
        "GET",
        f"{_terrain(terrain_id)}/soil-maps/{soil_map_id}",
        params={"classes": "true"} if classes else None,
    )
    return dict((yield from send_json(request)))


def soil_maps(terrain_id: str) -> Steps[list[dict[str, Any]]]:
    return list((yield from send_json(Request("GET", f"{_terrain(terrain_id)}/soil-maps"))))


def list_terrains(*, limit: int = 50) -> Steps[list[TerrainRecord]]:
    body = yield from send_json(Request("GET", "/api/v1/terrains", params={"limit": limit}))
    return list(body["items"])


def delete_terrain(terrain_id: str) -> Steps[None]:
    """Delete the terrain with its soil maps and orthoimages (409 while a plan on it runs)."""
    yield from send(Request("DELETE", _terrain(terrain_id)))


def delete_soil_map(terrain_id: str, soil_map_id: str) -> Steps[None]:
    """Delete one soil map of a terrain (409 while an active plan uses it)."""
    yield from send(Request("DELETE", f"{_terrain(terrain_id)}/soil-maps/{soil_map_id}"))


# --- plans --------------------------------------------------------------------------------------
def submit_plan(
    terrain_id: str,
    start_m: tuple[float, float] | None = None,
    goal_m: tuple[float, float] | None = None,
    *,
    start_map: tuple[float, float] | None = None,
    goal_map: tuple[float, float] | None = None,
    start_lonlat: tuple[float, float] | None = None,
    goal_lonlat: tuple[float, float] | None = None,
    rover: str | dict[str, Any] | None = None,
    soil: str | dict[str, Any] | None = None,
    planner: dict[str, Any] | None = None,
    simulation: dict[str, Any] | None = None,
    uncertainty: dict[str, Any] | None = None,
    soil_map_id: str | None = None,
    idempotency_key: str | None = None,
) -> Steps[PlanRecord]:
    """Queue a plan from start to goal given in one frame: ``start_m``/``goal_m`` (DEM
    frame, metres from the lower-left cell centre), ``start_map``/``goal_map`` (x, y in
    the DEM's CRS) or ``start_lonlat``/``goal_lonlat`` (degrees on the DEM's body); the
    API refuses a mix (422 naming the fields). ``uncertainty={"samples": N, "seed": S}``
    adds the soil Monte Carlo, ``soil_map_id`` plans on a stored soil map, and
    ``idempotency_key`` makes a retry of this call safe (a repeat gets the first plan,
    not a second one)."""
    body: dict[str, Any] = {"terrain_id": terrain_id}
    for name, point in (
        ("start_m", start_m),
        ("goal_m", goal_m),
        ("start_map", start_map),
        ("goal_map", goal_map),
        ("start_lonlat", start_lonlat),
        ("goal_lonlat", goal_lonlat),
    ):
        if point is not None:
            body[name] = [float(point[0]), float(point[1])]
    for name, value in (
        ("rover", rover),
        ("soil", soil),
        ("planner", planner),
        ("simulation", simulation),
        ("uncertainty", uncertainty),
        ("soil_map_id", soil_map_id),
    ):
        if value is not None:
            body[name] = value
    headers = {"Idempotency-Key": idempotency_key} if idempotency_key else None
    answer = yield from send_json(Request("POST", "/api/v1/plans", json=body, headers=headers))
    return cast(PlanRecord, answer)


def list_plans(*, limit: int = 50) -> Steps[list[dict[str, Any]]]:
    """The caller's plans, newest first, as small summaries (no results)."""
    body = yield from send_json(Request("GET", "/api/v1/plans", params={"limit": limit}))
    return list(body["items"])


def get_plan(plan_id: str) -> Steps[PlanRecord]:
    return cast(PlanRecord, (yield from send_json(Request("GET", _plan(plan_id)))))


def cancel_plan(plan_id: str) -> Steps[PlanRecord]:
    """Cancel the plan (POST …/cancel: never deletes it); the cancelled record."""
    return cast(PlanRecord, (yield from send_json(Request("POST", f"{_plan(plan_id)}/cancel"))))


def delete_plan(plan_id: str) -> Steps[PlanRecord | None]:
    """DELETE the plan: a finished one is removed with all it owns (None); an active one
    is cancelled instead, as the API does, and its cancelled record answered."""
    response = yield from send(Request("DELETE", _plan(plan_id)))
    return None if response.status_code == 204 else cast(PlanRecord, response.json())


def wait(
    plan_id: str,
    *,
    timeout_s: float = 600.0,
    poll_s: float = 0.25,
    on_progress: Callable[[PlanRecord], None] | None = None,
    stream: bool = True,
    stop: Callable[[], bool] | None = None,
) -> Steps[PlanRecord]:
    """Until the plan has finished (succeeded, failed or cancelled); returns it with its
    result. Follows the plan's event stream (``on_progress`` gets each change, without the
    result), re-opening it if the connection drops; polls every ``poll_s`` instead when
    ``stream`` is False or the server refuses a stream (429/503: it holds as many streams as
    it may).

    ``stop`` is asked after every event, every keep-alive of the stream (the API sends one
    every ``ROVERPATH_STREAM_KEEPALIVE_S``) and every poll; when it answers True the wait
    ends with :class:`WaitStoppedError` (the plan goes on on the server)."""
    watch = _PlanWatch(plan_id, timeout_s, on_progress, stop)
    while stream:
        try:
            # the keep-alive comments arrive every few seconds, so a read timeout bounds the wait
            yield Open(_events_request(plan_id), max(1.0, min(30.0, watch.left_s())))
            parser = EventParser(keepalives=stop is not None)
            while (item := (yield from next_event(parser))) is not None:
                watch.check_stop()
                if item[0] == "progress":
                    watch.seen(cast(PlanRecord, item[1]))
                elif item[0] == "end":
                    return watch.seen((yield from get_plan(plan_id)))
                if watch.left_s() < 0:
                    break
        except ApiError as exc:
            if exc.status not in RETRIED_STATUSES:
                raise
            stream = False  # the server holds as many streams as it may: poll
        except httpx.TransportError:
            pass  # the connection dropped (or fell silent): open the stream again, or time out
        watch.check_time()
    etag = None
    while True:
        # a conditional status read without the result: 304 while nothing changed
        response = yield from send(
            Request(
                "GET",
                _plan(plan_id),
                params={"result": "false"},
                headers={"If-None-Match": etag} if etag else None,
            )
        )
        if response.status_code != 304:
            etag = response.headers.get("ETag")
            plan = cast(PlanRecord, response.json())
            if plan["status"] in TERMINAL:
                return watch.seen((yield from get_plan(plan_id)))
            watch.seen(plan)
        watch.check_time()
        watch.check_stop()
        yield Pause(poll_s)


def events(plan_id: str, *, read_timeout_s: float | None = None) -> Steps[None]:
    """The plan's server-sent events as (event, data) pairs until it has finished
    (``read_timeout_s``: the longest silence before httpx.ReadTimeout; None: no limit)."""
    yield Open(_events_request(plan_id), read_timeout_s)
    parser = EventParser()
    while (item := (yield from next_event(parser))) is not None:
        yield Emit(item)
        if item[0] == "end":
            return


def trajectory(plan_id: str, label: str) -> Steps[dict[str, list[Any]]]:
    """A candidate's time series as columns (404 until it was simulated)."""
    body = yield from send_json(Request("GET", f"{_plan(plan_id)}/candidates/{label}/trajectory"))
    return dict(body["columns"])


def trajectory_csv(plan_id: str, label: str) -> Steps[str]:
    request = Request("GET", f"{_plan(plan_id)}/candidates/{label}/trajectory.csv")
    return (yield from send(request)).text


# --- operator paths and exports -----------------------------------------------------------------
def submit_path(
    plan_id: str, waypoints_m: list[tuple[float, float]], *, name: str | None = None
) -> Steps[dict[str, Any]]:
    """Queue an operator path (DEM-frame waypoints) for simulation beside the candidates."""
    body: dict[str, Any] = {"waypoints_m": [[float(x), float(y)] for x, y in waypoints_m]}
    if name is not None:
        body["name"] = name
    return dict((yield from send_json(Request("POST", f"{_plan(plan_id)}/paths", json=body))))


def upload_path(plan_id: str, path: str | Path, *, name: str | None = None) -> Steps[Any]:
    """Queue an operator path from a CSV (x_m,y_m) or GeoJSON file."""
    p = Path(path)
    return (yield from _path_upload(plan_id, p.read_bytes(), p.name, name))


def upload_path_bytes(
    plan_id: str, content: bytes, filename: str, *, name: str | None = None
) -> Steps[dict[str, Any]]:
    """``upload_path`` from bytes in memory (the viewer's upload button)."""
    return dict((yield from _path_upload(plan_id, content, filename, name)))


def operator_trajectory(plan_id: str, path_id: str) -> Steps[dict[str, list[Any]]]:
    """A driven operator path's time series as columns (the candidates' columns)."""
    body = yield from send_json(Request("GET", f"{_plan(plan_id)}/paths/{path_id}/trajectory"))
    return dict(body["columns"])


def export_csv(plan_id: str, label: str, what: str) -> Steps[bytes]:
    """``what`` = ``trajectory`` or ``waypoints``: the CSV export of a candidate or (label
    ``op-N``) an operator path, as the API's bytes."""
    if what not in ("trajectory", "waypoints"):
        raise ValueError(f"unknown export {what!r}: trajectory or waypoints")
    kind = "paths" if label.startswith("op-") else "candidates"
    suffix = "trajectory.csv" if what == "trajectory" else "waypoints.csv"
    if kind == "paths" and what == "waypoints":
        raise ValueError("the API serves an operator path's waypoints as JSON only")
    return (yield from send(Request("GET", f"{_plan(plan_id)}/{kind}/{label}/{suffix}"))).content


def paths_geojson_bytes(plan_id: str) -> Steps[bytes]:
    """``GET /plans/{id}/paths.geojson`` as the API's bytes (422: not georeferenced)."""
    return (yield from send(Request("GET", f"{_plan(plan_id)}/paths.geojson"))).content


def paths_geojson(plan_id: str) -> Steps[dict[str, Any]]:
    return dict((yield from send_json(Request("GET", f"{_plan(plan_id)}/paths.geojson"))))


def get_path(plan_id: str, path_id: str) -> Steps[dict[str, Any]]:
    return dict((yield from send_json(Request("GET", f"{_plan(plan_id)}/paths/{path_id}"))))


def paths(plan_id: str) -> Steps[list[dict[str, Any]]]:
    return list((yield from send_json(Request("GET", f"{_plan(plan_id)}/paths"))))


def delete_operator_path(plan_id: str, path_id: str) -> Steps[None]:
    """Delete one operator path and its time series (409 while it is queued or running)."""
    yield from send(Request("DELETE", f"{_plan(plan_id)}/paths/{path_id}"))


def wait_path(plan_id: str, path_id: str, *, timeout_s: float = 600.0) -> Steps[dict[str, Any]]:
    """Poll until the operator path has been driven (or failed) and return it."""
    deadline = time.monotonic() + timeout_s
    while True:
        path = yield from get_path(plan_id, path_id)
        if path["status"] not in ("queued", "running"):
            return path
        if time.monotonic() > deadline:
            raise PlanTimeoutError(f"operator path {path_id} still {path['status']}.")
        yield Pause(0.25)


def waypoints(plan_id: str, label: str, *, spacing_m: float = 0.5) -> Steps[list[Any]]:
    """A candidate's (or operator path's, label ``op-N``) waypoint list."""
    kind = "paths" if label.startswith("op-") else "candidates"
    request = Request(
        "GET", f"{_plan(plan_id)}/{kind}/{label}/waypoints", params={"spacing_m": spacing_m}
    )
    return list((yield from send_json(request)))


# --- the rest -----------------------------------------------------------------------------------
def presets() -> Steps[dict[str, Any]]:
    return dict((yield from send_json(Request("GET", "/api/v1/presets"))))


def limits() -> Steps[dict[str, int]]:
    """The API's size limits: ``max_upload_bytes``, ``max_grid_cells``, ``max_json_bytes``."""
    body = yield from send_json(Request("GET", "/api/v1/limits"))
    return {k: int(v) for k, v in body.items()}


def ready() -> Steps[dict[str, Any]]:
    """``GET /readyz`` as it answers (sent once: 503 is an answer here, not a refusal)."""
    return dict((yield from send(Request("GET", "/readyz"), checked=False)).json())


# --- helpers ------------------------------------------------------------------------------------
def _terrain(terrain_id: str) -> str:
    return f"/api/v1/terrains/{terrain_id}"


def _plan(plan_id: str) -> str:
    return f"/api/v1/plans/{plan_id}"


def _events_request(plan_id: str) -> Request:
    return Request("GET", f"{_plan(plan_id)}/events", headers={"Accept": "text/event-stream"})


def _npy(path: str, max_side: int | None) -> Steps[tuple[bytes, dict[str, str]]]:
    params: dict[str, str | int] = {"format": "npy"}
    if max_side is not None:
        params["max_side"] = max_side
    response = yield from send(Request("GET", path, params=params))
    return response.content, {k.lower(): v for k, v in response.headers.items()}


def _path_upload(plan_id: str, content: bytes, filename: str, name: str | None) -> Steps[Any]:
    files = {"file": (filename, content, "application/octet-stream")}
    data = {"name": name} if name else None
    return (
        yield from send_json(
            Request("POST", f"{_plan(plan_id)}/paths/upload", files=files, data=data)
        )
    )


def _upload_fields(
    resolution_m: float | None,
    z_scale_m: float | None,
    bbox: tuple[float, float, float, float] | None,
    resample_m: float | None,
) -> dict[str, str]:
    """The form fields of a terrain upload (numbers as Python writes them back exactly)."""
    data: dict[str, str] = {}
    if resolution_m is not None:
        data["resolution_m"] = repr(float(resolution_m))
    if z_scale_m is not None:
        data["z_scale_m"] = repr(float(z_scale_m))
    if bbox is not None:
        data["bbox"] = ",".join(repr(float(v)) for v in bbox)
    if resample_m is not None:
        data["resample_m"] = repr(float(resample_m))
    return data


class _PlanWatch:
    """What ``wait`` keeps between events and polls: its deadline, the last version it told
    ``on_progress`` of, and its ``stop``."""

    def __init__(
        self,
        plan_id: str,
        timeout_s: float,
        on_progress: Callable[[PlanRecord], None] | None,
        stop: Callable[[], bool] | None,
    ) -> None:
        self.plan_id = plan_id
        self.timeout_s = timeout_s
        self.deadline = time.monotonic() + timeout_s
        self.on_progress = on_progress
        self.stop = stop
        self.last_version = -1

    def left_s(self) -> float:
        return self.deadline - time.monotonic()

    def seen(self, plan: PlanRecord) -> PlanRecord:
        """Tell ``on_progress`` of ``plan`` when its version is new; ``plan``."""
        if self.on_progress is not None and plan["version"] != self.last_version:
            self.on_progress(plan)
        self.last_version = plan["version"]
        return plan

    def check_stop(self) -> None:
        if self.stop is not None and self.stop():
            raise WaitStoppedError(
                f"stopped waiting for plan {self.plan_id}; it goes on on the server."
            )

    def check_time(self) -> None:
        if self.left_s() < 0:
            raise PlanTimeoutError(
                f"plan {self.plan_id} has not finished after {self.timeout_s:g} s; it goes on "
                "on the server: wait again, or cancel it."
            )
