"""A small typed client of the roverpath HTTP API, for mission-operations scripts.

>>> from roverpath.client import RoverpathClient
>>> with RoverpathClient("http://127.0.0.1:8000") as api:      # doctest: +SKIP
...     terrain = api.upload_terrain("site.tif")
...     plan = api.submit_plan(terrain["id"], start_m=(1, 1), goal_m=(7, 7))
...     done = api.wait(plan["id"], on_progress=lambda p: print(p["progress"]["fraction"]))
...     print(done["result"]["recommended"])

Every error answer (RFC 9457 problem document) raises :class:`ApiError`, whose message is the
server's ``detail`` sentence.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import TracebackType
from typing import Any, Literal, TypedDict, cast

import httpx

TERMINAL = ("succeeded", "failed", "cancelled")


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
    ) -> None:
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
        response = self._http.request(method, path, **kwargs)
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
    ) -> TerrainRecord:
        """Upload a DEM file (GeoTIFF, .npy, .asc, .csv, PNG, PDS3, ISIS3)."""
        file = Path(path)
        data: dict[str, str] = {}
        if resolution_m is not None:
            data["resolution_m"] = repr(float(resolution_m))
        if z_scale_m is not None:
            data["z_scale_m"] = repr(float(z_scale_m))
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
    ) -> TerrainRecord:
        data: dict[str, str] = {}
        if resolution_m is not None:
            data["resolution_m"] = repr(float(resolution_m))
        if z_scale_m is not None:
            data["z_scale_m"] = repr(float(z_scale_m))
        files = {"file": (filename, content, "application/octet-stream")}
        return cast(TerrainRecord, self._json("POST", "/api/v1/terrains", files=files, data=data))

    def fractal_terrain(self, *, demo: bool = False, **spec: Any) -> TerrainRecord:
        """A fractal terrain; ``demo=True`` gives the default demo (``spec`` overrides it)."""
        body = {"demo": demo, **spec}
        return cast(TerrainRecord, self._json("POST", "/api/v1/terrains/fractal", json=body))

    def get_terrain(self, terrain_id: str) -> TerrainRecord:
        return cast(TerrainRecord, self._json("GET", f"/api/v1/terrains/{terrain_id}"))

    def elevation(self, terrain_id: str) -> dict[str, Any]:
        return dict(self._json("GET", f"/api/v1/terrains/{terrain_id}/elevation"))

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
        start_m: tuple[float, float],
        goal_m: tuple[float, float],
        *,
        rover: str | None = None,
        soil: str | None = None,
        planner: dict[str, Any] | None = None,
        simulation: dict[str, Any] | None = None,
        uncertainty: dict[str, Any] | None = None,
        soil_map_id: str | None = None,
        idempotency_key: str | None = None,
    ) -> PlanRecord:
        """Queue a plan; ``uncertainty={"samples": N, "seed": S}`` adds the soil Monte Carlo,
        ``soil_map_id`` plans on a stored soil map, and ``idempotency_key`` makes a retry of
        this call safe (a repeat gets the first plan, not a second one)."""
        body: dict[str, Any] = {
            "terrain_id": terrain_id,
            "start_m": [float(start_m[0]), float(start_m[1])],
            "goal_m": [float(goal_m[0]), float(goal_m[1])],
        }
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
    ) -> PlanRecord:
        """Poll until the plan has finished (succeeded, failed or cancelled) and return it."""
        deadline = time.monotonic() + timeout_s
        last_version = -1
        while True:
            plan = self.get_plan(plan_id)
            if on_progress is not None and plan["version"] != last_version:
                on_progress(plan)
            last_version = plan["version"]
            if plan["status"] in TERMINAL:
                return plan
            if time.monotonic() > deadline:
                raise PlanTimeoutError(
                    f"plan {plan_id} is still {plan['status']} after {timeout_s:g} s; it goes on "
                    "on the server: wait again, or cancel it."
                )
            time.sleep(poll_s)

    def events(self, plan_id: str) -> Iterator[tuple[str, dict[str, Any]]]:
        """The plan's server-sent events as (event, data) pairs until it has finished."""
        with self._http.stream(
            "GET",
            f"/api/v1/plans/{plan_id}/events",
            headers={"Accept": "text/event-stream"},
            timeout=httpx.Timeout(self._http.timeout.connect, read=None),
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
