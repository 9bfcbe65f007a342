"""Driving on a soil map: each wheel feels the soil of the cell under its contact point."""

from __future__ import annotations

import numpy as np
import pytest
from dynamics_scenes import east, plane

from roverpath.dynamics import DynamicsParams, RunResult, simulate_path
from roverpath.errors import InputError
from roverpath.planning.soil_cost import soil_costs
from roverpath.terrain.model import Terrain
from roverpath.terrain.soil_map import make_soil_map, uniform_soil_map
from roverpath.terramechanics import soil_preset

FIRM, LOOSE = "lete-sand", "lunar-regolith-simulant"
BOUNDARY_X_M = 3.0  # firm west of it, loose east of it
HALF_WHEELBASE_M = 0.25


def _east_west_map(terrain: Terrain, west: str, east_: str) -> object:
    xs = np.arange(terrain.cols) * terrain.resolution_m
    classes = np.broadcast_to((xs >= BOUNDARY_X_M - 1e-9).astype(np.uint8), terrain.shape)
    return make_soil_map(classes, {0: west, 1: east_}, terrain)


def test_a_map_whose_classes_are_all_one_preset_drives_exactly_like_that_soil() -> None:
    # two classes in stripes, both the default soil: every wheel reads a row of the soil table
    # at every step, and the run must be the uniform run bit for bit
    terrain = plane()
    stripes = np.broadcast_to((np.arange(terrain.cols) // 3 % 2).astype(np.uint8), terrain.shape)
    soil_map = make_soil_map(stripes, {0: LOOSE, 1: LOOSE}, terrain)
    params = DynamicsParams()
    uniform = simulate_path(terrain, east(2.0), params, soil_preset(LOOSE))
    mapped = simulate_path(terrain, east(2.0), params, soil_map=soil_map)
    assert uniform.status == mapped.status == "reached"
    assert np.array_equal(uniform.series, mapped.series)
    assert np.array_equal(uniform.summary, mapped.summary)
    one = simulate_path(terrain, east(2.0), params, soil_map=uniform_soil_map(terrain, LOOSE))
    assert np.array_equal(uniform.series, one.series)


@pytest.fixture(scope="module")
def firm_to_loose() -> RunResult:
    terrain = plane()
    run = simulate_path(
        terrain, east(4.0), DynamicsParams(), soil_map=_east_west_map(terrain, FIRM, LOOSE)
    )
    assert run.status == "reached"
    return run


def _wheel_x(run: RunResult, wheel: int) -> np.ndarray:
    front = wheel in (0, 1)  # 0 front-left, 1 front-right, 2 rear-left, 3 rear-right
    return run.column("x_m") + (HALF_WHEELBASE_M if front else -HALF_WHEELBASE_M)


def test_sinkage_and_slip_rise_where_each_wheel_rolls_from_firm_onto_loose_soil(
    firm_to_loose: RunResult,
) -> None:
    # steady flat-ground values of the two soils (self-propelled slip, sinkage at it)
    costs = soil_costs((FIRM, LOOSE))
    run = firm_to_loose
    t = run.column("t_s")
    for wheel in range(4):
        x = _wheel_x(run, wheel)
        sink = run.column(f"sinkage_m_{wheel}")
        slip = run.column(f"slip_ratio_{wheel}")
        on_firm = (t > 4.0) & (x < BOUNDARY_X_M - 0.15)
        on_loose = x > BOUNDARY_X_M + 0.4
        assert on_firm.sum() > 20 and on_loose.sum() > 20
        # the ramp is over and both stretches are steady: each soil's own steady state, to 10 %
        assert np.median(sink[on_firm]) == pytest.approx(costs[FIRM].sinkage_m, rel=0.1)
        assert np.median(sink[on_loose]) == pytest.approx(costs[LOOSE].sinkage_m, rel=0.1)
        assert np.median(slip[on_loose]) == pytest.approx(costs[LOOSE].self_propelled_slip, 0.1)
        # ten times deeper and more than twice the slip beyond the boundary
        assert np.median(sink[on_loose]) > 8 * np.median(sink[on_firm])
        assert np.median(slip[on_loose]) > 2 * np.median(slip[on_firm])
    # while the front axle is past the boundary and the rear one is not, the front wheels
    # sink deeper than the rear ones
    x = run.column("x_m")
    straddle = (x > BOUNDARY_X_M - HALF_WHEELBASE_M + 0.15) & (x < BOUNDARY_X_M + 0.1)
    front = run.column("sinkage_m_0")[straddle]
    rear = run.column("sinkage_m_2")[straddle]
    assert straddle.sum() > 5 and np.all(front > 3 * rear)


def test_driving_onto_loose_soil_costs_more_power(firm_to_loose: RunResult) -> None:
    run = firm_to_loose
    x = run.column("x_m")
    power = run.column("total_power_w")
    t = run.column("t_s")
    firm = power[(t > 4.0) & (x < BOUNDARY_X_M - HALF_WHEELBASE_M - 0.15)].mean()
    loose = power[x > BOUNDARY_X_M + HALF_WHEELBASE_M + 0.2].mean()
    costs = soil_costs((FIRM, LOOSE))
    # steady power per soil is energy per metre times speed: the steady-state estimate, 5 %
    assert firm == pytest.approx(costs[FIRM].energy_j_per_m * 0.06, rel=0.05)
    assert loose == pytest.approx(costs[LOOSE].energy_j_per_m * 0.06, rel=0.05)


def test_the_rover_is_placed_at_the_static_sinkage_of_the_soil_under_its_start() -> None:
    terrain = plane()
    params = DynamicsParams().with_sim(max_drive_s=0.004)
    on_firm = simulate_path(
        terrain, east(4.0), params, soil_map=_east_west_map(terrain, FIRM, LOOSE)
    )
    on_loose = simulate_path(
        terrain, east(4.0), params, soil_map=_east_west_map(terrain, LOOSE, FIRM)
    )
    firm_alone = simulate_path(terrain, east(4.0), params, soil_preset(FIRM))
    assert np.array_equal(on_firm.series, firm_alone.series)
    assert on_loose.column("sinkage_m_0")[0] > 5 * on_firm.column("sinkage_m_0")[0]


def test_a_soil_map_of_another_grid_is_refused() -> None:
    small = plane(cols=40)
    with pytest.raises(InputError, match="same grid"):
        simulate_path(plane(), east(1.0), soil_map=uniform_soil_map(small, FIRM))


def test_a_wheel_climbs_out_of_the_loose_soils_rut_onto_firm_soil_without_a_kick() -> None:
    # loose west, firm east: each wheel arrives at the boundary sunk ~17 mm into the loose
    # simulant, where firm LETE sand (static sinkage 1.7 mm) would bear twenty times the load.
    # The soils blend over the cell between the two centres, so the wheel rises out of the
    # rut as the firm soil's share grows: the normal force stays near the load, the attitude
    # near level, and the run does not depend on the step (with a nearest-cell switch the
    # force jumped within one step and the rover hopped)
    terrain = plane()
    soil_map = _east_west_map(terrain, LOOSE, FIRM)
    load_n = DynamicsParams().rover.mass_kg * DynamicsParams().body.gravity_m_s2 / 4
    runs = {
        dt: simulate_path(terrain, east(4.0), DynamicsParams().with_sim(dt_s=dt), soil_map=soil_map)
        for dt in (0.005, 0.010)
    }
    for run in runs.values():
        assert run.status == "reached"
        t = run.column("t_s")
        crossing = (t > 4.0) & (np.abs(run.column("x_m") - BOUNDARY_X_M) < 0.6)
        assert crossing.sum() > 50
        fz = np.stack([run.column(f"fz_n_{i}") for i in range(4)])[:, crossing]
        assert fz.max() < 2.0 * load_n
        assert np.abs(run.column("pitch_deg")[crossing]).max() < 2.0
        assert np.abs(run.column("roll_deg")[crossing]).max() < 0.5
        # and on the firm side the wheels ride at the firm soil's sinkage again
        past = run.column("x_m") > BOUNDARY_X_M + HALF_WHEELBASE_M + 0.3
        sink = run.column("sinkage_m_2")[past]
        assert np.median(sink) == pytest.approx(soil_costs((FIRM,))[FIRM].sinkage_m, rel=0.1)
    assert runs[0.010].energy_wh == pytest.approx(runs[0.005].energy_wh, rel=0.005)
