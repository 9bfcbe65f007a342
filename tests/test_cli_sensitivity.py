"""``roverpath sensitivity``, in-process through cli.main: a small Morris analysis on a small
DEM equals the pipeline's, and bad input exits 2 with one sentence on stderr."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from roverpath import cli
from roverpath.evaluation.sensitivity import SensitivitySpec
from roverpath.pipeline.sensitivity import run_sensitivity
from roverpath.planning import PlannerSpec
from roverpath.terrain.fractal import FractalSpec, fractal_terrain
from roverpath.terrain.io import read_dem

SPEC = FractalSpec(size_m=4.0, nodes=26, sigma_m=0.05, seed=3)
START, GOAL = "0.8,0.8", "3.2,3.0"


def run(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


@pytest.fixture(scope="module")
def dem(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("dem") / "small.npy"
    terrain = fractal_terrain(SPEC)
    np.save(path, terrain.elevation_m)
    return path


def test_a_small_morris_analysis_prints_its_table_and_writes_the_pipelines_block(
    dem: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s.json"
    argv = ["sensitivity", "--dem", str(dem), "--resolution-m", str(4.0 / 25)]
    argv += ["--start", START, "--goal", GOAL, "--samples", "2", "--seed", "5"]
    argv += ["--params", "kphi,drive_gear_efficiency", "--max-candidates", "2", "--out", str(out)]
    assert run(argv) == 0
    text = capsys.readouterr().out
    assert "Sensitivity (morris, 2 samples, seed 5): 6 runs per candidate" in text
    assert "μ* Wh" in text and "drive_gear_efficiency" in text
    payload = json.loads(out.read_text())
    block = payload["sensitivity"]
    assert block["resolved_method"] == "morris" and block["runs_per_candidate"] == 6
    assert [p["name"] for p in block["parameters"]] == ["kphi", "drive_gear_efficiency"]
    assert {k: len(v) for k, v in payload["runs"].items()} == {k: 6 for k in payload["nominal"]}
    terrain = read_dem(str(dem), resolution_m=4.0 / 25)
    local = run_sensitivity(
        terrain,
        (0.8, 0.8),
        (3.2, 3.0),
        SensitivitySpec(2, seed=5, parameters=("kphi", "drive_gear_efficiency")),
        planner=PlannerSpec(max_candidates=2),
    )
    assert {k: v for k, v in block.items() if k != "wall_s"} == local.sensitivity
    # a lower gear efficiency costs energy on every path: its mean effect is negative
    for o in block["outputs"]:
        if o["output"] == "energy_wh" and o["indices"]:
            assert o["indices"]["drive_gear_efficiency"]["mu"] < 0
            assert o["ranking"][0] == "drive_gear_efficiency"


def test_two_processes_give_the_serial_result(dem: Path) -> None:
    terrain = read_dem(str(dem), resolution_m=4.0 / 25)
    spec = SensitivitySpec(2, seed=1, parameters=("kc", "rebound_ratio"))
    kw = {"planner": PlannerSpec(max_candidates=2)}
    one = run_sensitivity(terrain, (0.8, 0.8), (3.2, 3.0), spec, **kw)  # type: ignore[arg-type]
    two = run_sensitivity(terrain, (0.8, 0.8), (3.2, 3.0), spec, processes=2, **kw)  # type: ignore[arg-type]
    assert one.runs == two.runs and one.sensitivity == two.sensitivity


@pytest.mark.parametrize(
    ("extra", "mentions"),
    [
        (["--samples", "24", "--method", "sobol"], "--samples"),
        (["--samples", "4096"], "--samples"),
        (["--params", "kc,cohesion"], "--params"),
        (["--params", ","], "--params"),
        (["--seed", "-1"], "--seed"),
        (["--processes", "0"], "--processes"),
        (["--soil", "moon-cheese"], "moon-cheese"),
    ],
)
def test_bad_input_exits_2_with_a_sentence_and_nothing_on_stdout(
    capsys: pytest.CaptureFixture[str], extra: list[str], mentions: str
) -> None:
    assert run(["sensitivity", *extra]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert mentions in captured.err and captured.err.startswith("roverpath: error:")


def test_an_unknown_method_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert run(["sensitivity", "--method", "fast"]) == 2
    assert "invalid choice" in capsys.readouterr().err
