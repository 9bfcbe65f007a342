"""Step convergence: the demo's runs at several time steps against a 1 ms reference.

``python -m bench step_convergence`` drives the default demo's 4 candidates on the default soil
and on soil draws of the default distribution (the draws the Monte Carlo makes) for each set
of ``SETS`` (seed, draws) at each step of ``STEPS_S``, and prints, per step, against the same
runs at ``REFERENCE_S``: how many outcomes differ, and over the runs that reached the goal at
both steps the worst relative difference of energy and elapsed time and the worst absolute
difference of the index's max slip ratio, max |roll| and max |pitch|; and the CPU time per run
(``time.process_time``, this one process). Then the runs of the default step whose energy is
more than ``TOLERANCE`` from the reference, with the reference's energy and time.
docs/dynamics.md ("Integrator") shows the tables and picks the default step from them.
"""

from __future__ import annotations

import time
from typing import Any

from roverpath.dynamics import DynamicsParams, simulate_batch
from roverpath.evaluation import mobility_index
from roverpath.pipeline import run_pipeline
from roverpath.terrain.fractal import (
    DEFAULT_DEMO_GOAL_M,
    DEFAULT_DEMO_START_M,
    default_demo_terrain,
)
from roverpath.terramechanics.uncertainty import distribution_from_dict, sample_soil

REFERENCE_S = 0.001
STEPS_S = (0.002, 0.004, 0.005, 0.008, 0.010, 0.020)
#: (seed, draws): the 6 draws of seed 1 the step was first studied on, and 20 of seed 7
SETS = ((1, 6), (7, 20))
TOLERANCE = 0.005


def runs_at(dt_s: float, setup: dict[str, Any]) -> tuple[dict[str, list[Any]], float]:
    """The mobility indices of every candidate × soil at ``dt_s``, and the CPU s per run."""
    params = setup["params"].with_sim(dt_s=dt_s)
    terrain, soils = setup["terrain"], setup["soils"]
    t0 = time.process_time()
    out = {
        label: [mobility_index(r) for r in simulate_batch(terrain, path, params, soils)]
        for label, path in setup["paths"].items()
    }
    n = sum(len(v) for v in out.values())
    return out, (time.process_time() - t0) / n


def compare(ref: dict[str, list[Any]], other: dict[str, list[Any]]) -> dict[str, float]:
    """Outcome differences and the worst index differences over runs reached at both."""
    pairs = [(a, b) for label in ref for a, b in zip(ref[label], other[label], strict=True)]
    both = [(a, b) for a, b in pairs if a.status == b.status == "reached"]
    return {
        "outcomes": float(sum(a.status != b.status for a, b in pairs)),
        "reached": float(len(both)),
        "energy": max(abs(b.energy_wh / a.energy_wh - 1.0) for a, b in both),
        "time": max(abs(b.elapsed_s / a.elapsed_s - 1.0) for a, b in both),
        "slip": max(abs(b.max_slip_ratio - a.max_slip_ratio) for a, b in both),
        "roll": max(abs(b.max_roll_deg - a.max_roll_deg) for a, b in both),
        "pitch": max(abs(b.max_pitch_deg - a.max_pitch_deg) for a, b in both),
    }


def setup(seed: int, draws: int) -> dict[str, Any]:
    terrain = default_demo_terrain()
    planned = run_pipeline(terrain, DEFAULT_DEMO_START_M, DEFAULT_DEMO_GOAL_M)
    dist = distribution_from_dict(planned.soil_name, None)
    return {
        "terrain": terrain,
        "params": planned.params,
        "paths": {c.label: c.smoothed_xyz_m for c in planned.planning.candidates},
        "soils": [planned.soil] + [sample_soil(dist, seed, i) for i in range(draws)],
    }


def one_set(seed: int, draws: int) -> None:
    s = setup(seed, draws)
    n_runs = len(s["paths"]) * len(s["soils"])
    print(
        f"\ndemo: {len(s['paths'])} candidates × {len(s['soils'])} soils (default + {draws} "
        f"draws, seed {seed}) = {n_runs} runs per step; against dt {REFERENCE_S * 1e3:g} ms"
    )
    ref, cpu_ref = runs_at(REFERENCE_S, s)
    print(
        "| dt ms | CPU ms/run | outcome diffs | worst energy | worst time | worst max slip "
        "| worst max roll ° | worst max pitch ° |"
    )
    print("|---|---|---|---|---|---|---|---|")
    print(f"| {REFERENCE_S * 1e3:g} | {cpu_ref * 1e3:.0f} | reference | | | | | |")
    default = DynamicsParams().sim.dt_s
    at_default: dict[str, list[Any]] = {}
    for dt in STEPS_S:
        out, cpu = runs_at(dt, s)
        if dt == default:
            at_default = out
        c = compare(ref, out)
        print(
            f"| {dt * 1e3:g} | {cpu * 1e3:.0f} | {c['outcomes']:.0f} | {c['energy'] * 100:.2f} % "
            f"| {c['time'] * 100:.2f} % | {c['slip']:.3f} | {c['roll']:.2f} | {c['pitch']:.2f} |"
        )
    print(f"(over the {int(c['reached'])} runs reached at both steps)")
    print(f"runs at the default {default * 1e3:g} ms more than {TOLERANCE:.1%} from the reference:")
    for label, runs in at_default.items():
        for i, (a, b) in enumerate(zip(ref[label], runs, strict=True)):
            gap = b.energy_wh / a.energy_wh - 1.0
            if a.status != b.status or abs(gap) > TOLERANCE:
                print(
                    f"  {label} soil {i}: {a.status} {a.energy_wh:.4f} Wh {a.elapsed_s:.1f} s → "
                    f"{b.status} {b.energy_wh:.4f} Wh {b.elapsed_s:.1f} s ({gap:+.2%})"
                )


def main() -> None:
    for seed, draws in SETS:
        one_set(seed, draws)


if __name__ == "__main__":
    main()
