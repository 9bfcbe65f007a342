"""A second demonstration scene whose candidates' indices fall in the paper's Table 2 ranges.

The paper's Table 2 (Ishigami, *Mobility-based Path Planning and Evaluation Strategy for
Exploration Rover*) has max pitch 4.6–9.4°, max roll 3.9–13.3° and elapsed times 181–218 s;
the scene is held to those rounded outwards (4–10°, 4–13°, 180–220 s).
The default demo terrain (docs/paper-reproduction.md) was chosen for other properties and its
climbs are steeper. This scene was found by a planning-only scan (the static terrain index of
each candidate) and then simulated; it is ``roverpath.terrain.fractal.PAPER_RANGES_SPEC``
(``paper_ranges_terrain()``), from the command line:

    roverpath terrain fractal --size-m 10 --nodes 62 --sigma-m 0.07 --seed 31 --out scene.tif
    roverpath plan --dem scene.tif --start 1,1 --goal 9,9

``python -m docs.paper_ranges_scene`` runs the pipeline on it twice, with the default idle power
of the motor drivers and with it set to zero, and prints the mobility indices of both as the
Markdown tables of docs/paper-reproduction.md.
"""

from __future__ import annotations

from dataclasses import replace

from roverpath.dynamics import DynamicsParams
from roverpath.pipeline import run_pipeline
from roverpath.pipeline.run import PipelineResult
from roverpath.terrain.fractal import (
    PAPER_RANGES_GOAL_M,
    PAPER_RANGES_START_M,
    paper_ranges_terrain,
)

#: Table 2 of the paper: the ranges the scene's candidates are meant to fall in.
PAPER_PITCH_DEG = (4.64, 9.40)
PAPER_ROLL_DEG = (3.89, 13.29)
PAPER_ELAPSED_S = (180.7, 217.5)


def without_idle_power(params: DynamicsParams) -> DynamicsParams:
    """``params`` with the drive and steering drivers' idle power set to 0 W."""
    return replace(
        params,
        drive=replace(params.drive, motor=replace(params.drive.motor, idle_power_w=0.0)),
        steering=replace(params.steering, motor=replace(params.steering.motor, idle_power_w=0.0)),
    )


def run_scene(*, idle: bool = True) -> PipelineResult:
    params = DynamicsParams() if idle else without_idle_power(DynamicsParams())
    return run_pipeline(
        paper_ranges_terrain(), PAPER_RANGES_START_M, PAPER_RANGES_GOAL_M, params=params
    )


ROWS = (
    ("Roll angle (abs.) (deg)", "max_roll_deg", "{:.2f}"),
    ("Pitch angle (abs.) (deg)", "max_pitch_deg", "{:.2f}"),
    ("Slip ratio (–)", "max_slip_ratio", "{:.2f}"),
    ("Slip angle (abs.) (deg)", "max_slip_angle_deg", "{:.2f}"),
    ("Elapsed time (s)", "elapsed_s", "{:.1f}"),
    ("Energy consumed (Wh)", "energy_wh", "{:.3f}"),
    ("Mean power (W)", "mean_power_w", "{:.1f}"),
    ("Length travelled (m)", "length_travelled_m", "{:.2f}"),
    ("Outcome", "status", "{}"),
)


def table(result: PipelineResult) -> str:
    labels = list(result.indices)
    lines = [
        "| Mobility index | " + " | ".join(f"Path {k}" for k in labels) + " |",
        "|---|" + "---|" * len(labels),
    ]
    for title, key, fmt in ROWS:
        cells = [fmt.format(getattr(result.indices[k], key)) for k in labels]
        lines.append(f"| {title} | " + " | ".join(cells) + " |")
    rec = result.recommendation.label
    lines.append(
        "| Recommended | " + " | ".join("**" + k + "**" if k == rec else "" for k in labels) + " |"
    )
    lengths = ", ".join(f"{c.length_m:.2f}" for c in result.planning.candidates)
    return "\n".join(lines) + f"\n\nPlanned lengths (m): {lengths}."


def main() -> None:
    for idle in (True, False):
        result = run_scene(idle=idle)
        print(f"### {'with' if idle else 'without'} idle power\n")
        print(table(result))
        print()


if __name__ == "__main__":
    main()
