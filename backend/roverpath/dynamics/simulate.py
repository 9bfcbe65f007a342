"""Drive one reference path on a terrain: placement, the compiled run, and its result.

:func:`simulate_path` places the rover at the start of the path (heading along it, resting on
the plane fitted through the terrain under its four wheels, at the steady-state sinkage of its
static wheel load), lets it settle, and runs :func:`roverpath.dynamics.kernel.run_kernel` until
an outcome. The result holds the outcome with when and where it happened, the index values and
the time series (≥ 10 Hz) as named columns.

Soil: one soil everywhere (``soil``), or a :class:`~roverpath.terrain.soil_map.SoilMap`, whose
class under each wheel's contact point picks that wheel's soil at every step. Both go through
the same compiled code: a soil table with one row per soil and a class grid (1×1 of zeros for
one soil).

Stopping early: with ``should_stop`` the run goes in slices of ``slice_steps`` steps
(:func:`roverpath.dynamics.kernel.run_slice`) and asks it between slices; when it answers True
the run raises :class:`~roverpath.errors.StopRequestedError`. A sliced run that is not stopped gives
the same result, bit for bit, as a run in one call.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
import numpy.typing as npt

from roverpath.errors import InputError, StopRequestedError
from roverpath.rover import Rover
from roverpath.terrain.model import Terrain
from roverpath.terrain.soil_map import SoilMap
from roverpath.terramechanics import (
    DEFAULT_SOIL_NAME,
    ContactModel,
    SoilParams,
    WheelParams,
    soil_preset,
    solve_sinkage,
)
from roverpath.terramechanics.fast import FastWheelModel
from roverpath.terramechanics.table import direct_tables, tables_for

from . import kernel as kn
from .params import DynamicsParams, FloatArray
from .rotations import quaternion_from_matrix

#: Steps between two questions to ``should_stop`` (about 15 ms of a run at 3 µs a step).
SLICE_STEPS = 5000


@dataclass(frozen=True, eq=False)
class RunResult:
    """One simulated run.

    Attributes:
        status: ``reached``, ``stuck``, ``rollover``, ``deviated`` or ``timeout``.
        event: when (``t_s`` of driving time) and where (``x_m, y_m, z_m``, ``progress_m``
            along the path) the outcome was decided, and a ``detail`` sentence.
        summary: raw index values (see :data:`roverpath.dynamics.kernel.N_SUMMARY`) in SI units.
        series: ``(rows, N_SERIES)`` samples; :attr:`columns` names them.
        path_length_m: length of the reference path (horizontal).
        final_state: the state vector at the end (``S_*`` layout).
    """

    status: str
    event: dict[str, Any]
    summary: FloatArray
    series: FloatArray
    path_length_m: float
    final_state: FloatArray
    params: DynamicsParams
    columns: tuple[str, ...] = field(default=tuple(kn.SERIES_COLUMNS))

    def column(self, name: str) -> FloatArray:
        return self.series[:, self.columns.index(name)]

    @property
    def elapsed_s(self) -> float:
        return float(self.summary[kn.U_T_EVENT])

    @property
    def energy_wh(self) -> float:
        return float(self.summary[kn.U_ENERGY_J]) / 3600.0

    def series_dict(self) -> dict[str, list[float]]:
        return {c: np.round(self.series[:, j], 6).tolist() for j, c in enumerate(self.columns)}


@lru_cache(maxsize=1024)
def fast_wheel_model(soil: SoilParams, wheel: WheelParams, gravity: float, points: int) -> Any:
    return FastWheelModel(ContactModel(soil=soil, wheel=wheel, gravity_m_s2=gravity), points)


def soil_table(
    soils: tuple[SoilParams, ...], params: DynamicsParams
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(table, nodes, weights): the packed wheel model of each soil, one row each
    (``(len(soils), N_PARAMS)``), and their shared Gauss–Legendre quadrature."""
    wheel = WheelParams.from_rover(params.rover)
    models = [
        fast_wheel_model(s, wheel, params.body.gravity_m_s2, params.contact.gauss_points)
        for s in soils
    ]
    table = np.ascontiguousarray(np.stack([m.params for m in models]), dtype=np.float64)
    return table, models[0].nodes, models[0].weights


def static_sinkage_m(params: DynamicsParams, soil: SoilParams) -> float:
    """Steady-state sinkage of one wheel under the static load at zero slip."""
    return _static_sinkage_cached(params.rover, params.body.gravity_m_s2, soil)


def initial_state(
    params: DynamicsParams, terrain: Terrain, path_xyz_m: FloatArray, soil: SoilParams
) -> FloatArray:
    """The rover at rest at the path's start, heading along it, on the terrain's local plane."""
    sink = (
        static_sinkage_m(params, soil)
        if params.sim.initial_sinkage_m is None
        else params.sim.initial_sinkage_m
    )
    return _placed(params, _placement(params, terrain, path_xyz_m), sink)


Placement = tuple[FloatArray, FloatArray, FloatArray]


def _placement(params: DynamicsParams, terrain: Terrain, path_xyz_m: FloatArray) -> Placement:
    """(ground point, plane normal, quaternion) of the rover at the path's start: what the
    start pose needs besides the sinkage (it depends on the hub positions, not the soil)."""
    path = np.asarray(path_xyz_m, dtype=np.float64)
    start = path[0, :2]
    # heading from the start towards the path point 0.3 m on (the end of a shorter path)
    ahead = path[min(int(np.searchsorted(_cum(path), 0.3)), len(path) - 1), :2]
    if len(path) > 1 and np.allclose(ahead, start):
        ahead = path[-1, :2]
    yaw = math.atan2(ahead[1] - start[1], ahead[0] - start[0]) if len(path) > 1 else 0.0
    c, s = math.cos(yaw), math.sin(yaw)
    hubs = params.hub_positions_body_m
    xy = start + np.stack([c * hubs[:, 0] - s * hubs[:, 1], s * hubs[:, 0] + c * hubs[:, 1]], 1)
    dem = np.ascontiguousarray(terrain.elevation_m, dtype=np.float64)
    z = np.array([kn.terrain_height(dem, terrain.resolution_m, p[0], p[1]) for p in xy])
    design = np.column_stack([np.ones(4), xy - start])
    coef = np.linalg.lstsq(design, z, rcond=None)[0]
    n = np.array([-coef[1], -coef[2], 1.0])
    n /= np.linalg.norm(n)
    heading = np.array([c, s, 0.0])
    bx = heading - heading.dot(n) * n
    bx /= np.linalg.norm(bx)
    by = np.cross(n, bx)
    R = np.column_stack([bx, by, n])
    ground = np.array([start[0], start[1], coef[0]])
    return ground, n, quaternion_from_matrix(R)


def _placed(params: DynamicsParams, placement: Placement, sinkage_m: float) -> FloatArray:
    ground, n, q = placement
    x = np.zeros(kn.N_STATE)
    x[kn.S_P : kn.S_P + 3] = ground + n * (params.rover.com_height_m - sinkage_m)
    x[kn.S_Q : kn.S_Q + 4] = q
    return x


def simulate_path(
    terrain: Terrain,
    path_xyz_m: FloatArray,
    params: DynamicsParams | None = None,
    soil: SoilParams | None = None,
    *,
    x0: FloatArray | None = None,
    soil_map: SoilMap | None = None,
    soils: Mapping[str, SoilParams] | None = None,
    should_stop: Callable[[], bool] | None = None,
    slice_steps: int = SLICE_STEPS,
) -> RunResult:
    """Simulate the rover following ``path_xyz_m`` ((m, 3) DEM frame, evenly resampled).

    With ``soil_map`` each wheel's forces use the soil of the map's cell nearest to its contact
    point (clamped to the map), and the rover is placed at the static sinkage of the soil under
    the path's start; ``soil`` is then not used, and ``soils`` (name → soil) replaces the
    presets the map's legend names (the soil-uncertainty draws). Without it, ``soil``
    (default: the default preset) lies everywhere.

    ``should_stop`` is asked every ``slice_steps`` steps; True stops the run
    (:class:`~roverpath.errors.StopRequestedError`).
    """
    params = params or DynamicsParams()
    course = _Course.of(terrain, path_xyz_m, soil_map)
    draw = soils if soil_map is not None else (soil or soil_preset(DEFAULT_SOIL_NAME))
    return course.run(params, draw, x0=x0, should_stop=should_stop, slice_steps=slice_steps)


#: One draw of :func:`simulate_batch`: a soil (one soil everywhere), or with a soil map the
#: name → soil mapping that replaces the presets its legend names (None: the presets).
SoilDraw = SoilParams | Mapping[str, SoilParams] | None


def simulate_batch(
    terrain: Terrain,
    path_xyz_m: FloatArray,
    params: DynamicsParams | Sequence[DynamicsParams],
    soils: Sequence[SoilDraw],
    *,
    soil_map: SoilMap | None = None,
    record_series: bool = False,
    should_stop: Callable[[], bool] | None = None,
    slice_steps: int = SLICE_STEPS,
    threads: int = 1,
) -> list[RunResult]:
    """Drive one path once per draw: ``soils[i]`` with ``params`` (one for every draw) or
    ``params[i]`` (per-draw model parameters: rover, motors, soil contact, controller…).

    Draw ``i`` gives exactly the :class:`RunResult` of ``simulate_path(terrain, path_xyz_m,
    params[i], soils[i])`` (with ``soil_map``: ``simulate_path(..., soil_map=soil_map,
    soils=soils[i])``): same summary, status and event, bit for bit
    (tests/dynamics/test_batch.py). It is cheaper per run because what does not change between
    draws is done once: the path's checks and arc lengths, the contiguous DEM, the soil map's
    class grid, the start pose on the terrain (per distinct rover geometry); and because without
    ``record_series`` the runs record no time series (``series`` is then ``(0, N_SERIES)``;
    the summary, the event and :func:`roverpath.evaluation.mobility_index` do not need it).
    The static sinkage and the packed wheel model are cached per distinct soil.

    ``should_stop`` is asked between slices of every run (:func:`simulate_path`).

    ``threads`` > 1 runs that many draws at a time in threads of this process (the compiled
    run releases the GIL); the results are the same, in the order of ``soils``. Use it in a
    process that has the cores to itself (an in-process study), not in a worker pool whose
    processes already fill the machine.
    """
    if isinstance(params, DynamicsParams):
        per_draw: Sequence[DynamicsParams] = [params] * len(soils)
    else:
        per_draw = params
        if len(per_draw) != len(soils):
            raise InputError(
                f"simulate_batch got {len(per_draw)} parameter sets for {len(soils)} soils; "
                "give one DynamicsParams, or one per draw."
            )
    course = _Course.of(terrain, path_xyz_m, soil_map)

    def one(draw: tuple[DynamicsParams, SoilDraw]) -> RunResult:
        return course.run(
            draw[0],
            draw[1],
            record_series=record_series,
            should_stop=should_stop,
            slice_steps=slice_steps,
        )

    draws = list(zip(per_draw, soils, strict=True))
    if threads <= 1 or len(draws) <= 1:
        return [one(d) for d in draws]
    with ThreadPoolExecutor(max_workers=int(threads)) as pool:
        return list(pool.map(one, draws))


@dataclass(eq=False)
class _Course:
    """What every run of one path on one terrain (and soil map) shares."""

    terrain: Terrain
    path: FloatArray
    cum: FloatArray
    length_m: float
    dem: FloatArray
    soil_map: SoilMap | None
    classes: npt.NDArray[np.uint8]
    names: tuple[str, ...]
    start_soil_name: str | None
    placements: dict[tuple[float, ...], Placement] = field(default_factory=dict)

    @classmethod
    def of(cls, terrain: Terrain, path_xyz_m: FloatArray, soil_map: SoilMap | None) -> _Course:
        path = np.ascontiguousarray(np.asarray(path_xyz_m, dtype=np.float64)[:, :3])
        if path.ndim != 2 or len(path) < 2:
            raise InputError("a path to simulate needs at least two points.", field="path")
        if not np.isfinite(path).all():
            raise InputError(
                "the path to simulate holds NaN or infinite coordinates.", field="path"
            )
        cum = _cum(path)
        if soil_map is None:
            classes = np.zeros((1, 1), dtype=np.uint8)
            names: tuple[str, ...] = ()
            start_name = None
        else:
            if soil_map.shape != terrain.shape:
                raise InputError(
                    f"the soil map is {soil_map.shape[0]}×{soil_map.shape[1]} cells but the DEM "
                    f"is {terrain.rows}×{terrain.cols}; they must have the same grid.",
                    field="soil_map",
                )
            rows_of, legend = soil_map.table()
            # one table row per distinct soil name: classes of one soil are one soil to the
            # kernel's blend (:func:`kn.soil_mix_at` sums equal rows), so a wheel between
            # two of them evaluates that soil once, unweighted, as on a uniform map
            names = tuple(dict.fromkeys(legend))
            lut = np.array([names.index(n) for n in legend], dtype=np.uint8)
            classes = np.ascontiguousarray(lut[rows_of])
            start_name = soil_map.soil_name_at_xy(float(path[0, 0]), float(path[0, 1]))
        dem = np.ascontiguousarray(terrain.elevation_m, dtype=np.float64)
        return cls(terrain, path, cum, float(cum[-1]), dem, soil_map, classes, names, start_name)

    def _start(self, params: DynamicsParams, soil: SoilParams) -> FloatArray:
        """:func:`initial_state`, with the pose on the terrain computed once per geometry."""
        key = (*params.hub_positions_body_m.reshape(-1).tolist(), params.rover.com_height_m)
        placement = self.placements.get(key)
        if placement is None:
            placement = self.placements[key] = _placement(params, self.terrain, self.path)
        sink = (
            static_sinkage_m(params, soil)
            if params.sim.initial_sinkage_m is None
            else params.sim.initial_sinkage_m
        )
        return _placed(params, placement, sink)

    def run(
        self,
        params: DynamicsParams,
        draw: SoilDraw,
        *,
        x0: FloatArray | None = None,
        record_series: bool = True,
        should_stop: Callable[[], bool] | None = None,
        slice_steps: int = SLICE_STEPS,
    ) -> RunResult:
        if self.soil_map is None:
            soil = draw if isinstance(draw, SoilParams) else soil_preset(DEFAULT_SOIL_NAME)
            table_soils: tuple[SoilParams, ...] = (soil,)
        else:
            lookup = dict(draw or {}) if not isinstance(draw, SoilParams) else {}
            table_soils = tuple(lookup.get(n) or soil_preset(n) for n in self.names)
            name = str(self.start_soil_name)
            soil = lookup.get(name) or soil_preset(name)
        if x0 is None:
            x0 = self._start(params, soil)
        table, nodes, weights = soil_table(table_soils, params)
        o = params.outcome
        max_drive = params.sim.max_drive_s
        if max_drive is None:
            max_drive = (
                o.timeout_factor * self.length_m / params.follower.speed_m_s + o.timeout_margin_s
            )
        rows = math.ceil(max_drive * params.sim.output_hz) + 4 if record_series else 0
        series = np.zeros((rows, kn.N_SERIES))
        summary = np.zeros(kn.N_SUMMARY)
        final = np.zeros(kn.N_STATE)
        d = float(self.terrain.resolution_m)
        values, filled = (
            tables_for(table, nodes)
            if params.contact.wheel_model == "table"
            else direct_tables(len(table))
        )
        inputs = (params.pack(), table, nodes, weights, self.dem, d, self.classes, values, filled)
        x0 = np.ascontiguousarray(x0, dtype=np.float64)
        path, cum = self.path, self.cum
        if should_stop is None:
            n = kn.run_kernel(*inputs, path, cum, x0, float(max_drive), series, summary, final)
        else:
            n = _run_in_slices(
                inputs,
                path,
                cum,
                x0,
                float(max_drive),
                series,
                summary,
                final,
                should_stop,
                max(1, int(slice_steps)),
            )
        code = int(summary[kn.U_STATUS])
        if code == kn.FAILED:
            raise RuntimeError(
                f"the simulation became numerically unstable at t = {summary[kn.U_T_EVENT]:.3f} "
                f"s (dt = {params.sim.dt_s} s); use a smaller --dt-s."
            )
        status = kn.STATUS_NAMES[code]
        return RunResult(
            status=status,
            event=_event(status, summary, self.length_m, params),
            summary=summary,
            series=series[:n].copy(),
            path_length_m=self.length_m,
            final_state=final,
            params=params,
        )


@lru_cache(maxsize=1024)
def _static_sinkage_cached(rover: Rover, gravity_m_s2: float, soil: SoilParams) -> float:
    """:func:`static_sinkage_m` by what it depends on (a soil drawn again costs nothing)."""
    model = ContactModel(soil=soil, wheel=WheelParams.from_rover(rover), gravity_m_s2=gravity_m_s2)
    load = rover.mass_kg * gravity_m_s2 / 4.0
    return float(solve_sinkage(model, load, 0.0, 0.0).sinkage_m)


def _run_in_slices(
    inputs: tuple[Any, ...],
    path: FloatArray,
    cum: FloatArray,
    x0: FloatArray,
    max_drive_s: float,
    series: FloatArray,
    summary: FloatArray,
    final: FloatArray,
    should_stop: Callable[[], bool],
    slice_steps: int,
) -> int:
    """:func:`kn.run_kernel` in slices of ``slice_steps`` steps, asking ``should_stop``
    before each."""
    state = kn.run_start(inputs[0], x0, summary)
    while True:
        if should_stop():
            raise StopRequestedError("the simulation was stopped on request")
        status = kn.run_slice(  # type: ignore[call-arg]
            *inputs, path, cum, max_drive_s, series, summary, *state, slice_steps
        )
        if status != kn.RUNNING:
            break
    xs, _, _, _, _, fs, ints = state
    return int(kn.run_finish(xs, fs, ints, summary, final))


def _event(status: str, u: FloatArray, length: float, params: DynamicsParams) -> dict[str, Any]:
    t = float(u[kn.U_T_EVENT])
    detail_value = float(u[kn.U_DETAIL])
    o = params.outcome
    closest = float(u[kn.U_CLOSEST_GOAL])
    progress = float(u[kn.U_PROGRESS])
    final_approach = progress + params.follower.lookahead_m >= length
    if status == "reached" and int(u[kn.U_REACH_RULE]) == kn.GOAL_PASSED:
        detail = (
            f"passed the goal {detail_value:.3f} m away (closest approach; within the arrival "
            f"radius {o.arrival_radius_m} m, outside the tolerance {o.goal_tolerance_m} m)"
        )
    elif status == "reached":
        detail = f"within {detail_value:.3f} m of the goal (tolerance {o.goal_tolerance_m} m)"
    elif status == "rollover":
        which = "roll" if bool(u[kn.U_ROLLOVER_AXIS] == 0.0) else "pitch"
        detail = (
            f"{which} {math.degrees(detail_value):.1f}° passed the static stability limit "
            f"(roll {math.degrees(params.roll_limit_rad):.1f}°, "
            f"pitch {math.degrees(params.pitch_limit_rad):.1f}°)"
        )
    elif status == "deviated":
        detail = (
            f"cross-track error {detail_value:.2f} m exceeded {o.max_cross_track_m} m "
            "(+ left of the path)"
        )
    elif status == "stuck":
        detail = (
            f"only {detail_value:.3f} m of progress along the path in the last "
            f"{o.stuck_window_s:g} s (needs {o.stuck_progress_m} m)"
        )
    else:
        detail = f"{detail_value:.2f} m of the path left when the time limit ran out"
    if status in ("deviated", "timeout", "stuck") and final_approach:
        detail += (
            f"; in the final approach, {closest:.3f} m from the goal at the closest (arrival "
            f"radius {o.arrival_radius_m} m)"
        )
    return {
        "type": status,
        "t_s": round(t, 3),
        "x_m": round(float(u[kn.U_X]), 4),
        "y_m": round(float(u[kn.U_Y]), 4),
        "z_m": round(float(u[kn.U_Z]), 4),
        "progress_m": round(float(u[kn.U_PROGRESS]), 4),
        "path_length_m": round(length, 4),
        "cross_track_m": round(float(u[kn.U_CROSS_TRACK]), 4),
        "closest_goal_m": round(closest, 4) if closest >= 0.0 else None,
        "detail": detail,
    }


def _cum(path: FloatArray) -> FloatArray:
    seg = np.hypot(np.diff(path[:, 0]), np.diff(path[:, 1]))
    return np.ascontiguousarray(np.concatenate([[0.0], np.cumsum(seg)]))
