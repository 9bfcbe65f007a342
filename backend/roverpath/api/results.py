"""The typed result of a finished plan (``Plan.result``), for the OpenAPI document.

The result is built by :func:`roverpath.pipeline.result.result_document` (the planning JSON of
:meth:`roverpath.planning.PlanningResult.to_dict`, each candidate's simulation block, the
recommendation and the comparisons of :func:`roverpath.evaluation.result.add_comparisons`),
with driven operator paths merged in by :func:`roverpath.services.plans.merged_result`. These
models describe that document field by field so that a client generator can type it; the
service does not validate stored results with them (GET /api/v1/plans/{id} answers the stored
JSON as it is), and tests/service/test_result_schema.py holds them to real results with
``extra="forbid"``, so a field the result gains without a model fails there.

Conventions: a field that is always present is required; ``X | None`` without a default is
present and may be null; :func:`absent_or` marks a field that some results leave out (a failed
run's index values, ``path_map`` without a CRS) and that is never null when present; ``X |
None`` with a default of None, one that may be left out or null. Fixed-size
tuples are lists with ``minItems``/``maxItems`` (no ``prefixItems``, which generators read
poorly). Unknown fields are allowed (``extra="allow"``): a newer service may add some.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Discriminator, Field, FiniteFloat, Tag


def _no_default(schema: dict[str, Any]) -> None:
    schema.pop("default", None)


def _is_none(value: Any) -> bool:
    return value is None


def absent_or(description: str = "", **kwargs: Any) -> Any:
    """A field a result may leave out but never sets to null: not required, and its schema
    has no null and no default. The Python attribute reads None when it was left out, and a
    model written out (a route's ``response_model``) leaves it out again."""
    if description:
        kwargs["description"] = description
    return Field(default=None, exclude_if=_is_none, json_schema_extra=_no_default, **kwargs)


def fixed_list(n: int, description: str) -> Any:
    """A list of exactly ``n`` items (a tuple in the result)."""
    return Field(min_length=n, max_length=n, description=description)


class ResultModel(BaseModel):
    """Base of the result models: unknown fields pass (module docstring)."""

    model_config = ConfigDict(extra="allow")


# --- shapes shared with the request and terrain records -------------------------------------
class TerrainSource(BaseModel):
    """The part of the file a terrain was read from (upload fields ``bbox``, ``resample_m``)."""

    bbox: list[float] | None = Field(
        min_length=4,
        max_length=4,
        description="the bbox asked for (xmin, ymin, xmax, ymax), null without one",
    )
    bbox_frame: Literal["map", "dem"] = Field(
        description="map: the DEM's CRS; dem: the DEM frame of the whole file (no CRS)"
    )
    window_rc: list[int] = fixed_list(
        4,
        "first row, first column, rows, columns of the cells read, in the file's north-up "
        "grid (row 0 its northern edge)",
    )
    resample_m: float | None = Field(description="the cell size asked for, null without one")
    resampling: Literal["average"] | None = Field(
        description="average: area-weighted mean of the valid fine cells; null: not resampled"
    )
    source_shape: list[int] = fixed_list(2, "rows, columns of the whole file")
    source_resolution_m: float = Field(description="the file's own cell size")


class BekkerLaw(BaseModel):
    model_config = ConfigDict(extra="forbid")

    form: Literal["bekker"]
    kc_n_per_m_np1: FiniteFloat = Field(ge=0, le=1e9, description="kc in N/m^(n+1)")
    kphi_n_per_m_np2: FiniteFloat = Field(ge=0, le=1e12, description="kφ in N/m^(n+2)")


class ReeceLaw(BaseModel):
    model_config = ConfigDict(extra="forbid")

    form: Literal["reece"]
    kc_prime: FiniteFloat = Field(ge=0, le=1e6, description="k′c (dimensionless)")
    kphi_prime: FiniteFloat = Field(ge=0, le=1e6, description="k′φ (dimensionless)")


#: A soil's pressure–sinkage law, by its ``form``.
PressureSinkage = Annotated[
    Annotated[BekkerLaw, Tag("bekker")] | Annotated[ReeceLaw, Tag("reece")],
    Discriminator(lambda v: v.get("form") if isinstance(v, dict) else getattr(v, "form", None)),
]


# --- sensitivity ------------------------------------------------------------------------------
class SensitivityIndices(BaseModel):
    """One parameter's indices for one output: Sobol' (S1, ST with their 95 % bootstrap
    half-widths) or Morris (μ, μ*, its 95 % half-width, σ; in the output's unit)."""

    S1: float | None = Field(default=None, description="first-order Sobol' index")
    S1_conf: float | None = Field(default=None, description="95 % half-width of S1")
    ST: float | None = Field(default=None, description="total-order Sobol' index")
    ST_conf: float | None = Field(default=None, description="95 % half-width of ST")
    mu: float | None = Field(default=None, description="Morris mean elementary effect")
    mu_star: float | None = Field(default=None, description="Morris mean |elementary effect|")
    mu_star_conf: float | None = Field(default=None, description="95 % half-width of μ*")
    sigma: float | None = Field(default=None, description="Morris std of the effects")


class SensitivityOutput(BaseModel):
    """The indices of one output of the sensitivity analysis."""

    output: Literal["energy_wh", "energy_gap_wh"] = Field(
        description="a candidate's energy, or E(second) − E(best) of the two least-energy "
        "candidates by nominal energy among those that reached"
    )
    candidate: str | None = Field(default=None, description="the candidate (energy_wh)")
    best: str | None = Field(default=None, description="the best candidate (energy_gap_wh)")
    second: str | None = Field(default=None, description="the second (energy_gap_wh)")
    ranking_swaps: int | None = Field(
        default=None, description="runs in which the gap was negative (the two swapped)"
    )
    method: Literal["sobol", "morris"]
    samples_used: int = Field(
        description="complete Sobol' blocks (D + 2 runs) or Morris trajectories (D + 1) used"
    )
    excluded_groups: int = Field(
        description="blocks or trajectories left out because one of their runs did not reach"
    )
    excluded_runs: int = Field(description="runs that did not reach (or did not run)")
    indices: dict[str, SensitivityIndices] | None = Field(
        description="parameter → indices; None with fewer than 2 complete groups"
    )
    ranking: list[str] = Field(description="the parameters by ST (Morris: μ*), largest first")
    deciding: list[str] | None = Field(
        default=None, description="energy_gap_wh: the parameters deciding the ranking"
    )
    reason: str | None = Field(default=None, description="why there are no indices")


class SensitivityParameter(BaseModel):
    """One varied parameter and its uniform interval, in its own unit."""

    name: str
    unit: str
    nominal: float
    low: float
    high: float


class SensitivityResult(BaseModel):
    """The ``sensitivity`` block of a finished plan's result."""

    samples: int
    seed: int
    method: str = Field(description="as asked (auto, sobol, morris)")
    resolved_method: Literal["sobol", "morris"]
    parameters: list[SensitivityParameter] = Field(
        description="each varied parameter: name, unit, nominal, low, high (uniform interval)"
    )
    held_fixed: list[str] = Field(description="asked for but with a zero-width interval")
    runs_per_candidate: int
    outputs: list[SensitivityOutput]
    deciding: list[str] = Field(
        description="the parameters with ST ≥ 0.1 of the gap (Morris: μ* ≥ 10 % of the "
        "largest), largest first; [] when fewer than two candidates reached nominally"
    )
    rule: str = Field(description="the intervals and the exclusion rule, in words")


# --- terrain, rover, soil ---------------------------------------------------------------------
class ResultTerrain(ResultModel):
    """The terrain planned on: its grid and, georeferenced, its map frame."""

    rows: int
    cols: int
    resolution_m: float
    size_m: list[float] = fixed_list(2, "extent (x, y) in metres")
    z_min_m: float
    z_max_m: float
    nodata_cells: int
    source_format: str
    origin_m: list[float] = fixed_list(
        2, "map coordinates of the lower-left cell centre (DEM frame origin)"
    )
    georeferenced: bool
    source: TerrainSource | None = Field(
        description="which window and cell size of the file; null when the whole file was "
        "read at its own resolution"
    )
    crs: str | None = Field(description="the DEM's CRS as WKT; null without one")
    transform: list[float] | None = Field(
        min_length=6,
        max_length=6,
        description="the north-up affine in GDAL order (x0, dx, 0, y0, 0, −dy); null without a CRS",
    )


class InertiaKgM2(ResultModel):
    """Principal inertias of the chassis about its centre of mass, kg·m² (body frame)."""

    xx: float = Field(description="roll axis")
    yy: float = Field(description="pitch axis")
    zz: float = Field(description="yaw axis")


class ResultDrive(ResultModel):
    """Each wheel's drive motor and gearhead."""

    torque_constant_nm_a: float
    winding_resistance_ohm: float
    gear_ratio: float
    gear_efficiency: float
    torque_limit_nm: float
    idle_power_w: float
    spin_inertia_kg_m2: float


class ResultSteering(ResultModel):
    """Each wheel's steering joint."""

    rate_limit_deg_s: float
    angle_limit_deg: float


class ResultRover(ResultModel):
    """The rover the plan ran (a request's rover fields, resolved), with its derived
    footprint and static wheel load."""

    name: str
    wheel_radius_m: float
    wheel_width_m: float
    wheelbase_m: float
    track_m: float
    mass_kg: float
    com_height_m: float
    max_inclination_deg: float
    inertia_kg_m2: InertiaKgM2
    inertia_given: bool = Field(description="false: the inertias were scaled from the default")
    drive: ResultDrive
    spin_inertia_given: bool = Field(description="false: the spin inertia was scaled")
    steering: ResultSteering
    gravity_m_s2: float
    body: Literal["earth", "moon", "mars"] | None = Field(
        description="the body driven on; null with a gravity given directly"
    )
    source: str
    footprint_length_m: float
    footprint_width_m: float
    static_wheel_load_n: float


class ResultSoil(ResultModel):
    """The whole soil the runs used (the fields of a soil of GET /api/v1/presets)."""

    name: str
    cohesion_pa: float
    friction_angle_deg: float
    sinkage_exponent_n: float
    pressure_sinkage: PressureSinkage
    bulk_density_kg_m3: float
    shear_modulus_x_m: float
    shear_modulus_x_per_rad_m: float
    shear_modulus_y_m: float
    shear_modulus_y_per_rad_m: float
    theta_m_a0: float
    theta_m_a1: float
    rebound_ratio: float
    source: str


# --- planner ----------------------------------------------------------------------------------
class Normalisation(ResultModel):
    """The divisors that make each feature sum dimensionless (the planner's normalisation)."""

    roughness: float
    roll: float
    pitch: float
    length: float


class MaxInclination(ResultModel):
    """How the planner's roll/pitch threshold was set: ``given`` (the rover's or the
    request's) or ``auto`` (the rover-on-soil climb limit, with how it was derived)."""

    mode: Literal["given", "auto"]
    max_inclination_deg: float
    limited_by: Literal["climbing slip", "static stability"] = absent_or("auto only")
    climb_slope_deg: float | None = Field(
        default=None,
        description="auto only: the slope where the climbing slip reaches slip_limit; null "
        "when the wheel still climbs at the stability limit",
    )
    slip_limit: float = absent_or("auto only")
    stability_limit_deg: float = absent_or("auto only")
    roll_stability_deg: float = absent_or("auto only")
    pitch_stability_deg: float = absent_or("auto only")
    wheel_load_n: float = absent_or("auto only")
    gravity_m_s2: float = absent_or("auto only")
    soil: str = absent_or("auto only: the soil it was derived on (on a soil map, the weakest)")
    soils: dict[str, float] = absent_or(
        "auto on a soil map: each soil some cell uses → its own limit, degrees; the lowest "
        "applies to the whole map"
    )
    rule: str = absent_or("auto only: the rule, in words")


class SoilCostEntry(ResultModel):
    """One soil's flat-ground steady state for the rover and its planning effort factor
    (null values: the rover cannot drive on it)."""

    soil: str
    passable: bool
    reason: str | None
    self_propelled_slip: float | None
    sinkage_m: float | None
    wheel_torque_nm: float | None
    wheel_work_j_per_m: float | None
    energy_j_per_m: float | None
    factor: float | None = Field(description="energy per metre over the default soil's")


class SoilMapSummary(ResultModel):
    """A soil map's grid, legend, class counts and the area share of each soil."""

    rows: int
    cols: int
    resolution_m: float
    legend: dict[str, str] = Field(description="class id → soil preset")
    class_counts: dict[str, int]
    soil_fractions: dict[str, float]


class PlannerSoilMap(SoilMapSummary):
    """The soil map the planner costed, with each soil's cost."""

    costs: dict[str, SoilCostEntry] = Field(description="soil preset → its cost")


class ResultPlanner(ResultModel):
    """The planner's settings and what it did (the sweep of the criteria weights)."""

    w_b: float
    w_l_min: float
    w_l_max: float
    w_l_step: float
    inclination_total: float
    roll_share: float
    similarity_m: float
    max_candidates: int
    normalisation: Normalisation | dict[str, float] = Field(
        description="empty when no search ran (a hierarchical plan without a path)"
    )
    dijkstra_runs: int
    sweep_points: int
    mode_requested: Literal["exact", "hierarchical", "auto"]
    mode: Literal["exact", "hierarchical"] = Field(description="the planner that ran")
    fallback: str | None = Field(
        default=None,
        description="a hierarchical request: why it fell back to exact (or planned nothing); "
        "null or absent: it did not",
    )
    coarse_factor: int = absent_or("hierarchical: fine cells per coarse cell side")
    coarse_shape: list[int] = absent_or("hierarchical: rows, columns of the coarse level")
    coarse_resolution_m: float = absent_or("hierarchical")
    corridor_radius_cells: int = absent_or("hierarchical")
    corridor_tiles: int = absent_or("hierarchical")
    corridor_cells: int = absent_or("hierarchical")
    coarse_paths: int = absent_or("hierarchical: distinct paths of the coarse sweep")
    coarse_dijkstra_runs: int = absent_or("hierarchical: Dijkstra runs of the coarse sweep")
    corridor_around: Literal["every coarse path", "the coarse candidates"] = absent_or(
        "hierarchical: what the fine corridor surrounds (the candidates when every path's "
        "corridor is over budget)"
    )
    normalisation_of: Literal["map", "corridor"] = absent_or(
        "hierarchical: whose maxima normalise the fine costs (Eq. 4)"
    )
    paths_along_corridor_edge: int = absent_or(
        "hierarchical: fine sweep paths along the corridor's edge after the last widening"
    )
    widened: int = absent_or("hierarchical: times the corridor was widened")
    dropped: list[str] = absent_or("hierarchical: coarse candidates without a fine path")
    soil: PlannerSoilMap = absent_or("with a soil map")
    max_inclination_deg_used: float = Field(description="the roll/pitch threshold used")
    max_inclination: MaxInclination


class Endpoint(ResultModel):
    """The start or goal: as asked, its cell, and the cell centre it snapped to."""

    requested_m: list[float] = fixed_list(2, "(x, y) asked, metres, DEM frame")
    node: list[int] = fixed_list(2, "(row, col) of its cell")
    snapped_m: list[float] = fixed_list(3, "(x, y, z) of the cell centre, metres, DEM frame")


class SweepPoint(ResultModel):
    """One weight set of the sweep and the path it found."""

    w_b: float
    w_l: float
    w_roll: float
    w_pitch: float
    path_id: int


class SweepPath(ResultModel):
    """One distinct path of the sweep."""

    path_id: int
    candidate: str | None = Field(description="the candidate it is grouped into")
    w_l_min: float
    w_l_max: float
    length_m: float
    nodes: list[list[int]] = Field(description="(row, col) cells, start to goal")


class NoPath(ResultModel):
    """Why the plan has no candidate path."""

    reason: str = Field(description="a sentence")
    start_region_cells: int = absent_or("cells reachable from the start")
    traversable_cells: int = absent_or("cells under the inclination limit")
    start_region_bbox_rc: list[int] = absent_or(
        "first row, first column, last row, last column of the start's region",
        min_length=4,
        max_length=4,
    )


# --- candidates and their runs ----------------------------------------------------------------
class CandidateWeights(ResultModel):
    """The ranges of the criteria weights whose paths this candidate stands for."""

    w_b: float
    w_l_min: float
    w_l_max: float
    w_roll_min: float
    w_roll_max: float
    w_pitch_min: float
    w_pitch_max: float


class TerrainIndex(ResultModel):
    """The terrain along the planned path (the paper's planning-stage index)."""

    max_roughness_m: float
    mean_roughness_m: float
    max_roll_deg: float
    max_pitch_deg: float


class RunEvent(ResultModel):
    """How and where a run ended."""

    type: Literal["reached", "stuck", "rollover", "deviated", "timeout"]
    t_s: float = Field(description="driving time at the event")
    x_m: float
    y_m: float
    z_m: float
    progress_m: float = Field(description="distance along the path")
    path_length_m: float
    cross_track_m: float = Field(description="+ left of the path")
    closest_goal_m: float | None = Field(description="closest approach to the goal")
    detail: str = Field(description="the rule that ended the run, in words")


class Simulation(ResultModel):
    """One path's run: its outcome and dynamic mobility index (the paper's Table 2), or, for
    a run that failed, ``status: failed`` and a ``message`` saying why."""

    status: Literal["reached", "stuck", "rollover", "deviated", "timeout", "failed"]
    message: str = absent_or("why the run failed")
    max_roll_deg: float = absent_or()
    max_pitch_deg: float = absent_or()
    max_slip_ratio: float = absent_or()
    max_slip_angle_deg: float = absent_or()
    elapsed_s: float = absent_or()
    energy_wh: float = absent_or()
    mean_power_w: float = absent_or()
    length_travelled_m: float = absent_or()
    max_cross_track_m: float = absent_or()
    raw_max_slip_ratio: float = absent_or("before the index's filter")
    raw_max_slip_angle_deg: float = absent_or("before the index's filter")
    event: RunEvent = absent_or()
    samples: int = absent_or("recorded time-series rows")
    sample_rate_hz: float = absent_or()


class Stats(ResultModel):
    """Mean, sample std and percentiles of one quantity over the runs that reached."""

    mean: float
    std: float
    min: float
    p10: float
    p50: float
    p90: float
    max: float


class EnergyStats(Stats):
    """:class:`Stats` of the energy, Wh; with an ``energy_percentile`` other than 10, 50 or
    90 also ``p<N>``, that percentile."""

    model_config = ConfigDict(extra="allow")
    __pydantic_extra__: dict[str, float] = Field(init=False)


class SampleSummary(ResultModel):
    """One path driven on the soil and model draws (docs/uncertainty.md): its outcomes and
    the statistics of the runs that reached (an operator path's record carries this)."""

    samples: int
    reached: int
    success_probability: float
    success_probability_95: list[float] = fixed_list(2, "Wilson 95 % interval")
    outcomes: dict[str, int] = Field(description="outcome → runs")
    energy_wh: EnergyStats | None = Field(description="null when no run reached")
    elapsed_s: Stats | None
    max_slip_ratio: Stats | None


class PathUncertainty(SampleSummary):
    """:class:`SampleSummary`, and how often the path used the least energy."""

    p_least_energy: float = Field(
        description="share of the draws in which it used the least energy of the paths that "
        "reached (ties to the first listed: candidates in order, then operator paths)"
    )
    least_energy_draws: int


class Candidate(ResultModel):
    """A candidate path: its weights, geometry, planning index and simulation."""

    label: str
    path_ids: list[int]
    representative_path_id: int
    weights: CandidateWeights
    nodes: list[list[int]] = Field(description="(row, col) cells, start to goal")
    path_xyz: list[list[float]] = Field(description="(x, y, z) of each cell, metres, DEM frame")
    path_map: list[list[float]] = absent_or("path_xyz in the DEM's CRS (georeferenced only)")
    smoothed_xyz: list[list[float]] = Field(description="the path driven, metres, DEM frame")
    length_m: float
    planning_cost: float
    planning_cost_w_l: float
    terrain_index: TerrainIndex
    simulation: Simulation
    pareto_optimal: bool
    uncertainty: PathUncertainty = absent_or("with uncertainty")


class ResultOperatorPath(ResultModel):
    """A driven operator path, beside the candidates; the same shape from the service and
    from ``roverpath plan --path`` (:func:`roverpath.pipeline.result.operator_path_entry`).
    The service's path record has its waypoints."""

    label: str
    name: str | None = Field(
        description="the name it was given, or its file's name (`plan --path`); null: none"
    )
    source: Literal["operator"]
    status: str = Field(description="the run's outcome, as its simulation's status")
    smoothed_xyz: list[list[float]] = Field(description="the path driven, metres, DEM frame")
    path_map: list[list[float]] = absent_or("smoothed_xyz in the DEM's CRS (georeferenced only)")
    length_m: float | None
    simulation: Simulation
    pareto_optimal: bool
    uncertainty: PathUncertainty = absent_or("with uncertainty")


# --- comparisons ------------------------------------------------------------------------------
class ParetoObjectives(ResultModel):
    energy_wh: float
    elapsed_s: float
    max_tilt_deg: float
    max_slip_ratio: float


class Pareto(ResultModel):
    """The Pareto view of the runs that reached (docs/comparison.md)."""

    objectives: list[str]
    sense: Literal["minimise"]
    front: list[str] = Field(description="the non-dominated labels")
    dominated_by: dict[str, list[str]] = Field(description="label → the labels dominating it")
    not_eligible: dict[str, str] = Field(description="label → why it is left out")
    values: dict[str, ParetoObjectives] = Field(description="label → its objectives")
    operator_paths: list[str] = absent_or("the operator paths in the view")


class Spread(ResultModel):
    distribution: Literal["normal", "lognormal"]
    std: float = Field(description="in the parameter's unit (lognormal: of its logarithm)")


class SpreadAsked(ResultModel):
    """A spread as the request gave it (``{"std": 0}`` holds the parameter)."""

    distribution: Literal["normal", "lognormal"] = absent_or()
    std: float = absent_or()


class Distribution(ResultModel):
    """The distribution the draws came from: the soil's and the model's spreads."""

    soil: str
    spreads: dict[str, Spread] = Field(description="parameter → its spread")
    independent: bool


class ResultUncertainty(ResultModel):
    """The Monte Carlo settings, the draws' distribution and the risk-aware recommendation."""

    samples: int
    seed: int
    min_success_probability: float
    energy_percentile: int
    spreads: dict[str, SpreadAsked | None] = absent_or("the request's spreads, when it gave some")
    distribution: Distribution
    recommended: str | None
    recommendation: str
    recommendation_stability: float | None = Field(
        description="share of the draws in which the deterministic recommendation used the "
        "least energy of the candidates; null without one"
    )
    recommendation_stability_explanation: str
    any_reached_draws: int


# --- simulation settings ----------------------------------------------------------------------
class MotorSettings(ResultModel):
    torque_constant_nm_a: float
    winding_resistance_ohm: float
    gear_ratio: float
    gear_efficiency: float
    supply_voltage_v: float
    idle_power_w: float


class BodySettings(ResultModel):
    inertia_xx_kg_m2: float
    inertia_yy_kg_m2: float
    inertia_zz_kg_m2: float
    gravity_m_s2: float


class DriveSettings(ResultModel):
    spin_inertia_kg_m2: float
    kp_nm_s_rad: float
    ki_nm_rad: float
    torque_limit_nm: float
    motor: MotorSettings


class SteeringSettings(ResultModel):
    gain_1_s: float
    rate_limit_rad_s: float
    angle_limit_rad: float
    inertia_kg_m2: float
    scrub_rate_rad_s: float
    motor: MotorSettings


class ContactSettings(ResultModel):
    normal_damping_n_s_m: float
    low_speed_m_s: float
    stiction_n_s_m: float
    gauss_points: int
    jacobian_every: int
    slip_step: float
    slip_angle_step_rad: float
    wheel_model: Literal["table", "direct"] = Field(
        description="table: the wheel model's forces read from a table filled as the run "
        "needs them; direct: integrated at every step (the reference)"
    )


class FollowerSettings(ResultModel):
    speed_m_s: float
    lookahead_m: float
    max_curvature_1_m: float
    speed_kp: float
    speed_ki_1_s: float
    ramp_s: float
    control_period_s: float


class OutcomeSettings(ResultModel):
    goal_tolerance_m: float
    arrival_radius_m: float
    arrival_rise_m: float
    stability_fraction: float
    max_cross_track_m: float
    stuck_window_s: float
    stuck_progress_m: float
    timeout_factor: float
    timeout_margin_s: float


class SimSettings(ResultModel):
    dt_s: float
    output_hz: float
    settle_s: float
    initial_sinkage_m: float | None
    index_delay_s: float
    index_filter_s: float
    loaded_fraction: float
    max_drive_s: float | None


class SimulationSettings(ResultModel):
    """The soil and the dynamics every run used (roverpath.dynamics.params)."""

    soil: str = Field(description="the soil preset or object's name")
    body: BodySettings
    drive: DriveSettings
    steering: SteeringSettings
    contact: ContactSettings
    follower: FollowerSettings
    outcome: OutcomeSettings
    sim: SimSettings
    soil_map: SoilMapSummary = absent_or(
        "roverpath plan --soil-map: each wheel drove on the map's soil (soil is the default)"
    )


# --- the result -------------------------------------------------------------------------------
class PlanResult(ResultModel):
    """A finished plan: the terrain, rover, soil and planner, the sweep, the candidates (each
    with its simulation), the recommendation and the comparisons; ``no_path`` says why there
    are no candidates when there are none."""

    terrain: ResultTerrain
    rover: ResultRover
    planner: ResultPlanner
    start: Endpoint
    goal: Endpoint
    sweep: list[SweepPoint]
    paths: list[SweepPath]
    candidates: list[Candidate]
    no_path: NoPath | None
    soil: ResultSoil
    simulation_settings: SimulationSettings
    recommended: str | None = Field(description="the recommended candidate's label")
    recommendation: str = Field(description="why, in a sentence")
    pareto: Pareto
    uncertainty: ResultUncertainty = absent_or(
        "when the plan asked for uncertainty: its settings, the draws' distribution, the "
        "risk-aware recommendation and recommendation_stability"
    )
    sensitivity: SensitivityResult = absent_or("when the plan asked for a sensitivity analysis")
    operator_paths: list[ResultOperatorPath] = absent_or(
        "once operator paths were driven: each with its simulation, pareto_optimal and, with "
        "uncertainty, its uncertainty block (p_least_energy against the candidates too)"
    )
