"""A plan's sensitivity analysis through the real API and workers (docs/uncertainty.md,
"Sensitivity"): the same block as the in-process run, and bad requests refused at submit."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import httpx
import pytest
from service_helpers import (
    SMALL_GOAL_M,
    SMALL_START_M,
    assert_problem,
    small_terrain,
    upload,
    wait_for_plan,
)

from roverpath.api.results import SensitivityResult
from roverpath.evaluation.sensitivity import SensitivitySpec
from roverpath.pipeline.sensitivity import run_sensitivity
from roverpath.terrain import read_dem_bytes, write_dem

#: Morris, 2 trajectories over 2 parameters: 6 runs per candidate, one job each
SENSITIVITY = {"samples": 2, "seed": 4, "method": "morris", "parameters": ["kphi", "kc"]}


def _upload(http: httpx.Client, tmp_path: Path) -> tuple[str, Any]:
    path = tmp_path / "small.tif"
    write_dem(small_terrain(), path)
    r = upload(http, "small.tif", path.read_bytes())
    assert r.status_code == 201, r.text
    return str(r.json()["id"]), read_dem_bytes(path.read_bytes(), "small.tif")


def _body(terrain_id: str, **extra: Any) -> dict[str, Any]:
    return {
        "terrain_id": terrain_id,
        "start_m": list(SMALL_START_M),
        "goal_m": list(SMALL_GOAL_M),
        **extra,
    }


def test_the_sensitivity_through_the_workers_equals_the_in_process_run(
    http: httpx.Client, tmp_path: Path
) -> None:
    tid, terrain = _upload(http, tmp_path)
    r = http.post("/api/v1/plans", json=_body(tid, sensitivity=SENSITIVITY))
    assert r.status_code == 202, r.text
    plan = wait_for_plan(http, r.json()["id"], timeout_s=240)
    assert plan["status"] == "succeeded", plan
    block = plan["result"]["sensitivity"]
    SensitivityResult.model_validate(block)  # the documented schema
    local = run_sensitivity(
        terrain, SMALL_START_M, SMALL_GOAL_M, SensitivitySpec.from_dict(SENSITIVITY)
    )
    assert block == local.sensitivity
    n = len(plan["result"]["candidates"])
    assert block["runs_per_candidate"] == 2 * (2 + 1)
    assert plan["progress"]["samples"] == {"done": 6 * n, "total": 6 * n}
    energies = [o for o in block["outputs"] if o["output"] == "energy_wh"]
    assert [o["candidate"] for o in energies] == [c["label"] for c in plan["result"]["candidates"]]


@pytest.mark.parametrize(
    ("sensitivity", "field"),
    [
        ({"samples": 24, "method": "sobol"}, "sensitivity.samples"),  # not a power of two
        ({"samples": 1024}, "sensitivity.samples"),  # 1024 (14 + 2) runs: past the maximum
        ({"samples": 4, "parameters": ["cohesion"]}, "sensitivity.parameters"),
        ({"samples": 4, "method": "fast"}, "sensitivity.method"),
        ({"seed": 1}, "sensitivity.samples"),
    ],
)
def test_bad_sensitivity_requests_are_422_naming_the_field(
    http: httpx.Client, tmp_path: Path, sensitivity: dict[str, Any], field: str
) -> None:
    tid, _ = _upload(http, tmp_path)
    before = http.get("/api/v1/plans").json()
    body = assert_problem(http.post("/api/v1/plans", json=_body(tid, sensitivity=sensitivity)), 422)
    assert body["field"] == field, body
    assert http.get("/api/v1/plans").json() == before  # nothing stored
