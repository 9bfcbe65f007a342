"""``roverpath plans list | show | wait | cancel | delete | export`` against the running service,
and the exit status of a plan that finds no path (3, as ``roverpath plan``'s)."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from service_helpers import SMALL_GOAL_M, SMALL_START_M, dem_file, small_terrain

from roverpath.cli import main
from roverpath.client import RoverpathClient


@pytest.fixture(scope="module")
def finished(stack: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A succeeded plan on the small terrain (two candidates simulated)."""
    tmp = tmp_path_factory.mktemp("plans")
    name, content, _ = dem_file("geotiff", small_terrain(), tmp)
    with RoverpathClient(stack.base_url) as api:
        terrain = api.upload_terrain_bytes(content, name)
        plan = api.submit_plan(
            terrain["id"], SMALL_START_M, SMALL_GOAL_M, planner={"max_candidates": 2}
        )
        done = api.wait(plan["id"], timeout_s=300)
    assert done["status"] == "succeeded", done
    return dict(done)


def _cli(stack: Any, *argv: str) -> list[str]:
    verb, *rest = argv
    return ["plans", verb, "--api", stack.base_url, *rest]


def test_list_shows_the_plan_with_its_recommendation(
    stack: Any, finished: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(_cli(stack, "list", "--limit", "200")) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if finished["id"] in x)
    assert "succeeded" in line and finished["result"]["recommended"] in line.split()
    assert main(_cli(stack, "list", "--limit", "200", "--json")) == 0
    items = json.loads(capsys.readouterr().out)
    assert finished["id"] in [item["id"] for item in items]
    assert main(_cli(stack, "list", "--limit", "0")) == 2
    assert "--limit" in capsys.readouterr().err


def test_show_and_wait_print_the_finished_plan(
    stack: Any, finished: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(_cli(stack, "show", finished["id"], "--json")) == 0
    assert json.loads(capsys.readouterr().out)["result"] == finished["result"]
    out = tmp_path / "plan.json"
    assert main(_cli(stack, "wait", finished["id"], "--out", str(out))) == 0
    captured = capsys.readouterr()
    assert f"recommended: {finished['result']['recommended']}" in captured.out
    assert json.loads(out.read_text())["id"] == finished["id"]


def test_export_writes_what_the_api_serves(
    stack: Any, finished: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "export"
    assert main(_cli(stack, "export", finished["id"], "--out", str(out))) == 0
    capsys.readouterr()
    labels = [c["label"] for c in finished["result"]["candidates"]]
    expected = {"plan.json"} | {f"{w}-{k}.csv" for k in labels for w in ("trajectory", "waypoints")}
    assert {p.name for p in out.iterdir()} == expected  # not georeferenced: no GeoJSON
    with RoverpathClient(stack.base_url) as api:
        for label in labels:
            for what in ("trajectory", "waypoints"):
                got = (out / f"{what}-{label}.csv").read_bytes()
                assert got == api.export_csv(finished["id"], label, what)
    rows = list(csv.DictReader(io.StringIO((out / f"trajectory-{labels[0]}.csv").read_text())))
    assert float(rows[-1]["t_s"]) > 0


def test_refusals_exit_2_with_the_apis_sentence(
    stack: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for verb in ("show", "wait", "cancel", "delete"):
        assert main(_cli(stack, verb, "pl-doesnotexist")) == 2
        assert "pl-doesnotexist" in capsys.readouterr().err
    assert main(["plans", "list", "--api", "http://127.0.0.1:9"]) == 1
    assert "cannot reach the API" in capsys.readouterr().err


def test_cancel_then_export_refuses_an_unfinished_plan(
    stack: Any, finished: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with RoverpathClient(stack.base_url) as api:
        plan = api.submit_plan(finished["terrain_id"], SMALL_START_M, SMALL_GOAL_M)
    out = tmp_path / "early"
    code = main(_cli(stack, "export", plan["id"], "--out", str(out)))
    if code == 2:  # still queued or running: refused, nothing written
        assert "plans wait" in capsys.readouterr().err and not out.exists()
    code = main(_cli(stack, "cancel", plan["id"]))
    captured = capsys.readouterr()
    if code == 0:
        assert captured.out.split()[-1] == "cancelled"
    else:  # it finished before the cancel: the API's 409, one sentence, exit 2
        assert code == 2 and "nothing to cancel" in captured.err, captured.err


def test_a_plan_without_a_path_exits_3_with_the_reason(
    stack: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    z = np.zeros((30, 30))
    z[:, 15] = np.nan  # a wall of nodata between start and goal
    dem = tmp_path / "wall.npy"
    np.save(dem, z)
    code = main(
        [
            "submit",
            "--api",
            stack.base_url,
            "--dem",
            str(dem),
            "--resolution-m",
            "0.2",
            "--start",
            "1,3",
            "--goal",
            "5,3",
            "--json",
        ]
    )
    captured = capsys.readouterr()
    assert code == 3, captured.err
    plan = json.loads(captured.out)
    assert plan["status"] == "succeeded" and plan["result"]["candidates"] == []
    assert plan["result"]["no_path"]["reason"] in captured.err
    assert main(_cli(stack, "wait", plan["id"])) == 3


def test_delete_removes_a_finished_plan_and_a_second_is_refused(
    stack: Any, finished: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    with RoverpathClient(stack.base_url) as api:
        plan = api.submit_plan(finished["terrain_id"], SMALL_START_M, SMALL_GOAL_M)
        api.wait(plan["id"], timeout_s=300)  # finished (whichever way): DELETE removes it
    assert main(_cli(stack, "delete", plan["id"])) == 0
    assert capsys.readouterr().out.strip() == f"plan {plan['id']}: deleted"
    assert main(_cli(stack, "delete", plan["id"])) == 2
    err = capsys.readouterr().err
    assert plan["id"] in err and "submit" in err  # the problem's detail, on stderr
    assert stack.store.plans.get(plan["id"]) is None
