"""``roverpath calibrate`` end to end: a CSV in, a soil file out that ``roverpath wheel
--soil-file`` uses; every kind of bad data is exit 2 with one sentence on stderr and no file."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from roverpath.cli import main
from roverpath.terramechanics import WheelParams, soil_preset
from roverpath.terramechanics.calibrate import predict_wheel_tests, wheel_test_data
from roverpath.terramechanics.soil import SoilParams

WHEEL = WheelParams(0.09, 0.11)
TRUE = soil_preset("lunar-regolith-simulant").with_overrides(
    friction_angle_deg=33.0, cohesion_pa=600.0
)
HEADER = ["slip", "load_n", "drawbar_pull_n", "torque_nm", "sinkage_m"]


def _rows(noise_n: float = 0.2) -> list[list[float]]:
    s, w = (g.ravel() for g in np.meshgrid(np.linspace(0.0, 0.8, 5), [45.0, 64.68, 85.0]))
    pred = predict_wheel_tests(TRUE, WHEEL, wheel_test_data(s, w, np.zeros_like(s)))
    rng = np.random.default_rng(2)
    return [
        [
            float(s[i]),
            float(w[i]),
            float(pred.drawbar_pull_n[i] + rng.normal(0.0, noise_n)),
            float(pred.torque_nm[i] + rng.normal(0.0, 0.01)),
            float(pred.sinkage_m[i] + rng.normal(0.0, 1e-4)),
        ]
        for i in range(s.size)
    ]


def _write(path: Path, header: list[str], rows: list[list[object]]) -> Path:
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows(rows)
    return path


def _calibrate(csv_path: Path, out: Path, *extra: str) -> int:
    return main(
        [
            "calibrate",
            "--wheel-data",
            str(csv_path),
            "--radius-m",
            "0.09",
            "--width-m",
            "0.11",
            "--soil",
            "lunar-regolith-simulant",
            "--free",
            "friction_angle_deg,cohesion_pa",
            "--out",
            str(out),
            *extra,
        ]
    )


def test_calibrate_writes_a_soil_file_that_roverpath_wheel_reads(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = _write(tmp_path / "tests.csv", HEADER, _rows())
    out = tmp_path / "soil.json"
    assert _calibrate(data, out) == 0
    report = capsys.readouterr().out
    for word in ("drawbar_pull_n", "torque_nm", "sinkage_m", "friction_angle_deg", "±"):
        assert word in report
    soil = SoilParams.from_dict(json.loads(out.read_text()))
    assert soil.friction_angle_deg == pytest.approx(33.0, abs=0.5)
    assert "tests.csv (15 rows)" in soil.source
    code = main(["wheel", "--soil-file", str(out), "--slip", "0.2", "--json"])
    assert code == 0
    state = json.loads(capsys.readouterr().out)
    assert state["input"]["soil"] == soil.name
    assert state["fz_n"] == pytest.approx(64.68, rel=1e-6)


def test_calibrate_json_report_names_every_parameter(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = _write(tmp_path / "tests.csv", HEADER, _rows())
    assert _calibrate(data, tmp_path / "soil.json", "--json") == 0
    doc = json.loads(capsys.readouterr().out)
    names = {p["name"] for p in doc["parameters"]}
    assert names == {"friction_angle_deg", "cohesion_pa"}
    assert {r["channel"] for r in doc["residuals"]} == {"drawbar_pull_n", "torque_nm", "sinkage_m"}


def _good() -> list[list[object]]:
    return [[*r] for r in _rows()]


BAD_CASES = {
    "missing column": (
        ["slip", "load_n", "torque_nm"],
        [[0.1, 64.68, 1.0]] * 5,
        "lacks the column",
    ),
    "non-numeric": (HEADER, [*_good()[:3], [0.2, "heavy", 1.0, 1.0, 0.02]], "not a number"),
    "load zero": (HEADER, [*_good()[:4], [0.2, 0.0, 1.0, 1.0, 0.02]], "load_n must be a positive"),
    "slip beyond 1": (HEADER, [*_good()[:4], [1.5, 64.68, 1.0, 1.0, 0.02]], "slip must lie in"),
    "NaN": (HEADER, [*_good()[:4], [0.2, 64.68, "nan", 1.0, 0.02]], "must be finite"),
    "pull beyond the load": (
        HEADER,
        [*_good()[:4], [0.2, 64.68, 500.0, 1.0, 0.02]],
        "exceeds 2 × the load",
    ),
    "too few rows": (HEADER, _good()[:2], "cannot fit 2 parameters"),
    "sinkage beyond the radius": (
        HEADER,
        [*_good()[:4], [0.2, 64.68, 1.0, 1.0, 0.2]],
        "reaches the wheel radius",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_data_is_exit_2_with_one_sentence_and_no_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    header, rows, message = BAD_CASES[case]
    data = _write(tmp_path / "bad.csv", header, rows)
    out = tmp_path / "soil.json"
    assert _calibrate(data, out) == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1 and err.startswith("roverpath: error: ")
    assert not out.exists()
    assert not list(tmp_path.glob(".calibrate-*"))


def test_a_missing_data_file_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "soil.json"
    assert _calibrate(tmp_path / "none.csv", out) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not out.exists()


def test_wheel_soil_file_errors_are_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"name": "x"}')
    assert main(["wheel", "--soil-file", str(bad)]) == 2
    assert "needs cohesion_pa" in capsys.readouterr().err
    bad.write_text("not json")
    assert main(["wheel", "--soil-file", str(bad)]) == 2
    assert "is not JSON" in capsys.readouterr().err
    assert main(["wheel", "--soil-file", str(tmp_path / "none.json")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_empty_optional_cells_are_not_measured_and_a_start_soil_file_works(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rows: list[list[object]] = [[*r] for r in _rows()]
    for r in rows[::3]:
        r[3] = ""  # torque not measured in every third row
    data = _write(tmp_path / "tests.csv", HEADER, rows)
    start = tmp_path / "start.json"
    start.write_text(json.dumps(soil_preset("apollo-lunar-soil").to_dict()))
    out = tmp_path / "soil.json"
    code = main(
        [
            "calibrate",
            "--wheel-data",
            str(data),
            "--radius-m",
            "0.09",
            "--width-m",
            "0.11",
            "--soil-file",
            str(start),
            "--free",
            "friction_angle_deg,cohesion_pa",
            "--name",
            "bed-7",
            "--json",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    torque = next(r for r in doc["residuals"] if r["channel"] == "torque_nm")
    assert torque["rows"] == 10
    soil = SoilParams.from_dict(json.loads(out.read_text()))
    assert soil.name == "bed-7"
    # the parameters not fitted are the start file's
    assert soil.shear_modulus_x_m == soil_preset("apollo-lunar-soil").shear_modulus_x_m


def test_preset_and_soil_file_together_are_a_usage_error(tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["wheel", "--soil", "dry-sand", "--soil-file", str(tmp_path / "x.json")])
    assert exc.value.code == 2
