"""``roverpath plan`` and ``roverpath terrain fractal``, in-process through cli.main.

Bad input must exit 2 with one sentence on stderr and nothing on stdout (README.md).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pyproj import CRS, Transformer

from frame_helpers import MARS_ORIGIN_LONLAT, UTM_ORIGIN_M, mars_dem, utm_dem
from roverpath import cli
from roverpath.api.results import PlanResult
from roverpath.terrain.io import read_dem


def run(argv: list[str]) -> int:
    """cli.main's exit code; argparse's own usage errors exit through SystemExit."""
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def test_plan_only_json_on_the_default_terrain_prints_the_candidates(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert run(["plan", "--plan-only", "--json"]) == 0
    captured = capsys.readouterr()
    payload = json.loads(captured.out)
    assert payload["terrain"]["rows"] == 50
    labels = [c["label"] for c in payload["candidates"]]
    assert 3 <= len(labels) <= 6 and labels[0] == "A"
    assert len(payload["sweep"]) == 76
    assert payload["start"]["requested_m"] == [1.0, 1.0]
    assert payload["goal"]["requested_m"] == [7.0, 7.0]
    assert captured.err == ""


def test_plan_only_table_lists_each_candidate(capsys: pytest.CaptureFixture[str]) -> None:
    assert run(["plan", "--plan-only", "--max-candidates", "3"]) == 0
    out = capsys.readouterr().out
    assert "Path A" in out and "Path C" in out and "Path D" not in out
    assert "76 weight sets" in out


def test_terrain_fractal_then_plan_on_the_written_dem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dem = tmp_path / "x.tif"
    argv = ["terrain", "fractal", "--size-m", "6", "--nodes", "30", "--seed", "3"]
    assert run([*argv, "--sigma-m", "0.1", "--out", str(dem), "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["rows"] == 30 and record["resolution_m"] == pytest.approx(0.2)
    assert read_dem(str(dem)).shape == (30, 30)

    out = tmp_path / "plan.json"
    plan = ["plan", "--plan-only", "--dem", str(dem), "--start", "1,1", "--goal", "5,4.5"]
    code = run([*plan, "--json", "--out", str(out)])
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    assert json.loads(out.read_text()) == printed
    assert printed["terrain"]["rows"] == 30
    assert printed["candidates"]
    for c in printed["candidates"]:
        assert c["nodes"][0] == printed["start"]["node"]
        assert c["nodes"][-1] == printed["goal"]["node"]


def test_terrain_fractal_npy_is_the_generated_array(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dem = tmp_path / "demo.npy"
    assert run(["terrain", "fractal", "--demo", "--out", str(dem)]) == 0
    assert "wrote" in capsys.readouterr().out
    from roverpath.terrain.fractal import default_demo_terrain

    np.testing.assert_array_equal(np.load(dem), default_demo_terrain().elevation_m)


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["plan", "--plan-only", "--start=-3,1"], "outside the map"),
        (["plan", "--plan-only", "--goal", "9,4"], "outside the map"),
        (["plan", "--plan-only", "--rover", "moonbuggy"], "unknown rover"),
        (["plan", "--plan-only", "--goal", "1.02,1.0"], "same cell"),
        (["plan", "--plan-only", "--w-l-step", "0"], "w_l_step"),
        (["plan", "--plan-only", "--max-candidates", "0"], "max_candidates"),
        (["plan", "--plan-only", "--start", "1;1"], "X,Y"),
        (["plan", "--plan-only", "--start", "1,2,3"], "X,Y"),
        (["plan", "--plan-only", "--goal", "nan,1"], "finite"),
        (["plan", "--soil", "mud"], "unknown soil"),
        (["plan", "--json", "--dt-s", "0.5"], "time step"),
        (["terrain", "fractal", "--hurst", "1.2", "--out", "x.npy"], "hurst"),
    ],
)
def test_bad_input_exits_2_with_a_message_on_stderr_and_nothing_on_stdout(
    argv: list[str], words: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert words in captured.err
    assert "Traceback" not in captured.err


def test_plan_with_a_dem_but_no_start_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dem = tmp_path / "x.npy"
    assert run(["terrain", "fractal", "--nodes", "20", "--out", str(dem)]) == 0
    capsys.readouterr()
    code = run(["plan", "--plan-only", "--dem", str(dem), "--resolution-m", "0.4", "--goal", "5,5"])
    assert code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "--start" in captured.err


def test_terrain_fractal_refuses_an_unknown_extension(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run(["terrain", "fractal", "--out", str(tmp_path / "x.png")]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and ".tif" in captured.err
    assert not (tmp_path / "x.png").exists()


def test_unreachable_goal_prints_the_reason_on_stderr_and_exits_3(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    z = np.zeros((30, 30))
    z[:, 15] = np.nan
    dem = tmp_path / "wall.npy"
    np.save(dem, z)
    plan = ["plan", "--plan-only", "--dem", str(dem), "--resolution-m", "0.2"]
    code = run([*plan, "--start", "1,3", "--goal", "5,3", "--json"])
    assert code == 3
    captured = capsys.readouterr()
    payload = json.loads(captured.out)
    assert payload["candidates"] == [] and payload["no_path"]["reason"]
    assert "no path" in captured.err
    # the whole chain too: nothing to simulate, the same exit status
    assert run([*plan[:1], *plan[2:], "--start", "1,3", "--goal", "5,3", "--json"]) == 3
    assert "no path" in capsys.readouterr().err


def test_a_vanishing_sweep_step_is_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    assert run(["plan", "--plan-only", "--w-l-step", "1e-310"]) == 2
    assert "over the limit" in capsys.readouterr().err


def _demo_soil_map(tmp_path: Path, value: int = 1, shape: tuple[int, int] = (50, 50)) -> Path:
    """A soil map for the default terrain (50×50): class 0 north half, ``value`` south half."""
    classes = np.zeros(shape, dtype=np.uint8)
    classes[shape[0] // 2 :] = value
    path = tmp_path / "soil.npy"
    np.save(path, classes)
    return path


def test_plan_with_a_soil_map_reports_its_legend_counts_and_factors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    soil = _demo_soil_map(tmp_path)
    argv = ["plan", "--plan-only", "--json", "--soil-map", str(soil)]
    assert run([*argv, "--soil-legend", "0=lete-sand,1=dry-sand"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    soil_block = json.loads(captured.out)["planner"]["soil"]
    assert soil_block["legend"] == {"0": "lete-sand", "1": "dry-sand"}
    assert soil_block["class_counts"] == {"0": 1250, "1": 1250}
    assert soil_block["costs"]["lete-sand"]["factor"] < soil_block["costs"]["dry-sand"]["factor"]


@pytest.mark.parametrize(
    ("legend", "value", "shape", "words"),
    [
        (None, 1, (50, 50), "--soil-map and --soil-legend go together"),
        ("0=lete-sand,1=mud", 1, (50, 50), "'mud', which is not a soil preset"),
        ("0=lete-sand", 1, (50, 50), "class(es) 1 have no legend entry"),
        ("0=lete-sand,1=dry-sand", 1, (50, 49), "50×49 cells but the DEM is 50×50"),
        ("0:lete-sand", 1, (50, 50), "not CLASS=SOIL"),
    ],
)
def test_bad_soil_map_input_exits_2_with_a_sentence(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    legend: str | None,
    value: int,
    shape: tuple[int, int],
    words: str,
) -> None:
    argv = ["plan", "--plan-only", "--soil-map", str(_demo_soil_map(tmp_path, value, shape))]
    if legend is not None:
        argv += ["--soil-legend", legend]
    assert run(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and words in captured.err and "Traceback" not in captured.err


def test_plan_with_samples_an_operator_path_and_exports(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    route = tmp_path / "route.csv"
    route.write_text("x_m,y_m\n1,1\n4,2.5\n7,7\n")
    out = tmp_path / "export"
    argv = ["plan", "--samples", "2", "--seed", "1", "--path", str(route), "--json"]
    assert run([*argv, "--export", str(out)]) == 0
    captured = capsys.readouterr()
    payload = json.loads(captured.out)
    # the CLI's result document is the service's, typed by roverpath/api/results.py
    PlanResult.model_validate(payload, extra="forbid")
    for cand in payload["candidates"]:
        assert cand["uncertainty"]["samples"] == 2
    assert payload["uncertainty"]["seed"] == 1
    assert payload["pareto"]["front"]
    (op,) = payload["operator_paths"]
    assert op["label"] == "route" and op["source"] == "operator"
    assert op["simulation"]["status"] in ("reached", "stuck", "rollover", "deviated", "timeout")
    # the route was driven on the candidates' draws and competes for the least energy
    assert op["uncertainty"]["samples"] == 2
    assert payload["pareto"]["operator_paths"] == ["route"]
    paths = [*payload["candidates"], op]
    draws = sum(p["uncertainty"]["least_energy_draws"] for p in paths)
    assert draws == payload["uncertainty"]["any_reached_draws"]
    from roverpath.cli.plan import format_uncertainty

    text = format_uncertainty(payload)
    assert "P(least E)" in text and "operator route" in text
    assert "recommendation stability:" in text
    labels = [c["label"] for c in payload["candidates"]] + ["route"]
    written = sorted(p.name for p in out.iterdir())
    assert written == sorted(
        [f"trajectory-{k}.csv" for k in labels] + [f"waypoints-{k}.csv" for k in labels]
    )  # no paths.geojson: the demo terrain is not georeferenced
    assert "wrote" in captured.err


@pytest.mark.parametrize(
    ("argv", "mentions"),
    [
        (["--samples", "0"], "samples"),
        (["--samples", "2", "--seed", "-1"], "seed"),
        (["--samples", "2", "--min-success", "2"], "min_success_probability"),
        (["--path", "/nonexistent/route.csv"], "route.csv"),
    ],
)
def test_bad_uncertainty_and_path_options_exit_2(
    argv: list[str], mentions: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run(["plan", *argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and mentions in captured.err


# --- start and goal in the map frame or in lon/lat (georeferenced DEMs) -----------------------
def _plan_json(argv: list[str], capsys: pytest.CaptureFixture[str]) -> dict[str, Any]:
    assert run(["plan", "--plan-only", "--json", *argv]) == 0
    return dict(json.loads(capsys.readouterr().out))


def test_start_map_plans_what_the_same_start_m_plans(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dem = str(utm_dem(tmp_path))
    ox, oy = UTM_ORIGIN_M
    in_dem = _plan_json(["--dem", dem, "--start", "1,1", "--goal", "8,8"], capsys)
    in_map = _plan_json(
        ["--dem", dem, "--start-map", f"{ox + 1},{oy + 1}", "--goal-map", f"{ox + 8},{oy + 8}"],
        capsys,
    )
    assert in_map["candidates"] and in_map["candidates"] == in_dem["candidates"]
    assert in_map["terrain"]["transform"] == [ox - 0.125, 0.25, 0.0, oy + 9.875, 0.0, -0.25]
    assert CRS.from_wkt(in_map["terrain"]["crs"]).to_epsg() == 32633
    for cand in in_map["candidates"]:
        xyz = np.asarray(cand["path_xyz"])
        assert np.array_equal(np.asarray(cand["path_map"]), xyz + np.array([ox, oy, 0.0]))


def test_start_lonlat_plans_from_the_same_cells(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dem = str(utm_dem(tmp_path))
    to_lonlat = Transformer.from_crs("EPSG:32633", "EPSG:4326", always_xy=True)
    ox, oy = UTM_ORIGIN_M
    start = to_lonlat.transform(ox + 1, oy + 1)
    goal = to_lonlat.transform(ox + 8, oy + 8)
    in_dem = _plan_json(["--dem", dem, "--start", "1,1", "--goal", "8,8"], capsys)
    argv = ["--dem", dem, f"--start-lonlat={start[0]!r},{start[1]!r}"]
    in_lonlat = _plan_json([*argv, f"--goal-lonlat={goal[0]!r},{goal[1]!r}"], capsys)
    assert in_lonlat["start"]["requested_m"] == pytest.approx([1.0, 1.0], abs=1e-6)
    assert in_lonlat["goal"]["requested_m"] == pytest.approx([8.0, 8.0], abs=1e-6)
    assert [c["nodes"] for c in in_lonlat["candidates"]] == [
        c["nodes"] for c in in_dem["candidates"]
    ]


def test_a_mars_dem_takes_mars_lonlat(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    dem = str(mars_dem(tmp_path))
    lon, lat = MARS_ORIGIN_LONLAT
    degrees_per_m = 360.0 / (2 * np.pi * 3_396_190.0)  # on the Mars sphere's equator
    argv = ["--dem", dem, f"--start-lonlat={lon + degrees_per_m},{lat + degrees_per_m}"]
    out = _plan_json(
        [*argv, f"--goal-lonlat={lon + 8 * degrees_per_m},{lat + 8 * degrees_per_m}"], capsys
    )
    assert out["start"]["requested_m"] == pytest.approx([1.0, 1.0], abs=1e-6)
    assert out["goal"]["requested_m"] == pytest.approx([8.0, 8.0], abs=1e-6)
    assert "Mars" in out["terrain"]["crs"] and out["candidates"]


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--start", "1,1", "--goal-map", "500008,4000008"], "--start, --goal-map"),
        (["--start-map", "500001,4000001"], "--goal-map is missing"),
        (["--start-lonlat", "15,36.1", "--goal-lonlat", "15.001,36.1"], "outside the map"),
        (["--start-lonlat", "15,95", "--goal-lonlat", "15,36"], "latitude"),
    ],
)
def test_bad_frames_exit_2_with_one_sentence(
    argv: list[str], words: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dem = str(utm_dem(tmp_path))
    assert run(["plan", "--plan-only", "--dem", dem, *argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and words in captured.err
    assert len(captured.err.strip().splitlines()) == 1


def test_map_frame_on_a_dem_without_crs_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dem = tmp_path / "x.npy"
    assert run(["terrain", "fractal", "--nodes", "20", "--out", str(dem)]) == 0
    capsys.readouterr()
    argv = ["plan", "--plan-only", "--dem", str(dem), "--resolution-m", "0.4"]
    assert run([*argv, "--start-map", "1,1", "--goal-map", "5,5"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "not georeferenced" in captured.err


def test_exports_of_a_georeferenced_plan_are_in_its_map_frame(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dem = str(utm_dem(tmp_path))
    ox, oy = UTM_ORIGIN_M
    out = tmp_path / "out"
    argv = ["plan", "--dem", dem, "--start", "1,1", "--goal", "3,3", "--max-candidates", "1"]
    assert run([*argv, "--dt-s", "0.01", "--export", str(out)]) == 0
    capsys.readouterr()
    lines = (out / "waypoints-A.csv").read_text().splitlines()
    assert lines[0].endswith(",x_map,y_map")
    first = dict(zip(lines[0].split(","), lines[1].split(","), strict=True))
    assert float(first["x_map"]) == pytest.approx(ox + float(first["x_m"]), abs=1e-4)
    assert float(first["y_map"]) == pytest.approx(oy + float(first["y_m"]), abs=1e-4)
    rows = list(csv.DictReader((out / "trajectory-A.csv").read_text().splitlines()))
    header = list(rows[0])
    assert header[header.index("y_m") + 1 : header.index("y_m") + 3] == ["x_map", "y_map"]
    for row in (rows[0], rows[-1]):
        assert float(row["x_map"]) == pytest.approx(ox + float(row["x_m"]), abs=1e-4)
        assert float(row["y_map"]) == pytest.approx(oy + float(row["y_m"]), abs=1e-4)
    doc = json.loads((out / "paths.geojson").read_text())
    assert doc["features"][0]["geometry"]["coordinates"][0][0] == pytest.approx(ox + 1, abs=0.2)


def test_progress_counts_every_run_once_in_order(tmp_path: Path) -> None:
    """``run_pipeline(progress=)`` reports planning, each candidate's run and each chunk of
    draws; the counts rise to the total and the draws are those of one call for all."""
    from roverpath.dynamics import DynamicsParams
    from roverpath.evaluation.uncertainty import UncertaintySpec
    from roverpath.pipeline.run import PROGRESS_CHUNK, run_pipeline
    from roverpath.planning import PlannerSpec
    from roverpath.terrain.fractal import FractalSpec, fractal_terrain

    terrain = fractal_terrain(FractalSpec(size_m=4.0, nodes=26, hurst=0.8, sigma_m=0.05, seed=3))
    spec = UncertaintySpec(samples=PROGRESS_CHUNK + 2, seed=5)
    seen: list[tuple[int, int, str]] = []
    result = run_pipeline(
        terrain,
        (0.8, 0.8),
        (3.0, 3.0),
        spec=PlannerSpec(max_candidates=1),
        params=DynamicsParams().with_sim(max_drive_s=3.0),
        uncertainty=spec,
        progress=lambda done, total, what: seen.append((done, total, what)),
    )
    n = len(result.planning.candidates)
    total = n * (1 + spec.samples)
    assert [d for d, _, _ in seen] == sorted(d for d, _, _ in seen)
    assert {t for _, t, _ in seen} == {total} and seen[-1][0] == total
    assert len(seen) == 1 + n + 2 * n  # planning, one per run, two chunks of draws each
    # the chunked draws are the draws of one call
    from roverpath.pipeline import stages

    cand = result.planning.candidates[0]
    whole = stages.monte_carlo_samples(
        terrain, cand.smoothed_xyz_m, result.params, result.soil, spec, range(spec.samples)
    )
    assert result.samples is not None and result.samples[cand.label] == whole


def test_the_progress_bar_draws_one_line_and_ends_it() -> None:
    import io

    from roverpath.cli.common import ProgressBar, progress_bar

    out = io.StringIO()
    bar = ProgressBar(out)
    for done in range(5):
        bar(done, 4, f"step {done}")
    text = out.getvalue()
    assert text.count("\n") == 1 and text.endswith("\n")
    assert "[" + "#" * ProgressBar.WIDTH + "] 4/4 runs" in text
    assert progress_bar(io.StringIO(), None) is None  # not a terminal: no bar unless asked
    assert progress_bar(io.StringIO(), True) is not None
