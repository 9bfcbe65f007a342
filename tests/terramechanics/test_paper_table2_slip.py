"""The paper's Table 2 slip–pitch pairs as steady-state climbs of the wheel model.

Each candidate's max pitch is taken as a uniform climb of the rover's four equally loaded
wheels (64.68 N each, the paper's) and the steady slip of that climb
(:func:`roverpath.terramechanics.steady_state.climbing_slip`) is compared with the table's max
slip ratio. The paper's slips come from a dynamic run on rough ground where the slip peak and
the pitch peak need not coincide, so agreement within 0.08 is what we hold; the worst is D
(model 0.27 against 0.35: the paper's D slipped more than its 4.6° pitch explains).
docs/paper-reproduction.md tabulates the pairs.
"""

from __future__ import annotations

import math

import pytest

from conftest import PAPER_LOAD_N, PAPER_WHEEL
from roverpath.terramechanics import ContactModel
from roverpath.terramechanics.steady_state import climbing_slip

#: Table 2 of the paper: max pitch (deg) and max slip ratio per candidate.
TABLE_2 = {"A": (8.35, 0.41), "B": (9.40, 0.41), "C": (5.51, 0.29), "D": (4.64, 0.35)}
#: The model's slips as measured (docs/paper-reproduction.md), to 1e-3.
MODEL_SLIP = {"A": 0.404, "B": 0.448, "C": 0.299, "D": 0.271}


@pytest.fixture(scope="module")
def model() -> ContactModel:
    return ContactModel(wheel=PAPER_WHEEL)


@pytest.mark.parametrize("label", sorted(TABLE_2))
def test_steady_climbing_slip_matches_table_2_within_0_08(model: ContactModel, label: str) -> None:
    pitch_deg, paper_slip = TABLE_2[label]
    slip = climbing_slip(model, PAPER_LOAD_N, math.radians(pitch_deg))
    assert slip == pytest.approx(MODEL_SLIP[label], abs=1e-3)
    assert abs(slip - paper_slip) <= 0.08


def test_climbing_slip_is_the_balance_of_pull_and_weight(model: ContactModel) -> None:
    from roverpath.terramechanics import solve_sinkage

    a = math.radians(8.0)
    s = climbing_slip(model, PAPER_LOAD_N, a)
    state = solve_sinkage(model, PAPER_LOAD_N * math.cos(a), s, 0.0)
    assert state.fx_n == pytest.approx(PAPER_LOAD_N * math.sin(a), rel=1e-6)
    assert state.fz_n == pytest.approx(PAPER_LOAD_N * math.cos(a), rel=1e-6)


def test_climbing_slip_rises_with_the_slope_and_refuses_what_the_soil_cannot_carry(
    model: ContactModel,
) -> None:
    from roverpath.errors import InputError

    slips = [climbing_slip(model, PAPER_LOAD_N, math.radians(d)) for d in (2.0, 6.0, 10.0, 14.0)]
    assert slips == sorted(slips)
    assert climbing_slip(model, PAPER_LOAD_N, math.radians(-10.0)) == 0.0  # downhill
    with pytest.raises(InputError, match="beyond this wheel"):
        climbing_slip(model, PAPER_LOAD_N, math.radians(25.0))


@pytest.mark.parametrize(("weight_n", "slope_deg"), [(0.0, 5.0), (-3.0, 5.0), (64.68, 90.0)])
def test_climbing_slip_refuses_non_physical_input(
    model: ContactModel, weight_n: float, slope_deg: float
) -> None:
    from roverpath.errors import InputError

    with pytest.raises(InputError):
        climbing_slip(model, weight_n, math.radians(slope_deg))
