"""A request's sensitivity read by pipeline.inputs, and the result block from stored runs
(no simulation: the runs are given)."""

from __future__ import annotations

import pytest

from roverpath.errors import InputError
from roverpath.evaluation.sensitivity import GAP_KEY, SensitivitySpec
from roverpath.jobs.names import sensitivity_chunks
from roverpath.pipeline.inputs import planning_inputs
from roverpath.pipeline.sensitivity import sensitivity_block

REQUEST = {"start_m": [1.0, 1.0], "goal_m": [5.0, 5.0]}


def test_the_inputs_carry_the_spec_and_its_design_rows() -> None:
    inputs = planning_inputs({**REQUEST, "sensitivity": {"samples": 16, "parameters": ["kc"]}})
    assert inputs.sensitivity == SensitivitySpec(16, parameters=("kc",))
    assert inputs.sensitivity_runs == 16 * 3
    assert sensitivity_chunks(48) == [(0, 32), (32, 48)]
    assert planning_inputs(REQUEST).sensitivity_runs == 0


def test_a_soil_map_or_a_bad_spec_is_refused_naming_the_field() -> None:
    with pytest.raises(InputError) as exc:
        planning_inputs({**REQUEST, "soil_map_id": "m1", "sensitivity": {"samples": 4}})
    assert exc.value.field == "sensitivity"
    with pytest.raises(InputError) as exc:
        planning_inputs({**REQUEST, "sensitivity": {"samples": 20, "method": "sobol"}})
    assert exc.value.field == "sensitivity.samples"


def test_rows_no_job_stored_count_as_runs_that_did_not_reach() -> None:
    spec = SensitivitySpec(4, seed=2, method="morris", parameters=("kc", "kphi"))
    rows = 4 * 3
    full = [{"index": i, "status": "reached", "energy_wh": 1.0 + 0.01 * i} for i in range(rows)]
    records = {"A": full, "B": [dict(r, energy_wh=r["energy_wh"] + 0.1) for r in full[3:]]}
    nominal = {
        "A": {"status": "reached", "energy_wh": 1.0},
        "B": {"status": "reached", "energy_wh": 1.1},
    }
    block = sensitivity_block(spec, "default", None, None, records, nominal)
    out = {o.get("candidate", GAP_KEY): o for o in block["outputs"]}
    assert out["A"]["excluded_runs"] == 0 and out["A"]["samples_used"] == 4
    assert out["B"]["excluded_runs"] == 3 and out["B"]["samples_used"] == 3  # trajectory 0 lost
    gap = out[GAP_KEY]
    assert (gap["best"], gap["second"]) == ("A", "B")
    assert gap["samples_used"] == 3 and gap["ranking_swaps"] == 0
    assert gap["indices"]["kc"]["mu_star"] == pytest.approx(0.0, abs=1e-9)  # a constant gap
