"""Figures of docs/uncertainty.md: the default demo's candidates under soil uncertainty, and
which parameters decide their energy ranking.

Run with ``make docs`` (or ``python -m docs.figures_uncertainty``). Writes
``uncertainty_energy.png``: per candidate, the energy of each of 50 soil samples (seed 1) that
reached the goal with their box, the deterministic run's energy, and the probability of
reaching the goal with its Wilson 95 % interval. Prints the per-candidate table quoted in the
doc.

:func:`sensitivity` (``python -m docs.figures_uncertainty sensitivity``, also run by ``make
docs``) writes ``sensitivity_gap.png``: the default sensitivity analysis of the demo (Sobol',
N = :data:`SENSITIVITY_SAMPLES`, seed 0; the run ``roverpath sensitivity`` makes), each
parameter's total-order index of every candidate's energy and the first- and total-order
indices of the energy gap between the two best candidates. It drives N (D + 2) runs per
candidate; ``sensitivity FILE.json`` redraws it from the JSON of ``roverpath sensitivity
--out FILE.json`` instead.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from roverpath.evaluation.sensitivity import SensitivitySpec
from roverpath.evaluation.uncertainty import UncertaintySpec
from roverpath.pipeline import run_pipeline
from roverpath.pipeline.sensitivity import run_sensitivity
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


#: Sobol' base samples of the docs' figure, the CLI's default: 64 × (14 + 2) = 1024 runs per
#: candidate (about 14 CPU minutes for the demo's 4 candidates). The block it gave is kept in
#: docs/figures/sensitivity_demo.json: ``sensitivity docs/figures/sensitivity_demo.json``
#: redraws the figure from it without driving.
SENSITIVITY_SAMPLES = 64


def sensitivity(from_json: str | None = None) -> None:
    """``sensitivity_gap.png`` from the demo's default analysis (or a saved CLI result)."""
    if from_json is not None:
        block: dict[str, Any] = json.loads(Path(from_json).read_text())["sensitivity"]
    else:
        block = run_sensitivity(
            default_demo_terrain(),
            DEFAULT_DEMO_START_M,
            DEFAULT_DEMO_GOAL_M,
            SensitivitySpec(SENSITIVITY_SAMPLES, seed=0),
        ).sensitivity
    outputs = block["outputs"]
    energies = [o for o in outputs if o["output"] == "energy_wh" and o["indices"]]
    gap = next((o for o in outputs if o["output"] == "energy_gap_wh" and o["indices"]), None)
    order = gap["ranking"] if gap is not None else energies[0]["ranking"]
    sobol = block["resolved_method"] == "sobol"
    key, conf, other = ("ST", "ST_conf", "S1") if sobol else ("mu_star", "mu_star_conf", "sigma")
    fig, (ax_e, ax_g) = plt.subplots(1, 2, figsize=(11, 4.6), sharey=True)
    y = np.arange(len(order))
    width = 0.8 / max(len(energies), 1)
    for i, o in enumerate(energies):
        ax_e.barh(
            y - 0.4 + (i + 0.5) * width,
            [o["indices"][n][key] or 0.0 for n in order],
            height=width,
            xerr=[o["indices"][n][conf] or 0.0 for n in order],
            color=COLOURS[i % len(COLOURS)],
            label=f"Path {o['candidate']}",
            error_kw={"lw": 0.6},
        )
    ax_e.set_yticks(y, order)
    ax_e.invert_yaxis()
    ax_e.set_xlabel("total-order index ST" if sobol else "μ* (Wh)")
    missing = [o["candidate"] for o in outputs if o["output"] == "energy_wh" and not o["indices"]]
    ax_e.set_title(
        "each candidate's energy"
        + (f" ({', '.join(missing)}: no indices, no complete block)" if missing else ""),
        fontsize=9,
    )
    ax_e.legend(fontsize=8, loc="lower right")
    if gap is not None:
        ax_g.barh(
            y - 0.2,
            [gap["indices"][n][key] or 0.0 for n in order],
            height=0.4,
            xerr=[gap["indices"][n][conf] or 0.0 for n in order],
            color="#1f3c88",
            label=key,
        )
        second = [gap["indices"][n][other] or 0.0 for n in order]
        s1_conf = [gap["indices"][n].get("S1_conf") or 0.0 for n in order] if sobol else None
        ax_g.barh(y + 0.2, second, height=0.4, xerr=s1_conf, color="#7fa7e6", label=other)
        ax_g.set_title(
            f"energy gap {gap['second']} − {gap['best']}: {gap['samples_used']} blocks, "
            f"{gap['excluded_groups']} excluded, swapped in {gap['ranking_swaps']} runs",
            fontsize=9,
        )
        ax_g.legend(fontsize=8, loc="lower right")
    ax_g.set_xlabel("Sobol' index (95 % bootstrap half-widths)" if sobol else "Wh")
    fig.suptitle(
        f"sensitivity of the demo ({block['resolved_method']}, N = {block['samples']}, "
        f"{block['runs_per_candidate']} runs per candidate)\ndeciding the ranking (ST of the "
        f"gap ≥ 0.1): {', '.join(block['deciding']) or 'none'}",
        fontsize=10,
    )
    fig.tight_layout()
    OUT.mkdir(exist_ok=True)
    fig.savefig(OUT / "sensitivity_gap.png", dpi=110)
    plt.close(fig)
    for o in outputs:
        what = f"E {o['candidate']}" if o["output"] == "energy_wh" else "gap"
        if not o["indices"]:
            print(f"{what}: no indices ({o.get('reason')})")
            continue
        top = ", ".join(
            f"{n} {o['indices'][n][key]:.3f}±{o['indices'][n][conf]:.3f}" for n in o["ranking"][:4]
        )
        print(f"{what}: {top}; excluded groups {o['excluded_groups']}")
    print("deciding:", block["deciding"])


if __name__ == "__main__":
    if sys.argv[1:2] == ["sensitivity"]:
        sensitivity(sys.argv[2] if len(sys.argv) > 2 else None)
    else:
        main()
