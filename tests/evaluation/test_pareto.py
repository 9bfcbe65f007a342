"""The Pareto view of candidate runs (roverpath.evaluation.pareto) on constructed cases."""

from __future__ import annotations

import itertools

import pytest

from roverpath.evaluation.pareto import dominates, pareto_front, pareto_view


def sim(energy: float, elapsed: float, roll: float, pitch: float, slip: float, **kw: object):
    return {
        "status": "reached",
        "energy_wh": energy,
        "elapsed_s": elapsed,
        "max_roll_deg": roll,
        "max_pitch_deg": pitch,
        "max_slip_ratio": slip,
        **kw,
    }


def test_dominance_needs_no_worse_everywhere_and_better_somewhere() -> None:
    assert dominates([1, 1], [1, 2])
    assert not dominates([1, 2], [1, 2])  # equal points do not dominate each other
    assert not dominates([1, 3], [2, 2])  # a trade-off
    assert not dominates([2, 2], [1, 3])


def test_a_constructed_front() -> None:
    sims = {
        "A": sim(1.0, 100, 9, 5, 0.5),  # cheapest and fastest, tilts most
        "B": sim(1.2, 120, 4, 4, 0.3),  # a trade-off: on the front
        "C": sim(1.3, 130, 5, 5, 0.4),  # worse than B on every count
        "D": sim(1.2, 120, 4, 4, 0.3),  # identical to B: both stay on the front
        "E": sim(2.0, 200, 2, 2, 0.1),  # the most stable
    }
    view = pareto_view(sims)
    assert view["front"] == ["A", "B", "D", "E"]
    assert view["dominated_by"]["C"] == ["B", "D"]
    assert view["values"]["A"]["max_tilt_deg"] == 9  # the larger of roll and pitch


def test_runs_that_did_not_reach_take_no_part() -> None:
    sims = {
        "A": sim(0.2, 20, 1, 1, 0.1, status="stuck"),  # would dominate everything
        "B": sim(1.0, 100, 5, 5, 0.3),
        "C": sim(1.1, 110, 6, 6, 0.4),
    }
    view = pareto_view(sims)
    assert view["front"] == ["B"]
    assert "A" in view["not_eligible"] and "stuck" in view["not_eligible"]["A"]


def test_the_front_of_one_objective_is_its_minimum() -> None:
    sims = {k: sim(e, 1, 1, 1, 1) for k, e in zip("ABCD", [3.0, 1.0, 2.0, 1.0], strict=True)}
    assert pareto_view(sims, ["energy_wh"])["front"] == ["B", "D"]


@pytest.mark.parametrize("seed", range(5))
def test_the_front_matches_a_brute_force_definition(seed: int) -> None:
    import random

    rnd = random.Random(seed)
    points = {f"P{i}": [rnd.randint(0, 4) for _ in range(3)] for i in range(12)}
    front = {k for k, d in pareto_front(points).items() if not d}
    brute = {
        k
        for k, p in points.items()
        if not any(
            all(a <= b for a, b in zip(q, p, strict=True)) and q != p
            for j, q in points.items()
            if j != k
        )
    }
    assert front == brute
    # no member of the front dominates another
    for a, b in itertools.permutations(front, 2):
        assert not dominates(points[a], points[b])
