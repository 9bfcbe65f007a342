"""Candidates that end ``stuck``: fixed 15° roll/pitch threshold vs ``max_inclination_deg auto``.

Not a timing benchmark (``python -m bench`` does not run it): it counts run outcomes. On the
demo-like terrains (the default demo's fractal-plus-hill spec, :data:`DEFAULT_DEMO_SPEC`, with
seed N, as ``roverpath terrain fractal --demo --seed N`` makes them), from (1, 1) to (7, 7),
with the default rover on the default soil, it plans and drives every candidate once with
``planner.max_inclination_deg`` 15 and once with ``auto`` (docs/planning.md,
"max_inclination_deg auto"), and prints per seed and in all the candidates, the stuck ones and
the no-path terrains.

    python -m bench.stuck_counts FIRST_SEED LAST_SEED [ROVER]
"""

from __future__ import annotations

import sys
from collections import Counter
from dataclasses import replace
from typing import Any

from roverpath.errors import InputError
from roverpath.pipeline.inputs import planning_inputs
from roverpath.pipeline.run import run_pipeline
from roverpath.terrain.fractal import DEFAULT_DEMO_SPEC, fractal_terrain

MODES: tuple[float | str, ...] = (15.0, "auto")


def outcomes(seed: int, mode: float | str, rover: str = "default") -> dict[str, Any]:
    """The run outcomes of the candidates on terrain ``seed`` with threshold ``mode``."""
    terrain = fractal_terrain(replace(DEFAULT_DEMO_SPEC, seed=seed))
    request = {
        "start_m": [1.0, 1.0],
        "goal_m": [7.0, 7.0],
        "rover": rover,
        "planner": {"max_inclination_deg": mode},
    }
    inputs = planning_inputs(request)
    try:
        result = run_pipeline(
            terrain,
            inputs.start_m,
            inputs.goal_m,
            inputs.rover,
            inputs.spec,
            soil=inputs.soil,
            params=inputs.dynamics_params(),
            max_inclination=inputs.max_inclination_dict(),
        )
    except InputError as exc:
        return {"threshold_deg": inputs.rover.max_inclination_deg, "error": str(exc)}
    return {
        "threshold_deg": inputs.rover.max_inclination_deg,
        "statuses": [idx.status for idx in result.indices.values()],
        "no_path": result.planning.no_path is not None,
    }


def main(argv: list[str]) -> int:
    first, last = int(argv[0]), int(argv[1])
    rover = argv[2] if len(argv) > 2 else "default"
    totals = {m: Counter[str]() for m in MODES}
    for seed in range(first, last + 1):
        cells = []
        for mode in MODES:
            out = outcomes(seed, mode, rover)
            t = totals[mode]
            if "error" in out:
                t["errors"] += 1
                cells.append(f"{mode}: error {out['error']}")
                continue
            st = Counter(out["statuses"])
            t["candidates"] += len(out["statuses"])
            t["no_path"] += int(out["no_path"])
            for k, v in st.items():
                t[k] += v
            cells.append(
                f"{mode} ({out['threshold_deg']:.2f}°): {len(out['statuses'])} candidates "
                + ", ".join(f"{k} {v}" for k, v in sorted(st.items()))
                + (" NO PATH" if out["no_path"] else "")
            )
        print(f"seed {seed}: " + " | ".join(cells), flush=True)
    for mode in MODES:
        t = totals[mode]
        print(
            f"{mode}: {t['candidates']} candidates, {t['stuck']} stuck, {t['reached']} reached, "
            f"{t['no_path']} terrains without a path; all: {dict(sorted(t.items()))}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
