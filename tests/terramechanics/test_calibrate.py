"""Fitting soil parameters to single-wheel test data (roverpath.terramechanics.calibrate).

The data are synthetic: the steady-state wheel model itself on a known soil (the default
preset with six parameters changed), plus seeded Gaussian noise of known σ per channel. A fit
that works must then (1) predict rows it did not see to within the noise, (2) recover the
parameters the data identify to within a few standard errors, (3) recover them closely from
noise-free data, and (4) name the parameters the data cannot identify. Tests fit five or six
parameters on 27–36 rows so each fit takes about a second.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from conftest import PAPER_WHEEL
from roverpath.errors import InputError
from roverpath.terramechanics import ContactModel, soil_preset, solve_sinkage
from roverpath.terramechanics.calibrate import (
    FIT_PARAMETERS,
    WheelTestData,
    fit_soil,
    predict_wheel_tests,
    wheel_test_data,
)
from roverpath.terramechanics.soil import BekkerPressureSinkage, SoilParams

START = soil_preset("lunar-regolith-simulant")
#: The "true" soil of the synthetic test bed: the default preset with c, φ, n, kφ, kx and λ
#: moved by 10–40 %.
TRUE = replace(
    START,
    cohesion_pa=500.0,
    friction_angle_deg=33.0,
    sinkage_exponent_n=1.1,
    pressure_sinkage=BekkerPressureSinkage(kc_n_per_m_np1=1.37e3, kphi_n_per_m_np2=6.0e5),
    shear_modulus_x_m=0.025,
    rebound_ratio=0.2,
)
#: Noise of the synthetic test bed, per channel: about 1 % of the channels' ranges.
NOISE = {"drawbar_pull_n": 0.3, "torque_nm": 0.02, "sinkage_m": 2e-4, "side_force_n": 0.3}
FREE = (
    "kphi_n_per_m_np2",
    "sinkage_exponent_n",
    "cohesion_pa",
    "friction_angle_deg",
    "shear_modulus_x_m",
    "rebound_ratio",
)


def synthetic(
    soil: SoilParams,
    slips: np.ndarray,
    loads_n: np.ndarray,
    *,
    betas_deg: np.ndarray | None = None,
    noise: dict[str, float] | None = None,
    seed: int = 0,
    side_force: bool = False,
) -> WheelTestData:
    """Rows of every (slip, load[, β]) combination, predicted on ``soil`` plus noise."""
    grids = np.meshgrid(slips, loads_n, betas_deg if betas_deg is not None else [0.0])
    s, w, b = (g.ravel() for g in grids)
    blank = wheel_test_data(s, w, np.zeros_like(s), slip_angle_deg=b)
    pred = predict_wheel_tests(soil, PAPER_WHEEL, blank)
    rng = np.random.default_rng(seed)
    sig = noise or {}

    def noisy(name: str) -> np.ndarray:
        values = pred.channel(name)
        return values + rng.normal(0.0, sig.get(name, 0.0), values.shape) if sig else values

    return wheel_test_data(
        s,
        w,
        noisy("drawbar_pull_n"),
        slip_angle_deg=b,
        torque_nm=noisy("torque_nm"),
        sinkage_m=noisy("sinkage_m"),
        side_force_n=noisy("side_force_n") if side_force else None,
        source="synthetic",
    )


SLIPS = np.linspace(0.0, 0.8, 9)
LOADS_N = np.array([40.0, 64.68, 90.0])


def test_the_fast_prediction_agrees_with_the_direct_steady_state_model() -> None:
    # fast.py's Gauss–Legendre model against contact.py's Simpson model, through the same
    # steady state: both solve Fz = W; the tests of fast.py hold the forces to 1e-3 of full
    # scale, and at these states they agree to 1e-5 relative.
    data = synthetic(TRUE, np.array([0.0, 0.3, 0.7]), np.array([40.0, 90.0]), betas_deg=[0.0, 8.0])
    pred = predict_wheel_tests(TRUE, PAPER_WHEEL, data)
    model = ContactModel(soil=TRUE, wheel=PAPER_WHEEL)
    for i in range(data.rows):
        st = solve_sinkage(model, data.load_n[i], data.slip[i], data.slip_angle_rad[i])
        assert pred.sinkage_m[i] == pytest.approx(st.sinkage_m, rel=1e-5)
        assert pred.drawbar_pull_n[i] == pytest.approx(st.fx_n, rel=1e-4, abs=1e-4)
        assert pred.torque_nm[i] == pytest.approx(st.torque_nm, rel=1e-5)
        assert pred.side_force_n[i] == pytest.approx(st.fy_n, rel=1e-4, abs=1e-4)
    assert pred.carried.all()


def test_noise_free_data_recover_the_parameters_closely() -> None:
    data = synthetic(TRUE, SLIPS, LOADS_N)
    result = fit_soil(data, PAPER_WHEEL, START, free=FREE)
    assert result.held == {}
    for name in FREE:
        truth = FIT_PARAMETERS[name].get(TRUE)
        # measured 1.5e-14: the fit ends at the truth to rounding; 1e-6 leaves the optimiser
        # its tolerances (ftol, xtol 1e-8)
        assert result.estimate(name).value == pytest.approx(truth, rel=1e-6), name
    for r in result.residuals:
        assert r.rms < 1e-6 * max(abs(data.channel(r.channel)).max(), 1e-3)


@pytest.fixture(scope="module")
def noisy_fit() -> tuple[WheelTestData, WheelTestData, object]:
    rng = np.random.default_rng(7)
    data = synthetic(TRUE, SLIPS, LOADS_N, noise=NOISE, seed=11)
    order = rng.permutation(data.rows)
    train, held_out = data.subset(order[:18]), data.subset(order[18:])
    return train, held_out, fit_soil(train, PAPER_WHEEL, START, free=FREE)


def test_the_fit_predicts_held_out_rows_within_the_noise(noisy_fit) -> None:  # type: ignore[no-untyped-def]
    # A fit that only memorised its rows would miss the held-out ones by more than the noise;
    # RMS ≤ 1.5 σ allows the held-out RMS's own sampling scatter with 9 rows (its relative
    # standard deviation ≈ 1/√(2·9) ≈ 0.24) plus the parameters' uncertainty.
    _, held_out, result = noisy_fit
    pred = predict_wheel_tests(result.soil, PAPER_WHEEL, held_out)
    for channel in ("drawbar_pull_n", "torque_nm", "sinkage_m"):
        rms = float(np.sqrt(np.mean((pred.channel(channel) - held_out.channel(channel)) ** 2)))
        assert rms <= 1.5 * NOISE[channel], channel


def test_the_fit_recovers_the_identified_parameters_within_their_standard_errors(
    noisy_fit,  # type: ignore[no-untyped-def]
) -> None:
    # Each estimate within 3.5 standard errors of the truth (for 6 parameters the chance that
    # a correct fit has one beyond 3.5σ is 0.3 %), and the standard errors are meaningful
    # (under 15 % of the value).
    _, _, result = noisy_fit
    for e in result.estimates:
        truth = FIT_PARAMETERS[e.name].get(TRUE)
        if e.std_error is None:
            continue
        assert abs(e.value - truth) <= 3.5 * e.std_error, (e.name, e.value, truth, e.std_error)
        assert e.std_error < 0.15 * abs(truth), e.name
    # the channels' noise estimates are close to the true noise (18 rows, 6 parameters)
    for r in result.residuals:
        assert r.sigma == pytest.approx(NOISE[r.channel], rel=0.5), r.channel


def test_single_load_and_no_slip_angle_cannot_identify_ky_nor_kc() -> None:
    # With β = 0 every row has jy = 0, so ky enters no prediction: its Jacobian column is zero.
    # At one wheel width kc only enters through kc/b + kφ: its column is parallel to kφ's.
    data = synthetic(TRUE, SLIPS, np.array([64.68]), noise=NOISE, seed=3)
    result = fit_soil(
        data,
        PAPER_WHEEL,
        START,
        free=("kc_n_per_m_np1", "kphi_n_per_m_np2", "friction_angle_deg", "shear_modulus_y_m"),
    )
    assert "shear_modulus_y_m" in result.held
    assert result.estimate("shear_modulus_y_m").value == START.shear_modulus_y_m
    assert result.estimate("shear_modulus_y_m").std_error is None
    assert "zero Jacobian column" in result.held["shear_modulus_y_m"]
    # kc, the smaller term of kc/b + kφ (12 % of it), is the one held; kφ is fitted
    assert "kphi_n_per_m_np2" in result.held["kc_n_per_m_np1"]
    assert "kphi_n_per_m_np2" not in result.held
    assert "friction_angle_deg" not in result.held
    assert "not identified" in result.soil.source


def test_side_force_rows_identify_ky() -> None:
    data = synthetic(
        TRUE,
        np.array([0.1, 0.3, 0.5]),
        np.array([64.68]),
        betas_deg=np.array([4.0, 8.0, 12.0]),
        noise=NOISE,
        seed=5,
        side_force=True,
    )
    # the parameters not fitted are the truth's; the two fitted start 40 % off
    start = replace(TRUE, friction_angle_deg=37.2, shear_modulus_y_m=0.02)
    result = fit_soil(data, PAPER_WHEEL, start, free=("friction_angle_deg", "shear_modulus_y_m"))
    assert result.held == {}
    e = result.estimate("shear_modulus_y_m")
    assert e.std_error is not None
    assert abs(e.value - TRUE.shear_modulus_y_m) <= 3.5 * e.std_error


def test_too_few_rows_and_bad_parameters_are_refused() -> None:
    data = synthetic(TRUE, np.array([0.1, 0.3]), np.array([64.68]))
    with pytest.raises(InputError, match="at least 4 rows"):
        fit_soil(
            data, PAPER_WHEEL, START, free=("kphi_n_per_m_np2", "friction_angle_deg", "cohesion_pa")
        )
    with pytest.raises(InputError, match="unknown parameter"):
        fit_soil(data, PAPER_WHEEL, START, free=("bogus",))
    with pytest.raises(InputError, match="noise level"):
        fit_soil(data, PAPER_WHEEL, START, free=("cohesion_pa",), noise={"torque_nm": -1.0})


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"load_n": [64.68, 0.0, 64.68]}, "row 2: load_n must be a positive"),
        ({"slip": [0.1, 1.2, 0.3]}, "row 2: slip must lie in"),
        ({"drawbar_pull_n": [1.0, 140.0, 2.0]}, "exceeds 2 × the load"),
        ({"drawbar_pull_n": [1.0, math.nan, 2.0]}, "row 2: drawbar_pull_n must be a finite"),
        ({"slip_angle_deg": [0.0, 95.0, 0.0]}, "slip_angle_deg must lie in"),
        ({"sinkage_m": [0.01, -0.01, 0.01]}, "sinkage_m must be ≥ 0"),
    ],
)
def test_non_physical_rows_are_refused_naming_the_row(changes: dict, message: str) -> None:  # type: ignore[type-arg]
    columns = {
        "slip": [0.1, 0.2, 0.3],
        "load_n": [64.68, 64.68, 64.68],
        "drawbar_pull_n": [1.0, 2.0, 3.0],
        "slip_angle_deg": [0.0, 0.0, 0.0],
        "sinkage_m": [0.01, 0.01, 0.01],
        **changes,
    }
    with pytest.raises(InputError, match=message):
        wheel_test_data(
            columns["slip"],
            columns["load_n"],
            columns["drawbar_pull_n"],
            slip_angle_deg=columns["slip_angle_deg"],
            sinkage_m=columns["sinkage_m"],
        )


def test_the_fitted_soil_round_trips_through_from_dict() -> None:
    data = synthetic(TRUE, SLIPS, np.array([64.68]), noise=NOISE, seed=1)
    result = fit_soil(data, PAPER_WHEEL, START, free=("friction_angle_deg", "cohesion_pa"))
    back = SoilParams.from_dict(result.soil.to_dict())
    assert back == result.soil
    assert back.source == result.soil.source
    assert "synthetic (9 rows)" in back.source
    assert back.name == "lunar-regolith-simulant-calibrated"
