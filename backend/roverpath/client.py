"""A small typed client of the roverpath HTTP API, for mission-operations scripts.

>>> from roverpath.client import RoverpathClient
>>> with RoverpathClient("http://127.0.0.1:8000") as api:      # doctest: +SKIP
...     terrain = api.upload_terrain("site.tif")
...     plan = api.submit_plan(terrain["id"], start_m=(1, 1), goal_m=(7, 7))
...     done = api.wait(plan["id"], on_progress=lambda p: print(p["progress"]["fraction"]))
...     print(done["result"]["recommended"])

Every error answer (RFC 9457 problem document) raises :class:`ApiError`, whose message is the
server's ``detail`` sentence.

429 and 503 answers are retried, honouring ``Retry-After`` (seconds or an HTTP date), at most
``max_retries`` times and never waiting more than ``max_retry_wait_s`` in all: the API answers
those two statuses only for refusals that changed nothing (a rate limit, the parsers busy, the
store unavailable or full, too many streams), so a retry cannot do anything twice. Past the
bound the last answer raises :class:`ApiError` as any other. :meth:`RoverpathClient.wait`
follows the plan's event stream and falls back to polling when the server refuses a stream.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from email.utils import parsedate_to_datetime
from pathlib import Path
from types import TracebackType
from typing import Any, Literal, TypedDict, cast

import httpx

TERMINAL = ("succeeded", "failed", "cancelled")
#: statuses retried after Retry-After: refusals that changed nothing on the server
RETRIED_STATUSES = (429, 503)
#: the wait before a retry of an answer without Retry-After: 0.5 s, 1 s, 2 s, …
BACKOFF_S = 0.5


class TerrainRecord(TypedDict):
    id: str
    name: str | None
    rows: int
    cols: int
    resolution_m: float
    size_m: list[float]
    z_min_m: float
    z_max_m: float
    nodata_cells: int
    source_format: str
    origin_m: list[float]
    georeferenced: bool
    created_at: float


class Progress(TypedDict):
    stage: str
    fraction: float
    message: str
    candidates: dict[str, str]


class PlanRecord(TypedDict):
    id: str
    status: Literal["queued", "planning", "simulating", "succeeded", "failed", "cancelled"]
    terrain_id: str
    created_at: float
    updated_at: float
    version: int
    progress: Progress
    request: dict[str, Any]
    error: dict[str, Any] | None
    result: dict[str, Any] | None
    links: dict[str, str]


class ApiError(Exception):
    """An error answer from the API; ``problem`` is its RFC 9457 document."""

    def __init__(self, status: int, problem: dict[str, Any]) -> None:
        self.status = status
        self.problem = problem
        super().__init__(str(problem.get("detail") or problem.get("title") or f"HTTP {status}"))

    @property
    def is_client_error(self) -> bool:
        return 400 <= self.status < 500


def retry_delay_s(retry_after: str | None, attempt: int, *, now: float | None = None) -> float:
    """Seconds to wait before retry number ``attempt`` (0 = the first): the ``Retry-After``
    header's seconds or date when it has one that parses, else a doubling back-off."""
    if retry_after:
        value = retry_after.strip()
        if value.isdigit():
            return float(value)
        try:
            when = parsedate_to_datetime(value).timestamp()
        except (TypeError, ValueError):
            pass
        else:
            return max(0.0, when - (time.time() if now is None else now))
    return BACKOFF_S * 2**attempt


def _rewind(files: Any) -> None:
    for item in (files or {}).values():
        handle = item[1] if isinstance(item, tuple) else item
        if hasattr(handle, "seek"):
            handle.seek(0)


class WaitStoppedError(Exception):
    """:meth:`RoverpathClient.wait` ended because its ``stop`` said so."""


class PlanTimeoutError(TimeoutError):
    """:meth:`RoverpathClient.wait` gave up before the plan finished."""


class RoverpathClient:
    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        *,
        api_key: str | None = None,
        timeout_s: float = 60.0,
        transport: httpx.BaseTransport | None = None,
        max_retries: int = 3,
        max_retry_wait_s: float = 60.0,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.max_retries = max_retries
        self.max_retry_wait_s = max_retry_wait_s
        self._sleep = sleep
        headers = {"Accept": "application/json"}
        if api_key:
            headers["X-API-Key"] = api_key
        self._http = httpx.Client(
            base_url=base_url.rstrip("/"), headers=headers, timeout=timeout_s, transport=transport
        )

    def __enter__(self) -> RoverpathClient:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    # --- plumbing -----------------------------------------------------------------------------
    def _request(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        waited_s = 0.0
        for attempt in range(self.max_retries + 1):
            response = self._http.request(method, path, **kwargs)
            if response.status_code not in RETRIED_STATUSES or attempt == self.max_retries:
                break
            delay_s = retry_delay_s(response.headers.get("Retry-After"), attempt)
            if waited_s + delay_s > self.max_retry_wait_s:
                break
            waited_s += delay_s
            self._sleep(delay_s)
            _rewind(kwargs.get("files"))  # an uploaded file handle is sent again from its start
        if response.status_code >= 400:
            try:
                problem = response.json()
            except ValueError:
                problem = {"title": response.reason_phrase, "detail": response.text[:500]}
            if not isinstance(problem, dict):
                problem = {"detail": str(problem)}
            raise ApiError(response.status_code, problem)
        return response

    def _json(self, method: str, path: str, **kwargs: Any) -> Any:
        return self._request(method, path, **kwargs).json()

    # --- terrains -----------------------------------------------------------------------------
    def upload_terrain(
        self,
        path: str | Path,
        *,
        resolution_m: float | None = None,
        z_scale_m: float | None = None,
        bbox: tuple[float, float, float, float] | None = None,
        resample_m: float | None = None,
    ) -> TerrainRecord:
        """Upload a DEM file (GeoTIFF, .npy, .asc, .csv, PNG, PDS3, ISIS3); ``bbox``
        (xmin, ymin, xmax, ymax: map coordinates of the DEM's CRS, DEM frame without one) and
        ``resample_m`` have the server read only that window, at that coarser cell size."""
        file = Path(path)
        data = _upload_fields(resolution_m, z_scale_m, bbox, resample_m)
        with file.open("rb") as handle:
            files = {"file": (file.name, handle, "application/octet-stream")}
            return cast(
                TerrainRecord, self._json("POST", "/api/v1/terrains", files=files, data=data)
            )

    def upload_terrain_bytes(
        self,
        content: bytes,
        filename: str,
        *,
        resolution_m: float | None = None,
        z_scale_m: float | None = None,
        bbox: tuple[float, float, float, float] | None = None,
        resample_m: float | None = None,
    ) -> TerrainRecord:
        data = _upload_fields(resolution_m, z_scale_m, bbox, resample_m)
        files = {"file": (filename, content, "application/octet-stream")}
        return cast(TerrainRecord, self._json("POST", "/api/v1/terrains", files=files, data=data))

    def fractal_terrain(self, *, demo: bool = False, **spec: Any) -> TerrainRecord:
        """A fractal terrain; ``demo=True`` gives the default demo (``spec`` overrides it)."""
        body = {"demo": demo, **spec}
        return cast(TerrainRecord, self._json("POST", "/api/v1/terrains/fractal", json=body))

    def get_terrain(self, terrain_id: str) -> TerrainRecord:
        return cast(TerrainRecord, self._json("GET", f"/api/v1/terrains/{terrain_id}"))

    def elevation(self, terrain_id: str) -> dict[str, Any]:
        """The elevation grid as JSON rows (null = nodata); :meth:`elevation_array` is the
        compact form."""
        return dict(self._json("GET", f"/api/v1/terrains/{terrain_id}/elevation"))

    def elevation_array(self, terrain_id: str, **query: Any) -> Any:
        """The elevation grid as a numpy array (row 0 the northern edge, NaN = nodata), read
        from the API's binary ``.npy`` answer; ``query`` adds the endpoint's other parameters."""
        import io

        import numpy as np

        response = self._request(
            "GET",
            f"/api/v1/terrains/{terrain_id}/elevation",
            params={**query, "format": "npy"},
        )
        return np.load(io.BytesIO(response.content), allow_pickle=False)

    def elevation_npy(
        self, terrain_id: str, *, max_side: int | None = None
    ) -> tuple[bytes, dict[str, str]]:
        """The elevation grid as ``.npy`` bytes (float64, NaN nodata), at most ``max_side``
        cells a side when given, and the answer's headers (``x-elevation-step``,
        ``x-elevation-resolution-m``, ``x-elevation-offset-m``)."""
        params: dict[str, str | int] = {"format": "npy"}
        if max_side is not None:
            params["max_side"] = max_side
        response = self._request("GET", f"/api/v1/terrains/{terrain_id}/elevation", params=params)
        return response.content, {k.lower(): v for k, v in response.headers.items()}

    # --- orthoimages ---------------------------------------------------------------------------
    def upload_image_bytes(self, terrain_id: str, content: bytes, filename: str) -> dict[str, Any]:
        """An orthoimage (GeoTIFF, 1–4 bands) beside a terrain."""
        files = {"file": (filename, content, "image/tiff")}
        return dict(self._json("POST", f"/api/v1/terrains/{terrain_id}/images", files=files))

    def images(self, terrain_id: str) -> list[dict[str, Any]]:
        return list(self._json("GET", f"/api/v1/terrains/{terrain_id}/images"))

    def image_npy(
        self, terrain_id: str, image_id: str, *, max_side: int | None = None
    ) -> tuple[bytes, dict[str, str]]:
        """An orthoimage's RGBA pixels on the terrain's grid (or the coarser grid of
        ``max_side``, as :meth:`elevation_npy`) as ``.npy`` bytes, and the headers."""
        params: dict[str, str | int] = {"format": "npy"}
        if max_side is not None:
            params["max_side"] = max_side
        response = self._request(
            "GET", f"/api/v1/terrains/{terrain_id}/images/{image_id}/pixels", params=params
        )
        return response.content, {k.lower(): v for k, v in response.headers.items()}

    # --- soil maps ----------------------------------------------------------------------------
    def upload_soil_map_bytes(
        self, terrain_id: str, content: bytes, filename: str, legend: str
    ) -> dict[str, Any]:
        """A soil-class raster of the DEM's shape with its legend (``0=lete-sand,1=…``)."""
        files = {"file": (filename, content, "application/octet-stream")}
        return dict(
            self._json(
                "POST",
                f"/api/v1/terrains/{terrain_id}/soil-maps",
                files=files,
                data={"legend": legend},
            )
        )

    def paint_soil_map(
        self,
        terrain_id: str,
        default_soil: str,
        regions: list[dict[str, Any]],
        *,
        name: str | None = None,
    ) -> dict[str, Any]:
        """A soil map from polygons: ``regions`` = ``[{"polygon_m": [[x, y], …], "soil": …}]``."""
        body: dict[str, Any] = {"default_soil": default_soil, "regions": regions}
        if name:
            body["name"] = name
        return dict(
            self._json("POST", f"/api/v1/terrains/{terrain_id}/soil-maps/regions", json=body)
        )

    def soil_map(
        self, terrain_id: str, soil_map_id: str, *, classes: bool = False
    ) -> dict[str, Any]:
        return dict(
            self._json(
                "GET",
                f"/api/v1/terrains/{terrain_id}/soil-maps/{soil_map_id}",
                params={"classes": "true"} if classes else None,
            )
        )

    def soil_maps(self, terrain_id: str) -> list[dict[str, Any]]:
        return list(self._json("GET", f"/api/v1/terrains/{terrain_id}/soil-maps"))

    # --- plans --------------------------------------------------------------------------------
    def submit_plan(
        self,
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
    ) -> PlanRecord:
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
        headers = {"Idempotency-Key": idempotency_key} if idempotency_key else {}
        return cast(PlanRecord, self._json("POST", "/api/v1/plans", json=body, headers=headers))

    def list_plans(self, *, limit: int = 50) -> list[dict[str, Any]]:
        """The caller's plans, newest first, as small summaries (no results)."""
        return list(self._json("GET", "/api/v1/plans", params={"limit": limit})["items"])

    def list_terrains(self, *, limit: int = 50) -> list[TerrainRecord]:
        return list(self._json("GET", "/api/v1/terrains", params={"limit": limit})["items"])

    def upload_soil_map(
        self, terrain_id: str, path: str | Path, legend: dict[int, str] | str
    ) -> dict[str, Any]:
        """Store a soil-class raster file beside a terrain; ``legend`` maps class id → preset."""
        p = Path(path)
        text = (
            legend if isinstance(legend, str) else ",".join(f"{k}={v}" for k, v in legend.items())
        )
        return self.upload_soil_map_bytes(terrain_id, p.read_bytes(), p.name, text)

    def get_plan(self, plan_id: str) -> PlanRecord:
        return cast(PlanRecord, self._json("GET", f"/api/v1/plans/{plan_id}"))

    def cancel_plan(self, plan_id: str) -> PlanRecord:
        return cast(PlanRecord, self._json("DELETE", f"/api/v1/plans/{plan_id}"))

    def wait(
        self,
        plan_id: str,
        *,
        timeout_s: float = 600.0,
        poll_s: float = 0.25,
        on_progress: Callable[[PlanRecord], None] | None = None,
        stream: bool = True,
        stop: Callable[[], bool] | None = None,
    ) -> PlanRecord:
        """Until the plan has finished (succeeded, failed or cancelled); returns it with its
        result. Follows the plan's event stream (``on_progress`` gets each change, without the
        result), re-opening it if the connection drops; polls every ``poll_s`` instead when
        ``stream`` is False or the server refuses a stream (429/503 past the retries).

        ``stop`` is asked after every event, every keep-alive of the stream (the API sends one
        every ``ROVERPATH_STREAM_KEEPALIVE_S``) and every poll; when it answers True the wait
        ends with :class:`WaitStoppedError` (the plan goes on on the server)."""
        deadline = time.monotonic() + timeout_s
        last_version = -1

        def seen(plan: PlanRecord) -> None:
            nonlocal last_version
            if on_progress is not None and plan["version"] != last_version:
                on_progress(plan)
            last_version = plan["version"]

        def check_stop() -> None:
            if stop is not None and stop():
                raise WaitStoppedError(
                    f"stopped waiting for plan {plan_id}; it goes on on the server."
                )

        while stream:
            try:
                for event, data in self._events(plan_id, deadline, keepalives=stop is not None):
                    check_stop()
                    if event == "progress":
                        seen(cast(PlanRecord, data))
                    elif event == "end":
                        plan = self.get_plan(plan_id)
                        seen(plan)
                        return plan
            except ApiError as exc:
                if exc.status not in RETRIED_STATUSES:
                    raise
                stream = False  # the server holds as many streams as it may: poll
            except httpx.TransportError:
                pass  # the connection dropped: open the stream again (or time out)
            if time.monotonic() > deadline:
                raise self._still_running(plan_id, timeout_s)
        etag = None
        while True:
            # a conditional status read without the result: 304 while nothing changed
            response = self._request(
                "GET",
                f"/api/v1/plans/{plan_id}",
                params={"result": "false"},
                headers={"If-None-Match": etag} if etag else {},
            )
            if response.status_code != 304:
                etag = response.headers.get("ETag")
                plan = cast(PlanRecord, response.json())
                if plan["status"] in TERMINAL:
                    plan = self.get_plan(plan_id)
                    seen(plan)
                    return plan
                seen(plan)
            if time.monotonic() > deadline:
                raise self._still_running(plan_id, timeout_s)
            check_stop()
            time.sleep(poll_s)

    def _still_running(self, plan_id: str, timeout_s: float) -> PlanTimeoutError:
        return PlanTimeoutError(
            f"plan {plan_id} has not finished after {timeout_s:g} s; it goes on on the server: "
            "wait again, or cancel it."
        )

    def _events(
        self, plan_id: str, deadline: float, *, keepalives: bool = False
    ) -> Iterator[tuple[str, dict[str, Any]]]:
        """:meth:`events`, ending (TransportError) at ``deadline``: the stream's keep-alive
        comments arrive every few seconds, so a read timeout bounds the wait. With
        ``keepalives`` each keep-alive comes as ``("", {})``."""
        read_s = max(1.0, min(30.0, deadline - time.monotonic()))
        for item in self._stream(plan_id, read_s, keepalives=keepalives):
            yield item
            if time.monotonic() > deadline:
                return

    def events(
        self, plan_id: str, *, read_timeout_s: float | None = None
    ) -> Iterator[tuple[str, dict[str, Any]]]:
        """The plan's server-sent events as (event, data) pairs until it has finished
        (``read_timeout_s``: the longest silence before httpx.ReadTimeout; None: no limit)."""
        yield from self._stream(plan_id, read_timeout_s)

    def _stream(
        self, plan_id: str, read_timeout_s: float | None, *, keepalives: bool = False
    ) -> Iterator[tuple[str, dict[str, Any]]]:
        with self._http.stream(
            "GET",
            f"/api/v1/plans/{plan_id}/events",
            headers={"Accept": "text/event-stream"},
            timeout=httpx.Timeout(self._http.timeout.connect, read=read_timeout_s),
        ) as response:
            if response.status_code >= 400:
                response.read()
                raise ApiError(response.status_code, response.json())
            event = "message"
            data: list[str] = []
            for line in response.iter_lines():
                if not line:
                    if data:
                        yield event, json.loads("\n".join(data))
                        if event == "end":
                            return
                    event, data = "message", []
                elif line.startswith("event:"):
                    event = line[6:].strip()
                elif line.startswith("data:"):
                    data.append(line[5:].strip())
                elif line.startswith(":") and keepalives:
                    yield "", {}

    def trajectory(self, plan_id: str, label: str) -> dict[str, list[Any]]:
        """A candidate's time series as columns (404 until it was simulated)."""
        body = self._json("GET", f"/api/v1/plans/{plan_id}/candidates/{label}/trajectory")
        return dict(body["columns"])

    def trajectory_csv(self, plan_id: str, label: str) -> str:
        return self._request(
            "GET", f"/api/v1/plans/{plan_id}/candidates/{label}/trajectory.csv"
        ).text

    # --- operator paths and exports -----------------------------------------------------------
    def submit_path(
        self, plan_id: str, waypoints_m: list[tuple[float, float]], *, name: str | None = None
    ) -> dict[str, Any]:
        """Queue an operator path (DEM-frame waypoints) for simulation beside the candidates."""
        body: dict[str, Any] = {"waypoints_m": [[float(x), float(y)] for x, y in waypoints_m]}
        if name is not None:
            body["name"] = name
        return dict(self._json("POST", f"/api/v1/plans/{plan_id}/paths", json=body))

    def upload_path(self, plan_id: str, path: str | Path, *, name: str | None = None) -> Any:
        """Queue an operator path from a CSV (x_m,y_m) or GeoJSON file."""
        p = Path(path)
        files = {"file": (p.name, p.read_bytes(), "application/octet-stream")}
        data = {"name": name} if name else {}
        return self._json("POST", f"/api/v1/plans/{plan_id}/paths/upload", files=files, data=data)

    def upload_path_bytes(
        self, plan_id: str, content: bytes, filename: str, *, name: str | None = None
    ) -> dict[str, Any]:
        """:meth:`upload_path` from bytes in memory (the viewer's upload button)."""
        files = {"file": (filename, content, "application/octet-stream")}
        data = {"name": name} if name else {}
        return dict(
            self._json("POST", f"/api/v1/plans/{plan_id}/paths/upload", files=files, data=data)
        )

    def operator_trajectory(self, plan_id: str, path_id: str) -> dict[str, list[Any]]:
        """A driven operator path's time series as columns (the candidates' columns)."""
        body = self._json("GET", f"/api/v1/plans/{plan_id}/paths/{path_id}/trajectory")
        return dict(body["columns"])

    def export_csv(self, plan_id: str, label: str, what: str) -> bytes:
        """``what`` = ``trajectory`` or ``waypoints``: the CSV export of a candidate or (label
        ``op-N``) an operator path, as the API's bytes."""
        if what not in ("trajectory", "waypoints"):
            raise ValueError(f"unknown export {what!r}: trajectory or waypoints")
        kind = "paths" if label.startswith("op-") else "candidates"
        suffix = "trajectory.csv" if what == "trajectory" else "waypoints.csv"
        if kind == "paths" and what == "waypoints":
            raise ValueError("the API serves an operator path's waypoints as JSON only")
        return self._request("GET", f"/api/v1/plans/{plan_id}/{kind}/{label}/{suffix}").content

    def paths_geojson_bytes(self, plan_id: str) -> bytes:
        """``GET /plans/{id}/paths.geojson`` as the API's bytes (422: not georeferenced)."""
        return self._request("GET", f"/api/v1/plans/{plan_id}/paths.geojson").content

    def get_path(self, plan_id: str, path_id: str) -> dict[str, Any]:
        return dict(self._json("GET", f"/api/v1/plans/{plan_id}/paths/{path_id}"))

    def paths(self, plan_id: str) -> list[dict[str, Any]]:
        return list(self._json("GET", f"/api/v1/plans/{plan_id}/paths"))

    def wait_path(self, plan_id: str, path_id: str, *, timeout_s: float = 600.0) -> dict[str, Any]:
        """Poll until the operator path has been driven (or failed) and return it."""
        deadline = time.monotonic() + timeout_s
        while True:
            path = self.get_path(plan_id, path_id)
            if path["status"] not in ("queued", "running"):
                return path
            if time.monotonic() > deadline:
                raise PlanTimeoutError(f"operator path {path_id} still {path['status']}.")
            time.sleep(0.25)

    def waypoints(self, plan_id: str, label: str, *, spacing_m: float = 0.5) -> list[Any]:
        """A candidate's (or operator path's, label ``op-N``) waypoint list."""
        kind = "paths" if label.startswith("op-") else "candidates"
        return list(
            self._json(
                "GET",
                f"/api/v1/plans/{plan_id}/{kind}/{label}/waypoints",
                params={"spacing_m": spacing_m},
            )
        )

    def paths_geojson(self, plan_id: str) -> dict[str, Any]:
        return dict(self._json("GET", f"/api/v1/plans/{plan_id}/paths.geojson"))

    # --- the rest -----------------------------------------------------------------------------
    def presets(self) -> dict[str, Any]:
        return dict(self._json("GET", "/api/v1/presets"))

    def limits(self) -> dict[str, int]:
        """The API's size limits: ``max_upload_bytes``, ``max_grid_cells``, ``max_json_bytes``."""
        return {k: int(v) for k, v in self._json("GET", "/api/v1/limits").items()}

    def ready(self) -> dict[str, Any]:
        response = self._http.get("/readyz")
        return dict(response.json())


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
