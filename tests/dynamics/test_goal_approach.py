"""The end of a run: a path that curls into its goal, the goal rule, and why runs end.

Issue 15 §5: on demo seed 6 two candidates curl into the goal more tightly than the rover
can turn (0.6 m radius); the rover passed 0.11 m and 0.14 m beside the goal, outside the
0.1 m tolerance, drove on past the end (progress 12.17 m along an 11.37 m path) and ended
``deviated``. A run now ends ``reached`` when it passes the goal within the arrival radius,
progress never exceeds the path's length, and a run that still ends ``deviated``, ``timeout``
or ``stuck`` in its final approach says how close it came.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from dynamics_scenes import plane

from roverpath.dynamics import DynamicsParams, simulate_path
from roverpath.dynamics import kernel as kn
from roverpath.dynamics import reference as ref
from roverpath.dynamics.simulate import _cum
from roverpath.pipeline import run_pipeline
from roverpath.terrain.fractal import (
    DEFAULT_DEMO_GOAL_M,
    DEFAULT_DEMO_SPEC,
    DEFAULT_DEMO_START_M,
    fractal_terrain,
)

#: Demo-like terrains (``roverpath terrain fractal --demo --seed N``) the family test drives.
SEEDS = tuple(range(1, 13))
PHYSICAL_ENDS = {"reached", "stuck", "rollover"}


def curl_path(radius_m: float = 0.3, sweep_deg: float = 120.0) -> np.ndarray:
    """2.5 m east along y = 3 m, then an arc of ``radius_m`` turning left by ``sweep_deg``
    into the goal: tighter than the rover's 0.6 m turning radius."""
    straight = np.column_stack([np.linspace(1.5, 4.0, 32), np.full(32, 3.0)])
    a = np.radians(np.linspace(-90.0, -90.0 + sweep_deg, 12))[1:]
    arc = np.column_stack([4.0 + radius_m * np.cos(a), 3.0 + radius_m + radius_m * np.sin(a)])
    xy = np.vstack([straight, arc])
    return np.column_stack([xy, np.zeros(len(xy))])


def _with_arrival_radius(radius_m: float) -> DynamicsParams:
    p = DynamicsParams()
    return replace(p, outcome=replace(p.outcome, arrival_radius_m=radius_m))


def test_a_path_curling_into_its_goal_ends_reached_passing_beside_the_goal() -> None:
    terrain, path = plane(), curl_path()
    run = simulate_path(terrain, path, DynamicsParams())
    ev = run.event
    assert run.status == "reached"
    assert int(run.summary[kn.U_REACH_RULE]) == kn.GOAL_PASSED
    assert DynamicsParams().outcome.goal_tolerance_m < ev["closest_goal_m"] <= 0.2
    assert "passed the goal" in ev["detail"]
    assert run.summary[kn.U_PROGRESS] <= run.path_length_m
    # the closest approach recorded is the closest the series saw (within the 10 Hz spacing)
    gx, gy = path[-1, :2]
    seen = np.hypot(run.column("x_m") - gx, run.column("y_m") - gy).min()
    assert ev["closest_goal_m"] == pytest.approx(seen, abs=0.01)


def test_without_the_arrival_radius_the_same_run_overshoots_and_says_so() -> None:
    # what every such run did before: on past the goal until the cross-track limit
    terrain, path = plane(), curl_path()
    run = simulate_path(terrain, path, _with_arrival_radius(1e-6))
    assert run.status == "deviated"
    assert run.summary[kn.U_PROGRESS] <= run.path_length_m  # bounded by the path
    assert "final approach" in run.event["detail"]
    assert run.event["closest_goal_m"] == pytest.approx(
        simulate_path(terrain, path, DynamicsParams()).event["closest_goal_m"], abs=1e-9
    )


def test_a_straight_run_still_reaches_within_the_tolerance() -> None:
    terrain = plane()
    path = curl_path(sweep_deg=0.0)[:32]
    run = simulate_path(terrain, path, DynamicsParams())
    assert run.status == "reached"
    assert int(run.summary[kn.U_REACH_RULE]) == kn.GOAL_WITHIN
    # the summary's value: the event's is rounded to 0.1 mm and may round up to the tolerance
    assert run.summary[kn.U_CLOSEST_GOAL] < DynamicsParams().outcome.goal_tolerance_m


# --- the compiled follower's geometry and goal rule are the readable reference's -------------
def test_nearest_on_path_equals_the_reference_and_never_runs_past_the_goal() -> None:
    path = curl_path()
    cum = _cum(path)
    rng = np.random.default_rng(3)
    points = np.vstack(
        [
            rng.uniform([1.0, 2.4], [4.8, 3.9], (400, 2)),
            path[-1, :2] + rng.normal(0.0, 0.3, (100, 2)),  # around and past the goal
            # behind the start
            path[0, :2] - np.column_stack([rng.uniform(0, 1, 50), rng.normal(0, 0.2, 50)]),
        ]
    )
    for x, y in points:
        for hint in (0, 20, len(path) - 2):
            got = kn.nearest_on_path(path, cum, x, y, hint)
            want = ref.nearest_on_path(path, cum, x, y, hint)
            assert got[0] == want[0]
            assert got[1] == pytest.approx(want[1], abs=1e-12)
            assert got[2] == pytest.approx(want[2], abs=1e-12)
            assert got[1] <= cum[-1]
    # past the goal the cross-track error is the distance to the goal
    gx, gy = path[-1, :2]
    _, progress, xte = kn.nearest_on_path(path, cum, gx + 0.05, gy + 0.4, len(path) - 2)
    assert progress == cum[-1]
    assert abs(xte) == pytest.approx(math.hypot(0.05, 0.4))


def test_the_lookahead_point_equals_the_reference_and_stops_at_the_goal() -> None:
    path = curl_path()
    cum = _cum(path)
    for s in np.linspace(-0.2, cum[-1] + 1.0, 97):
        got = kn.point_at(path, cum, s + 0.5, 0)
        want = ref.lookahead_point(path, cum, s, 0.5)
        assert got == pytest.approx(want, abs=1e-12)
    assert kn.point_at(path, cum, cum[-1] - 0.1 + 0.5, 0) == tuple(path[-1, :2])


@pytest.mark.parametrize(
    ("distance", "closest", "progress", "expected"),
    [
        (0.09, 0.09, 2.0, kn.GOAL_WITHIN),  # within the tolerance, anywhere
        (0.114, 0.11, 2.9, kn.GOAL_NOT_YET),  # risen 4 mm: not yet moving away
        (0.116, 0.11, 2.9, kn.GOAL_PASSED),  # risen 6 mm in the final approach
        (0.116, 0.11, 2.0, kn.GOAL_NOT_YET),  # not in the final approach (1 m left)
        (0.30, 0.21, 2.9, kn.GOAL_NOT_YET),  # passed outside the arrival radius
        (0.25, 0.19, 2.9, kn.GOAL_PASSED),  # closest inside the radius, now outside it
    ],
)
def test_the_goal_rule_equals_the_reference(
    distance: float, closest: float, progress: float, expected: int
) -> None:
    params = DynamicsParams()
    length = 3.0
    want = ref.goal_outcome(params, distance, closest, progress, length)
    got = kn.goal_outcome(params.pack(), distance, closest, progress, length)
    assert got == want == expected


# --- demo-like terrains: seed 6 reproduced, and every run ends for a reason ------------------
@pytest.fixture(scope="module")
def seed_runs() -> dict[int, object]:
    """Every candidate of every seed, driven once on the default soil (about 30 s)."""
    return {
        seed: run_pipeline(
            fractal_terrain(replace(DEFAULT_DEMO_SPEC, seed=seed)),
            DEFAULT_DEMO_START_M,
            DEFAULT_DEMO_GOAL_M,
        )
        for seed in SEEDS
    }


def test_seed_6_candidates_that_curl_into_the_goal_reach_it(seed_runs) -> None:
    result = seed_runs[6]
    for label in ("C", "D"):
        run = result.runs[label]
        assert run.status == "reached", (label, run.event)
        assert int(run.summary[kn.U_REACH_RULE]) == kn.GOAL_PASSED
        assert run.event["closest_goal_m"] <= 0.2
        assert run.summary[kn.U_PROGRESS] <= run.path_length_m


def test_every_run_over_twelve_demo_terrains_ends_for_a_physical_reason(seed_runs) -> None:
    outcomes: dict[str, int] = {}
    for seed, result in seed_runs.items():
        for label, run in result.runs.items():
            outcomes[run.status] = outcomes.get(run.status, 0) + 1
            ev = run.event
            assert run.summary[kn.U_PROGRESS] <= run.path_length_m, (seed, label)
            assert ev["detail"], (seed, label)
            if run.status not in PHYSICAL_ENDS:
                # a deviated or timed-out run must say why: its cause in numbers, and in the
                # final approach how close it came to the goal
                assert ev["closest_goal_m"] is not None, (seed, label, ev)
                cause = "cross-track error" if run.status == "deviated" else "time limit"
                assert cause in ev["detail"], (seed, label, ev)
                final = ev["progress_m"] + run.params.follower.lookahead_m >= run.path_length_m
                assert not final or "final approach" in ev["detail"], (seed, label, ev)
    # on these twelve terrains no run ends deviated or timed out any more (2 did: seed 6 C, D)
    assert set(outcomes) <= PHYSICAL_ENDS, outcomes
    assert outcomes.get("reached", 0) >= 30
