"""Typed schemas of the answers beside a plan's result: the presets (GET /api/v1/presets) and
a run's time series (the ``columns`` of a trajectory), for the OpenAPI document.

As the result models of :mod:`roverpath.api.results`, they describe what the service answers
field by field and let unknown fields through (``extra="allow"``: a newer service may add
some); tests/service/test_result_schema.py holds them to real answers with ``extra="forbid"``.
A stored time series is answered as stored, not validated with them.
"""

from __future__ import annotations

import re
from typing import Any

from pydantic import Field, create_model

from roverpath.api.results import ResultModel, ResultRover, ResultSoil, Spread, absent_or
from roverpath.dynamics.kernel import SERIES_COLUMNS


# --- presets ----------------------------------------------------------------------------------
class BodyGravity(ResultModel):
    """Surface gravity of each body a rover may name, m/s²."""

    earth: float
    moon: float
    mars: float


class Bodies(ResultModel):
    gravity_m_s2: BodyGravity
    source: str = Field(description="where the gravity values come from")


class MaxInclinationAuto(ResultModel):
    """How ``planner.max_inclination_deg: "auto"`` is derived."""

    slip_limit: float = Field(description="the steady-state climbing slip that sets the limit")
    note: str


class SoilUncertaintyDefaults(ResultModel):
    """The spreads the Monte Carlo draws with when a request names none."""

    default_spreads: dict[str, Spread] = Field(description="parameter → its default spread")
    parameters: list[str] = Field(description="every parameter a request may spread or hold")
    note: str


# --- time series ------------------------------------------------------------------------------
#: what each column family is, by the name's stem (a ``_0`` … ``_3`` suffix is the wheel:
#: front-left, front-right, rear-left, rear-right)
_COLUMN_MEANING = {
    "t_s": "time since the start, s",
    "x_m": "x of the chassis, m, DEM frame",
    "y_m": "y of the chassis, m, DEM frame",
    "z_m": "z of the chassis, m",
    "roll_deg": "roll, degrees",
    "pitch_deg": "pitch, degrees",
    "yaw_deg": "yaw, degrees",
    "speed_m_s": "ground speed, m/s",
    "progress_m": "distance along the reference path, m",
    "cross_track_m": "distance off the reference path, m (+ left)",
    "slip_ratio": "longitudinal slip ratio",
    "slip_angle_deg": "slip angle, degrees",
    "sinkage_m": "sinkage, m",
    "drive_torque_nm": "drive torque, N·m",
    "drive_power_w": "drive electrical power, W",
    "steer_angle_deg": "steering angle, degrees",
    "steer_power_w": "steering power, W",
    "fz_n": "normal load, N",
    "total_power_w": "total electrical power, W",
    "energy_wh": "energy used since the start, Wh",
}
_WHEELS = ("front-left", "front-right", "rear-left", "rear-right")


def column_description(name: str) -> str:
    """What the time-series column ``name`` holds, in words."""
    wheel = re.fullmatch(r"(.+)_([0-3])", name)
    if wheel and wheel.group(1) in _COLUMN_MEANING:
        stem, i = wheel.group(1), int(wheel.group(2))
        return f"{_COLUMN_MEANING[stem]}, wheel {i} ({_WHEELS[i]})"
    return _COLUMN_MEANING[name]


_SERIES_FIELDS: dict[str, Any] = {
    name: (list[float | None], Field(description=column_description(name)))
    for name in SERIES_COLUMNS
}
_MAP_FIELDS: dict[str, Any] = {
    "x_map": (list[float | None], absent_or("x in the DEM's CRS (georeferenced only)")),
    "y_map": (list[float | None], absent_or("y in the DEM's CRS (georeferenced only)")),
}

#: A run's time series, one list per column, all of one length (10 Hz by default).
TrajectoryColumns = create_model(
    "TrajectoryColumns",
    __base__=ResultModel,
    __doc__="A run's time series by column, all of one length (one value a recorded sample).",
    **_SERIES_FIELDS,
    **_MAP_FIELDS,
)

__all__ = [
    "Bodies",
    "BodyGravity",
    "MaxInclinationAuto",
    "ResultRover",
    "ResultSoil",
    "SoilUncertaintyDefaults",
    "TrajectoryColumns",
    "column_description",
]
