"""Run outcomes over a family of demo-like terrains (issue 15 §5).

``python -m bench outcomes [--json FILE]``: the demo terrain with seeds 1…12
(``roverpath terrain fractal --demo --seed N``), start (1, 1), goal (7, 7), every candidate the
default sweep plans driven once on the default soil. Prints one line per run (seed, label,
status, path length, progress and distance to the path's end at the outcome, the event's
detail) and
the outcome counts. With ``--json FILE`` it also writes the runs as JSON (to compare two
versions of the code run by run).
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import replace
from typing import Any

from roverpath.pipeline import run_pipeline
from roverpath.terrain.fractal import (
    DEFAULT_DEMO_GOAL_M,
    DEFAULT_DEMO_SPEC,
    DEFAULT_DEMO_START_M,
    fractal_terrain,
)

SEEDS = tuple(range(1, 13))


def seed_runs(seed: int) -> list[dict[str, Any]]:
    """Every candidate of demo seed ``seed`` driven once: label, status, event, energy."""
    terrain = fractal_terrain(replace(DEFAULT_DEMO_SPEC, seed=seed))
    result = run_pipeline(terrain, DEFAULT_DEMO_START_M, DEFAULT_DEMO_GOAL_M)
    out = []
    paths = {c.label: c.smoothed_xyz_m for c in result.planning.candidates}
    for label, index in result.indices.items():
        run = result.runs[label]
        e = run.event
        gx, gy = paths[label][-1, :2]  # the path's end (the goal cell's centre)
        out.append(
            {
                "seed": seed,
                "label": label,
                "status": run.status,
                "path_length_m": round(run.path_length_m, 3),
                "progress_m": e["progress_m"],
                "goal_distance_m": round(math.hypot(e["x_m"] - gx, e["y_m"] - gy), 3),
                "closest_goal_m": e.get("closest_goal_m"),
                "elapsed_s": index.elapsed_s,
                "energy_wh": index.energy_wh,
                "detail": e["detail"],
            }
        )
    return out


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[2:] if argv is None else argv
    t0 = time.perf_counter()
    runs = [r for seed in SEEDS for r in seed_runs(seed)]
    counts: dict[str, int] = {}
    for r in runs:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
        print(
            f"seed {r['seed']:2d} {r['label']}: {r['status']:8s} path {r['path_length_m']:6.2f} m"
            f"  progress {r['progress_m']:6.2f} m  goal {r['goal_distance_m']:5.2f} m  "
            f"{r['energy_wh']:.4f} Wh  {r['detail']}"
        )
    summary = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
    print(
        f"{len(runs)} runs over seeds {SEEDS[0]}–{SEEDS[-1]}: {summary} "
        f"({time.perf_counter() - t0:.1f} s)"
    )
    if "--json" in argv:
        with open(argv[argv.index("--json") + 1], "w", encoding="utf-8") as f:
            json.dump(runs, f, indent=1)


if __name__ == "__main__":
    main(sys.argv[1:])
