"""Figure of docs/uncertainty.md: the default demo's candidates under soil uncertainty.

Run with ``make docs`` (or ``python -m docs.figures_uncertainty``). Writes
``uncertainty_energy.png``: per candidate, the energy of each of 50 soil samples (seed 1) that
reached the goal with their box, the deterministic run's energy, and the probability of
reaching the goal with its Wilson 95 % interval. Prints the per-candidate table quoted in the
doc.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from roverpath.evaluation.uncertainty import UncertaintySpec
from roverpath.pipeline import run_pipeline
from roverpath.terrain.fractal import (
    DEFAULT_DEMO_GOAL_M,
    DEFAULT_DEMO_START_M,
    default_demo_terrain,
)

OUT = Path(__file__).parent / "figures"
COLOURS = ["#d62728", "#ffbf00", "#9467bd", "#2ca02c", "#1f77b4", "#8c564b"]
SAMPLES = 50
SEED = 1


def main() -> None:
    result = run_pipeline(
        default_demo_terrain(),
        DEFAULT_DEMO_START_M,
        DEFAULT_DEMO_GOAL_M,
        uncertainty=UncertaintySpec(SAMPLES, seed=SEED),
    )
    d = result.to_dict()
    labels = [c["label"] for c in d["candidates"]]
    fig, (ax_e, ax_p) = plt.subplots(1, 2, figsize=(10, 4.2), width_ratios=[2.2, 1])
    rng = np.random.default_rng(0)  # horizontal jitter of the dots only
    for i, cand in enumerate(d["candidates"]):
        runs = (result.samples or {})[cand["label"]]
        reached = [s["energy_wh"] for s in runs if s["status"] == "reached"]
        other = [s["energy_wh"] for s in runs if s["status"] != "reached"]
        colour = COLOURS[i % len(COLOURS)]
        ax_e.boxplot([reached], positions=[i], widths=0.5, showfliers=False)
        ax_e.scatter(i + rng.uniform(-0.18, 0.18, len(reached)), reached, s=9, color=colour)
        ax_e.scatter(
            i + rng.uniform(-0.18, 0.18, len(other)), other, s=14, marker="x", color="grey"
        )
        ax_e.plot([i - 0.3, i + 0.3], [cand["simulation"]["energy_wh"]] * 2, "k--", lw=1.2)
        u = cand["uncertainty"]
        low, high = u["success_probability_95"]
        p = u["success_probability"]
        ax_p.bar(i, p, color=colour, yerr=[[p - low], [high - p]], capsize=4)
    ax_e.set_xticks(range(len(labels)), [f"Path {k}" for k in labels])
    ax_e.set_ylabel("energy (Wh)")
    ax_e.set_title(
        f"energy over {SAMPLES} soil samples (dots: reached; x: did not; dashes: nominal soil)",
        fontsize=9,
    )
    ax_p.set_xticks(range(len(labels)), labels)
    ax_p.set_ylim(0, 1.05)
    ax_p.set_ylabel("P(reach goal)")
    ax_p.set_title("success probability, Wilson 95 %", fontsize=9)
    u = d["uncertainty"]
    fig.suptitle(f"risk-aware choice: {u['recommended']} (deterministic: {d['recommended']})")
    fig.tight_layout()
    OUT.mkdir(exist_ok=True)
    fig.savefig(OUT / "uncertainty_energy.png", dpi=110)
    plt.close(fig)
    print(
        "| path | P(reach) | 95 % | E mean | E std | E p10 | E p50 | E p90 | t p50 s | nominal E |"
    )
    for cand in d["candidates"]:
        b = cand["uncertainty"]
        e, t = b["energy_wh"] or {}, b["elapsed_s"] or {}
        lo, hi = b["success_probability_95"]
        print(
            f"| {cand['label']} | {b['success_probability']:.2f} | {lo:.2f}–{hi:.2f} | "
            f"{e.get('mean', float('nan')):.3f} | {e.get('std', float('nan')):.3f} | "
            f"{e.get('p10', float('nan')):.3f} | {e.get('p50', float('nan')):.3f} | "
            f"{e.get('p90', float('nan')):.3f} | {t.get('p50', float('nan')):.1f} | "
            f"{cand['simulation']['energy_wh']:.3f} | outcomes {b['outcomes']}"
        )
    print("risk-aware:", u["recommendation"])
    print("pareto:", d["pareto"]["front"], d["pareto"]["dominated_by"])


if __name__ == "__main__":
    main()
