"""A rover described in full (issue 15 §1): its presets, its fields reaching the planner, the
simulation and the energy model, its gravity, and ``planner.max_inclination_deg: auto``."""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from roverpath.cli import main
from roverpath.dynamics import DynamicsParams, simulate_path
from roverpath.dynamics import params as kp
from roverpath.dynamics.simulate import static_sinkage_m
from roverpath.errors import InputError
from roverpath.pipeline.inputs import planning_inputs, simulation_params
from roverpath.planning import PlannerSpec, plan_candidates
from roverpath.planning.features import compute_edge_features, contact_points, footprint_stencil
from roverpath.rover import BODY_GRAVITY_M_S2, ROVER_PRESETS, DriveSpec, Rover, rover_preset
from roverpath.services.presets import presets
from roverpath.terrain import make_terrain
from roverpath.terrain.fractal import DEFAULT_DEMO_SPEC, FractalSpec, fractal_terrain
from roverpath.terramechanics.climb import (
    DEFAULT_SLIP_LIMIT,
    climb_limit,
    climb_limit_on_soils,
    static_stability_deg,
)
from roverpath.terramechanics.soil import SOIL_PRESETS, resolve_soil

DEFAULT_SOIL = resolve_soil(None)
START, GOAL = [1.0, 1.0], [7.0, 7.0]


# --- presets ------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(ROVER_PRESETS))
def test_every_preset_round_trips_through_its_object(name: str) -> None:
    rover = ROVER_PRESETS[name]
    again = Rover.from_dict(json.loads(json.dumps(rover.to_dict())))
    assert again.to_dict() == rover.to_dict()
    assert np.array_equal(
        DynamicsParams.for_rover(again).pack(), DynamicsParams.for_rover(rover).pack()
    )
    assert rover.source  # every preset says where its numbers come from


def test_presets_list_every_rover_with_its_source_and_the_bodies() -> None:
    listed = presets()
    assert [r["name"] for r in listed["rovers"]] == sorted(ROVER_PRESETS)
    assert listed["rovers"][0]["name"] == "default"
    assert listed["bodies"]["gravity_m_s2"] == {"earth": 9.80665, "moon": 1.62, "mars": 3.71}
    by_name = {r["name"]: r for r in listed["rovers"]}
    assert by_name["default-moon"]["gravity_m_s2"] == 1.62
    assert by_name["micro-lunar-10kg"]["mass_kg"] == 10.0
    assert by_name["k10-class-100kg"]["mass_kg"] == 100.0
    for r in listed["rovers"][1:]:  # the numbers not published are said to be assumptions
        assert "roverpath assumption" in r["source"]


def test_the_default_rover_gives_the_default_dynamics_bit_for_bit() -> None:
    assert DynamicsParams.for_rover(Rover()) == DynamicsParams()
    assert np.array_equal(simulation_params(Rover()).pack(), DynamicsParams().pack())
    assert Rover().principal_inertia_kg_m2 == (0.6, 0.8, 1.2)


# --- every field reaches the simulation ----------------------------------------------------------
@pytest.mark.parametrize(
    ("change", "index", "expected"),
    [
        ({"gravity_m_s2": 3.71, "body": "mars"}, kp.K_GRAVITY, 3.71),
        ({"inertia_kg_m2": (1.0, 2.0, 2.5)}, kp.K_IXX, 1.0),
        ({"inertia_kg_m2": (1.0, 2.0, 2.5)}, kp.K_IZZ, 2.5),
        ({"drive": DriveSpec(torque_limit_nm=9.0)}, kp.K_TAU_MAX, 9.0),
        ({"drive": DriveSpec(gear_ratio=80.0)}, kp.K_DRIVE_MOTOR + kp.M_N, 80.0),
        ({"drive": DriveSpec(torque_constant_nm_a=0.05)}, kp.K_DRIVE_MOTOR + kp.M_KT, 0.05),
        ({"drive": DriveSpec(winding_resistance_ohm=1.1)}, kp.K_DRIVE_MOTOR + kp.M_R, 1.1),
        ({"drive": DriveSpec(gear_efficiency=0.8)}, kp.K_DRIVE_MOTOR + kp.M_ETA, 0.8),
        ({"drive": DriveSpec(idle_power_w=3.0)}, kp.K_DRIVE_MOTOR + kp.M_IDLE, 3.0),
        ({"drive": DriveSpec(spin_inertia_kg_m2=0.05)}, kp.K_SPIN_J, 0.05),
        ({"mass_kg": 40.0}, kp.K_MASS, 40.0),
        ({"wheel_radius_m": 0.12}, kp.K_RADIUS, 0.12),
    ],
)
def test_each_rover_field_reaches_the_packed_dynamics(
    change: dict[str, Any], index: int, expected: float
) -> None:
    assert DynamicsParams.for_rover(Rover(**change)).pack()[index] == expected


def test_steering_limits_and_scaled_inertia_reach_the_dynamics() -> None:
    rover = Rover.from_dict({"steering": {"rate_limit_deg_s": 45}, "mass_kg": 52.75})
    k = DynamicsParams.for_rover(rover).pack()
    assert k[kp.K_STEER_RATE] == pytest.approx(math.radians(45))
    # the scaling rule: twice the mass at the same size, twice the inertias
    ratio = 52.75 / Rover().mass_kg
    assert k[kp.K_IXX] == pytest.approx(0.6 * ratio)
    assert k[kp.K_IZZ] == pytest.approx(1.2 * ratio)


def test_the_static_wheel_load_uses_the_rover_gravity() -> None:
    moon = rover_preset("default-moon")
    assert moon.static_wheel_load_n == pytest.approx(Rover().mass_kg * 1.62 / 4)
    assert DynamicsParams.for_rover(moon).pack()[kp.K_LOADED] == pytest.approx(
        0.25 * moon.static_wheel_load_n
    )


@pytest.mark.parametrize("soil_name", sorted(SOIL_PRESETS))
def test_static_sinkage_on_the_moon_follows_the_rigid_wheel_power_law(soil_name: str) -> None:
    # Bekker soils: gravity enters only through the load W. Fz of the rigid wheel grows as
    # h^(n + 1/2) for small contact angles (σ = k zⁿ integrated over a contact of length
    # ∝ √h), so h ∝ W^(2/(2n+1)) (Wong 2008's rigid-wheel sinkage); the contact angles here
    # (≈ 0.3–0.6 rad) put the model within 2 % of the small-angle power law.
    soil = SOIL_PRESETS[soil_name]
    earth = static_sinkage_m(DynamicsParams.for_rover(rover_preset("default")), soil)
    moon = static_sinkage_m(DynamicsParams.for_rover(rover_preset("default-moon")), soil)
    n = soil.sinkage_exponent_n
    assert moon < earth
    assert moon / earth == pytest.approx((1.62 / 9.80665) ** (2 / (2 * n + 1)), rel=0.02)


@pytest.mark.parametrize("name", sorted(ROVER_PRESETS))
@pytest.mark.parametrize("soil_name", ["lunar-regolith-simulant", "lete-sand"])
def test_every_preset_drives_a_straight_path_on_flat_ground(name: str, soil_name: str) -> None:
    # soft and firm soil at the default 4 ms step: each preset's scaled inertias keep the
    # step stable (the K10-class rover with the default rover's 0.015 kg·m² wheel did not)
    terrain = make_terrain(np.zeros((30, 30)), 0.2, "npy")
    path = np.array([[1.0, 3.0, 0.0], [2.0, 3.0, 0.0], [3.0, 3.0, 0.0]])
    params = DynamicsParams.for_rover(ROVER_PRESETS[name]).with_sim(max_drive_s=60.0)
    run = simulate_path(terrain, path, params, SOIL_PRESETS[soil_name])
    assert run.status == "reached", run.event


def test_wheel_spin_inertia_scales_with_mass_and_radius_squared() -> None:
    assert Rover().spin_inertia_kg_m2 == 0.015
    bigger = Rover(mass_kg=2 * Rover().mass_kg, wheel_radius_m=0.18)
    assert bigger.spin_inertia_kg_m2 == pytest.approx(0.015 * 2 * 4)
    given = Rover.from_dict({"drive": {"spin_inertia_kg_m2": 0.2}})
    assert DynamicsParams.for_rover(given).drive.spin_inertia_kg_m2 == 0.2


# --- bad fields ----------------------------------------------------------------------------------
BAD_ROVERS: list[tuple[dict[str, Any], str]] = [
    ({"mass_kg": -1}, "rover.mass_kg"),
    ({"wheel_radius_m": 0}, "rover.wheel_radius_m"),
    ({"wheel_width_m": "wide"}, "rover.wheel_width_m"),
    ({"com_height_m": 0}, "rover.com_height_m"),
    ({"max_inclination_deg": 95}, "rover.max_inclination_deg"),
    ({"inertia_kg_m2": {"xx": -1, "yy": 1, "zz": 1}}, "rover.inertia_kg_m2"),
    ({"inertia_kg_m2": {"xx": 1, "yy": 1, "zz": 5}}, "rover.inertia_kg_m2"),
    ({"drive": {"gear_efficiency": 1.5}}, "rover.drive.gear_efficiency"),
    ({"drive": {"brand": "acme"}}, "rover.drive.brand"),
    ({"steering": {"rate_limit_deg_s": 0}}, "rover.steering.rate_limit_deg_s"),
    ({"body": "venus"}, "rover.body"),
    ({"gravity_m_s2": 100}, "rover.gravity_m_s2"),
    ({"gravity_m_s2": 1.62, "body": "earth"}, "rover.gravity_m_s2"),
    ({"colour": "red"}, "rover.colour"),
]


@pytest.mark.parametrize(("bad", "field"), BAD_ROVERS)
def test_a_bad_rover_field_is_refused_naming_it(bad: dict[str, Any], field: str) -> None:
    with pytest.raises(InputError) as caught:
        planning_inputs({"start_m": START, "goal_m": GOAL, "rover": bad})
    assert caught.value.field == field, caught.value
    assert field.split(".")[-1] in str(caught.value)


def _write(tmp_path: Path, name: str, obj: Any) -> str:
    path = tmp_path / name
    path.write_text(json.dumps(obj))
    return str(path)


@pytest.mark.parametrize(("bad", "field"), BAD_ROVERS[:4] + BAD_ROVERS[7:])
def test_a_bad_rover_file_exits_2_naming_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], bad: dict[str, Any], field: str
) -> None:
    code = main(["plan", "--plan-only", "--rover-file", _write(tmp_path, "r.json", bad)])
    err = capsys.readouterr().err
    assert code == 2
    assert "--rover-file" in err and field in err


def test_bad_soil_file_and_unreadable_files_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    soil = {**DEFAULT_SOIL.to_dict(), "friction_angle_deg": 80}
    assert main(["plan", "--plan-only", "--soil-file", _write(tmp_path, "s.json", soil)]) == 2
    assert "soil.friction_angle_deg" in capsys.readouterr().err
    assert main(["plan", "--plan-only", "--rover-file", str(tmp_path / "none.json")]) == 2
    assert "cannot read --rover-file" in capsys.readouterr().err
    (tmp_path / "broken.json").write_text("{")
    assert main(["plan", "--plan-only", "--rover-file", str(tmp_path / "broken.json")]) == 2
    assert "not valid JSON" in capsys.readouterr().err
    with pytest.raises(SystemExit) as usage:  # argparse's own exit 2
        main(["plan", "--plan-only", "--max-inclination-deg", "steep"])
    assert usage.value.code == 2
    assert "number of degrees or auto" in capsys.readouterr().err


# --- the planner follows the rover ---------------------------------------------------------------
def test_footprint_and_contact_points_follow_the_rover() -> None:
    big = rover_preset("k10-class-100kg")
    small = rover_preset("micro-lunar-10kg")
    d = 0.16
    for rover in (big, small, Rover()):
        grid, _, _ = footprint_stencil(rover, d)
        assert np.ptp(grid[:, 0]) == pytest.approx(rover.wheelbase_m + 2 * rover.wheel_radius_m)
        assert np.ptp(grid[:, 1]) == pytest.approx(rover.track_m + rover.wheel_width_m)
        pts = contact_points(rover)
        assert np.ptp(pts[:, 0]) == pytest.approx(rover.wheelbase_m)
        assert np.ptp(pts[:, 1]) == pytest.approx(rover.track_m)
    terrain = fractal_terrain(FractalSpec(size_m=4.0, nodes=25, sigma_m=0.1, seed=3))
    roll_big = compute_edge_features(terrain, big).roll_rad
    roll_small = compute_edge_features(terrain, small).roll_rad
    assert not np.allclose(np.nan_to_num(roll_big), np.nan_to_num(roll_small))


def test_a_rover_file_of_another_size_gives_another_plan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_default, out_big = tmp_path / "default.json", tmp_path / "big.json"
    big = {"wheelbase_m": 1.2, "track_m": 1.1, "wheel_radius_m": 0.2, "mass_kg": 120}
    assert main(["plan", "--plan-only", "--out", str(out_default)]) == 0
    assert (
        main(
            [
                "plan",
                "--plan-only",
                "--rover-file",
                _write(tmp_path, "big.json", big),
                "--out",
                str(out_big),
            ]
        )
        == 0
    )
    capsys.readouterr()
    a, b = json.loads(out_default.read_text()), json.loads(out_big.read_text())
    assert b["rover"]["footprint_length_m"] == pytest.approx(1.2 + 0.4)
    assert b["rover"]["footprint_width_m"] == pytest.approx(1.1 + 0.11)
    assert b["planner"]["similarity_m"] == pytest.approx(1.21)  # the rover's width
    assert [c["path_xyz"] for c in a["candidates"]] != [c["path_xyz"] for c in b["candidates"]]


# --- max_inclination_deg auto ----------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(ROVER_PRESETS))
def test_auto_lies_between_zero_and_the_stability_limit(name: str) -> None:
    rover = ROVER_PRESETS[name]
    limit = climb_limit(rover, DEFAULT_SOIL)
    roll, pitch = static_stability_deg(rover)
    assert limit.stability_limit_deg == min(roll, pitch)
    assert 0 < limit.max_inclination_deg <= limit.stability_limit_deg
    if limit.limited_by == "climbing slip":  # the root: the wheel pulls just the slope there
        from roverpath.terramechanics.climb import climbing_pull_margin_n
        from roverpath.terramechanics.contact import ContactModel
        from roverpath.terramechanics.wheel import WheelParams

        model = ContactModel(DEFAULT_SOIL, WheelParams.from_rover(rover), rover.gravity_m_s2)
        w = rover.static_wheel_load_n
        margin = climbing_pull_margin_n(model, w, limit.max_inclination_deg, DEFAULT_SLIP_LIMIT)
        assert abs(margin) < 1e-6 * w


@pytest.mark.parametrize(
    ("field", "values"),
    [("friction_angle_deg", (30.0, 34.0, 38.0, 42.0)), ("cohesion_pa", (0.0, 400.0, 800.0, 2e3))],
)
def test_auto_is_steeper_on_firmer_soil(field: str, values: tuple[float, ...]) -> None:
    slopes = [
        climb_limit(Rover(), replace(DEFAULT_SOIL, **{field: v})).max_inclination_deg
        for v in values
    ]
    assert all(b > a for a, b in itertools.pairwise(slopes)), slopes


def test_auto_is_capped_by_the_static_stability_of_a_tall_rover() -> None:
    tall = Rover(com_height_m=2.0)  # roll stability atan(0.23 / 2) ≈ 6.6°
    limit = climb_limit(tall, DEFAULT_SOIL)
    assert limit.limited_by == "static stability"
    assert limit.max_inclination_deg == pytest.approx(math.degrees(math.atan2(0.23, 2.0)))


def test_auto_in_a_request_sets_the_threshold_and_says_how() -> None:
    inputs = planning_inputs(
        {"start_m": START, "goal_m": GOAL, "planner": {"max_inclination_deg": "auto"}}
    )
    expected = climb_limit(Rover(), DEFAULT_SOIL)
    assert inputs.rover.max_inclination_deg == expected.max_inclination_deg
    info = inputs.max_inclination_dict()
    assert info["mode"] == "auto" and info["slip_limit"] == DEFAULT_SLIP_LIMIT
    assert info["limited_by"] == "climbing slip"
    fixed = planning_inputs({"start_m": START, "goal_m": GOAL, "planner": {}})
    assert fixed.max_inclination_dict() == {"mode": "given", "max_inclination_deg": 15.0}


def test_cli_auto_and_body_show_in_the_plan(tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    code = main(
        [
            "plan",
            "--plan-only",
            "--max-inclination-deg",
            "auto",
            "--body",
            "moon",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    doc = json.loads(out.read_text())
    expected = climb_limit(rover_preset("default").on_body("moon"), DEFAULT_SOIL)
    assert doc["planner"]["max_inclination_deg_used"] == expected.max_inclination_deg
    assert doc["planner"]["max_inclination"]["mode"] == "auto"
    assert doc["rover"]["gravity_m_s2"] == BODY_GRAVITY_M_S2["moon"]
    assert doc["rover"]["body"] == "moon"


def test_auto_on_several_soils_is_the_weakest_soils_limit() -> None:
    soils = [SOIL_PRESETS[n] for n in ("lete-sand", "dry-sand", "apollo-lunar-soil")]
    each = {s.name: climb_limit(Rover(), s) for s in soils}
    limit = climb_limit_on_soils(Rover(), soils)
    weakest = min(each.values(), key=lambda c: c.max_inclination_deg)
    assert limit.soil == weakest.soil == "dry-sand"
    assert limit.max_inclination_deg == weakest.max_inclination_deg
    assert limit.soils == {n: c.max_inclination_deg for n, c in each.items()}
    assert limit.to_dict()["soils"] == limit.soils and "weakest" in limit.to_dict()["rule"]
    # one soil: the single-soil limit, with its own entry
    one = climb_limit_on_soils(Rover(), [SOIL_PRESETS["lete-sand"]])
    assert one.max_inclination_deg == each["lete-sand"].max_inclination_deg
    with pytest.raises(InputError):
        climb_limit_on_soils(Rover(), [])


def test_auto_with_a_soil_map_waits_for_the_maps_soils() -> None:
    """The request's own soil says nothing of a soil map's cells: ``auto`` there is derived
    on the soils the map uses (the request's soil was used before)."""
    request = {
        "start_m": START,
        "goal_m": GOAL,
        "soil": "apollo-lunar-soil",
        "soil_map_id": "a" * 32,
        "planner": {"max_inclination_deg": "auto"},
    }
    inputs = planning_inputs(request)
    assert inputs.inclination_auto and inputs.climb is None
    on_map = inputs.on_soils(("dry-sand", "lete-sand"))
    expected = climb_limit(Rover(), SOIL_PRESETS["dry-sand"])
    assert on_map.rover.max_inclination_deg == expected.max_inclination_deg
    info = on_map.max_inclination_dict()
    assert info["mode"] == "auto" and info["soil"] == "dry-sand"
    assert set(info["soils"]) == {"dry-sand", "lete-sand"}
    # a number stays a number on any map
    fixed = planning_inputs({**request, "planner": {"max_inclination_deg": 12}})
    assert fixed.on_soils(("dry-sand",)).max_inclination_dict()["max_inclination_deg"] == 12


def test_cli_auto_on_a_soil_map_follows_the_maps_weakest_soil(tmp_path: Path) -> None:
    classes = np.zeros((50, 50), dtype=np.uint8)  # the default terrain's grid
    classes[25:] = 1
    soil_map = tmp_path / "soil.npy"
    np.save(soil_map, classes)
    out = tmp_path / "plan.json"
    argv = ["plan", "--plan-only", "--max-inclination-deg", "auto", "--out", str(out)]
    argv += ["--soil", "apollo-lunar-soil", "--soil-map", str(soil_map)]
    assert main([*argv, "--soil-legend", "0=lete-sand,1=dry-sand"]) == 0
    doc = json.loads(out.read_text())
    expected = climb_limit(Rover(), SOIL_PRESETS["dry-sand"])
    planner = doc["planner"]
    assert planner["max_inclination_deg_used"] == expected.max_inclination_deg
    assert planner["max_inclination"]["soil"] == "dry-sand"
    assert set(planner["max_inclination"]["soils"]) == {"dry-sand", "lete-sand"}


def test_demo_plan_with_the_default_rover_is_unchanged_by_the_new_fields() -> None:
    # the default rover given as an object plans exactly as the preset name does
    terrain = fractal_terrain(DEFAULT_DEMO_SPEC)
    a = plan_candidates(terrain, (1.0, 1.0), (7.0, 7.0), Rover(), PlannerSpec())
    as_object = Rover.from_dict({})
    b = plan_candidates(terrain, (1.0, 1.0), (7.0, 7.0), as_object, PlannerSpec())
    assert [c.path_xyz_m.tolist() for c in a.candidates] == [
        c.path_xyz_m.tolist() for c in b.candidates
    ]


def test_wheel_takes_a_soil_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    soil = SOIL_PRESETS["dry-sand"].to_dict()
    assert main(["wheel", "--soil", "dry-sand", "--slip", "0.3", "--json"]) == 0
    by_name = json.loads(capsys.readouterr().out)
    path = _write(tmp_path, "soil.json", soil)
    assert main(["wheel", "--soil-file", path, "--slip", "0.3", "--json"]) == 0
    by_file = json.loads(capsys.readouterr().out)
    forces = ("sinkage_m", "fx_n", "fy_n", "fz_n", "torque_nm")
    assert [by_file[k] for k in forces] == [by_name[k] for k in forces]
    assert main(["wheel", "--soil-file", _write(tmp_path, "bad.json", {"cohesion_pa": 1})]) == 2
    assert "friction_angle_deg" in capsys.readouterr().err


@pytest.mark.parametrize("soil_name", sorted(SOIL_PRESETS))
def test_auto_is_where_the_steady_climbing_slip_reaches_the_limit(soil_name: str) -> None:
    # the inverse question, answered by steady_state.climbing_slip's own bracketing: at the
    # threshold auto gives, the wheel's steady climbing slip is the slip limit
    from roverpath.terramechanics.contact import ContactModel
    from roverpath.terramechanics.steady_state import climbing_slip
    from roverpath.terramechanics.wheel import WheelParams

    rover, soil = Rover(), SOIL_PRESETS[soil_name]
    limit = climb_limit(rover, soil)
    model = ContactModel(soil, WheelParams.from_rover(rover), rover.gravity_m_s2)
    slip = climbing_slip(model, rover.static_wheel_load_n, math.radians(limit.max_inclination_deg))
    assert slip == pytest.approx(DEFAULT_SLIP_LIMIT, abs=1e-6)
