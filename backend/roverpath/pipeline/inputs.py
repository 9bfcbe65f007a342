"""A plan request (the JSON the API stores) turned into the stages' typed inputs, once.

The API reads a request here before it stores anything, the workers read the stored request
here again, and the CLI takes its option defaults and help from the same table: one reading of
a request and one list of the planner options, their defaults and their bounds
(:data:`PLANNER_OPTIONS`), for all three. The sweep's defaults themselves are
:class:`~roverpath.planning.sweep.SweepSpec`'s (the paper's sweep, docs/planning.md).

A request gives its start and goal in exactly one frame (:data:`ENDPOINT_FRAMES`): the DEM
frame (``start_m``), the DEM's map frame (``start_map``) or longitude/latitude on the DEM's body
(``start_lonlat``). :func:`dem_frame_request` turns one into the DEM frame with the terrain
(:mod:`roverpath.terrain.frames` converts), before it is stored or planned; the stored request
keeps what was given under ``endpoints_given``.

Also here: the simulation options a request may set (:data:`SIMULATION_OPTIONS`) and the
dynamics they give (:func:`simulation_params`), and a candidate's path as the planning JSON
holds it (:func:`candidate_path`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from roverpath.dynamics import DynamicsParams
from roverpath.errors import InputError, PlacementError
from roverpath.evaluation.draws import run_distribution_from_dict
from roverpath.evaluation.model_parameters import nominal_values
from roverpath.evaluation.sensitivity import SensitivitySpec, design_size
from roverpath.evaluation.uncertainty import UncertaintySpec
from roverpath.planning import PlannerSpec, SweepSpec
from roverpath.planning.planner import DEFAULT_MAX_CANDIDATES, MAX_CANDIDATES_LIMIT, cell_of_point
from roverpath.planning.sweep import DEFAULT_SWEEP
from roverpath.rover import Rover, resolve_rover
from roverpath.terrain import Terrain
from roverpath.terrain.frames import dem_xy_of_lonlat, dem_xy_of_map, require_crs
from roverpath.terramechanics.climb import (
    DEFAULT_SLIP_LIMIT,
    ClimbLimit,
    climb_limit,
    climb_limit_on_soils,
)
from roverpath.terramechanics.soil import SoilParams, resolve_soil

SWEEP_FIELDS = ("w_b", "w_l_min", "w_l_max", "w_l_step", "inclination_total", "roll_share")


@dataclass(frozen=True)
class PlannerOption:
    """One planner option of a request (``planner.<name>``) and of ``roverpath plan``.

    ``default`` is what applies when it is not given (None: derived, ``default_text`` says
    from what); ``ge``/``gt``/``le``/``lt`` are the bounds the API's schema enforces."""

    help: str
    default: float | None = None
    default_text: str | None = None
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None

    @property
    def shown_default(self) -> str:
        """The default as help texts print it: ``0.25``, ``0``, ``the rover's width``."""
        return self.default_text if self.default_text is not None else f"{self.default:g}"

    def described(self) -> str:
        """``help (default)``: the schema's description and the CLI's help."""
        return f"{self.help} ({self.shown_default})"


#: Every planner option with its default and bounds: the API schema, the CLI and
#: :func:`planning_inputs` all read them here.
PLANNER_OPTIONS: dict[str, PlannerOption] = {
    "w_b": PlannerOption("roughness weight W_B", DEFAULT_SWEEP.w_b, ge=0, le=100),
    "w_l_min": PlannerOption("sweep start of W_L", DEFAULT_SWEEP.w_l_min, ge=0, le=100),
    "w_l_max": PlannerOption("sweep end of W_L", DEFAULT_SWEEP.w_l_max, ge=0, le=100),
    "w_l_step": PlannerOption("sweep step of W_L", DEFAULT_SWEEP.w_l_step, ge=1e-4, le=100),
    "inclination_total": PlannerOption(
        "W_L + W_roll + W_pitch along the sweep", DEFAULT_SWEEP.inclination_total, ge=0, le=100
    ),
    "roll_share": PlannerOption(
        "W_roll / (W_roll + W_pitch)", DEFAULT_SWEEP.roll_share, ge=0, le=1
    ),
    "similarity_m": PlannerOption(
        "grouping distance in metres", default_text="the rover's width", gt=0, le=1000
    ),
    "max_candidates": PlannerOption(
        "candidate cap", DEFAULT_MAX_CANDIDATES, ge=1, le=MAX_CANDIDATES_LIMIT
    ),
    "max_inclination_deg": PlannerOption(
        "roll/pitch threshold in degrees, or auto: the slope where the wheel's steady-state "
        f"climbing slip on the request's soil (with a soil map: on the weakest soil the map "
        f"uses) reaches {DEFAULT_SLIP_LIMIT:g}, capped by the rover's static stability angles "
        "(docs/planning.md)",
        default_text=f"the rover's, {Rover().max_inclination_deg:g} for the default rover",
        gt=0,
        lt=90,
    ),
}

#: The word ``planner.max_inclination_deg`` (and ``--max-inclination-deg``) takes for the
#: derived threshold (:func:`roverpath.terramechanics.climb.climb_limit`).
AUTO = "auto"


@dataclass(frozen=True)
class PlanningInputs:
    """What a request asks for, typed: the planner's and the simulation's inputs."""

    start_m: tuple[float, float]
    goal_m: tuple[float, float]
    rover: Rover
    rover_name: str
    soil_name: str
    spec: PlannerSpec
    simulation_options: dict[str, Any]
    uncertainty: UncertaintySpec | None = None
    soil_map_id: str | None = None
    soil: SoilParams = field(default_factory=lambda: resolve_soil(None))
    #: how ``planner.max_inclination_deg: auto`` was derived (None: a number or the rover's,
    #: or an ``auto`` one still to be derived on the soil map: :attr:`inclination_auto`)
    climb: ClimbLimit | None = None
    #: ``planner.max_inclination_deg`` was ``auto``: with a soil map it is derived on the
    #: map's soils (:meth:`on_soils`), never on the request's soil
    inclination_auto: bool = False
    #: whether the request named a preset (True) or gave an object
    rover_by_name: bool = True
    soil_by_name: bool = True

    @property
    def rover_ref(self) -> str | Rover:
        """What a job hands a stage as the rover: the preset's name when the request named
        one (the simulation does not read the planner's threshold), else the rover itself."""
        return self.rover_name if self.rover_by_name else self.rover

    @property
    def soil_ref(self) -> str | SoilParams:
        """What a job hands a stage as the soil: the preset's name, or the soil itself."""
        return self.soil_name if self.soil_by_name else self.soil

    def on_soils(self, soils_in_use: tuple[str, ...] | list[str]) -> PlanningInputs:
        """The inputs with an ``auto`` threshold derived on the soils a soil map's cells use
        (:attr:`~roverpath.terrain.soil_map.SoilMap.soils_in_use`, or a stored soil map's
        names): the weakest soil's (:func:`climb_limit_on_soils`); unchanged without
        ``auto``. InputError as :func:`climb_limit` gives for a soil the wheel cannot drive."""
        if not self.inclination_auto or not soils_in_use:
            return self
        rover, climb = resolve_max_inclination(
            self.rover, self.soil, AUTO, soils_in_use=soils_in_use
        )
        return replace(self, rover=rover, climb=climb)

    def max_inclination_dict(self) -> dict[str, Any]:
        """The threshold the planner used and where it came from (the result's
        ``planner.max_inclination``)."""
        return max_inclination_dict(self.rover, self.climb)

    #: the sensitivity analysis asked for (docs/uncertainty.md, "Sensitivity")
    sensitivity: SensitivitySpec | None = None
    #: The rows of the sensitivity design (runs per candidate; 0 without a sensitivity).
    sensitivity_runs: int = 0

    @property
    def samples(self) -> int:
        """Soil-uncertainty samples per candidate (0: none asked for)."""
        return self.uncertainty.samples if self.uncertainty is not None else 0

    def dynamics_params(self) -> DynamicsParams:
        """The dynamics of the request's rover with its simulation options applied."""
        return simulation_params(self.rover, self.simulation_options)


def max_inclination_dict(rover: Rover, climb: ClimbLimit | None) -> dict[str, Any]:
    """``{"max_inclination_deg", "mode", ...}``: the planner's threshold and how it was set."""
    if climb is not None:
        return climb.to_dict()
    return {"mode": "given", "max_inclination_deg": rover.max_inclination_deg}


def resolve_max_inclination(
    rover: Rover,
    soil: SoilParams,
    value: float | str | None,
    *,
    soils_in_use: tuple[str, ...] | list[str] | None = None,
) -> tuple[Rover, ClimbLimit | None]:
    """``rover`` with the planner threshold ``value`` (degrees, ``"auto"`` or None: the
    rover's own), and the derivation of an ``auto`` one: on ``soil``, or, given the soil
    presets a soil map's cells use (``soils_in_use``), on the weakest of them."""
    if value is None:
        return rover, None
    if isinstance(value, str):
        if value != AUTO:
            raise InputError(
                f"planner.max_inclination_deg must be a number of degrees or {AUTO!r}, got "
                f"{value!r}.",
                field="planner.max_inclination_deg",
            )
        if soils_in_use:
            climb = climb_limit_on_soils(rover, [resolve_soil(n) for n in soils_in_use])
        else:
            climb = climb_limit(rover, soil)
        return rover.with_overrides(max_inclination_deg=climb.max_inclination_deg), climb
    return rover.with_overrides(max_inclination_deg=float(value)), None


def _name_of(value: Any, resolved_name: str) -> str:
    return value if isinstance(value, str) else resolved_name


def planning_inputs(request: dict[str, Any]) -> PlanningInputs:
    """Rover, soil and planner settings of a request; InputError names what is wrong.

    ``rover`` and ``soil`` are each a preset name or an object (:meth:`Rover.from_dict`,
    :meth:`SoilParams.from_dict`); ``planner.max_inclination_deg`` a number or ``"auto"``."""
    rover = resolve_rover(request.get("rover") or None)
    rover_name = _name_of(request.get("rover") or "default", rover.name)
    soil = resolve_soil(request.get("soil") or None)
    soil_name = _name_of(request.get("soil") or soil.name, soil.name)
    planner: dict[str, Any] = dict(request.get("planner") or {})
    max_inclination = planner.pop("max_inclination_deg", None)
    mode = planner.pop("mode", None)  # planner.mode: exact | hierarchical | auto
    inclination_auto = max_inclination == AUTO
    if inclination_auto and request.get("soil_map_id") is not None:
        climb = None  # derived on the map's soils once they are known (PlanningInputs.on_soils)
    else:
        rover, climb = resolve_max_inclination(rover, soil, max_inclination)
    sweep = SweepSpec(**{k: planner[k] for k in SWEEP_FIELDS if planner.get(k) is not None})
    extra = set(planner) - set(PLANNER_OPTIONS)
    if extra:
        raise InputError(
            f"unknown planner option(s) {', '.join(sorted(extra))}; known: "
            f"{', '.join(PLANNER_OPTIONS)}.",
            field="planner",
        )
    spec = PlannerSpec(
        sweep=sweep,
        similarity_m=planner.get("similarity_m"),
        max_candidates=int(planner.get("max_candidates") or DEFAULT_MAX_CANDIDATES),
        mode=str(mode) if mode is not None else "auto",
    )
    uncertainty = None
    if request.get("uncertainty") is not None:
        uncertainty = UncertaintySpec.from_dict(dict(request["uncertainty"]))
        run_distribution_from_dict(soil, uncertainty.spreads)  # refuse bad spreads now
    sensitivity, sensitivity_runs = _sensitivity(request, rover, soil)
    if endpoint_frame(request) != "dem":
        raise InputError(
            "the start and goal are not in the DEM frame; convert the request with "
            "dem_frame_request(request, terrain) first.",
            field=", ".join(endpoint_fields(request)),
        )
    start = request["start_m"]
    goal = request["goal_m"]
    return PlanningInputs(
        start_m=(float(start[0]), float(start[1])),
        goal_m=(float(goal[0]), float(goal[1])),
        rover=rover,
        rover_name=rover_name,
        soil_name=soil_name,
        spec=spec,
        simulation_options=dict(request.get("simulation") or {}),
        uncertainty=uncertainty,
        soil_map_id=request.get("soil_map_id"),
        soil=soil,
        climb=climb,
        inclination_auto=inclination_auto,
        rover_by_name=not isinstance(request.get("rover"), Mapping),
        soil_by_name=not isinstance(request.get("soil"), Mapping),
        sensitivity=sensitivity,
        sensitivity_runs=sensitivity_runs,
    )


def _sensitivity(
    request: dict[str, Any], rover: Rover, soil: SoilParams
) -> tuple[SensitivitySpec | None, int]:
    """The request's sensitivity analysis and its design's rows per candidate (its intervals
    checked here, so a bad one is refused before anything is stored)."""
    if request.get("sensitivity") is None:
        return None, 0
    spec = SensitivitySpec.from_dict(request["sensitivity"])
    if request.get("soil_map_id") is not None:
        raise InputError(
            "a sensitivity analysis varies one soil; it cannot be combined with a soil map "
            "(soil_map_id) yet.",
            field="sensitivity",
        )
    params = simulation_params(rover, dict(request.get("simulation") or {}))
    return spec, design_size(spec, nominal_values(soil, params))


#: The frames a request may give its start and goal in: frame → (start field, goal field).
ENDPOINT_FRAMES: dict[str, tuple[str, str]] = {
    "dem": ("start_m", "goal_m"),
    "map": ("start_map", "goal_map"),
    "lonlat": ("start_lonlat", "goal_lonlat"),
}

_FRAME_WORDS = {
    "dem": "metres in the DEM frame",
    "map": "x, y in the DEM's coordinate reference system",
    "lonlat": "longitude, latitude in degrees",
}


def endpoint_fields(request: dict[str, Any]) -> list[str]:
    """The start/goal fields a request sets, in :data:`ENDPOINT_FRAMES` order."""
    return [n for pair in ENDPOINT_FRAMES.values() for n in pair if request.get(n) is not None]


def endpoint_frame(request: dict[str, Any]) -> str:
    """The one frame (``dem``, ``map`` or ``lonlat``) of a request's start and goal;
    InputError, naming the fields, when none, two frames or only one of a pair is given."""
    fields = endpoint_fields(request)
    frames = [f for f, pair in ENDPOINT_FRAMES.items() if set(pair) & set(fields)]
    if not frames:
        raise InputError(
            "give the start and goal in one frame: start_m and goal_m (metres, DEM frame), "
            "start_map and goal_map (the DEM's coordinate reference system) or start_lonlat "
            "and goal_lonlat (degrees).",
            field="start_m, goal_m",
        )
    if len(frames) > 1:
        raise InputError(
            f"the start and goal are given in more than one frame ({', '.join(fields)}); give "
            "exactly one pair: start_m/goal_m, start_map/goal_map or start_lonlat/goal_lonlat.",
            field=", ".join(fields),
        )
    frame = frames[0]
    missing = [n for n in ENDPOINT_FRAMES[frame] if n not in fields]
    if missing:
        raise InputError(
            f"{missing[0]} is missing: give the start and goal in the same frame "
            f"({_FRAME_WORDS[frame]}).",
            field=missing[0],
        )
    return frame


def _pair(value: Any, name: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be two numbers, got {value!r}.", field=name) from None
    return (a, b)


def dem_frame_request(request: dict[str, Any], terrain: Terrain) -> dict[str, Any]:
    """``request`` with its start and goal as ``start_m``/``goal_m`` in the DEM frame.

    A request already in the DEM frame comes back unchanged. One in the map or lon/lat frame
    is converted on ``terrain`` (:mod:`roverpath.terrain.frames`); what it gave is kept under
    ``endpoints_given``. InputError (PlacementError for a point off the map or on nodata)
    names the field: mixed or missing frames, a map or lon/lat point on a terrain without a
    coordinate reference system, a point that is not on the map."""
    frame = endpoint_frame(request)
    if frame == "dem":
        return request
    out = {k: v for k, v in request.items() if k not in ENDPOINT_FIELD_NAMES}
    given: dict[str, list[float]] = {}
    for which, name in zip(("start", "goal"), ENDPOINT_FRAMES[frame], strict=True):
        a, b = _pair(request[name], name)
        given[name] = [a, b]
        require_crs(terrain, name)
        xy_m = (
            dem_xy_of_map(terrain, a, b)
            if frame == "map"
            else dem_xy_of_lonlat(terrain, a, b, field=name)
        )
        try:
            cell_of_point(terrain, xy_m, which)
        except PlacementError as exc:
            raise PlacementError(
                f"{exc} It was given as {name} {a:.10g}, {b:.10g} ({_FRAME_WORDS[frame]}).",
                field=name,
            ) from None
        out[f"{which}_m"] = [xy_m[0], xy_m[1]]
    out["endpoints_given"] = given
    return out


ENDPOINT_FIELD_NAMES = frozenset(n for pair in ENDPOINT_FRAMES.values() for n in pair)


#: Options :func:`simulation_params` accepts, with the parameter each sets.
SIMULATION_OPTIONS = {
    "dt_s": "sim.dt_s",
    "output_hz": "sim.output_hz",
    "speed_m_s": "follower.speed_m_s",
    "max_drive_s": "sim.max_drive_s",
    "wheel_model": "contact.wheel_model",
}
#: The options among them that take a word, not a number.
WORD_OPTIONS = frozenset({"wheel_model"})


def simulation_params(rover: Rover, options: dict[str, Any] | None = None) -> DynamicsParams:
    """The dynamics of ``rover`` (:meth:`DynamicsParams.for_rover`: every field of the rover
    reaches the simulation) with the allowed ``options`` applied."""
    params = DynamicsParams.for_rover(rover)
    options = dict(options or {})
    unknown = sorted(set(options) - set(SIMULATION_OPTIONS))
    if unknown:
        known = ", ".join(sorted(SIMULATION_OPTIONS))
        raise InputError(
            f"unknown simulation option(s) {', '.join(unknown)}; known: {known}.",
            field="simulation",
        )
    for key, value in options.items():
        if value is None:
            continue
        if key in WORD_OPTIONS:
            if not isinstance(value, str):
                raise InputError(f"simulation option {key} must be a word, got {value!r}.")
        elif isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(f"simulation option {key} must be a number, got {value!r}.")
        group, name = SIMULATION_OPTIONS[key].split(".")
        params = replace(params, **{group: replace(getattr(params, group), **{name: value})})
    return params


def candidate_path(candidate: dict[str, Any]) -> NDArray[np.float64]:
    """A candidate's ``smoothed_xyz`` (planning JSON) as an (m, 3) array."""
    try:
        path = np.asarray(candidate["smoothed_xyz"], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        raise InputError(
            "the candidate has no usable smoothed_xyz path to simulate.", field="candidate"
        ) from None
    if path.ndim != 2 or path.shape[1] < 2:
        raise InputError("the candidate's smoothed_xyz must be a list of [x, y, z].")
    return path
