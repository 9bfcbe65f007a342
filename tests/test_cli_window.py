"""``--bbox`` and ``--resample-m`` on ``roverpath plan``: a region and a cell size of the DEM
read (negative map coordinates included), the result's terrain saying which, and refusals as
one sentence on stderr with exit 2."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
from pyproj import CRS

from roverpath import cli
from roverpath.terrain import write_dem
from roverpath.terrain.fractal import FractalSpec, fractal_terrain

ORIGIN_M = (-5.0, -5.0)  # lower-left cell centre: the map around (0, 0), negative coordinates


def run(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


@pytest.fixture()
def dem(tmp_path: Path) -> str:
    terrain = fractal_terrain(FractalSpec(size_m=10.0, nodes=40, sigma_m=0.05, seed=2))
    path = tmp_path / "negative.tif"
    write_dem(replace(terrain, origin_m=ORIGIN_M, crs_wkt=CRS.from_epsg(32633).to_wkt()), path)
    return str(path)


def test_plan_on_a_resampled_window_with_negative_map_coordinates(
    dem: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["plan", "--plan-only", "--json", "--dem", dem, "--bbox=-4.125,-4.125,3.875,3.875"]
    argv += ["--resample-m", "0.5", "--start-map=-3,-3", "--goal-map", "3,3"]
    assert run(argv) == 0
    terrain = json.loads(capsys.readouterr().out)["terrain"]
    assert (terrain["rows"], terrain["cols"], terrain["resolution_m"]) == (16, 16, 0.5)
    # the window's north-west corner is the bbox's: cells tile it with 0.5 m
    assert terrain["transform"] == [-4.125, 0.5, 0.0, 3.875, 0.0, -0.5]
    assert terrain["origin_m"] == [-3.875, -3.875]
    assert terrain["source"]["window_rc"] == [4, 4, 32, 32]
    assert terrain["source"]["bbox"] == [-4.125, -4.125, 3.875, 3.875]
    assert terrain["source"]["resample_m"] == 0.5


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--bbox=-100,-100,-50,-50"], "not inside the raster"),
        (["--bbox=1,1,-1,-1"], "empty or inverted"),
        (["--resample-m", "0.1"], "finer than the file's cells"),
    ],
)
def test_window_refusals_exit_2_with_one_sentence(
    dem: str, capsys: pytest.CaptureFixture[str], extra: list[str], words: str
) -> None:
    argv = ["plan", "--plan-only", "--dem", dem, "--start-map=-3,-3", "--goal-map", "3,3"]
    assert run([*argv, *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and err.count("\n") == 0, err


def test_bbox_needs_a_dem(capsys: pytest.CaptureFixture[str]) -> None:
    assert run(["plan", "--plan-only", "--bbox=0,0,4,4"]) == 2
    assert "--dem" in capsys.readouterr().err


def test_a_bbox_that_is_not_four_numbers_is_a_usage_error(
    dem: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run(["plan", "--dem", dem, "--bbox", "1,2,3"]) == 2
    assert "xmin,ymin,xmax,ymax" in capsys.readouterr().err
