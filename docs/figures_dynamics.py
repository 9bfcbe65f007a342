"""Figures of docs/dynamics.md and docs/paper-reproduction.md.

Run with ``make docs`` (or ``python -m docs.figures_dynamics``). Writes

* ``dynamics_slopes.png``: steady slip against uphill slope (simulation and the steady-state
  wheel solve) and roll / slip angle against cross-slope;
* ``dynamics_convergence.png``: elapsed time and energy of a demo candidate against the step;
* ``paper_fig5_terrain_paths.png``, ``paper_fig6_tracks.png``, ``paper_fig7_attitude.png``,
  ``paper_fig8_power.png``: our counterparts of the paper's Figs. 5–8 on the default demo, for
  the default 15° planning threshold and for 12°.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from roverpath.dynamics import DynamicsParams, simulate_path
from roverpath.pipeline import PipelineResult, run_pipeline
from roverpath.rover import Rover
from roverpath.terrain.fractal import (
    DEFAULT_DEMO_GOAL_M,
    DEFAULT_DEMO_START_M,
    default_demo_terrain,
)
from roverpath.terrain.model import Terrain, make_terrain
from roverpath.terramechanics import ContactModel, soil_preset, solve_sinkage

OUT = Path(__file__).parent / "figures"
COLOURS = ["#d62728", "#ffbf00", "#9467bd", "#2ca02c", "#1f77b4", "#8c564b"]


def _plane(sx_deg: float, sy_deg: float) -> Terrain:
    x = np.arange(80) * 0.1
    y = (59 - np.arange(60)) * 0.1
    X, Y = np.meshgrid(x, y)
    z = math.tan(math.radians(sx_deg)) * X + math.tan(math.radians(sy_deg)) * Y
    return make_terrain(z, 0.1, "synthetic")


def _east() -> np.ndarray:  # type: ignore[type-arg]
    return np.column_stack([np.linspace(1.5, 5.5, 41), np.full(41, 3.0), np.zeros(41)])


def slopes() -> None:
    soil = soil_preset("lunar-regolith-simulant")
    model = ContactModel(soil=soil)
    w = DynamicsParams().rover.mass_kg * 9.80665 / 4
    up = np.arange(0, 21, 2.0)
    sim_slip, ss_slip = [], []
    for a in up:
        run = simulate_path(_plane(a, 0), _east(), DynamicsParams(), soil)
        cruise = run.column("t_s") > 15
        ok = run.status == "reached"
        s = np.mean([run.column(f"slip_ratio_{i}")[cruise] for i in range(4)]) if ok else np.nan
        sim_slip.append(s)
        grid = np.linspace(0, 0.99, 100)
        r = math.radians(a)
        pull = [solve_sinkage(model, w * math.cos(r), g, 0).fx_n - w * math.sin(r) for g in grid]
        ss_slip.append(float(np.interp(0.0, pull, grid)) if max(pull) > 0 else np.nan)
    cross = np.arange(0, 21, 2.0)
    rolls, betas, status = [], [], []
    for a in cross:
        run = simulate_path(_plane(0, a), _east(), DynamicsParams(), soil)
        cruise = run.column("t_s") > 15
        rolls.append(np.abs(run.column("roll_deg")[cruise]).mean())
        betas.append(np.mean([np.abs(run.column(f"slip_angle_deg_{i}")[cruise]) for i in range(4)]))
        status.append(run.status)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    a1.plot(up, ss_slip, "k--", label="steady-state wheel solve, equal loads")
    a1.plot(up, sim_slip, "o-", label="simulation (mean of 4 wheels, cruising)")
    a1.set_xlabel("uphill slope (°)")
    a1.set_ylabel("slip ratio")
    a1.set_title("Climbing: slip rises; stuck where no point is drawn")
    a1.legend(fontsize=8)
    a2.plot(cross, rolls, "o-", label="|roll| (°)")
    a2.plot(cross, betas, "s-", label="|slip angle| (°)")
    a2.plot(cross, cross, "k:", lw=0.8, label="slope")
    for a, st, rr in zip(cross, status, rolls, strict=True):
        if st != "reached":
            a2.annotate(st, (a, rr), textcoords="offset points", xytext=(-30, 8), fontsize=8)
    a2.set_xlabel("cross-slope (°)")
    a2.set_title("Traversing: roll follows the slope, slip angle grows")
    a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "dynamics_slopes.png", dpi=110)
    plt.close(fig)


def convergence(result: PipelineResult) -> None:
    terrain = result.planning.terrain
    path = result.planning.candidates[-1].smoothed_xyz_m
    dts = np.array([0.020, 0.016, 0.010, 0.008, 0.004, 0.002, 0.001])
    runs = [simulate_path(terrain, path, DynamicsParams().with_sim(dt_s=dt)) for dt in dts]
    e = np.array([r.energy_wh for r in runs])
    t = np.array([r.elapsed_s for r in runs])
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.loglog(dts[:-1] * 1e3, np.abs(e[:-1] - e[-1]) / e[-1], "o-", label="energy")
    ax.loglog(dts[:-1] * 1e3, np.abs(t[:-1] - t[-1]) / t[-1] + 1e-9, "s-", label="elapsed time")
    ax.axhline(0.02, color="k", ls=":", lw=0.8)
    ax.text(dts[-2] * 1e3, 0.022, "2 %", fontsize=8)
    ax.set_xlabel("time step (ms)")
    ax.set_ylabel("relative difference to dt = 1 ms")
    ax.set_title(f"Path {result.planning.candidates[-1].label} of the demo: step convergence")
    ax.legend()
    fig.tight_layout()
    fig.savefig(OUT / "dynamics_convergence.png", dpi=110)
    plt.close(fig)


def _terrain_axes(ax, terrain: Terrain):  # type: ignore[no-untyped-def]
    d = terrain.resolution_m
    extent = (-d / 2, (terrain.cols - 0.5) * d, -d / 2, (terrain.rows - 0.5) * d)
    im = ax.imshow(terrain.elevation_m, extent=extent, cmap="gist_earth", origin="upper")
    xs = np.arange(terrain.cols) * d
    ys = (terrain.rows - 1 - np.arange(terrain.rows)) * d
    ax.contour(
        *np.meshgrid(xs, ys), terrain.elevation_m, levels=12, colors="k", linewidths=0.3, alpha=0.4
    )
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return im


def paper_figures(results: dict[str, PipelineResult]) -> None:
    fig5, axes5 = plt.subplots(1, len(results), figsize=(6.5 * len(results), 5.5))
    fig6, axes6 = plt.subplots(1, len(results), figsize=(6.5 * len(results), 5.5))
    fig7, axes7 = plt.subplots(2, len(results), figsize=(7 * len(results), 6), sharex="col")
    fig8, axes8 = plt.subplots(1, len(results), figsize=(7 * len(results), 3.8))
    for col, (title, res) in enumerate(results.items()):
        terrain = res.planning.terrain
        ax5, ax6 = axes5[col], axes6[col]
        im = _terrain_axes(ax5, terrain)
        _terrain_axes(ax6, terrain)
        fig5.colorbar(im, ax=ax5, label="elevation (m)", shrink=0.8)
        for cand, colour in zip(res.planning.candidates, COLOURS, strict=False):
            xyz = cand.smoothed_xyz_m
            ax5.plot(xyz[:, 0], xyz[:, 1], color=colour, lw=2, label=f"Path {cand.label}")
            run = res.runs[cand.label]
            ax6.plot(xyz[:, 0], xyz[:, 1], color=colour, lw=0.8, ls="--")
            ax6.plot(run.column("x_m"), run.column("y_m"), color=colour, lw=2, label=cand.label)
            ev = run.event
            ax6.plot(ev["x_m"], ev["y_m"], "x" if run.status != "reached" else "o", color=colour)
            if run.status != "reached":
                ax6.annotate(
                    f"{cand.label} {run.status} t={ev['t_s']:.0f} s",
                    (ev["x_m"], ev["y_m"]),
                    textcoords="offset points",
                    xytext=(6, -12),
                    fontsize=8,
                    color="white",
                )
            t = run.column("t_s")
            axes7[0, col].plot(t, run.column("roll_deg"), color=colour, label=f"Path {cand.label}")
            axes7[1, col].plot(t, run.column("pitch_deg"), color=colour)
            p = run.column("total_power_w")
            # 1 s centred moving average for readability (the raw series is 10 Hz)
            smooth = np.array([p[max(0, j - 5) : j + 5].mean() for j in range(len(p))])
            axes8[col].plot(t, smooth, color=colour, label=f"Path {cand.label}")
        for ax in (ax5, ax6):
            ax.set_title(title)
            ax.legend(loc="lower right", fontsize=8)
        axes7[0, col].set_title(title)
        axes7[0, col].set_ylabel("roll (°)")
        axes7[1, col].set_ylabel("pitch (°, + nose down)")
        axes7[1, col].set_xlabel("time (s)")
        axes7[0, col].legend(fontsize=8)
        axes8[col].set_title(title)
        axes8[col].set_xlabel("time (s)")
        axes8[col].set_ylabel("total electric power (W, 1 s mean)")
        axes8[col].legend(fontsize=8)
    for fig, name in (
        (fig5, "paper_fig5_terrain_paths.png"),
        (fig6, "paper_fig6_tracks.png"),
        (fig7, "paper_fig7_attitude.png"),
        (fig8, "paper_fig8_power.png"),
    ):
        fig.tight_layout()
        fig.savefig(OUT / name, dpi=100)
        plt.close(fig)


def main() -> None:
    OUT.mkdir(exist_ok=True)
    terrain = default_demo_terrain()
    results = {
        "default (15° planning threshold)": run_pipeline(
            terrain, DEFAULT_DEMO_START_M, DEFAULT_DEMO_GOAL_M
        ),
        "12° planning threshold": run_pipeline(
            terrain, DEFAULT_DEMO_START_M, DEFAULT_DEMO_GOAL_M, Rover(max_inclination_deg=12.0)
        ),
    }
    paper_figures(results)
    convergence(next(iter(results.values())))
    slopes()


if __name__ == "__main__":
    main()
