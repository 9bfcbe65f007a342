"""The one name space of a run's uncertain parameters (soil and rover model)."""

from __future__ import annotations

import math

import pytest

from roverpath.dynamics import DynamicsParams
from roverpath.errors import InputError
from roverpath.evaluation.model_parameters import (
    MODEL_PARAMETER_NAMES,
    PARAMETER_NAMES,
    apply_values,
    nominal_values,
)
from roverpath.terramechanics.soil import resolve_soil
from roverpath.terramechanics.uncertainty import PARAMETER_RANGES


def test_soil_names_keep_their_draw_order_and_model_names_follow() -> None:
    n = len(PARAMETER_RANGES)
    assert PARAMETER_NAMES[:n] == tuple(PARAMETER_RANGES)
    assert PARAMETER_NAMES[n:] == MODEL_PARAMETER_NAMES


def test_no_change_is_the_nominal_pair_itself() -> None:
    soil, params = resolve_soil(None), DynamicsParams()
    assert apply_values(soil, params, {}) == (soil, params)
    same = apply_values(soil, params, nominal_values(soil, params))
    assert same[0] == soil and same[1] == params


def test_each_value_lands_where_it_belongs() -> None:
    soil, params = resolve_soil(None), DynamicsParams()
    wanted = {"rebound_ratio": 0.5, "kc": 2.0e3, "drive_gear_efficiency": 0.7, "com_height_m": 0.25}
    s, p = apply_values(soil, params, {**wanted, "idle_power_w": 3.0})
    got = nominal_values(s, p)
    for name, value in wanted.items():
        assert got[name] == pytest.approx(value)
    # the idle total is split over the drivers in the nominal proportion (1 W : 0.5 W)
    assert p.drive.motor.idle_power_w == pytest.approx(0.5)
    assert p.steering.motor.idle_power_w == pytest.approx(0.25)
    # the centre-of-mass height moves the hubs and the tip-over limits
    assert p.hub_positions_body_m[0, 2] == pytest.approx(0.09 - 0.25)
    assert p.roll_limit_rad == pytest.approx(math.atan2(0.23, 0.25))


def test_values_are_clipped_to_their_range_and_unknown_names_refused() -> None:
    soil, params = resolve_soil(None), DynamicsParams()
    s, p = apply_values(soil, params, {"rebound_ratio": 1.7, "drive_gear_efficiency": 3.0})
    assert s.rebound_ratio == 1.0 and p.drive.motor.gear_efficiency == 1.0
    with pytest.raises(InputError, match="unknown parameter"):
        apply_values(soil, params, {"wheel_colour": 1.0})
