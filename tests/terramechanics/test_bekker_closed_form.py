"""Bekker's rigid-wheel closed form at λ = 0 for the paper's wheel on the default soil.

Bekker's classical rigid wheel (Wong 2008, §2.4.2; Bekker 1969) on a soil σ = k zⁿ,
k = kc/b + kφ, carries its load W with the normal stress alone, over the front contact
0 ≤ θ ≤ θf only (no rebound: λ = 0 here), with the stress σ(θ) = k rⁿ (cos θ − cos θf)ⁿ peaking
at the bottom (θm = 0) and no shear stress. For n = 1 the vertical balance integrates exactly:

    W = b ∫₀^θf σ(θ) r cos θ dθ = k b r² ∫₀^θf (cos θ − cos θf) cos θ dθ
      = (k b r² / 2) (θf − sin θf cos θf),                     z = r (1 − cos θf),

and the horizontal component of the same stress, the compaction resistance, is

    Rc = b ∫₀^θf σ(θ) r sin θ dθ = k b r² (1 − cos θf)² / 2 = b k z² / 2,

which is Bekker's Rc = b k z^(n+1)/(n+1) for n = 1 exactly. Bekker's sinkage formula
z0 = [3W / ((3 − n) k b √D)]^(2/(2n+1)) (D = 2r) instead replaces the contact chord by √(D z),
i.e. drops the terms of relative order z/D. Expanding both in θf:
exact W = (k b r²/3) θf³ (1 − θf²/5 + …), Bekker's W(z) = (k b r²/3) θf³ (1 − θf²/8 + …) at the
same sinkage, so the exact sinkage is deeper by a factor 1 + θf²/20 + O(θf⁴) and the exact Rc
(∝ z²) larger by 1 + θf²/10. With θf ≈ 0.65 rad here those are +2.1 % and +4.2 %.

For the paper's wheel (r = 0.09 m, b = 0.11 m) under 64.68 N on the default soil
(kc = 1.37e3, kφ = 8.14e5, n = 1; k = 8.265e5 N/m³) Bekker's formulas give z0 = 18.50 mm and
Rc = 15.55 N = 0.240 W: the "≈ 0.24 W" of the issue is a fraction of the load (15.6 N), not
0.24 N (a 0.24 N resistance would be 0.4 % of the load, far below any loose-soil rolling
resistance). The exact integral gives 18.90 mm and 16.24 N = 0.251 W.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from scipy.optimize import brentq

from conftest import PAPER_LOAD_N, PAPER_WHEEL
from roverpath.terramechanics import ContactModel, soil_preset, solve_sinkage
from roverpath.terramechanics.soil import BekkerPressureSinkage

SOIL = soil_preset("lunar-regolith-simulant")
R, B = PAPER_WHEEL.wheel_radius_m, PAPER_WHEEL.wheel_width_m


def _k() -> float:
    ps = SOIL.pressure_sinkage
    assert isinstance(ps, BekkerPressureSinkage)
    return ps.kc_n_per_m_np1 / B + ps.kphi_n_per_m_np2


def _bekker_approximation(load_n: float) -> tuple[float, float]:
    """Bekker's z0 and Rc for n = 1 (the small-sinkage formulas)."""
    z0 = (3.0 * load_n / (2.0 * _k() * B * math.sqrt(2.0 * R))) ** (2.0 / 3.0)
    return z0, B * _k() * z0**2 / 2.0


def _exact(load_n: float) -> tuple[float, float, float]:
    """θf, z and Rc from the exact n = 1 integrals (module docstring)."""
    k = _k()
    tf = brentq(lambda t: 0.5 * k * B * R * R * (t - math.sin(t) * math.cos(t)) - load_n, 1e-9, 1.5)
    z = R * (1.0 - math.cos(tf))
    return tf, z, B * k * z * z / 2.0


def _bekker_model() -> ContactModel:
    """The model reduced to Bekker's assumptions: λ = 0, θm = 0 (a0 = a1 = 0), no shear
    (c = 0, φ = 0, so τ = 0). Bulldozing acts only on Fy and β = 0 here."""
    soil = replace(
        SOIL,
        rebound_ratio=0.0,
        theta_m_a0=0.0,
        theta_m_a1=0.0,
        cohesion_pa=0.0,
        friction_angle_deg=0.0,
    )
    return ContactModel(soil=soil, wheel=PAPER_WHEEL)


def test_bekker_formulas_give_the_issues_numbers() -> None:
    z0, rc = _bekker_approximation(PAPER_LOAD_N)
    assert z0 == pytest.approx(18.50e-3, abs=0.01e-3)
    assert rc / PAPER_LOAD_N == pytest.approx(0.240, abs=0.001)  # Rc ≈ 0.24 W = 15.6 N


def test_model_at_lambda_zero_equals_the_exact_closed_form() -> None:
    # Simpson with 200 steps per segment on a smooth integrand: far below 1e-6.
    state = solve_sinkage(_bekker_model(), PAPER_LOAD_N, 0.0, 0.0)
    tf, z, rc = _exact(PAPER_LOAD_N)
    assert state.theta_f_rad == pytest.approx(tf, rel=1e-6)
    assert state.sinkage_m == pytest.approx(z, rel=1e-6)
    assert -state.fx_n == pytest.approx(rc, rel=1e-6)  # the drawbar pull is −Rc
    assert state.torque_nm == 0.0  # no shear, no torque
    assert state.theta_r_rad == 0.0


def test_model_differs_from_bekkers_approximation_by_the_small_sinkage_term() -> None:
    # The deviation is the one the expansion predicts (θf²/20 for z, θf²/10 for Rc) to within
    # its O(θf⁴) remainder (θf⁴ ≈ 0.18, times coefficients of order 1e-2: under 0.5 %).
    state = solve_sinkage(_bekker_model(), PAPER_LOAD_N, 0.0, 0.0)
    z0, rc0 = _bekker_approximation(PAPER_LOAD_N)
    tf = state.theta_f_rad
    assert state.sinkage_m / z0 - 1.0 == pytest.approx(tf**2 / 20.0, abs=0.005)
    assert -state.fx_n / rc0 - 1.0 == pytest.approx(tf**2 / 10.0, abs=0.005)
    # and so within 3 % (sinkage) and 5 % (Rc) of Bekker's numbers
    assert state.sinkage_m == pytest.approx(z0, rel=0.03)
    assert -state.fx_n == pytest.approx(rc0, rel=0.05)


@pytest.mark.parametrize("load_n", [20.0, 64.68, 150.0])
def test_the_closed_form_holds_at_other_loads(load_n: float) -> None:
    state = solve_sinkage(_bekker_model(), load_n, 0.0, 0.0)
    _, z, rc = _exact(load_n)
    assert state.sinkage_m == pytest.approx(z, rel=1e-6)
    assert -state.fx_n == pytest.approx(rc, rel=1e-6)
