"""Planning at mission scale (docs/planning.md, "Planning at scale"): ``python -m bench scale``.

For fBm DEMs of 2048², 4096² and (with ``--big``, or ``ROVERPATH_BENCH_8192=1``) 8192² cells
(H = 0.8, 0.16 m cells, RMS height as given below, corner to corner), each case is one
``roverpath plan --plan-only`` **child process**, so its wall time and peak RSS are the whole
process's (``resource.getrusage(RUSAGE_CHILDREN)`` read by a small wrapper process around
each child, so each figure is that child's alone; the DEMs are written first, by children of
their own). Modes: exact and hierarchical (8192²: hierarchical only).

Then the quality figure on 2048² maps of several seeds: for each hierarchical candidate, its
cost on the full-resolution graph (Eq. (4) with the full map's N_*) against the exact
optimum for the same weights, and whether each exact candidate has a hierarchical one within
the similarity distance (Hausdorff) and whether it has an identical one (node for node) — the
"same candidate set" figures — and how many of the exact sweep's distinct paths the
hierarchical sweep found. ``python -m bench scale --quality`` prints this figure alone.

:func:`service_cases` is where the service path (upload, plan, API and worker memory) is to be
measured; it prints nothing yet.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CELL_M = 0.16
HURST = 0.8
#: (cells a side, RMS height m, goal x = y m): corner to corner; the start is (5, 5) m
CASES = ((2048, 1.5, 320.0), (4096, 2.0, 650.0), (8192, 2.6, 1300.0))
QUALITY_SEEDS = (1, 2, 3, 4)


def write_fbm_dem(path: Path, cells: int, sigma_m: float, seed: int = 1) -> None:
    """An fBm DEM of ``cells``² cells of :data:`CELL_M` m as float64 ``.npy``."""
    from roverpath.terrain.fractal import FractalSpec, fractal_terrain

    spec = FractalSpec(
        size_m=CELL_M * (cells - 1), nodes=cells, hurst=HURST, sigma_m=sigma_m, seed=seed
    )
    terrain = fractal_terrain(spec, max_cells=cells * cells)
    np.save(path, np.asarray(terrain.elevation_m, dtype=np.float64))


#: Runs its arguments as a child and prints that child's peak RSS (kB) last: so each case's
#: figure is its own, not the largest of every child this benchmark started.
_MEASURE = (
    "import resource, subprocess, sys; "
    "p = subprocess.run(sys.argv[1:]); "
    "print('PEAK_KB', resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); "
    "sys.exit(p.returncode)"
)


def _child(args: list[str]) -> tuple[float, float, int, str]:
    """Run ``python args...`` as a child: (wall s, its peak RSS GiB, exit code, output)."""
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", _MEASURE, sys.executable, *args],
        capture_output=True,
        text=True,
        env=os.environ.copy(),
    )
    wall = time.perf_counter() - t0
    peak_kb = 0
    lines = []
    for line in proc.stdout.splitlines():
        if line.startswith("PEAK_KB "):
            peak_kb = int(line.split()[1])
        else:
            lines.append(line)
    return wall, peak_kb / 2**20, proc.returncode, "\n".join(lines) + proc.stderr


def plan_case(dem: Path, goal_m: float, mode: str, out: Path) -> dict[str, object]:
    """One ``roverpath plan --plan-only`` child on ``dem``: time, peak RSS, what it found."""
    wall, peak, rc, text = _child(
        [
            "-m", "roverpath.cli", "plan", "--dem", str(dem), "--resolution-m", str(CELL_M),
            "--start", "5,5", "--goal", f"{goal_m:g},{goal_m:g}", "--plan-only",
            "--planner-mode", mode, "--json", "--out", str(out),
        ]
    )  # fmt: skip
    row: dict[str, object] = {"mode": mode, "wall_s": wall, "peak_rss_gib": peak, "rc": rc}
    if rc == 0:
        doc = json.loads(out.read_text())
        row.update(
            ran=doc["planner"].get("mode"),
            paths=len(doc["paths"]),
            candidates=len(doc["candidates"]),
            no_path=doc["no_path"] is not None,
        )
    else:
        row["error"] = text.strip().splitlines()[-1] if text.strip() else "?"
    return row


def quality(seeds: tuple[int, ...] = QUALITY_SEEDS, cells: int = 2048) -> list[dict[str, object]]:
    """Hierarchical against exact on ``cells``² maps (module docstring), in this process."""
    from roverpath.planning import PlannerSpec, plan_candidates
    from roverpath.planning.candidates import GridXY, hausdorff_m
    from roverpath.planning.features import compute_edge_features
    from roverpath.planning.graph import build_graph
    from roverpath.planning.grid_search import GridSearch
    from roverpath.rover import Rover
    from roverpath.terrain.fractal import FractalSpec, fractal_terrain

    rows = []
    for seed in seeds:
        spec = FractalSpec(
            size_m=CELL_M * (cells - 1), nodes=cells, hurst=HURST, sigma_m=1.5, seed=seed
        )
        terrain = fractal_terrain(spec, max_cells=cells * cells)
        start, goal = (5.0, 5.0), (CELL_M * cells * 0.97, CELL_M * cells * 0.97)
        t0 = time.perf_counter()
        hier = plan_candidates(terrain, start, goal, spec=PlannerSpec(mode="hierarchical"))
        hier_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        exact = plan_candidates(terrain, start, goal, spec=PlannerSpec(mode="exact"))
        exact_s = time.perf_counter() - t0
        if not exact.candidates:
            rows.append(
                {
                    "seed": seed,
                    "note": "no path on this map",
                    "hier_no_path": hier.no_path is not None,
                }
            )
            continue
        graph = build_graph(compute_edge_features(terrain, Rover()))
        n = terrain.cols
        s = exact.start.node[0] * n + exact.start.node[1]
        g = exact.goal.node[0] * n + exact.goal.node[1]
        zeros = np.zeros(graph.n_nodes)
        excess = []
        for cand in hier.candidates:
            w = exact.spec.sweep.weights(cand.planning_cost_w_l).vector()
            found = GridSearch(graph, w, np.zeros(4)).astar(0.0, s, g, zeros, zeros, 0.0, 0.0)
            assert found is not None
            excess.append(graph.path_cost(cand.nodes, w) / found[0] - 1.0)
        xy = GridXY(terrain.rows, terrain.resolution_m)
        matched = identical = 0
        for cand in exact.candidates:
            a = xy[cand.nodes[:, 0], cand.nodes[:, 1]]
            near = min(hausdorff_m(a, xy[k.nodes[:, 0], k.nodes[:, 1]]) for k in hier.candidates)
            matched += near <= exact.similarity_m
            identical += any(np.array_equal(cand.nodes, k.nodes) for k in hier.candidates)
        hier_paths = {p.nodes.tobytes() for p in hier.sweep.paths} if hier.sweep else set()
        rows.append(
            {
                "seed": seed,
                "exact_candidates": len(exact.candidates),
                "hier_candidates": len(hier.candidates),
                "max_excess_pct": 100 * max(excess),
                "mean_excess_pct": 100 * float(np.mean(excess)),
                "exact_matched": matched,
                "exact_identical": identical,
                "exact_paths": len(exact.sweep.paths) if exact.sweep else 0,
                "exact_paths_found": sum(
                    p.nodes.tobytes() in hier_paths
                    for p in (exact.sweep.paths if exact.sweep else [])
                ),
                "hier_wall_s": hier_s,
                "exact_wall_s": exact_s,
                "coarse_factor": hier.mode_info.get("coarse_factor"),
                "hier_mode": hier.mode_info.get("mode"),
            }
        )
    return rows


def _peak_mib(pid: int) -> float:
    """A live process's peak resident set (VmHWM), MiB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _tree_peak_mib(pid: int) -> float:
    """The largest peak resident set of a process and its children (a worker's pool), MiB."""
    import psutil

    procs = [psutil.Process(pid), *psutil.Process(pid).children(recursive=True)]
    return max(_peak_mib(p.pid) for p in procs)


def service_cases(dems: dict[int, Path]) -> None:
    """The service path at each size: the DEM uploaded to the API (streamed to disk, parsed in
    the isolated child, stored as tiles), then one plan through a worker (the planning job on
    the whole map in ``auto`` mode, one short candidate simulated), and the peak resident set of
    the API process and of the worker's processes (VmHWM; each size on a fresh stack). The plan
    crosses the map corner to corner as the CLI cases do (the planning job is the whole-map
    work); its one candidate is driven for 30 simulated seconds only, which is enough to show
    the simulation job reading its corridor and keeps the case short."""
    import httpx

    from bench.bench_service import Service
    from roverpath.client import RoverpathClient

    print(f"\nservice path ({'cells':>5}: upload s, plan s, ran, API peak MiB, worker peak MiB)")
    for cells, dem in sorted(dems.items()):
        with tempfile.TemporaryDirectory(prefix="roverpath-scale-svc-") as tmp:
            service = Service(Path(tmp), {"ROVERPATH_STORAGE_QUOTA_BYTES": "0"})
            try:
                service.set_workers(1, concurrency=1)
                with RoverpathClient(service.base_url, timeout_s=600) as api:
                    t0 = time.perf_counter()
                    terrain = api.upload_terrain(dem, resolution_m=CELL_M)
                    upload_s = time.perf_counter() - t0
                    t0 = time.perf_counter()
                    goal_m = next(goal for c, _, goal in CASES if c == cells)
                    plan = api.submit_plan(
                        terrain["id"],
                        (5.0, 5.0),
                        (goal_m, goal_m),
                        planner={"max_candidates": 1},
                        simulation={"max_drive_s": 30.0},
                    )
                    done = api.wait(plan["id"], timeout_s=1200)
                    plan_s = time.perf_counter() - t0
                api_peak = _peak_mib(service.api.pid)
                worker_peak = _tree_peak_mib(service.workers[0].pid)
                ran = ((done.get("result") or {}).get("planner") or {}).get("mode", "?")
                print(
                    f"  {cells:>5}²: {upload_s:6.1f}  {plan_s:6.1f}  {done['status']} ({ran})  "
                    f"{api_peak:7.0f}  {worker_peak:7.0f}"
                )
            except (httpx.HTTPError, RuntimeError) as exc:
                print(f"  {cells:>5}²: failed: {exc}")
            finally:
                service.close()


def print_quality() -> None:
    print(
        "\nquality, hierarchical vs exact, 2048² maps (cost excess on the full graph, same weights)"
    )
    for row in quality():
        print(
            "  "
            + ", ".join(
                f"{k} {v:.4f}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()
            ),
            flush=True,
        )


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if "--quality" in argv:  # the quality figure alone
        print_quality()
        return
    big = "--big" in argv or os.environ.get("ROVERPATH_BENCH_8192") == "1"
    cases = [c for c in CASES if big or c[0] <= 4096]
    with open("/proc/loadavg") as fh:
        print(f"load average at start: {fh.read().split()[:3]}")
    with tempfile.TemporaryDirectory(prefix="roverpath-scale-") as tmp:
        dems: dict[int, Path] = {}
        for cells, sigma, _ in cases:
            dems[cells] = Path(tmp) / f"dem{cells}.npy"
            code = (
                "from bench.bench_scale import write_fbm_dem; from pathlib import Path; "
                f"write_fbm_dem(Path({str(dems[cells])!r}), {cells}, {sigma})"
            )
            _child(["-c", code])
        # warm the numba cache outside the timed children
        _child(["-m", "roverpath.cli", "plan", "--plan-only", "--json", "--out", os.devnull])
        print(
            f"{'cells':>7}  {'mode':>12}  {'ran':>12}  {'wall s':>7}  {'peak GiB':>8}  paths  cand"
        )
        for cells, _, goal in cases:
            modes = ["exact", "hierarchical"] if cells <= 4096 else ["hierarchical"]
            for mode in modes:
                row = plan_case(dems[cells], goal, mode, Path(tmp) / "out.json")
                print(
                    f"{cells:>5}²  {mode:>12}  {row.get('ran', '-')!s:>12}  {row['wall_s']:7.1f}  "
                    f"{row['peak_rss_gib']:8.2f}  {row.get('paths', '-')!s:>5}  "
                    f"{row.get('candidates', '-')!s:>4}  {row.get('error', '')}",
                    flush=True,
                )
        service_cases(dems)
    print_quality()
    with open("/proc/loadavg") as fh:
        print(f"load average at end: {fh.read().split()[:3]}")


if __name__ == "__main__":
    main()
