"""The comparisons a finished result carries beyond the paper's single winner.

:func:`add_comparisons` works on the result JSON (what ``roverpath plan --json`` prints and
the service's evaluation step stores), so the CLI and the service add the same blocks:

* ``pareto`` — :func:`roverpath.evaluation.pareto.pareto_view` of the candidates' runs, and
  ``pareto_optimal`` on each candidate;
* with soil-uncertainty samples: ``uncertainty`` on each candidate
  (:func:`roverpath.evaluation.uncertainty.summarise_samples`) and a top-level
  ``uncertainty`` block with the settings, the soil distribution and the risk-aware
  recommendation (:func:`roverpath.evaluation.uncertainty.recommend_risk_aware`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from roverpath.terramechanics.soil import SoilParams
from roverpath.terramechanics.uncertainty import distribution_from_dict

from .pareto import pareto_view
from .uncertainty import UncertaintySpec, recommend_risk_aware, summarise_samples


def add_comparisons(
    result: dict[str, Any],
    samples: Mapping[str, Sequence[Mapping[str, Any]]] | None,
    spec: UncertaintySpec | None,
    *,
    soil: str | SoilParams,
) -> dict[str, Any]:
    """``result`` with ``pareto`` (and, given samples, ``uncertainty``) added, in place."""
    candidates = result.get("candidates") or []
    sims = {c["label"]: c.get("simulation") or {} for c in candidates}
    pareto = pareto_view(sims)
    result["pareto"] = pareto
    for c in candidates:
        c["pareto_optimal"] = c["label"] in pareto["front"]
    if spec is None or samples is None:
        return result
    blocks = {}
    for c in candidates:
        block = summarise_samples(samples.get(c["label"], []), spec.energy_percentile)
        c["uncertainty"] = block
        blocks[c["label"]] = block
    verdict = recommend_risk_aware(blocks, spec.min_success_probability, spec.energy_percentile)
    result["uncertainty"] = {
        **spec.to_dict(),
        "distribution": distribution_from_dict(soil, spec.spreads).to_dict(),
        "recommended": verdict.label,
        "recommendation": verdict.explanation,
    }
    return result
