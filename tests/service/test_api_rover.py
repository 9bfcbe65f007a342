"""Rover and soil objects through the real API and worker (issue 15 §1): a moon run echoes its
rover and gravity, a bad field of each kind is a 422 naming it and stores nothing."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from service_helpers import assert_problem, dem_file, small_terrain, upload, wait_for_plan

from roverpath.cli import main
from roverpath.rover import ROVER_PRESETS, Rover
from roverpath.terramechanics.climb import climb_limit
from roverpath.terramechanics.soil import SOIL_PRESETS

# a short run: ~1.4 m on the small terrain
START, GOAL = [1.0, 1.0], [2.0, 2.0]


@pytest.fixture(scope="module")
def terrain(stack: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    name, content, fields = dem_file("npy", small_terrain(), tmp_path_factory.mktemp("dem"))
    with stack.client() as http:
        r = upload(http, name, content, fields)
    assert r.status_code == 201, r.text
    return dict(r.json())


@pytest.fixture()
def unchanged(stack: Any) -> Iterator[None]:
    before = stack.store.fingerprint()
    yield
    assert stack.store.fingerprint() == before, "a refused request changed the store"


def test_presets_list_the_rovers_as_objects_a_request_takes(http: httpx.Client) -> None:
    body = http.get("/api/v1/presets").json()
    assert [r["name"] for r in body["rovers"]] == sorted(ROVER_PRESETS)
    for listed in body["rovers"]:  # each listed rover is the preset, read back
        assert Rover.from_dict(listed).to_dict() == ROVER_PRESETS[listed["name"]].to_dict()
    assert body["bodies"]["gravity_m_s2"]["moon"] == 1.62


def test_a_moon_rover_object_runs_and_is_echoed_with_its_gravity(
    http: httpx.Client, terrain: dict[str, Any]
) -> None:
    rover = {"name": "my moon rover", "mass_kg": 20.0, "body": "moon", "drive": {"idle_power_w": 2}}
    soil = {**SOIL_PRESETS["apollo-lunar-soil"].to_dict(), "name": "my regolith"}
    del soil["source"]
    request = {
        "terrain_id": terrain["id"],
        "start_m": START,
        "goal_m": GOAL,
        "rover": rover,
        "soil": soil,
        "planner": {"max_candidates": 1, "max_inclination_deg": "auto"},
    }
    r = http.post("/api/v1/plans", json=request)
    assert r.status_code in (201, 202), r.text
    done = wait_for_plan(http, r.json()["id"], timeout_s=240)
    assert done["status"] == "succeeded", done
    assert done["request"]["rover"] == rover  # the stored request keeps what was sent
    assert done["request"]["soil"] == soil
    result = done["result"]
    echoed = result["rover"]
    assert echoed["gravity_m_s2"] == 1.62 and echoed["body"] == "moon"
    assert echoed["mass_kg"] == 20.0 and echoed["drive"]["idle_power_w"] == 2
    assert echoed["static_wheel_load_n"] == pytest.approx(20.0 * 1.62 / 4)
    assert result["soil"]["name"] == "my regolith"
    assert result["soil"]["cohesion_pa"] == soil["cohesion_pa"]
    assert result["simulation_settings"]["body"]["gravity_m_s2"] == 1.62
    assert result["simulation_settings"]["drive"]["motor"]["idle_power_w"] == 2
    expected = climb_limit(Rover.from_dict(rover), SOIL_PRESETS["apollo-lunar-soil"])
    assert result["planner"]["max_inclination_deg_used"] == pytest.approx(
        expected.max_inclination_deg
    )
    assert result["planner"]["max_inclination"]["mode"] == "auto"
    sims = [c["simulation"] for c in result["candidates"]]
    assert sims and all(s["status"] in ("reached", "stuck", "timeout") for s in sims)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"rover": {"mass_kg": -1}}, "rover.mass_kg"),
        ({"rover": {"wheel_radius_m": 0}}, "rover.wheel_radius_m"),
        ({"rover": {"inertia_kg_m2": {"xx": 0, "yy": 1, "zz": 1}}}, "rover.inertia_kg_m2.xx"),
        ({"rover": {"inertia_kg_m2": {"xx": 1, "yy": 1, "zz": 5}}}, "rover.inertia_kg_m2"),
        ({"rover": {"drive": {"gear_efficiency": 1.5}}}, "rover.drive.gear_efficiency"),
        ({"rover": {"drive": {"torque_limit_nm": 0}}}, "rover.drive.torque_limit_nm"),
        ({"rover": {"steering": {"rate_limit_deg_s": -5}}}, "rover.steering.rate_limit_deg_s"),
        ({"rover": {"body": "venus"}}, "rover.body"),
        ({"rover": {"gravity_m_s2": 100}}, "rover.gravity_m_s2"),
        ({"rover": {"gravity_m_s2": 1.62, "body": "mars"}}, "rover.gravity_m_s2"),
        ({"rover": {"colour": "red"}}, "rover.colour"),
        ({"rover": 7}, "rover"),
        ({"soil": {"cohesion_pa": 1}}, "soil.friction_angle_deg"),
        (
            {"soil": {**SOIL_PRESETS["dry-sand"].to_dict(), "rebound_ratio": 2}},
            "soil.rebound_ratio",
        ),
        ({"planner": {"max_inclination_deg": "steep"}}, "planner.max_inclination_deg"),
        ({"planner": {"max_inclination_deg": 95}}, "planner.max_inclination_deg"),
    ],
)
def test_a_bad_rover_or_soil_field_is_422_naming_it(
    http: httpx.Client,
    terrain: dict[str, Any],
    change: dict[str, Any],
    field: str,
    unchanged: None,
) -> None:
    body = {"terrain_id": terrain["id"], "start_m": START, "goal_m": GOAL, **change}
    problem = assert_problem(http.post("/api/v1/plans", json=body), 422)
    assert problem["field"] == field, problem


def test_submit_takes_rover_and_soil_files_and_refuses_a_bad_one(
    stack: Any, terrain: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"wheelbase_m": -0.5}))
    code = main(["submit", "--api", stack.base_url, "--rover-file", str(bad)])
    assert code == 2
    assert "rover.wheelbase_m" in capsys.readouterr().err
    rover, soil, out = tmp_path / "rover.json", tmp_path / "soil.json", tmp_path / "out.json"
    rover.write_text(json.dumps({"mass_kg": 15.0, "track_m": 0.4}))
    soil.write_text(json.dumps(SOIL_PRESETS["lete-sand"].to_dict()))
    code = main(
        [
            "submit",
            "--api",
            stack.base_url,
            "--terrain-id",
            terrain["id"],
            "--start",
            "1,1",
            "--goal",
            "2,2",
            "--max-candidates",
            "1",
            "--rover-file",
            str(rover),
            "--body",
            "mars",
            "--soil-file",
            str(soil),
            "--out",
            str(out),
        ]
    )
    assert code == 0, capsys.readouterr().err
    done = json.loads(out.read_text())
    assert done["request"]["rover"] == {"mass_kg": 15.0, "track_m": 0.4, "body": "mars"}
    assert done["result"]["rover"]["gravity_m_s2"] == 3.71
    assert done["result"]["rover"]["footprint_width_m"] == pytest.approx(0.4 + 0.11)
    assert done["result"]["soil"]["name"] == "lete-sand"
