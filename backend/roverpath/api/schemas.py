"""Request and response bodies of the HTTP API (DESIGN.md §2), with OpenAPI examples."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, FiniteFloat

PlanStatus = Literal["queued", "planning", "simulating", "succeeded", "failed", "cancelled"]
Point = tuple[FiniteFloat, FiniteFloat]

EXAMPLE_TERRAIN_ID = "3f2b0c9e8d7a4b6c9e1f0a2b3c4d5e6f"
EXAMPLE_PLAN_ID = "9a8b7c6d5e4f40312a1b2c3d4e5f6a7b"


class Problem(BaseModel):
    """An RFC 9457 problem document (``application/problem+json``)."""

    type: str = Field(examples=["urn:roverpath:problem:bad-placement"])
    title: str = Field(examples=["Start or goal not usable"])
    status: int = Field(examples=[422])
    detail: str = Field(
        examples=[
            "the start (9, 9) m lies outside the map, which spans x 0–7.84 m and y 0–7.84 m "
            "(DEM frame: origin at the centre of the lower-left cell)."
        ]
    )
    instance: str | None = Field(default=None, examples=["/api/v1/plans"])
    field: str | None = Field(default=None, description="the offending input, where one is")
    errors: list[dict[str, Any]] | None = Field(
        default=None, description="each schema violation (422 from validation only)"
    )


class Terrain(BaseModel):
    """A stored terrain (DESIGN.md §2 terrain record)."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "id": EXAMPLE_TERRAIN_ID,
                    "name": "default demo terrain",
                    "rows": 50,
                    "cols": 50,
                    "resolution_m": 0.16,
                    "size_m": [8.0, 8.0],
                    "z_min_m": -0.323,
                    "z_max_m": 0.465,
                    "nodata_cells": 0,
                    "source_format": "fractal",
                    "origin_m": [0.0, 0.0],
                    "georeferenced": False,
                    "created_at": 1797130000.0,
                }
            ]
        }
    )

    id: str
    name: str | None = None
    rows: int
    cols: int
    resolution_m: float
    size_m: tuple[float, float]
    z_min_m: float
    z_max_m: float
    nodata_cells: int
    source_format: str
    origin_m: tuple[float, float]
    georeferenced: bool
    created_at: float


class Elevation(BaseModel):
    """The elevation grid for the viewer: row 0 is the northern edge, null is nodata."""

    id: str
    rows: int
    cols: int
    resolution_m: float
    origin_m: tuple[float, float]
    z_min_m: float
    z_max_m: float
    elevation_m: list[list[float | None]]


class Hill(BaseModel):
    model_config = ConfigDict(extra="forbid")

    x_m: FiniteFloat = Field(ge=-1e6, le=1e6)
    y_m: FiniteFloat = Field(ge=-1e6, le=1e6)
    height_m: FiniteFloat = Field(ge=-1e4, le=1e4)
    sigma_m: FiniteFloat = Field(gt=0, le=1e6)


class FractalRequest(BaseModel):
    """A fractal (fBm) terrain, the generator of ``roverpath terrain fractal``."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {"demo": True},
                {"size_m": 8.0, "nodes": 50, "hurst": 0.8, "sigma_m": 0.17, "seed": 3},
            ]
        },
    )

    demo: bool = Field(
        default=False,
        description="start from the default paper-like demo (other fields override it)",
    )
    size_m: FiniteFloat | None = Field(default=None, gt=0, le=100_000)
    nodes: int | None = Field(default=None, ge=3, le=8192)
    hurst: FiniteFloat | None = Field(default=None, gt=0, lt=1)
    sigma_m: FiniteFloat | None = Field(default=None, ge=0, le=1e4)
    seed: int | None = Field(default=None, ge=0, le=2**32 - 1)
    hill: Hill | None = None


class PlannerOptions(BaseModel):
    """The weight sweep and candidate settings (``roverpath plan`` options).

    Every number is bounded; the sweep's size, (w_l_max − w_l_min) / w_l_step + 1, is bounded
    too, by ``ROVERPATH_MAX_SWEEP_POINTS`` (checked when the plan is submitted)."""

    model_config = ConfigDict(extra="forbid")

    w_b: FiniteFloat | None = Field(
        default=None, ge=0, le=100, description="roughness weight (0.25)"
    )
    w_l_min: FiniteFloat | None = Field(default=None, ge=0, le=100, description="sweep start (0)")
    w_l_max: FiniteFloat | None = Field(default=None, ge=0, le=100, description="sweep end (0.75)")
    w_l_step: FiniteFloat | None = Field(
        default=None, ge=1e-4, le=100, description="sweep step (0.01)"
    )
    inclination_total: FiniteFloat | None = Field(
        default=None, ge=0, le=100, description="W_L + W_roll + W_pitch (0.75)"
    )
    roll_share: FiniteFloat | None = Field(default=None, ge=0, le=1)
    max_candidates: int | None = Field(default=None, ge=1, le=26)
    similarity_m: FiniteFloat | None = Field(default=None, gt=0, le=1000)
    max_inclination_deg: FiniteFloat | None = Field(default=None, gt=0, lt=90)


class SimulationOptions(BaseModel):
    """Options of each candidate's dynamic simulation; every one bounded.

    Without ``max_drive_s`` a run stops at 3 × path length / speed + 60 s of simulated time
    (the ``timeout`` outcome); the worker's time limit (``ROVERPATH_SIMULATE_TIME_LIMIT_S``)
    bounds the wall time in every case."""

    model_config = ConfigDict(extra="forbid")

    dt_s: FiniteFloat | None = Field(
        default=None, ge=1e-4, le=0.02, description="integration time step (0.004 s)"
    )
    output_hz: FiniteFloat | None = Field(
        default=None, ge=10, le=1000, description="recording rate, at most 1/dt_s (10 Hz)"
    )
    speed_m_s: FiniteFloat | None = Field(
        default=None, ge=0.005, le=1.0, description="driving speed (0.06 m/s)"
    )
    max_drive_s: FiniteFloat | None = Field(
        default=None,
        gt=0,
        le=86_400,
        description="simulated driving time after which a run times out; at most "
        "ROVERPATH_MAX_DRIVE_S (3600 s by default)",
    )


class PlanRequest(BaseModel):
    """Plan candidate paths on a stored terrain from start to goal (metres, DEM frame)."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {"terrain_id": EXAMPLE_TERRAIN_ID, "start_m": [1.0, 1.0], "goal_m": [7.0, 7.0]},
                {
                    "terrain_id": EXAMPLE_TERRAIN_ID,
                    "start_m": [1.0, 1.0],
                    "goal_m": [7.0, 7.0],
                    "rover": "default",
                    "soil": "lunar-regolith-simulant",
                    "planner": {"w_l_step": 0.02, "max_candidates": 4},
                },
            ]
        },
    )

    terrain_id: str = Field(max_length=64)
    start_m: Point = Field(description="start (x, y) in metres in the DEM frame")
    goal_m: Point = Field(description="goal (x, y) in metres in the DEM frame")
    rover: str = Field(default="default", max_length=64, description="rover preset")
    soil: str | None = Field(default=None, max_length=64, description="soil preset")
    planner: PlannerOptions | None = None
    simulation: SimulationOptions | None = Field(
        default=None,
        description="options of the dynamic simulation of each candidate",
    )


class Progress(BaseModel):
    stage: str = Field(examples=["simulating"])
    fraction: float = Field(ge=0, le=1, examples=[0.4625])
    message: str = Field(examples=["candidate A: reached"])
    candidates: dict[str, str] = Field(examples=[{"A": "reached", "B": "running"}])


class Plan(BaseModel):
    """A plan and where it stands; ``result`` once it has succeeded."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "id": EXAMPLE_PLAN_ID,
                    "status": "simulating",
                    "terrain_id": EXAMPLE_TERRAIN_ID,
                    "created_at": 1797130000.0,
                    "updated_at": 1797130001.5,
                    "version": 7,
                    "progress": {
                        "stage": "simulating",
                        "fraction": 0.6,
                        "message": "candidate B: reached",
                        "candidates": {"A": "reached", "B": "reached", "C": "queued"},
                    },
                    "request": {
                        "terrain_id": EXAMPLE_TERRAIN_ID,
                        "start_m": [1.0, 1.0],
                        "goal_m": [7.0, 7.0],
                    },
                    "error": None,
                    "result": None,
                    "links": {
                        "self": f"/api/v1/plans/{EXAMPLE_PLAN_ID}",
                        "events": f"/api/v1/plans/{EXAMPLE_PLAN_ID}/events",
                        "terrain": f"/api/v1/terrains/{EXAMPLE_TERRAIN_ID}",
                    },
                }
            ]
        }
    )

    id: str
    status: PlanStatus
    terrain_id: str
    created_at: float
    updated_at: float
    version: int = Field(description="bumped on every change; the events stream's id")
    progress: Progress
    request: dict[str, Any]
    error: Problem | None = None
    result: dict[str, Any] | None = Field(
        default=None,
        description="the finished plan: terrain, sweep, candidates (each with its simulation), "
        "recommended and recommendation (a sentence saying why; DESIGN.md §2)",
    )
    links: dict[str, str]


class PlanSummary(BaseModel):
    """A plan in the list: where it stands and what it was for, not its result."""

    id: str
    status: PlanStatus
    created_at: float
    updated_at: float
    terrain_id: str
    start_m: tuple[float, float] | None
    goal_m: tuple[float, float] | None
    recommended: str | None = Field(description="the recommended candidate, once succeeded")
    links: dict[str, str]


class PlanList(BaseModel):
    items: list[PlanSummary] = Field(description="the caller's plans, newest first")
    count: int
    limit: int


class TerrainList(BaseModel):
    items: list[Terrain] = Field(description="the caller's terrains, newest first")
    count: int
    limit: int


class Trajectory(BaseModel):
    plan_id: str
    label: str
    columns: dict[str, list[Any]] = Field(
        description="time series by column (t_s, x_m, y_m, ...), equal lengths"
    )


class Presets(BaseModel):
    default_rover: str
    default_soil: str
    rovers: list[dict[str, Any]]
    soils: list[dict[str, Any]]


class Health(BaseModel):
    status: Literal["ok"] = "ok"
    version: str


class Ready(BaseModel):
    ready: bool
    redis: str
    workers: int
    worker_names: list[str]
    detail: str | None = None


def _bounds_text(metadata: list[Any]) -> str:
    parts = []
    for item in metadata:
        for attr, sign in (("ge", "≥"), ("gt", ">"), ("le", "≤"), ("lt", "<")):
            value = getattr(item, attr, None)
            if value is not None:
                parts.append(f"{sign} {value}" if isinstance(value, int) else f"{sign} {value:g}")
    return " and ".join(parts)


def field_ranges(model: type[BaseModel], prefix: str = "") -> dict[str, str]:
    """Dotted field path → its allowed range in words ("≥ 0.0001 and ≤ 0.02"), for the
    validation problems (nested models included)."""
    out: dict[str, str] = {}
    for name, info in model.model_fields.items():
        path = f"{prefix}{name}"
        text = _bounds_text(list(info.metadata))
        if text:
            out[path] = text
        for arg in (info.annotation, *getattr(info.annotation, "__args__", ())):
            if isinstance(arg, type) and issubclass(arg, BaseModel):
                out.update(field_ranges(arg, f"{path}."))
    return out


#: the allowed ranges of every bounded request field, by dotted path
FIELD_RANGES: dict[str, str] = {
    **field_ranges(PlanRequest),
    **field_ranges(FractalRequest),
}
