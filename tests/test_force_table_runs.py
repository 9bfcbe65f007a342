"""Whole runs with the tabulated wheel forces (the default) against the direct wheel model.

The table stands in for the compiled model within 1 % of the force scale
(tests/terramechanics/test_force_table.py); over a run those errors average out: on the demo
and the paper-ranges scene the runs end the same way and their indices agree within
ENERGY_TOL, TIME_TOL, ANGLE_TOL_DEG and SLIP_TOL (measured: energy within 0.06 %, time, roll
and pitch equal to the printed digits, docs/dynamics.md). The Monte Carlo with one seed gives
the same per-draw outcomes, energies within ENERGY_TOL, the same p_least_energy and the same
recommendations with either model.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from roverpath.dynamics import DynamicsParams, simulate_path
from roverpath.errors import InputError
from roverpath.evaluation import mobility_index
from roverpath.evaluation.uncertainty import UncertaintySpec
from roverpath.pipeline import run_pipeline, simulation_params
from roverpath.rover import Rover
from roverpath.terrain.fractal import (
    DEFAULT_DEMO_GOAL_M,
    DEFAULT_DEMO_START_M,
    PAPER_RANGES_GOAL_M,
    PAPER_RANGES_START_M,
    default_demo_terrain,
    paper_ranges_terrain,
)
from roverpath.terramechanics import soil_preset

#: Energy and elapsed time: 1 % (relative); max roll and pitch 0.3°; max slip ratio 0.02.
ENERGY_TOL, TIME_TOL, ANGLE_TOL_DEG, SLIP_TOL = 0.01, 0.01, 0.3, 0.02


def _direct(params: DynamicsParams) -> DynamicsParams:
    return replace(params, contact=replace(params.contact, wheel_model="direct"))


def _assert_same_runs(terrain, planned) -> None:
    assert planned.params.contact.wheel_model == "table"  # the default
    soil = soil_preset(planned.soil_name)
    for c in planned.planning.candidates:
        fast = planned.indices[c.label]
        direct = mobility_index(
            simulate_path(terrain, c.smoothed_xyz_m, _direct(planned.params), soil)
        )
        assert fast.status == direct.status, c.label
        assert fast.energy_wh == pytest.approx(direct.energy_wh, rel=ENERGY_TOL), c.label
        assert fast.elapsed_s == pytest.approx(direct.elapsed_s, rel=TIME_TOL), c.label
        assert fast.max_roll_deg == pytest.approx(direct.max_roll_deg, abs=ANGLE_TOL_DEG), c.label
        assert fast.max_pitch_deg == pytest.approx(direct.max_pitch_deg, abs=ANGLE_TOL_DEG), c.label
        assert fast.max_slip_ratio == pytest.approx(direct.max_slip_ratio, abs=SLIP_TOL), c.label


def test_the_demo_candidates_run_as_with_the_direct_model() -> None:
    terrain = default_demo_terrain()
    planned = run_pipeline(terrain, DEFAULT_DEMO_START_M, DEFAULT_DEMO_GOAL_M)
    assert len(planned.planning.candidates) >= 3
    _assert_same_runs(terrain, planned)


@pytest.mark.slow
def test_the_paper_ranges_candidates_run_as_with_the_direct_model() -> None:
    terrain = paper_ranges_terrain()
    planned = run_pipeline(terrain, PAPER_RANGES_START_M, PAPER_RANGES_GOAL_M)
    _assert_same_runs(terrain, planned)


@pytest.mark.slow
def test_the_same_seed_gives_the_same_monte_carlo_with_either_wheel_model() -> None:
    terrain = default_demo_terrain()
    spec = UncertaintySpec(samples=8, seed=1)
    fast, direct = (
        run_pipeline(terrain, DEFAULT_DEMO_START_M, DEFAULT_DEMO_GOAL_M, params=p, uncertainty=spec)
        for p in (DynamicsParams(), _direct(DynamicsParams()))
    )
    assert fast.samples is not None and direct.samples is not None
    assert fast.samples.keys() == direct.samples.keys()
    for label, records in fast.samples.items():
        for a, b in zip(records, direct.samples[label], strict=True):
            assert a["index"] == b["index"]
            assert a["status"] == b["status"], (label, a["index"])
            assert a["energy_wh"] == pytest.approx(b["energy_wh"], rel=ENERGY_TOL)
            assert a["elapsed_s"] == pytest.approx(b["elapsed_s"], rel=TIME_TOL)
    fd, dd = fast.to_dict(), direct.to_dict()
    # the same choices (the sentences print the energies, which may differ in the last digit)
    assert fd["recommended"] == dd["recommended"]
    assert fd["uncertainty"]["recommended"] == dd["uncertainty"]["recommended"]
    assert (
        fd["uncertainty"]["recommendation_stability"]
        == dd["uncertainty"]["recommendation_stability"]
    )
    for a, b in zip(fd["candidates"], dd["candidates"], strict=True):
        assert a["uncertainty"]["p_least_energy"] == b["uncertainty"]["p_least_energy"]
        assert a["uncertainty"]["success_probability"] == b["uncertainty"]["success_probability"]


def test_the_wheel_model_is_a_simulation_option_and_a_wrong_one_is_refused() -> None:
    assert simulation_params(Rover()).contact.wheel_model == "table"
    assert simulation_params(Rover(), {"wheel_model": "direct"}).contact.wheel_model == "direct"
    with pytest.raises(InputError, match="wheel_model must be one of table, direct"):
        simulation_params(Rover(), {"wheel_model": "lookup"})
    with pytest.raises(InputError, match="must be a word"):
        simulation_params(Rover(), {"wheel_model": 1})
