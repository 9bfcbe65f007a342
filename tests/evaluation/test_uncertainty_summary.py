"""Per-candidate Monte Carlo summaries and the risk-aware rule (evaluation.uncertainty)."""

from __future__ import annotations

import numpy as np
import pytest

from roverpath.errors import InputError
from roverpath.evaluation.uncertainty import (
    UncertaintySpec,
    recommend_risk_aware,
    summarise_samples,
    wilson_interval,
)


def samples(energies: list[float], statuses: list[str] | None = None) -> list[dict]:
    statuses = statuses or ["reached"] * len(energies)
    return [
        {"index": i, "status": s, "energy_wh": e, "elapsed_s": 100.0 + i, "max_slip_ratio": 0.1}
        for i, (e, s) in enumerate(zip(energies, statuses, strict=True))
    ]


def test_wilson_interval_matches_the_textbook_value() -> None:
    # 8 successes in 10 at 95 %: (0.490, 0.943) (Wilson 1927; e.g. Brown, Cai & DasGupta 2001)
    low, high = wilson_interval(8, 10)
    assert low == pytest.approx(0.490, abs=5e-4)
    assert high == pytest.approx(0.943, abs=5e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_statistics_are_over_the_runs_that_reached_only() -> None:
    s = samples([1.0, 2.0, 3.0, 0.1], ["reached", "reached", "reached", "stuck"])
    u = summarise_samples(s)
    assert u["samples"] == 4 and u["reached"] == 3
    assert u["success_probability"] == 0.75
    assert u["outcomes"] == {"reached": 3, "stuck": 1}
    assert u["energy_wh"]["mean"] == pytest.approx(2.0)
    assert u["energy_wh"]["std"] == pytest.approx(1.0)
    assert u["energy_wh"]["p50"] == pytest.approx(2.0)
    assert u["energy_wh"]["p90"] == pytest.approx(np.percentile([1, 2, 3], 90))
    assert u["energy_wh"]["min"] == 1.0  # the stuck run's 0.1 Wh is not in it


def test_the_order_of_the_samples_does_not_matter() -> None:
    s = samples([1.3, 1.1, 1.7, 1.2])
    assert summarise_samples(s) == summarise_samples(s[::-1])


def test_no_run_reaching_gives_no_distribution() -> None:
    u = summarise_samples(samples([0.5, 0.6], ["stuck", "rollover"]))
    assert u["success_probability"] == 0.0
    assert u["energy_wh"] is None and u["elapsed_s"] is None


def test_risk_aware_rule_takes_the_lowest_percentile_among_reliable_candidates() -> None:
    blocks = {
        # cheapest median but fails a third of the time
        "A": summarise_samples(samples([1.0, 1.0, 1.0], ["reached", "reached", "stuck"])),
        # reliable, low typical energy but a long tail
        "B": summarise_samples(samples([1.1, 1.1, 1.1, 1.1, 2.0])),
        # reliable and a tight distribution
        "C": summarise_samples(samples([1.3, 1.3, 1.3, 1.3, 1.3])),
    }
    at_p90 = recommend_risk_aware(blocks, 0.9, 90)
    assert at_p90.label == "C"
    assert "not reliable enough: A 67%" in at_p90.explanation
    assert recommend_risk_aware(blocks, 0.9, 50).label == "B"
    assert recommend_risk_aware(blocks, 0.5, 50).label == "A"


def test_risk_aware_rule_says_so_when_no_candidate_is_reliable_enough() -> None:
    blocks = {"A": summarise_samples(samples([1.0, 1.0], ["reached", "stuck"]))}
    verdict = recommend_risk_aware(blocks, 0.9)
    assert verdict.label is None
    assert "most reliable, A, in 50%" in verdict.explanation


@pytest.mark.parametrize(
    ("spec", "field"),
    [
        ({"samples": 0}, "samples"),
        ({"samples": 501}, "samples"),
        ({"samples": True}, "samples"),
        ({"samples": 5, "seed": -2}, "seed"),
        ({"samples": 5, "min_success_probability": 1.5}, "min_success_probability"),
        ({"samples": 5, "energy_percentile": 100}, "energy_percentile"),
        ({"samples": 5, "percentile": 50}, "uncertainty"),
        ({"seed": 1}, "samples"),
    ],
)
def test_bad_uncertainty_requests_name_the_field(spec: dict, field: str) -> None:
    with pytest.raises(InputError) as err:
        UncertaintySpec.from_dict(spec)
    assert err.value.field == field
