"""Direct contact model: analytic limits, convergence, invariants and singular cases."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from roverpath.errors import InputError
from roverpath.terramechanics import (
    ContactModel,
    WheelForces,
    WheelParams,
    contact_angles,
    solve_sinkage,
    wheel_forces,
)
from roverpath.terramechanics.contact import normal_stress_pa, shear_stress_pa, vertical_force_n
from roverpath.terramechanics.soil import ISHIGAMI_2007_SIMULANT, BekkerPressureSinkage

#: The paper's static wheel load (docs/terramechanics.md), as in conftest.py.
PAPER_LOAD_N = 64.68


def _operating_sinkage_m(model: ContactModel) -> float:
    """The sinkage at which ``model``'s soil carries the paper's static wheel load at s = 0."""
    return solve_sinkage(model, PAPER_LOAD_N, 0.0, 0.0).sinkage_m


def _forces(f: WheelForces) -> np.ndarray:
    return np.array([f.fx_n, f.fy_n, f.fz_n, f.torque_nm])


def test_static_sinkage_matches_the_closed_form_for_n1_without_shear() -> None:
    """W = r²(kc + b kφ)(θs − sin θs cos θs), to 0.1 %.

    Derivation from Eq. (9) with n = 1, λ = 1 (θr = −θf), θm = 0 (a0 = a1 = 0) and shear off
    (c = 0, φ = 0, so τx = τy = 0):

    * front, 0 ≤ θ ≤ θf: σ = (kc/b + kφ) r (cos θ − cos θf);
    * rear, −θf ≤ θ < 0: the mapped angle is θf − (θ + θf)(θf − 0)/(0 + θf) = −θ, so
      σ = (kc/b + kφ) r (cos θ − cos θf) as well: the contact is symmetric.
    * Fz = r b ∫_{−θf}^{θf} σ cos θ dθ = r² (kc + b kφ) ∫_{−θf}^{θf} (cos²θ − cos θf cos θ) dθ
      = r² (kc + b kφ) [θf + sin θf cos θf − 2 sin θf cos θf]
      = r² (kc + b kφ) (θf − sin θf cos θf).

    Setting Fz = W gives the static entry angle θs and the sinkage h = r (1 − cos θs).
    """
    soil = ISHIGAMI_2007_SIMULANT.with_overrides(
        cohesion_pa=0.0,
        friction_angle_deg=0.0,
        theta_m_a0=0.0,
        theta_m_a1=0.0,
        rebound_ratio=1.0,
    )
    r, b = 0.09, 0.11
    model = ContactModel(soil=soil, wheel=WheelParams(r, b))
    kc, kphi = 1.37e3, 8.14e5
    for load in (10.0, 64.68, 200.0):
        theta_s = brentq(
            lambda t, w=load: r**2 * (kc + b * kphi) * (t - math.sin(t) * math.cos(t)) - w,
            1e-6,
            math.pi / 2,
            xtol=1e-15,
        )
        h_exact = r * (1.0 - math.cos(theta_s))
        state = solve_sinkage(model, load, 0.0, 0.0)
        assert state.sinkage_m == pytest.approx(h_exact, rel=1e-3)
        assert state.theta_f_rad == pytest.approx(theta_s, rel=1e-3)
        assert state.fx_n == pytest.approx(0.0, abs=1e-9 * load)  # symmetric: no net σ sin θ
        assert state.torque_nm == 0.0


@pytest.mark.parametrize(
    ("h", "s", "beta"),
    [
        (0.005, 0.0, 0.0),
        (0.02, 0.3, 0.2),
        (0.04, 0.9, -0.6),
        (0.02, -0.6, 0.1),
        (0.02, 1.0, 1.2),
        (0.03, -1.0, 0.0),
    ],
)
def test_integration_is_converged_halving_the_step_changes_forces_below_0p1_percent(
    preset_model: ContactModel, h: float, s: float, beta: float
) -> None:
    coarse = _forces(wheel_forces(preset_model.with_overrides(steps_per_segment=100), h, s, beta))
    fine = _forces(wheel_forces(preset_model.with_overrides(steps_per_segment=200), h, s, beta))
    scale = np.maximum(np.abs(fine), 1e-3 * abs(fine[2]))  # Fx crosses zero: floor at 0.1 % Fz
    assert np.all(np.abs(coarse - fine) / scale < 1e-3)


def test_drawbar_pull_rises_with_slip_and_is_negative_at_zero_slip(
    preset_model: ContactModel,
) -> None:
    """Strictly rising up to s = 0.8; beyond it the shear is mobilised and the curve is flat.

    At a fixed sinkage θm moves forward with s (Eq. (2) of Ishigami 2007), which lowers the
    peak normal stress and with it the Mohr–Coulomb strength, so on a soil whose shear
    saturates early (Apollo soil, K = 1.8 cm) Fx levels off and may dip by a fraction of a
    percent just before s = 1: we allow a dip of 2 % of the peak below the running maximum.

    Evaluated at each soil's operating point, the sinkage that carries the paper's static wheel
    load (16–18 mm on the loose soils, 1.7 mm on LETE sand): a fixed 2 cm would load the firm
    LETE sand with ~1.3 kN, twenty times the wheel's load, where its short shear modulus
    (K = 1 cm) saturates the shear by s ≈ 0.7 and the θm shift then lowers Fx.
    """
    h = _operating_sinkage_m(preset_model)
    slips = np.linspace(-1.0, 1.0, 41)
    fx = np.array([wheel_forces(preset_model, h, s, 0.0).fx_n for s in slips])
    rising = slips <= 0.8 + 1e-12
    assert np.all(np.diff(fx[rising]) > 0.0)
    assert np.all(fx >= np.maximum.accumulate(fx) - 0.02 * abs(fx.max()))
    assert wheel_forces(preset_model, h, 0.0, 0.0).fx_n < 0.0  # compaction resistance


def test_torque_rises_with_slip_and_changes_sign_when_braking(
    preset_model: ContactModel,
) -> None:
    h = _operating_sinkage_m(preset_model)  # as for the drawbar pull
    slips = np.linspace(-1.0, 1.0, 41)
    torque = np.array([wheel_forces(preset_model, h, s, 0.0).torque_nm for s in slips])
    rising = slips <= 0.8 + 1e-12  # saturation beyond, as for the drawbar pull
    assert np.all(np.diff(torque[rising]) > 0.0)
    assert np.all(torque >= np.maximum.accumulate(torque) - 0.02 * abs(torque.max()))
    assert torque[0] < 0.0 < torque[-1]


def test_side_force_grows_with_slip_angle_and_opposes_it(preset_model: ContactModel) -> None:
    betas = np.radians(np.linspace(0.0, 80.0, 17))
    fy = np.array([wheel_forces(preset_model, 0.02, 0.2, b).fy_n for b in betas])
    assert fy[0] == 0.0
    assert np.all(np.diff(fy) < 0.0)  # more negative (pushing right) as β > 0 grows


@pytest.mark.parametrize(("s", "beta"), [(0.0, 0.1), (0.3, 0.5), (-0.4, 0.8), (1.0, 1.5)])
def test_mirror_symmetry_in_slip_angle(default_model: ContactModel, s: float, beta: float) -> None:
    """β → −β mirrors the wheel in its x–z plane: Fx, Fz, T unchanged, Fy flips."""
    a = wheel_forces(default_model, 0.02, s, beta)
    b = wheel_forces(default_model, 0.02, s, -beta)
    assert b.fx_n == pytest.approx(a.fx_n, rel=1e-13, abs=1e-12)
    assert b.fz_n == pytest.approx(a.fz_n, rel=1e-13)
    assert b.torque_nm == pytest.approx(a.torque_nm, rel=1e-13, abs=1e-12)
    assert b.fy_n == pytest.approx(-a.fy_n, rel=1e-13)


@pytest.mark.parametrize(("s", "beta"), [(0.2, 0.0), (0.3, 0.4), (-0.5, -0.2)])
def test_reverse_travel_is_the_forward_wheel_mirrored_in_x(
    default_model: ContactModel, s: float, beta: float
) -> None:
    """x → −x maps (direction −1, β) to (forward, −β): Fx and T flip, Fy and Fz keep sign."""
    rev = wheel_forces(default_model, 0.02, s, beta, direction=-1.0)
    fwd = wheel_forces(default_model, 0.02, s, -beta)
    assert rev.fx_n == pytest.approx(-fwd.fx_n, rel=1e-13, abs=1e-12)
    assert rev.fy_n == pytest.approx(fwd.fy_n, rel=1e-13, abs=1e-12)
    assert rev.fz_n == pytest.approx(fwd.fz_n, rel=1e-13)
    assert rev.torque_nm == pytest.approx(-fwd.torque_nm, rel=1e-13, abs=1e-12)


def test_thrust_never_exceeds_the_mohr_coulomb_limit(preset_model: ContactModel) -> None:
    """|τx| ≤ c + σ tan φ, so T/r² b ≤ ∫ (c + σ tan φ) dθ: the torque saturates there."""
    for h in (0.01, 0.03):
        f = wheel_forces(preset_model, h, 1.0, 0.0)
        angles = contact_angles(preset_model, h, 1.0)
        theta = np.linspace(angles.theta_r_rad, angles.theta_f_rad, 4001)
        sigma = normal_stress_pa(preset_model, theta, angles)
        soil = preset_model.soil
        limit = np.trapezoid(soil.cohesion_pa + sigma * math.tan(soil.friction_angle_rad), theta)
        r, b = preset_model.wheel.wheel_radius_m, preset_model.wheel.wheel_width_m
        assert 0.0 < f.torque_nm <= r * r * b * limit * (1 + 1e-3)
        # ... and the shear stress at the rear of a fully spinning wheel is almost that limit.
        tau_x, _ = shear_stress_pa(preset_model, theta[:1], angles, 1.0, 0.0)
        assert tau_x[0] <= soil.cohesion_pa + sigma[0] * math.tan(soil.friction_angle_rad)


def test_no_contact_gives_zero_forces(default_model: ContactModel) -> None:
    for h in (0.0, -0.01):
        f = wheel_forces(default_model, h, 0.5, 0.3)
        assert (f.fx_n, f.fy_n, f.fz_n, f.torque_nm) == (0.0, 0.0, 0.0, 0.0)
        assert f.sinkage_m == 0.0


def test_sinkage_past_the_axle_is_clamped_to_the_axle(default_model: ContactModel) -> None:
    r = default_model.wheel.wheel_radius_m
    at_axle = wheel_forces(default_model, r, 0.2, 0.1)
    deeper = wheel_forces(default_model, 3 * r, 0.2, 0.1)
    assert at_axle.theta_f_rad == pytest.approx(math.pi / 2)
    assert _forces(deeper) == pytest.approx(_forces(at_axle))
    assert deeper.sinkage_m == r


def test_every_singular_case_is_finite(default_model: ContactModel) -> None:
    """|s| → 1, β → ±90°, h → 0 and h ≥ r, in every combination and both directions."""
    r = default_model.wheel.wheel_radius_m
    sinkages = [0.0, 1e-12, 1e-6, 0.02, r * (1 - 1e-12), r, 2 * r]
    slips = [-1.0, -1.0 + 1e-12, -1e-12, 0.0, 1e-12, 1.0 - 1e-12, 1.0, 5.0, -5.0]
    betas = [0.0, 1e-12, math.pi / 2 - 1e-12, math.pi / 2, -math.pi / 2, 3.0]
    soil, b = default_model.soil, default_model.wheel.wheel_width_m
    for h, s, beta, d in itertools.product(sinkages, slips, betas, (1.0, -1.0)):
        f = wheel_forces(default_model, h, s, beta, direction=d)
        values = _forces(f)
        assert np.all(np.isfinite(values)), (h, s, beta, d, values)
        if s >= 0.0:  # driving: the rim shear at the front pushes the wheel up
            assert f.fz_n >= 0.0, (h, s, beta, d, f.fz_n)
        else:  # braking: the cohesion's pull is at most b c h (1 + λ) (test below)
            bound = b * soil.cohesion_pa * f.sinkage_m * (1.0 + soil.rebound_ratio)
            assert f.fz_n >= -bound * (1.0 + 1e-9), (h, s, beta, d, f.fz_n, bound)


def test_a_skidding_wheel_at_tiny_sinkage_is_pulled_down_by_the_cohesion() -> None:
    """The negative Fz of a locked wheel at µm sinkage is Eq. (9) itself, not an artefact.

    A locked wheel (s = −1) has fully mobilised shear τx = −(c + σ tan φ) along the whole
    contact, so the cohesion alone contributes r b ∫ −c sin θ dθ over [θr, θf]
    = −r b c (cos θr − cos θf) = −b c h (1 − λ), exactly, at any sinkage; the normal stress
    contributes r b ∫ σ (cos θ − tan φ sin θ) dθ ∝ h^(n + 1/2). Below a few µm the first wins
    and Fz < 0: the soil drags the rim backwards along its tangent, which at the front of the
    wheel points down. With the simulant (c = 800 Pa, λ = 0.3, b = 0.11 m) that is at most
    6.2e-5 N at h = 1 µm, 1e-6 of the wheel load. The contact model returns the published
    integral unchanged (its forces are one consistent set, and the compiled model is tested
    against it); the dynamics is where contact is one-sided: it clamps the hub's normal force
    at 0 (roverpath.dynamics.reference, ``max(fz_total, 0)``), so a wheel is never pulled into
    the ground. Checked here: the exact cohesion term with the pressure law switched off, the
    sign change with h, and that without cohesion the same skid never gives Fz < 0.
    """
    wheel = WheelParams(0.09, 0.11)
    soil = ISHIGAMI_2007_SIMULANT
    c, lam, b, r = soil.cohesion_pa, soil.rebound_ratio, wheel.wheel_width_m, 0.09
    # σ ≡ 0 (no pressure-sinkage stiffness) and φ = 0: only the cohesion's shear acts
    cohesion_only = ContactModel(
        soil=soil.with_overrides(
            friction_angle_deg=0.0,
            pressure_sinkage=BekkerPressureSinkage(0.0, 0.0),
        ),
        wheel=wheel,
        steps_per_segment=2000,
    )
    for h in (1e-6, 1e-4, 0.02, 0.06):
        f = wheel_forces(cohesion_only, h, -1.0, 0.0)
        # Simpson's end node at θf has j = 0, so τ = 0 there instead of −c: a first-order
        # defect of weight Δθ/3 at the end of [θm, θf] (Δθ = 0.75 θf / 2000), about 0.05 % of
        # the integral at small h (sin θf / (θf (1 − λ)/2) · Δθ/3), hence rel 2e-3
        assert f.fz_n == pytest.approx(-b * c * h * (1.0 - lam), rel=2e-3), h
        assert f.fx_n < 0.0 and f.torque_nm < 0.0
    # the real simulant: negative at 1 µm, by less than the cohesion term; positive at 0.1 mm
    # and at the operating sinkage, where the normal stress dominates
    model = ContactModel(soil=soil, wheel=wheel)
    tiny = wheel_forces(model, 1e-6, -1.0, 0.0, direction=-1.0)
    assert -b * c * 1e-6 * (1.0 - lam) < tiny.fz_n < 0.0
    assert wheel_forces(model, 1e-4, -1.0, 0.0, direction=-1.0).fz_n > 0.0
    assert wheel_forces(model, 0.02, -1.0, 0.0, direction=-1.0).fz_n > 0.0
    # no cohesion, no pull: every skid of the singular grid pushes up (or is 0)
    dry = ContactModel(soil=soil.with_overrides(cohesion_pa=0.0), wheel=wheel)
    for h, s, d in itertools.product([1e-12, 1e-6, 1e-4, 0.02, r], [-1.0, -0.5, -1e-12], (1, -1)):
        assert wheel_forces(dry, h, s, 0.3, direction=d).fz_n >= 0.0, (h, s, d)


def test_locked_wheel_skids_with_saturated_braking_shear(default_model: ContactModel) -> None:
    """s = −1 (ω = 0) gives a finite, fully mobilised braking force, not a singularity."""
    locked = wheel_forces(default_model, 0.02, -1.0, 0.0)
    nearly = wheel_forces(default_model, 0.02, -1.0 + 1e-6, 0.0)
    assert locked.fx_n < 0.0 and locked.torque_nm < 0.0
    assert locked.fx_n == pytest.approx(nearly.fx_n, rel=1e-3)


@pytest.mark.parametrize("bad", [math.nan, math.inf, "x"])
def test_nan_or_garbage_input_is_an_input_error(default_model: ContactModel, bad: object) -> None:
    with pytest.raises(InputError, match="sinkage_m"):
        wheel_forces(default_model, bad, 0.2, 0.0)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="slip_ratio"):
        wheel_forces(default_model, 0.02, bad, 0.0)  # type: ignore[arg-type]


def test_vertical_force_alone_is_the_wheels_fz_bit_for_bit(preset_model: ContactModel) -> None:
    """solve_sinkage balances vertical_force_n; it must be wheel_forces' Fz exactly, so that
    the sinkage it finds (the simulation's start pose) does not move by a bit."""
    h0 = _operating_sinkage_m(preset_model)
    for h, s, beta, d in itertools.product(
        (0.0, 0.3 * h0, h0, 2.5 * h0), (-0.6, 0.0, 0.2, 1.0), (-0.3, 0.0, 0.02), (1.0, -1.0)
    ):
        whole = wheel_forces(preset_model, h, s, beta, direction=d).fz_n
        alone = vertical_force_n(preset_model, h, s, beta, direction=d)
        assert alone == whole, (h, s, beta, d)
    with pytest.raises(InputError):
        vertical_force_n(preset_model, math.nan, 0.0, 0.0)
