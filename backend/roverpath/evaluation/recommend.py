"""Recommendation (paper §4): the least-energy candidate among the runs that reached the goal.

The paper argues energy is a gross cost of stability, slippage and time; a run that did not
reach the goal has no meaningful energy for the whole path, so it is never recommended. When
no run reached the goal the recommendation is None and the explanation lists each outcome.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

from .mobility import MobilityIndex


@dataclass(frozen=True)
class Recommendation:
    label: str | None
    explanation: str


def recommend(indices: dict[str, MobilityIndex]) -> Recommendation:
    """Pick the least-energy ``reached`` run; ties go to the shorter elapsed time."""
    # unrounded values: the sentence's figures then round once, as the tables do
    return recommend_summaries({k: asdict(v) for k, v in indices.items()})


def recommend_summaries(summaries: Mapping[str, Mapping[str, Any]]) -> Recommendation:
    """The same rule on the JSON ``simulation`` blocks of the candidates (what the service's
    evaluation step holds): ``status``, ``energy_wh``, ``elapsed_s``, ``mean_power_w``. A
    candidate whose simulation failed or did not run counts as not reaching the goal."""
    if not summaries:
        return Recommendation(None, "no candidate path to evaluate.")

    def usable(s: Mapping[str, Any]) -> bool:
        return s.get("status") == "reached" and _finite(s.get("energy_wh"))

    reached = {k: v for k, v in summaries.items() if usable(v)}
    others = ", ".join(
        f"{k}: {v.get('status', 'unknown')}" for k, v in summaries.items() if k not in reached
    )
    if not reached:
        return Recommendation(
            None,
            "no candidate reached the goal in simulation (" + others + "); nothing is "
            "recommended. Try another start or goal, a lower --max-inclination-deg for the "
            "planner, or a firmer soil.",
        )

    def key(k: str) -> tuple[float, float]:
        elapsed = reached[k].get("elapsed_s")
        return (float(reached[k]["energy_wh"]), float(elapsed) if _finite(elapsed) else math.inf)  # type: ignore[arg-type]

    best = min(reached, key=key)
    b = reached[best]
    text = (
        f"Path {best} needs the least energy among the {len(reached)} run(s) that reached the "
        f"goal: {float(b['energy_wh']):.3f} Wh"
    )
    if _finite(b.get("elapsed_s")) and _finite(b.get("mean_power_w")):
        text += f" over {float(b['elapsed_s']):.1f} s ({float(b['mean_power_w']):.1f} W mean)"
    rivals = sorted((float(v["energy_wh"]), k) for k, v in reached.items() if k != best)
    if rivals:
        text += "; next " + ", ".join(f"{k} {e:.3f} Wh" for e, k in rivals)
    if others:
        text += "; not reaching the goal: " + others
    return Recommendation(best, text + ".")


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
