"""Monte Carlo over soil and model parameters: per-path distributions and a risk-aware choice.

Each candidate path is driven ``N`` times, once on each draw of the soil and the model's
uncertain parameters from the stated distributions (:mod:`roverpath.terramechanics.
uncertainty`, :mod:`roverpath.evaluation.draws`). Per candidate
(:func:`summarise_samples`):

* ``success_probability`` — the fraction of runs that reached the goal (with its Wilson 95 %
  interval, since N is usually small);
* ``energy_wh`` and ``elapsed_s`` — mean, std (ddof = 1) and the 10th/50th/90th percentiles
  (linear interpolation, numpy's default) **over the runs that reached the goal**: a run that
  stalled half-way has used the energy of half a path, and mixing it in would make a path that
  often fails look cheap. ``None`` when no run reached.

Across candidates (:func:`compare_draws`), since draw ``i`` is the same soil and model for every
path (common random numbers):

* ``p_least_energy`` of a path — the share of the ``N`` draws in which it is the least-energy
  path among those that reached the goal on that draw. A draw in which no path reached counts
  for none, so the shares add up to the share of draws in which any path reached. Ties (equal
  recorded energies, e.g. an operator path drawn along a candidate) go to the path listed
  first: the candidates in the plan's order, then the operator paths;
* ``recommendation_stability`` — the share of draws in which the deterministic recommendation
  (the least-energy candidate that reached on the nominal soil and model) is the least-energy
  *candidate*; None, with why, when there is no deterministic recommendation. Operator paths
  compete in ``p_least_energy`` but not here: the stability is the planner's own.

The risk-aware recommendation (:func:`recommend_risk_aware`): among the candidates whose
success probability is at least ``min_success_probability``, the one with the lowest energy at
the ``energy_percentile``-th percentile (default: 90 % success, the 90th percentile — "the
path whose bad-case energy is lowest, among the paths that nearly always get there"). When no
candidate is reliable enough it recommends none and names the most reliable one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from roverpath.errors import InputError

from .recommend import Recommendation

#: The per-sample fields kept from each run (the index of the run on its soil sample).
SAMPLE_FIELDS = (
    "status",
    "energy_wh",
    "elapsed_s",
    "max_roll_deg",
    "max_pitch_deg",
    "max_slip_ratio",
    "max_slip_angle_deg",
)

DEFAULT_MIN_SUCCESS_PROBABILITY = 0.9
DEFAULT_ENERGY_PERCENTILE = 90


@dataclass(frozen=True)
class UncertaintySpec:
    """What the request asks: ``samples`` draws from ``seed``, the risk-aware rule's settings
    and any changed spreads (parameter → ``{"distribution", "std"}``)."""

    samples: int
    seed: int = 0
    min_success_probability: float = DEFAULT_MIN_SUCCESS_PROBABILITY
    energy_percentile: int = DEFAULT_ENERGY_PERCENTILE
    spreads: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        if isinstance(self.samples, bool) or not isinstance(self.samples, int):
            raise InputError(f"samples must be an integer, got {self.samples!r}.", field="samples")
        if not 1 <= self.samples <= MAX_SAMPLES:
            raise InputError(
                f"samples must be 1..{MAX_SAMPLES}, got {self.samples}.", field="samples"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"seed must be an integer ≥ 0, got {self.seed!r}.", field="seed")
        p = self.min_success_probability
        if not isinstance(p, int | float) or not 0.0 <= p <= 1.0:
            raise InputError(
                f"min_success_probability must be in [0, 1], got {p!r}.",
                field="min_success_probability",
            )
        q = self.energy_percentile
        if isinstance(q, bool) or not isinstance(q, int) or not 1 <= q <= 99:
            raise InputError(
                f"energy_percentile must be an integer 1..99, got {q!r}.",
                field="energy_percentile",
            )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> UncertaintySpec:
        known = {"samples", "seed", "min_success_probability", "energy_percentile", "spreads"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise InputError(
                f"unknown uncertainty option(s) {', '.join(unknown)}; known: "
                f"{', '.join(sorted(known))}.",
                field="uncertainty",
            )
        if "samples" not in d:
            raise InputError(f"uncertainty needs 'samples' (1..{MAX_SAMPLES}).", field="samples")
        return cls(
            samples=d["samples"],
            seed=d.get("seed", 0),
            min_success_probability=d.get(
                "min_success_probability", DEFAULT_MIN_SUCCESS_PROBABILITY
            ),
            energy_percentile=d.get("energy_percentile", DEFAULT_ENERGY_PERCENTILE),
            spreads=d.get("spreads"),
        )

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "samples": self.samples,
            "seed": self.seed,
            "min_success_probability": self.min_success_probability,
            "energy_percentile": self.energy_percentile,
        }
        if self.spreads:
            out["spreads"] = dict(self.spreads)
        return out


#: The most samples one request may ask per candidate (each is a full simulation).
MAX_SAMPLES = 500


def sample_record(
    index: int,
    sim: Mapping[str, Any],
    soil: Mapping[str, float],
    model: Mapping[str, float] | None = None,
) -> dict[str, Any]:
    """One sample as stored: its index, its run's index values, the soil it drew and (when
    given) the model parameters' values it ran with."""
    out = {"index": index, **{k: sim.get(k) for k in SAMPLE_FIELDS}, "soil": dict(soil)}
    if model is not None:
        out["model"] = dict(model)
    return out


def _stats(values: Sequence[float]) -> dict[str, float] | None:
    if not values:
        return None
    a = np.asarray(values, dtype=np.float64)
    p10, p50, p90 = np.percentile(a, [10, 50, 90])
    return {
        "mean": round(float(a.mean()), 6),
        "std": round(float(a.std(ddof=1)), 6) if len(a) > 1 else 0.0,
        "min": round(float(a.min()), 6),
        "p10": round(float(p10), 6),
        "p50": round(float(p50), 6),
        "p90": round(float(p90), 6),
        "max": round(float(a.max()), 6),
    }


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % for the default z)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def summarise_samples(
    samples: Sequence[Mapping[str, Any]], energy_percentile: int = DEFAULT_ENERGY_PERCENTILE
) -> dict[str, Any]:
    """The ``uncertainty`` block of one candidate from its sample records (any order)."""
    ordered = sorted(samples, key=lambda s: int(s["index"]))
    n = len(ordered)
    reached = [s for s in ordered if s.get("status") == "reached" and _finite(s.get("energy_wh"))]
    outcomes: dict[str, int] = {}
    for s in ordered:
        key = str(s.get("status"))
        outcomes[key] = outcomes.get(key, 0) + 1
    low, high = wilson_interval(len(reached), n)
    energies = [float(s["energy_wh"]) for s in reached]
    out: dict[str, Any] = {
        "samples": n,
        "reached": len(reached),
        "success_probability": round(len(reached) / n, 6) if n else 0.0,
        "success_probability_95": [round(low, 4), round(high, 4)],
        "outcomes": dict(sorted(outcomes.items())),
        "energy_wh": _stats(energies),
        "elapsed_s": _stats([float(s["elapsed_s"]) for s in reached if _finite(s["elapsed_s"])]),
        "max_slip_ratio": _stats(
            [float(s["max_slip_ratio"]) for s in reached if _finite(s.get("max_slip_ratio"))]
        ),
    }
    if energies and out["energy_wh"] is not None:
        out["energy_wh"][f"p{energy_percentile}"] = round(
            float(np.percentile(energies, energy_percentile)), 6
        )
    return out


def _reached_energy(sample: Mapping[str, Any] | None) -> float | None:
    if sample is None or sample.get("status") != "reached" or not _finite(sample.get("energy_wh")):
        return None
    return float(sample["energy_wh"])


def _winner(
    by_label: Mapping[str, Mapping[int, Mapping[str, Any]]], labels: Sequence[str], i: int
) -> str | None:
    """The least-energy label among ``labels`` that reached on draw ``i`` (first on ties)."""
    best: tuple[float, str] | None = None
    for label in labels:  # strict <: an equal energy later in the order does not win
        e = _reached_energy(by_label.get(label, {}).get(i))
        if e is not None and (best is None or e < best[0]):
            best = (e, label)
    return None if best is None else best[1]


@dataclass(frozen=True)
class DrawComparison:
    """Which path used the least energy on each draw, over ``draws`` draws."""

    draws: int
    least_energy_draws: dict[str, int]  # label → draws in which it was the least-energy path
    any_reached_draws: int  # draws in which at least one path reached
    recommendation_stability: float | None
    stability_explanation: str

    def p_least_energy(self, label: str) -> float:
        return round(self.least_energy_draws.get(label, 0) / self.draws, 6) if self.draws else 0.0


def compare_draws(
    samples: Mapping[str, Sequence[Mapping[str, Any]]],
    labels: Sequence[str],
    draws: int,
    recommended: str | None,
    candidates: Sequence[str] | None = None,
) -> DrawComparison:
    """Per path of ``labels`` (in tie-breaking order), the draws ``0..draws-1`` in which it
    used the least energy among the paths that reached; and the share of draws in which
    ``recommended`` is the least-energy of ``candidates`` (default: all ``labels``). A path
    without a record for a draw counts as not having reached on it."""
    by_label = {lb: {int(s["index"]): s for s in samples.get(lb, [])} for lb in labels}
    pool = list(candidates) if candidates is not None else list(labels)
    counts = dict.fromkeys(labels, 0)
    any_reached = stable = 0
    for i in range(draws):
        w = _winner(by_label, labels, i)
        if w is not None:
            counts[w] += 1
            any_reached += 1
        if recommended is not None and _winner(by_label, pool, i) == recommended:
            stable += 1
    if recommended is None:
        stability, why = None, "no deterministic recommendation: no candidate reached the goal"
    elif draws == 0:
        stability, why = None, "no draws"
    else:
        stability = round(stable / draws, 6)
        why = (
            f"{recommended}, the deterministic recommendation, is the least-energy candidate "
            f"in {stable} of {draws} draws"
        )
    return DrawComparison(draws, counts, any_reached, stability, why)


def recommend_risk_aware(
    uncertainty: Mapping[str, Mapping[str, Any]],
    min_success_probability: float = DEFAULT_MIN_SUCCESS_PROBABILITY,
    energy_percentile: int = DEFAULT_ENERGY_PERCENTILE,
) -> Recommendation:
    """The lowest ``energy_percentile``-th percentile energy among the candidates that reach
    the goal with probability ≥ ``min_success_probability`` (``uncertainty``: label → the
    block of :func:`summarise_samples`). Ties go to the higher success probability."""
    if not uncertainty:
        return Recommendation(None, "no candidate was sampled.")
    q = f"p{energy_percentile}"

    def energy_q(u: Mapping[str, Any]) -> float | None:
        e = u.get("energy_wh")
        return float(e[q]) if isinstance(e, Mapping) and _finite(e.get(q)) else None

    eligible = {
        k: u
        for k, u in uncertainty.items()
        if float(u.get("success_probability", 0.0)) >= min_success_probability
        and energy_q(u) is not None
    }
    rule = (
        f"lowest {energy_percentile}th-percentile energy among candidates reaching the goal "
        f"in at least {min_success_probability:.0%} of the soil samples"
    )
    if not eligible:
        best_p = max(uncertainty, key=lambda k: float(uncertainty[k].get("success_probability", 0)))
        p = float(uncertainty[best_p].get("success_probability", 0.0))
        return Recommendation(
            None,
            f"no candidate reaches the goal in at least {min_success_probability:.0%} of the "
            f"soil samples (the most reliable, {best_p}, in {p:.0%}); nothing is recommended "
            "under the risk-aware rule. Lower min_success_probability or plan another route.",
        )

    def key(k: str) -> tuple[float, float]:
        return (energy_q(eligible[k]) or math.inf, -float(eligible[k]["success_probability"]))

    best = min(eligible, key=key)
    b = eligible[best]
    text = (
        f"Path {best} ({rule}): {energy_q(b):.3f} Wh at the {energy_percentile}th percentile, "
        f"reaching the goal in {float(b['success_probability']):.0%} of "
        f"{int(b.get('samples', 0))} samples"
    )
    rivals = sorted((energy_q(u) or math.inf, k) for k, u in eligible.items() if k != best)
    if rivals:
        text += "; next " + ", ".join(f"{k} {e:.3f} Wh" for e, k in rivals)
    excluded = [
        f"{k} {float(u.get('success_probability', 0.0)):.0%}"
        for k, u in uncertainty.items()
        if k not in eligible
    ]
    if excluded:
        text += "; not reliable enough: " + ", ".join(excluded)
    return Recommendation(best, text + ".")
