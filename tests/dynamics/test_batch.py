"""simulate_batch gives, draw by draw, exactly the runs of simulate_path (the per-run path)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from dynamics_scenes import line

from roverpath.dynamics import DynamicsParams, simulate_batch, simulate_path
from roverpath.errors import InputError
from roverpath.rover import Rover
from roverpath.terrain.fractal import FractalSpec, fractal_terrain
from roverpath.terrain.soil_map import soil_map_from_regions
from roverpath.terramechanics import soil_preset
from roverpath.terramechanics.uncertainty import distribution_from_dict, sample_soil

TERRAIN = fractal_terrain(FractalSpec(size_m=6.4, nodes=40, hurst=0.8, sigma_m=0.12, seed=7))
PATH = line(1.0, 1.0, 4.0, 3.5)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def _draws(n: int) -> list:
    dist = distribution_from_dict("lunar-regolith-simulant", None)
    return [sample_soil(dist, 11, i) for i in range(n)]


def test_each_draw_is_the_run_simulate_path_gives() -> None:
    soils = _draws(3)
    params = DynamicsParams()
    batch = simulate_batch(TERRAIN, PATH, params, soils)
    for soil, run in zip(soils, batch, strict=True):
        single = simulate_path(TERRAIN, PATH, params, soil)
        assert run.status == single.status
        assert _same(run.summary, single.summary)
        assert _same(run.final_state, single.final_state)
        assert run.event == single.event
        assert run.series.shape == (0, single.series.shape[1])  # no series unless asked
    assert len({float(r.summary[6]) for r in batch}) == 3  # three soils, three energies


def test_per_draw_model_parameters_and_the_recorded_series() -> None:
    # what a sensitivity analysis varies beside the soil: drive efficiency, idle power,
    # centre-of-mass height (another start pose), a soil's rebound ratio
    base = DynamicsParams()
    motor = base.drive.motor
    params = [
        base,
        replace(base, drive=replace(base.drive, motor=replace(motor, gear_efficiency=0.5))),
        replace(base, drive=replace(base.drive, motor=replace(motor, idle_power_w=1.5))),
        replace(base, rover=replace(Rover(), com_height_m=0.25)),
    ]
    soil = soil_preset("lunar-regolith-simulant")
    soils = [soil, soil, soil, replace(soil, rebound_ratio=0.1)]
    batch = simulate_batch(TERRAIN, PATH, params, soils, record_series=True)
    energies = set()
    for p, s, run in zip(params, soils, batch, strict=True):
        single = simulate_path(TERRAIN, PATH, p, s)
        assert _same(run.summary, single.summary)
        assert _same(run.series, single.series)
        assert run.event == single.event
        energies.add(run.energy_wh)
    assert len(energies) == 4


def test_with_a_soil_map_each_draw_is_the_map_run() -> None:
    soil_map = soil_map_from_regions(
        TERRAIN,
        "lunar-regolith-simulant",
        [{"polygon_m": [[0, 0], [6.4, 0], [6.4, 2.0], [0, 2.0]], "soil": "dry-sand"}],
    )
    names = soil_map.soils_in_use
    dists = {n: distribution_from_dict(n, None) for n in names}
    draws = [{n: sample_soil(d, 3, i) for n, d in dists.items()} for i in range(2)]
    draws.append(None)  # the map's own presets
    batch = simulate_batch(TERRAIN, PATH, DynamicsParams(), draws, soil_map=soil_map)
    for soils, run in zip(draws, batch, strict=True):
        single = simulate_path(TERRAIN, PATH, DynamicsParams(), soil_map=soil_map, soils=soils)
        assert _same(run.summary, single.summary)
        assert run.event == single.event


def test_one_parameter_set_per_draw_or_one_for_all() -> None:
    with pytest.raises(InputError, match="2 parameter sets for 3 soils"):
        simulate_batch(TERRAIN, PATH, [DynamicsParams()] * 2, _draws(3))
    with pytest.raises(InputError, match="two points"):
        simulate_batch(TERRAIN, PATH[:1], DynamicsParams(), _draws(1))
    assert simulate_batch(TERRAIN, PATH, DynamicsParams(), []) == []


def test_runs_in_threads_are_the_same_runs_in_the_same_order() -> None:
    soils = _draws(4)
    serial = simulate_batch(TERRAIN, PATH, DynamicsParams(), soils)
    threaded = simulate_batch(TERRAIN, PATH, DynamicsParams(), soils, threads=2)
    assert [r.summary.tobytes() for r in threaded] == [r.summary.tobytes() for r in serial]
    assert [r.event for r in threaded] == [r.event for r in serial]
