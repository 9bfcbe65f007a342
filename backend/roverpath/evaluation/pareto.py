"""The Pareto view of the candidates: which runs no other run beats on every count.

Energy is the paper's single figure of merit, but an operator trading a few per cent of energy
for a much lower tilt wants to see that trade. Here every objective is minimised:

* ``energy_wh`` — energy to drive the path;
* ``elapsed_s`` — time to drive it;
* ``max_tilt_deg`` — the larger of max |roll| and max |pitch| (the stability of paper §4 in one
  number: the rover tips over the axis it tilts most about);
* ``max_slip_ratio`` — the worst (filtered, loaded-wheel) slip ratio.

Candidate ``a`` *dominates* ``b`` when ``a`` is no worse than ``b`` on every objective and
strictly better on at least one. The Pareto set is the candidates no other dominates. Only runs
that reached the goal take part: a run that stalled early used little energy and time, which
says nothing good about its path.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

DEFAULT_OBJECTIVES = ("energy_wh", "elapsed_s", "max_tilt_deg", "max_slip_ratio")


def objective_values(sim: Mapping[str, Any]) -> dict[str, float | None]:
    """The objectives of one ``simulation`` block (``max_tilt_deg`` derived from roll/pitch)."""

    def num(key: str) -> float | None:
        v = sim.get(key)
        if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v):
            return float(v)
        return None

    roll, pitch = num("max_roll_deg"), num("max_pitch_deg")
    tilt = max(roll, pitch) if roll is not None and pitch is not None else None
    return {
        "energy_wh": num("energy_wh"),
        "elapsed_s": num("elapsed_s"),
        "max_tilt_deg": tilt,
        "max_slip_ratio": num("max_slip_ratio"),
    }


def dominates(a: Sequence[float], b: Sequence[float]) -> bool:
    """True when ``a`` is ≤ ``b`` everywhere and < somewhere (all objectives minimised)."""
    return all(x <= y for x, y in zip(a, b, strict=True)) and any(
        x < y for x, y in zip(a, b, strict=True)
    )


def pareto_front(points: Mapping[str, Sequence[float]]) -> dict[str, list[str]]:
    """For each label, the labels that dominate it (an empty list: it is on the front)."""
    return {
        k: [j for j, q in points.items() if j != k and dominates(q, p)] for k, p in points.items()
    }


def pareto_view(
    simulations: Mapping[str, Mapping[str, Any]],
    objectives: Sequence[str] = DEFAULT_OBJECTIVES,
) -> dict[str, Any]:
    """The ``pareto`` block of a result from the candidates' ``simulation`` blocks.

    ``front`` lists the non-dominated labels (in the order given), ``dominated_by`` maps every
    eligible label to the labels dominating it, ``not_eligible`` names the runs left out and
    why, and ``values`` holds each eligible run's objectives.
    """
    unknown = [o for o in objectives if o not in DEFAULT_OBJECTIVES]
    if unknown:
        raise ValueError(f"unknown Pareto objective(s): {unknown}")
    values: dict[str, dict[str, float]] = {}
    not_eligible: dict[str, str] = {}
    for label, sim in simulations.items():
        obj = objective_values(sim)
        if sim.get("status") != "reached":
            not_eligible[label] = f"did not reach the goal ({sim.get('status', 'not simulated')})"
        elif any(obj[o] is None for o in objectives):
            not_eligible[label] = "its run lacks one of the objectives"
        else:
            values[label] = {o: float(obj[o]) for o in objectives}  # type: ignore[arg-type]
    dominated_by = pareto_front({k: [v[o] for o in objectives] for k, v in values.items()})
    return {
        "objectives": list(objectives),
        "sense": "minimise",
        "front": [k for k, d in dominated_by.items() if not d],
        "dominated_by": dominated_by,
        "not_eligible": not_eligible,
        "values": values,
    }
