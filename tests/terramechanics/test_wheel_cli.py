"""``roverpath wheel``: output keys, JSON, and exit code 2 on bad input."""

from __future__ import annotations

import json

import pytest

cli = pytest.importorskip(
    "roverpath.cli",
    reason="roverpath.cli needs its other sub-commands (terrain, plan) to import",
    exc_type=ImportError,
)

KEYS = (
    "sinkage_m",
    "theta_f_rad",
    "theta_r_rad",
    "theta_m_rad",
    "fx_n",
    "fy_n",
    "fz_n",
    "torque_nm",
)


def test_wheel_json_prints_every_design_key_and_balances_the_load(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = cli.main(
        [
            "wheel",
            "--soil",
            "lunar-regolith-simulant",
            "--load-n",
            "64.68",
            "--slip",
            "0.2",
            "--slip-angle-deg",
            "10",
            "--json",
        ]
    )
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    for key in KEYS:
        assert isinstance(data[key], float)
    assert data["fz_n"] == pytest.approx(64.68, rel=1e-6)
    assert data["fy_n"] < 0.0
    assert data["theta_r_rad"] < 0.0 < data["theta_m_rad"] < data["theta_f_rad"]


def test_wheel_table_is_readable(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["wheel", "--radius-m", "0.1", "--width-m", "0.15", "--slip", "0.3"]) == 0
    out = capsys.readouterr().out
    for key in KEYS:
        assert key in out


@pytest.mark.parametrize(
    "argv",
    [
        ["--soil", "mud"],
        ["--load-n", "-5"],
        ["--load-n", "nan"],
        ["--slip", "1.5"],
        ["--load-n", "1e6"],
        ["--radius-m", "0"],
    ],
)
def test_bad_input_exits_2_with_a_sentence_on_stderr(
    capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    assert cli.main(["wheel", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("roverpath: error:")


@pytest.mark.parametrize("module", ["roverpath", "roverpath.cli"])
def test_python_dash_m_runs_the_command_line(module: str) -> None:
    """``python -m roverpath`` and ``python -m roverpath.cli`` are the console script."""
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-m", module, "wheel", "--soil", "dry-sand", "--load-n", "60"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "sinkage_m" in done.stdout
