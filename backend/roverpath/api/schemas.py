"""Request and response bodies of the HTTP API (docs/operations.md, "HTTP API"), with OpenAPI
examples."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import AllowInfNan, BaseModel, ConfigDict, Discriminator, Field, Strict, Tag

from roverpath.api.documents import (
    Bodies,
    MaxInclinationAuto,
    SoilUncertaintyDefaults,
    TrajectoryColumns,
)
from roverpath.api.results import (
    PlanResult,
    PressureSinkage,
    ResultRover,
    ResultSoil,
    SampleSummary,
    Simulation,
    TerrainSource,
    absent_or,
)
from roverpath.evaluation.model_parameters import PARAMETER_NAMES
from roverpath.evaluation.sensitivity import (
    MAX_RUNS_PER_CANDIDATE,
    SOBOL_MIN_SAMPLES,
)
from roverpath.evaluation.uncertainty import (
    DEFAULT_ENERGY_PERCENTILE,
    DEFAULT_MIN_SUCCESS_PROBABILITY,
    MAX_SAMPLES,
)
from roverpath.pipeline.inputs import PLANNER_OPTIONS
from roverpath.rover import (
    BODY_GRAVITY_M_S2,
    DEFAULT_INERTIA_KG_M2,
    RANGES,
    ROVER_PRESETS,
    DriveSpec,
    Rover,
)
from roverpath.rover import EXCLUSIVE_LOW as ROVER_EXCLUSIVE_LOW
from roverpath.rover import SteeringSpec as _SteeringSpec
from roverpath.terramechanics.soil import SOIL_PRESETS

#: a finite JSON number: strict, so that ``true`` or ``"1.5"`` (not numbers in the schema) are
#: refused with a 422 instead of read as 1.0 and 1.5; an integer is a number and is taken
FiniteFloat = Annotated[float, Strict(), AllowInfNan(False)]
PlanStatus = Literal["queued", "planning", "simulating", "succeeded", "failed", "cancelled"]
Point = tuple[FiniteFloat, FiniteFloat]
LonLat = tuple[
    Annotated[FiniteFloat, Field(ge=-360, le=360)], Annotated[FiniteFloat, Field(ge=-90, le=90)]
]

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
    request_id: str | None = Field(
        default=None, description="the request's X-Request-ID (also in the answer's headers)"
    )


class Terrain(BaseModel):
    """A stored terrain (its record, as GET /api/v1/terrains/{id} shows it)."""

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
    source: TerrainSource | None = Field(
        default=None,
        description="which window and cell size of the file this terrain is; null when the "
        "whole file was read at its own resolution",
    )
    created_at: float
    expires_at: str | None = Field(
        None,
        description="ISO-8601 UTC time this record expires; null: it is kept until its owner "
        "deletes it (the default: ROVERPATH_TERRAIN_TTL_S is 0)",
    )


class Elevation(BaseModel):
    """The elevation grid for the viewer: row 0 is the northern edge, null is nodata."""

    id: str
    rows: int
    cols: int
    resolution_m: float
    origin_m: tuple[float, float]
    step: int = Field(1, description="source cells per block side (1: the full grid)")
    offset_m: tuple[float, float] = Field(
        (0.0, 0.0), description="DEM-frame centre of this grid's lower-left cell"
    )
    z_min_m: float
    z_max_m: float
    elevation_m: list[list[float | None]]


#: a soil preset's name: the schema lists the presets; the soil map refuses any other name
#: with a 422 that names the known ones (roverpath.terrain.soil_map)
SOIL_PRESET_SCHEMA: dict[str, Any] = {"enum": sorted(SOIL_PRESETS)}


class SoilRegion(BaseModel):
    model_config = ConfigDict(extra="forbid")

    polygon_m: list[Point] = Field(
        min_length=3, max_length=10_000, description="vertices (x, y), DEM frame, metres"
    )
    soil: str = Field(
        max_length=64,
        description="a soil preset (GET /api/v1/presets)",
        json_schema_extra=SOIL_PRESET_SCHEMA,
    )


class SoilRegionsRequest(BaseModel):
    """A soil map painted from polygons: ``default_soil`` everywhere, then each region's soil
    on the cells whose centres lie inside it (later regions over earlier ones)."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "default_soil": "lunar-regolith-simulant",
                    "regions": [
                        {"polygon_m": [[0, 0], [8, 0], [8, 3], [0, 3]], "soil": "lete-sand"}
                    ],
                }
            ]
        },
    )

    name: str | None = Field(default=None, max_length=100)
    default_soil: str = Field(max_length=64, json_schema_extra=SOIL_PRESET_SCHEMA)
    regions: list[SoilRegion] = Field(default_factory=list, max_length=256)


class SoilMapRecord(BaseModel):
    """A stored soil map of a terrain (``classes`` only with ``?classes=true``)."""

    id: str
    terrain_id: str
    name: str | None = None
    rows: int
    cols: int
    resolution_m: float
    legend: dict[str, str] = Field(description="class id → soil preset")
    class_counts: dict[str, int]
    soil_fractions: dict[str, float]
    created_at: float
    expires_at: str | None = Field(
        None,
        description="ISO-8601 UTC time this record expires; null: it is kept until its owner "
        "deletes it (the default: ROVERPATH_TERRAIN_TTL_S is 0)",
    )
    classes: list[list[int]] | None = Field(default=None, description="row 0 is the north edge")
    links: dict[str, str]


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


def planner_field(name: str) -> Any:
    """The schema field of planner option ``name``: optional, with the bounds and the default
    of :data:`roverpath.pipeline.inputs.PLANNER_OPTIONS` (the inputs apply the default)."""
    option = PLANNER_OPTIONS[name]
    return Field(
        default=None,
        ge=option.ge,
        gt=option.gt,
        le=option.le,
        lt=option.lt,
        description=option.described(),
    )


def _degrees_or_auto(value: Any) -> str:
    return "auto" if isinstance(value, str) else "degrees"


MaxInclinationField = Annotated[
    Annotated[
        FiniteFloat,
        Tag("degrees"),
        Field(
            gt=PLANNER_OPTIONS["max_inclination_deg"].gt,
            lt=PLANNER_OPTIONS["max_inclination_deg"].lt,
        ),
    ]
    | Annotated[Literal["auto"], Tag("auto")],
    Discriminator(_degrees_or_auto),
]


class PlannerOptions(BaseModel):
    """The weight sweep and candidate settings (``roverpath plan`` options).

    Every number is bounded; the sweep's size, (w_l_max − w_l_min) / w_l_step + 1, is bounded
    too, by ``ROVERPATH_MAX_SWEEP_POINTS`` (checked when the plan is submitted)."""

    model_config = ConfigDict(extra="forbid")

    w_b: FiniteFloat | None = planner_field("w_b")
    w_l_min: FiniteFloat | None = planner_field("w_l_min")
    w_l_max: FiniteFloat | None = planner_field("w_l_max")
    w_l_step: FiniteFloat | None = planner_field("w_l_step")
    inclination_total: FiniteFloat | None = planner_field("inclination_total")
    roll_share: FiniteFloat | None = planner_field("roll_share")
    max_candidates: int | None = planner_field("max_candidates")
    similarity_m: FiniteFloat | None = planner_field("similarity_m")
    max_inclination_deg: MaxInclinationField | None = Field(
        default=None, description=PLANNER_OPTIONS["max_inclination_deg"].described()
    )
    mode: Literal["exact", "hierarchical", "auto"] | None = Field(
        default=None,
        description="exact full-resolution sweep, coarse-to-fine, or auto by map size (auto)",
    )


class SpreadOptions(BaseModel):
    """How one soil or model parameter varies (docs/uncertainty.md)."""

    model_config = ConfigDict(extra="forbid")

    distribution: Literal["normal", "lognormal"] | None = Field(
        default=None,
        description="lognormal: std of ln(value); normal: std in the parameter's unit",
    )
    std: FiniteFloat = Field(ge=0, le=100)


class UncertaintyOptions(BaseModel):
    """Soil-uncertainty Monte Carlo: drive every candidate on ``samples`` soils drawn around the
    plan's soil preset (seeded, reproducible) and add a risk-aware recommendation."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {"samples": 50, "seed": 1},
                {
                    "samples": 20,
                    "seed": 7,
                    "min_success_probability": 0.95,
                    "energy_percentile": 90,
                    "spreads": {"friction_angle_deg": {"distribution": "normal", "std": 3.0}},
                },
            ]
        },
    )

    samples: int = Field(ge=1, le=MAX_SAMPLES, description="soil draws per candidate")
    seed: int = Field(default=0, ge=0, le=2**32 - 1)
    min_success_probability: FiniteFloat = Field(
        default=DEFAULT_MIN_SUCCESS_PROBABILITY,
        ge=0,
        le=1,
        description="risk-aware rule: a candidate must reach the goal at least this often",
    )
    energy_percentile: int = Field(
        default=DEFAULT_ENERGY_PERCENTILE,
        ge=1,
        le=99,
        description="risk-aware rule: the energy percentile compared between candidates",
    )
    spreads: dict[str, SpreadOptions] | None = Field(
        default=None,
        description="per soil or model parameter (roverpath.evaluation.model_parameters."
        "PARAMETER_NAMES: the soil's, theta_m_a0, theta_m_a1, rebound_ratio, "
        "drive_gear_efficiency, idle_power_w, com_height_m), its spread replacing roverpath's "
        'default ({"std": 0} holds it at the nominal value); GET /api/v1/presets lists the '
        "defaults",
    )


class SensitivityOptions(BaseModel):
    """Global sensitivity of the energy ranking (docs/uncertainty.md, "Sensitivity"): every
    candidate is also driven on each row of a Sobol' or Morris design over the uncertain soil
    and model parameters, and the result's ``sensitivity`` block gives, per output (each
    candidate's energy, the energy gap of the two best), each parameter's indices."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {"samples": 64, "seed": 0},
                {"samples": 8, "method": "morris", "parameters": ["kc", "kphi", "cohesion_pa"]},
            ]
        },
    )

    samples: int = Field(
        ge=2,
        le=MAX_RUNS_PER_CANDIDATE,
        description=f"Sobol' base samples N (a power of two; N (D + 2) runs per candidate for D "
        f"parameters) or Morris trajectories (N (D + 1) runs); at most "
        f"{MAX_RUNS_PER_CANDIDATE} runs per candidate in all",
    )
    seed: int = Field(
        default=0, ge=0, le=2**32 - 1, description="seed of the design and the bootstrap"
    )
    method: Literal["auto", "sobol", "morris"] = Field(
        default="auto",
        description=f"auto: Sobol' from {SOBOL_MIN_SAMPLES} samples on, Morris below",
    )
    parameters: list[str] | None = Field(
        default=None,
        max_length=len(PARAMETER_NAMES),
        description="the parameters to vary (absent: every one with a default interval): "
        + ", ".join(PARAMETER_NAMES),
    )


class SimulationOptions(BaseModel):
    """Options of each candidate's dynamic simulation; every one bounded.

    Without ``max_drive_s`` a run stops at 3 × path length / speed + 60 s of simulated time
    (the ``timeout`` outcome); the worker's time limit (``ROVERPATH_SIMULATE_TIME_LIMIT_S``)
    bounds the wall time in every case."""

    model_config = ConfigDict(extra="forbid")

    dt_s: FiniteFloat | None = Field(
        default=None, ge=1e-4, le=0.02, description="integration time step (0.005 s)"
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
    wheel_model: Literal["table", "direct"] | None = Field(
        default=None,
        description="wheel-soil forces from a table of the compiled model's values (table, "
        "the default: about 2x faster, within 1 % of the force scale) or from the model "
        "itself at every evaluation (direct)",
    )


#: The tags of the preset-or-object unions; a validation problem's field leaves them out.
UNION_TAGS = frozenset({"preset", "object", "bekker", "reece", "degrees", "auto"})

_DEFAULT_ROVER = Rover()


def rover_field(name: str, default: Any, unit: str = "", what: str = "") -> Any:
    """An optional rover number with the bounds of :data:`roverpath.rover.RANGES`; the
    description states the default rover's value, which applies when it is absent."""
    low, high = RANGES[name]
    exclusive = name in ROVER_EXCLUSIVE_LOW
    return Field(
        default=None,
        gt=low if exclusive else None,
        ge=None if exclusive else low,
        le=high,
        description=f"{what} (absent: the default rover's {default:g}{unit})".strip(),
    )


class InertiaSpec(BaseModel):
    """Principal inertias of the chassis about its centre of mass, kg·m² (body frame)."""

    model_config = ConfigDict(extra="forbid")

    xx: FiniteFloat = Field(gt=0, le=RANGES["inertia_kg_m2"][1], description="roll axis")
    yy: FiniteFloat = Field(gt=0, le=RANGES["inertia_kg_m2"][1], description="pitch axis")
    zz: FiniteFloat = Field(gt=0, le=RANGES["inertia_kg_m2"][1], description="yaw axis")


_D = DriveSpec()
_S = _SteeringSpec()


class DriveOptions(BaseModel):
    """Each wheel's drive motor and gearhead (missing fields: the default rover's)."""

    model_config = ConfigDict(extra="forbid")

    torque_constant_nm_a: FiniteFloat | None = rover_field(
        "drive.torque_constant_nm_a", _D.torque_constant_nm_a, " N·m/A", "motor torque constant"
    )
    winding_resistance_ohm: FiniteFloat | None = rover_field(
        "drive.winding_resistance_ohm", _D.winding_resistance_ohm, " Ω", "winding resistance"
    )
    gear_ratio: FiniteFloat | None = rover_field(
        "drive.gear_ratio", _D.gear_ratio, "", "gear ratio motor : wheel"
    )
    gear_efficiency: FiniteFloat | None = rover_field(
        "drive.gear_efficiency", _D.gear_efficiency, "", "gearhead efficiency"
    )
    torque_limit_nm: FiniteFloat | None = rover_field(
        "drive.torque_limit_nm", _D.torque_limit_nm, " N·m", "wheel joint torque limit"
    )
    idle_power_w: FiniteFloat | None = rover_field(
        "drive.idle_power_w", _D.idle_power_w, " W", "driver electronics power while running"
    )
    spin_inertia_kg_m2: FiniteFloat | None = Field(
        default=None,
        gt=RANGES["drive.spin_inertia_kg_m2"][0],
        le=RANGES["drive.spin_inertia_kg_m2"][1],
        description="each wheel's spin inertia, rotor reflected (absent: the default rover's "
        "0.015 kg·m² scaled by mass and wheel radius², docs/dynamics.md)",
    )


class SteeringOptions(BaseModel):
    """Each wheel's steering joint (missing fields: the default rover's)."""

    model_config = ConfigDict(extra="forbid")

    rate_limit_deg_s: FiniteFloat | None = rover_field(
        "steering.rate_limit_deg_s", _S.rate_limit_deg_s, " °/s", "largest steering rate"
    )
    angle_limit_deg: FiniteFloat | None = rover_field(
        "steering.angle_limit_deg", _S.angle_limit_deg, "°", "largest steering angle"
    )


class RoverSpec(BaseModel):
    """A 4-wheeled rover described in full (docs/dynamics.md, "Describing a rover"); every
    field is optional and a missing one takes the default rover's value. Give ``gravity_m_s2``
    or ``body``, not both (both are accepted only when they agree, as in an echoed rover;
    neither: Earth). The derived fields of an echoed rover (footprint, static wheel load) are
    accepted and ignored."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {"body": "moon"},
                {
                    "name": "my rover",
                    "wheel_radius_m": 0.12,
                    "wheel_width_m": 0.1,
                    "wheelbase_m": 0.6,
                    "track_m": 0.55,
                    "mass_kg": 40,
                    "com_height_m": 0.25,
                    "drive": {"torque_limit_nm": 10},
                    "body": "mars",
                },
            ]
        },
    )

    name: str | None = Field(default=None, min_length=1, max_length=64)
    wheel_radius_m: FiniteFloat | None = rover_field(
        "wheel_radius_m", _DEFAULT_ROVER.wheel_radius_m, " m", "wheel radius"
    )
    wheel_width_m: FiniteFloat | None = rover_field(
        "wheel_width_m", _DEFAULT_ROVER.wheel_width_m, " m", "wheel width"
    )
    wheelbase_m: FiniteFloat | None = rover_field(
        "wheelbase_m", _DEFAULT_ROVER.wheelbase_m, " m", "front to rear axle"
    )
    track_m: FiniteFloat | None = rover_field(
        "track_m", _DEFAULT_ROVER.track_m, " m", "left to right wheel centres"
    )
    mass_kg: FiniteFloat | None = rover_field(
        "mass_kg", _DEFAULT_ROVER.mass_kg, " kg", "total mass"
    )
    com_height_m: FiniteFloat | None = rover_field(
        "com_height_m", _DEFAULT_ROVER.com_height_m, " m", "centre of mass above the ground"
    )
    max_inclination_deg: FiniteFloat | None = rover_field(
        "max_inclination_deg",
        _DEFAULT_ROVER.max_inclination_deg,
        "°",
        "planner roll/pitch threshold (planner.max_inclination_deg overrides it)",
    )
    inertia_kg_m2: InertiaSpec | None = Field(
        default=None,
        description="principal inertias (absent: the default rover's "
        f"{', '.join(f'{v:g}' for v in DEFAULT_INERTIA_KG_M2)} kg·m² scaled by mass, "
        "track² and wheelbase², docs/dynamics.md)",
    )
    inertia_given: bool | None = Field(
        default=None, description="false: read inertia_kg_m2 as scaled (as an echo says)"
    )
    spin_inertia_given: bool | None = Field(
        default=None,
        description="false: read drive.spin_inertia_kg_m2 as scaled (as an echo says)",
    )
    drive: DriveOptions | None = None
    steering: SteeringOptions | None = None
    gravity_m_s2: FiniteFloat | None = rover_field(
        "gravity_m_s2", _DEFAULT_ROVER.gravity_m_s2, " m/s²", "surface gravity"
    )
    body: Literal["earth", "moon", "mars"] | None = Field(
        default=None,
        description="the body driven on, for its gravity: "
        + ", ".join(f"{k} {v:g} m/s²" for k, v in BODY_GRAVITY_M_S2.items())
        + " (absent with no gravity_m_s2: earth)",
    )
    source: str | None = Field(default=None, max_length=4000)
    footprint_length_m: FiniteFloat | None = Field(default=None, description="ignored (derived)")
    footprint_width_m: FiniteFloat | None = Field(default=None, description="ignored (derived)")
    static_wheel_load_n: FiniteFloat | None = Field(default=None, description="ignored (derived)")


class SoilSpec(BaseModel):
    """A soil described in full: the fields of a soil of ``GET /api/v1/presets``
    (docs/terramechanics.md)."""

    model_config = ConfigDict(extra="forbid")

    name: str | None = Field(default=None, min_length=1, max_length=200)
    cohesion_pa: FiniteFloat = Field(ge=0, le=1e6, description="c in Pa")
    friction_angle_deg: FiniteFloat = Field(ge=0, le=60, description="φ in degrees")
    sinkage_exponent_n: FiniteFloat = Field(gt=0, le=3, description="n")
    pressure_sinkage: PressureSinkage
    bulk_density_kg_m3: FiniteFloat = Field(gt=0, le=10_000, description="ρ in kg/m³")
    shear_modulus_x_m: FiniteFloat = Field(gt=0, le=10, description="kx in m")
    shear_modulus_y_m: FiniteFloat = Field(gt=0, le=10, description="ky in m")
    shear_modulus_x_per_rad_m: FiniteFloat | None = Field(default=None, ge=0, le=10)
    shear_modulus_y_per_rad_m: FiniteFloat | None = Field(default=None, ge=0, le=10)
    theta_m_a0: FiniteFloat | None = Field(default=None, ge=0, le=1)
    theta_m_a1: FiniteFloat | None = Field(default=None, ge=-1, le=1)
    rebound_ratio: FiniteFloat | None = Field(default=None, ge=0, le=1)
    source: str | None = Field(default=None, max_length=4000)


def _preset_or_object(value: Any) -> str:
    return "preset" if isinstance(value, str) else "object"


RoverField = Annotated[
    Annotated[
        str, Tag("preset"), Field(max_length=64, json_schema_extra={"enum": sorted(ROVER_PRESETS)})
    ]
    | Annotated[RoverSpec, Tag("object")],
    Discriminator(_preset_or_object),
]
SoilField = Annotated[
    Annotated[str, Tag("preset"), Field(max_length=64, json_schema_extra=SOIL_PRESET_SCHEMA)]
    | Annotated[SoilSpec, Tag("object")],
    Discriminator(_preset_or_object),
]


class PlanRequest(BaseModel):
    """Plan candidate paths on a stored terrain from start to goal, both given in one frame:
    ``start_m``/``goal_m`` (metres, DEM frame), ``start_map``/``goal_map`` (the DEM's
    coordinate reference system) or ``start_lonlat``/``goal_lonlat`` (degrees on the DEM's
    body); the last two need a georeferenced terrain."""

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
    start_m: Point | None = Field(
        default=None, description="start (x, y) in metres in the DEM frame"
    )
    goal_m: Point | None = Field(default=None, description="goal (x, y) in metres in the DEM frame")
    start_map: Point | None = Field(
        default=None, description="start (x, y) in the DEM's coordinate reference system"
    )
    goal_map: Point | None = Field(
        default=None, description="goal (x, y) in the DEM's coordinate reference system"
    )
    start_lonlat: LonLat | None = Field(
        default=None,
        description="start (longitude, latitude) in degrees, in the geographic CRS of the "
        "DEM's body",
    )
    goal_lonlat: LonLat | None = Field(
        default=None,
        description="goal (longitude, latitude) in degrees, in the geographic CRS of the "
        "DEM's body",
    )
    rover: RoverField = Field(
        default="default",
        description="a rover preset (GET /api/v1/presets) or a rover object (docs/dynamics.md)",
    )
    soil: SoilField | None = Field(
        default=None,
        description="a soil preset (GET /api/v1/presets) or a soil object with the fields of "
        "one (absent: lunar-regolith-simulant)",
    )
    planner: PlannerOptions | None = None
    simulation: SimulationOptions | None = Field(
        default=None,
        description="options of the dynamic simulation of each candidate",
    )
    uncertainty: UncertaintyOptions | None = Field(
        default=None, description="soil-uncertainty Monte Carlo (absent: none)"
    )
    sensitivity: SensitivityOptions | None = Field(
        default=None,
        description="global sensitivity of the energy ranking (absent: none); the result's "
        "sensitivity block follows SensitivityResult",
    )
    soil_map_id: str | None = Field(
        default=None,
        max_length=64,
        description="a soil map of the terrain (POST /api/v1/terrains/{id}/soil-maps): the "
        "planner's costs and every wheel then use the soil of the class under them",
    )


class Progress(BaseModel):
    stage: str = Field(examples=["simulating"])
    fraction: float = Field(ge=0, le=1, examples=[0.4625])
    message: str = Field(examples=["candidate A: reached"])
    candidates: dict[str, str] = Field(examples=[{"A": "reached", "B": "running"}])
    samples: dict[str, int] | None = Field(
        default=None,
        description="soil-uncertainty runs done and in all, when the plan asked for them",
        examples=[{"done": 40, "total": 200}],
    )


class AcceptedRequest(BaseModel):
    """A plan's request as it was stored: the fields of PlanRequest that were given, with
    the start and goal in the DEM frame; one given in the map or lon/lat frame is kept under
    ``endpoints_given``."""

    model_config = ConfigDict(extra="allow")

    terrain_id: str
    start_m: list[float] = Field(
        min_length=2, max_length=2, description="start (x, y) in metres in the DEM frame"
    )
    goal_m: list[float] = Field(
        min_length=2, max_length=2, description="goal (x, y) in metres in the DEM frame"
    )
    endpoints_given: dict[str, list[float]] = absent_or(
        "the start and goal as given (start_map, goal_map or start_lonlat, goal_lonlat), when "
        "they came in another frame"
    )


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
    expires_at: str | None = Field(
        None,
        description="ISO-8601 UTC time this record expires; null: it is kept until its owner "
        "deletes it (the default: ROVERPATH_PLAN_TTL_S is 0)",
    )
    updated_at: float
    version: int = Field(description="bumped on every change; the events stream's id")
    progress: Progress
    request: AcceptedRequest
    request_id: str | None = Field(
        default=None,
        description="the X-Request-ID of the request that created the plan; its jobs' log "
        "lines carry it",
    )
    error: Problem | None = None
    result: PlanResult | None = Field(
        default=None,
        description="the finished plan (PlanResult); null until it has succeeded and with "
        "result=false",
    )
    links: dict[str, str]


class OperatorPathRequest(BaseModel):
    """A path to evaluate beside the candidates: waypoints (x, y) in metres, DEM frame."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [{"name": "ridge line", "waypoints_m": [[1, 1], [4, 2.5], [7, 7]]}]
        },
    )

    name: str | None = Field(default=None, max_length=100)
    waypoints_m: list[Point] = Field(min_length=2, max_length=20_000)


class OperatorPath(BaseModel):
    """An operator path: its waypoints, its status and, once driven, its simulation block."""

    id: str = Field(examples=["op-1"])
    label: str = Field(examples=["op-1"])
    plan_id: str
    name: str | None = None
    source: Literal["operator"] = "operator"
    status: str = Field(examples=["queued", "running", "reached", "stuck", "failed"])
    waypoints_m: list[tuple[float, float]] = Field(description="as the operator gave them")
    waypoint_count: int
    path_point_count: int | None = Field(
        default=None, description="points of the densified path that is driven"
    )
    created_at: float
    expires_at: str | None = Field(
        None,
        description="ISO-8601 UTC time this record expires; null: it is kept until its owner "
        "deletes it (the default: ROVERPATH_PLAN_TTL_S is 0)",
    )
    smoothed_xyz: list[list[float]] | None = None
    length_m: float | None = None
    simulation: Simulation | None = Field(
        default=None, description="once driven: the run, as a candidate's simulation block"
    )
    uncertainty: SampleSummary | None = Field(
        default=None,
        description="when the plan asked for uncertainty: this path driven on the plan's "
        "draws (same seed and indices as the candidates'), summarised as a candidate's "
        "uncertainty block; its p_least_energy against the candidates and the other paths is "
        "in the plan's result, under result.operator_paths",
    )
    message: str | None = None
    links: dict[str, str]


class Waypoint(BaseModel):
    index: int
    x_m: float
    y_m: float
    z_m: float
    heading_deg: float = Field(description="clockwise from grid north (+y), 0–360")
    speed_m_s: float
    distance_m: float = Field(description="along the path from the start")
    x_map: float | None = Field(
        default=None, description="x in the DEM's coordinate reference system, when it has one"
    )
    y_map: float | None = Field(
        default=None, description="y in the DEM's coordinate reference system, when it has one"
    )


class PlanSummary(BaseModel):
    """A plan in the list: where it stands and what it was for, not its result."""

    id: str
    status: PlanStatus
    created_at: float
    expires_at: str | None = Field(
        None,
        description="ISO-8601 UTC time this record expires; null: it is kept until its owner "
        "deletes it (the default: ROVERPATH_PLAN_TTL_S is 0)",
    )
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
    columns: TrajectoryColumns = Field(  # type: ignore[valid-type]
        description="time series by column (t_s, x_m, y_m, ...), equal lengths"
    )


class Presets(BaseModel):
    default_rover: str
    default_soil: str
    rovers: list[ResultRover] = Field(
        description="each preset as a rover object (the request's rover fields, inertias "
        "resolved, with its footprint, static wheel load and source)"
    )
    bodies: Bodies = Field(description="the bodies a rover may name, their gravity")
    max_inclination_auto: MaxInclinationAuto = Field(
        description="how planner.max_inclination_deg 'auto' is derived"
    )
    soils: list[ResultSoil] = Field(description="each soil preset, with its source")
    soil_uncertainty: SoilUncertaintyDefaults


class Limits(BaseModel):
    max_upload_bytes: int = Field(
        description="largest DEM upload (request body of POST /terrains), bytes; larger is 413"
    )
    max_grid_cells: int = Field(description="largest DEM, rows × cols; larger is 413")
    max_json_bytes: int = Field(description="largest body of any other request, bytes")


class Health(BaseModel):
    status: Literal["ok"] = "ok"
    version: str


class RedisMemory(BaseModel):
    used_bytes: int | None = Field(default=None, description="Redis's used_memory")
    maxmemory_bytes: int | None = Field(default=None, description="its limit; 0: none")
    policy: str = Field(description="maxmemory-policy (noeviction keeps users' data)")
    warning: str | None = Field(
        default=None, description="set when Redis would evict keys or has no limit"
    )


class Ready(BaseModel):
    ready: bool
    redis: str
    workers: int
    worker_names: list[str] | None = Field(
        default=None,
        description="host names of the live workers: only for a request with a valid API key "
        "(or when the service runs without keys)",
    )
    memory: RedisMemory | None = Field(
        default=None, description="Redis's memory limit and eviction policy, when reachable"
    )
    detail: str | None = None


class UsageCounts(BaseModel):
    """Records held, by kind (orthoimages counted apart from the terrain they drape)."""

    terrains: int
    soil_maps: int
    images: int
    plans: int


class Usage(BaseModel):
    """What the caller's API key (without keys: everyone together) holds in the store."""

    used_bytes: int = Field(description="bytes held: terrains, soil maps, plans and results")
    quota_bytes: int = Field(description="ROVERPATH_STORAGE_QUOTA_BYTES; 0: no quota")
    available_bytes: int | None = Field(description="quota minus used; null without a quota")
    counts: UsageCounts
    next_expiry_at: float | None = Field(
        description="Unix time the first record held expires (if not used before); null when "
        "none expires (records are kept until deleted)"
    )
    terrain_ttl_s: int = Field(
        description="terrains expire this long after their last use; 0: kept until deleted"
    )
    plan_ttl_s: int = Field(
        description="plans expire this long after their last change; 0: kept until deleted"
    )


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
        for arg in _models_in(info.annotation):
            out.update(field_ranges(arg, f"{path}."))
    return out


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """The models a field's annotation holds, through unions and ``Annotated``."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in getattr(annotation, "__args__", ()) for m in _models_in(arg)]


#: the allowed ranges of every bounded request field, by dotted path
FIELD_RANGES: dict[str, str] = {
    **field_ranges(PlanRequest),
    **field_ranges(FractalRequest),
    "planner.max_inclination_deg": "> 0 and < 90, or auto",
}


class OrthoimageRecord(BaseModel):
    """An orthoimage beside a terrain, resampled onto the terrain's grid."""

    id: str
    terrain_id: str
    name: str | None
    rows: int
    cols: int
    coverage: float = Field(description="share of the terrain's cells the image covers")
    source: dict[str, Any] = Field(description="the file's pixels, bands, type and CRS")
    created_at: float
    expires_at: str | None = Field(
        None,
        description="ISO-8601 UTC time this image expires (with its terrain); null: it is kept "
        "until its terrain is deleted (the default: ROVERPATH_TERRAIN_TTL_S is 0)",
    )
    links: dict[str, str]
