"""Planning on a soil map: the effort-equivalent length of Eq. (4) and impassable soils.

The key scene: a flat 8 × 6 m map with a steep mound in the middle (its core over the 15° limit),
start and goal west and east of it on the centre line, so every route goes round the mound by
the north or by the south, and the scene is mirror-symmetric about the centre line. With one
soil the two sides are equal; with loose soil on one half and firm soil on the other, every
candidate, and the recommendation, must take the firm side, and the simulation must agree that
the loose side costs more energy.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from numpy.typing import NDArray

from roverpath.dynamics import DynamicsParams, simulate_path
from roverpath.errors import InputError, PlacementError
from roverpath.pipeline import PipelineResult, run_pipeline
from roverpath.planning import PlannerSpec, plan_candidates
from roverpath.planning.features import compute_edge_features, with_soil_effort
from roverpath.planning.graph import build_graph
from roverpath.planning.soil_cost import soil_costs
from roverpath.rover import Rover
from roverpath.terrain.model import Terrain, make_terrain
from roverpath.terrain.soil_map import SoilMap, make_soil_map, uniform_soil_map
from roverpath.terramechanics import SOIL_PRESETS

FIRM, LOOSE = "lete-sand", "lunar-regolith-simulant"
CELL_M, COLS, ROWS = 0.1, 81, 61
CENTRE_Y_M = 3.0
START_M, GOAL_M = (1.0, CENTRE_Y_M), (7.0, CENTRE_Y_M)
SPEC = PlannerSpec(max_candidates=4)


def mound_terrain() -> Terrain:
    x = np.arange(COLS) * CELL_M
    y = (ROWS - 1 - np.arange(ROWS)) * CELL_M
    X, Y = np.meshgrid(x, y)
    z = 0.8 * np.exp(-((X - 4.0) ** 2 + (Y - CENTRE_Y_M) ** 2) / (2 * 0.5**2))
    return make_terrain(z, CELL_M, "synthetic")


TERRAIN = mound_terrain()


def half_loose(loose_side: str) -> SoilMap:
    """Loose soil on one half (the centre row with it, where start and goal lie), firm on the
    other; the two maps are mirror images of each other."""
    y = (ROWS - 1 - np.arange(ROWS))[:, None] * CELL_M * np.ones((1, COLS))
    loose = y >= CENTRE_Y_M - 1e-9 if loose_side == "north" else y <= CENTRE_Y_M + 1e-9
    return make_soil_map(loose.astype(np.uint8), {0: FIRM, 1: LOOSE}, TERRAIN)


def mirrored(path_xyz_m: NDArray[np.float64]) -> NDArray[np.float64]:
    out = path_xyz_m.copy()
    out[:, 1] = 2 * CENTRE_Y_M - out[:, 1]
    return out


def side_of(nodes: NDArray[np.int64]) -> set[str]:
    """'north' / 'south' for the nodes off the centre row (row 30)."""
    centre = (ROWS - 1) // 2
    return {"north" if r < centre else "south" for r in nodes[:, 0] if r != centre}


@pytest.fixture(scope="module")
def runs() -> dict[str, PipelineResult]:
    return {
        "uniform": run_pipeline(
            TERRAIN, START_M, GOAL_M, spec=SPEC, soil_map=uniform_soil_map(TERRAIN, LOOSE)
        ),
        "loose north": run_pipeline(
            TERRAIN, START_M, GOAL_M, spec=SPEC, soil_map=half_loose("north")
        ),
        "loose south": run_pipeline(
            TERRAIN, START_M, GOAL_M, spec=SPEC, soil_map=half_loose("south")
        ),
    }


def recommended(result: PipelineResult):  # type: ignore[no-untyped-def]
    label = result.recommendation.label
    assert label is not None
    return next(c for c in result.planning.candidates if c.label == label)


def test_with_one_soil_the_north_and_south_routes_are_mirror_images(
    runs: dict[str, PipelineResult],
) -> None:
    result = runs["uniform"]
    assert {s for c in result.planning.candidates for s in side_of(c.nodes)} == {
        "north",
        "south",
    }  # the sweep finds routes on both sides
    best = recommended(result)
    # the mirror image of the recommended route is just as good a plan ...
    graph = build_graph(compute_edge_features(TERRAIN, Rover()))
    w = SPEC.sweep.weights(best.planning_cost_w_l).vector()
    flipped = best.nodes.copy()
    flipped[:, 0] = ROWS - 1 - flipped[:, 0]
    assert graph.path_cost(flipped, w) == pytest.approx(graph.path_cost(best.nodes, w), rel=1e-6)
    # ... and drives the same: the simulation is mirror-symmetric (1 %: the follower's
    # discrete control ticks and float round-off are not)
    energy = result.runs[best.label].energy_wh
    mirror_run = simulate_path(
        TERRAIN, mirrored(best.smoothed_xyz_m), result.params, soil_map=result.soil_map
    )
    assert mirror_run.status == "reached"
    assert mirror_run.energy_wh == pytest.approx(energy, rel=0.01)


@pytest.mark.parametrize(
    ("case", "firm_side"), [("loose north", "south"), ("loose south", "north")]
)
def test_with_one_half_loose_every_candidate_and_the_recommendation_take_the_firm_half(
    runs: dict[str, PipelineResult], case: str, firm_side: str
) -> None:
    result = runs[case]
    assert len(result.planning.candidates) >= 2
    for cand in result.planning.candidates:
        assert side_of(cand.nodes) == {firm_side}, cand.label
        assert result.runs[cand.label].status == "reached"
    best = recommended(result)
    assert side_of(best.nodes) == {firm_side}
    # the same route on the loose side, simulated: it costs clearly more energy (the flat
    # ground energies differ by a factor of two, docs/planning.md)
    energy = result.runs[best.label].energy_wh
    loose_run = simulate_path(
        TERRAIN, mirrored(best.smoothed_xyz_m), result.params, soil_map=result.soil_map
    )
    assert loose_run.status == "reached"
    assert loose_run.energy_wh > 1.5 * energy
    # and the firm route beats the best one-soil (all loose) route too
    assert energy < 0.7 * runs["uniform"].runs[recommended(runs["uniform"]).label].energy_wh


def test_swapping_the_halves_mirrors_the_recommended_route(
    runs: dict[str, PipelineResult],
) -> None:
    a = recommended(runs["loose north"])
    b = recommended(runs["loose south"])
    ea = runs["loose north"].runs[a.label].energy_wh
    eb = runs["loose south"].runs[b.label].energy_wh
    # not necessarily the same node path (near-ties in the sweep break differently under
    # float32 features), but routes of the same quality: 3 % in energy, 0.3 m in length
    assert eb == pytest.approx(ea, rel=0.03)
    assert abs(a.length_m - b.length_m) < 0.3


def test_soil_map_notes_travel_in_the_plan_and_the_simulation_settings(
    runs: dict[str, PipelineResult],
) -> None:
    payload = json.loads(json.dumps(runs["loose north"].to_dict(), allow_nan=False))
    soil = payload["planner"]["soil"]
    assert soil["legend"] == {"0": FIRM, "1": LOOSE}
    assert soil["class_counts"]["1"] == 31 * COLS
    assert soil["costs"][FIRM]["factor"] == pytest.approx(0.503, abs=0.01)
    assert soil["costs"][LOOSE]["factor"] == 1.0
    assert "classes" not in soil
    settings = payload["simulation_settings"]["soil_map"]
    assert settings["legend"] == {"0": FIRM, "1": LOOSE}
    assert settings["class_counts"] == {"0": 30 * COLS, "1": 31 * COLS}


def test_a_uniform_soil_map_plans_exactly_like_no_map() -> None:
    plain = plan_candidates(TERRAIN, START_M, GOAL_M, spec=SPEC)
    assert "soil" not in plain.to_dict()["planner"]
    for soil in (FIRM, LOOSE):
        mapped = plan_candidates(
            TERRAIN, START_M, GOAL_M, spec=SPEC, soil_map=uniform_soil_map(TERRAIN, soil)
        )
        assert len(mapped.candidates) == len(plain.candidates)
        for a, b in zip(plain.candidates, mapped.candidates, strict=True):
            assert np.array_equal(a.nodes, b.nodes)
            assert a.planning_cost == b.planning_cost
        assert mapped.normalisation == plain.normalisation


def test_soil_factors_are_the_flat_ground_energy_per_metre_relative_to_the_default_soil() -> None:
    costs = soil_costs(tuple(sorted(SOIL_PRESETS)))
    assert costs[LOOSE].factor == 1.0
    assert costs[FIRM].factor == pytest.approx(0.503, abs=0.005)
    assert all(c.passable for c in costs.values())
    # self-propelled: the firm sand needs far less slip and sinks a tenth as deep
    assert costs[FIRM].self_propelled_slip < 0.5 * costs[LOOSE].self_propelled_slip
    assert costs[FIRM].sinkage_m < 0.15 * costs[LOOSE].sinkage_m
    # the mechanical wheel work alone would overstate the saving (no idle power in it)
    work = costs[FIRM].wheel_work_j_per_m / costs[LOOSE].wheel_work_j_per_m
    assert work < 0.3 < costs[FIRM].factor


def test_the_factor_does_not_depend_on_which_soil_is_the_reference() -> None:
    # the map-maximum normalisation of Eq. (4) divides the factor's reference out: scaling
    # every factor (another reference soil) leaves every edge cost unchanged up to rounding
    rover = Rover()
    features = compute_edge_features(TERRAIN, rover)
    rows, names = half_loose("north").table()
    costs = soil_costs(names)
    factor = np.array([costs[n].factor for n in names])[rows]
    blocked = np.zeros(TERRAIN.shape, dtype=bool)
    w = SPEC.sweep.weights(0.4).vector()
    dense = [
        build_graph(with_soil_effort(features, rover, CELL_M, scale * factor, blocked)).dense_costs(
            w
        )
        for scale in (1.0, 1.0 / costs[FIRM].factor)
    ]
    ok = features.traversable
    assert np.allclose(dense[0][ok], dense[1][ok], rtol=1e-6)
    # and the factor does change the costs: the loose half's edges weigh more than the firm's
    plain = build_graph(features).dense_costs(w)
    assert not np.allclose(dense[0][ok], plain[ok], rtol=1e-3)


HEAVY = Rover().with_overrides(name="heavy", mass_kg=400.0)


def test_soil_that_cannot_carry_the_wheel_load_blocks_its_cells() -> None:
    # a 400 kg rover sinks to its axles on the loose simulant but not on LETE sand
    costs = soil_costs((FIRM, LOOSE), HEAVY)
    assert costs[FIRM].passable and not costs[LOOSE].passable
    assert "cannot carry" in (costs[LOOSE].reason or "")
    # loose north of y = 3.5 m (start and goal on firm ground): every route goes south
    y = (ROWS - 1 - np.arange(ROWS))[:, None] * CELL_M * np.ones((1, COLS))
    soil_map = make_soil_map((y > 3.5).astype(np.uint8), {0: FIRM, 1: LOOSE}, TERRAIN)
    result = plan_candidates(TERRAIN, START_M, GOAL_M, HEAVY, SPEC, soil_map=soil_map)
    assert result.candidates
    footprint_half_width = 0.5 * HEAVY.footprint_width_m
    for cand in result.candidates:
        assert side_of(cand.nodes) == {"south"}
        assert cand.path_xyz_m[:, 1].max() <= 3.5 - footprint_half_width + 1e-9
    assert result.to_dict()["planner"]["soil"]["costs"][LOOSE]["passable"] is False


def test_a_start_on_impassable_soil_is_refused_naming_the_soil() -> None:
    soil_map = uniform_soil_map(TERRAIN, LOOSE)
    with pytest.raises(PlacementError, match="soil the rover cannot drive on"):
        plan_candidates(TERRAIN, START_M, GOAL_M, HEAVY, SPEC, soil_map=soil_map)


def test_a_soil_map_of_another_grid_is_refused() -> None:
    other = make_terrain(np.zeros((10, 10)), CELL_M, "synthetic")
    with pytest.raises(InputError, match="same grid"):
        plan_candidates(TERRAIN, START_M, GOAL_M, soil_map=uniform_soil_map(other, FIRM))


def test_dynamics_params_set_the_speed_the_factors_assume() -> None:
    base = DynamicsParams()
    slow = replace(base, follower=replace(base.follower, speed_m_s=0.03))
    fast_costs = soil_costs((FIRM, LOOSE))
    slow_costs = soil_costs((FIRM, LOOSE), params=slow)
    # idle power weighs twice as much per metre at half the speed: firm ground saves less
    assert slow_costs[FIRM].factor > fast_costs[FIRM].factor
