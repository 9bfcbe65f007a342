"""The comparisons a finished result carries beyond the paper's single winner.

:func:`add_comparisons` works on the result JSON (what ``roverpath plan --json`` prints and
the service's evaluation step stores), so the CLI and the service add the same blocks:

* ``pareto`` — :func:`roverpath.evaluation.pareto.pareto_view` of the candidates' runs, and
  ``pareto_optimal`` on each candidate;
* with soil-uncertainty samples: ``uncertainty`` on each candidate
  (:func:`roverpath.evaluation.uncertainty.summarise_samples`, with ``p_least_energy`` and
  ``least_energy_draws`` of :func:`roverpath.evaluation.uncertainty.compare_draws`) and a
  top-level ``uncertainty`` block with the settings, the distribution of the soil and model
  parameters, the risk-aware recommendation
  (:func:`roverpath.evaluation.uncertainty.recommend_risk_aware`) and the
  ``recommendation_stability`` of the deterministic one.

Operator paths: a result may hold ``operator_paths`` (each with ``label``, ``simulation`` and,
driven on the same draws, samples under its label in ``samples``). They join the Pareto view
(listed in ``pareto.operator_paths``, each with ``pareto_optimal``) and compete in
``p_least_energy``; the risk-aware rule and ``recommendation_stability`` stay the candidates'.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from roverpath.terramechanics.soil import SoilParams

from .draws import run_distribution_from_dict
from .pareto import pareto_view
from .uncertainty import (
    UncertaintySpec,
    compare_draws,
    recommend_risk_aware,
    summarise_samples,
)


def add_comparisons(
    result: dict[str, Any],
    samples: Mapping[str, Sequence[Mapping[str, Any]]] | None,
    spec: UncertaintySpec | None,
    *,
    soil: str | SoilParams,
) -> dict[str, Any]:
    """``result`` with ``pareto`` (and, given samples, ``uncertainty``) added, in place; its
    ``operator_paths``, when it has any, take part (module docstring). Running it again on
    its own output gives the same blocks."""
    candidates = result.get("candidates") or []
    operators = result.get("operator_paths") or []
    labels = [str(c["label"]) for c in candidates]
    op_labels = [str(p["label"]) for p in operators]
    clash = sorted(set(labels) & set(op_labels))
    if clash or len(set(op_labels)) != len(op_labels):
        raise ValueError(f"operator path labels must be unique and not candidates': {op_labels}")
    paths = [*candidates, *operators]
    sims = {str(c["label"]): c.get("simulation") or {} for c in paths}
    pareto = pareto_view(sims)
    if operators:
        pareto["operator_paths"] = op_labels
    result["pareto"] = pareto
    for c in paths:
        c["pareto_optimal"] = c["label"] in pareto["front"]
    if spec is None or samples is None:
        return result
    blocks = {}
    for c in paths:
        block = summarise_samples(samples.get(c["label"], []), spec.energy_percentile)
        c["uncertainty"] = block
        blocks[str(c["label"])] = block
    draws = compare_draws(
        samples, [*labels, *op_labels], spec.samples, result.get("recommended"), labels
    )
    for c in paths:
        c["uncertainty"]["p_least_energy"] = draws.p_least_energy(str(c["label"]))
        c["uncertainty"]["least_energy_draws"] = draws.least_energy_draws[str(c["label"])]
    verdict = recommend_risk_aware(
        {k: blocks[k] for k in labels}, spec.min_success_probability, spec.energy_percentile
    )
    result["uncertainty"] = {
        **spec.to_dict(),
        "distribution": run_distribution_from_dict(soil, spec.spreads).to_dict(),
        "recommended": verdict.label,
        "recommendation": verdict.explanation,
        "recommendation_stability": draws.recommendation_stability,
        "recommendation_stability_explanation": draws.stability_explanation,
        "any_reached_draws": draws.any_reached_draws,
    }
    return result
