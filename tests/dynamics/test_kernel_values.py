"""The compiled run gives, within the step's accuracy, the numbers it gave before.

The values below were printed by the kernel at the 4 ms step before the drive joints were
coupled to the chassis in the implicit solve and the default step went to 10 ms (issue 15 §6),
and they are the same, bit for bit, as before the run loop was made faster (that change
reordered no arithmetic). The drawn model parameters (gear efficiency, idle power,
centre-of-mass height) and soils are the Monte Carlo's own
(:func:`roverpath.evaluation.draws.sample_run`) and do not depend on the step; two of the three
runs end stuck, so the outcome checks are covered as well as the drive.

"Same seed → same distributions where the parameters are the same": each draw's results at
today's default step must stay within the tolerance that picked that step (docs/dynamics.md,
"Integrator": energy within 0.5 %, max slip within 0.01, max pitch within 0.1°), which is also
what the two integrators' distance to a 1 ms run allows: the 4 ms values below are up to
0.46 % from the new step's 1 ms run (the stuck run spinning its wheels), the 10 ms ones up to
0.25 %.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from dynamics_scenes import line

from roverpath.dynamics import DynamicsParams, simulate_batch, simulate_path
from roverpath.dynamics import kernel as kn
from roverpath.evaluation.draws import sample_run
from roverpath.pipeline.stages import run_distribution_from_dict
from roverpath.terrain.fractal import default_demo_terrain

#: (status, t_event s, energy J, max pitch rad, max slip, final x m, final y m) per draw
BEFORE = [
    ("reached", 76.956, 2489.964647389052, 0.30370982906401983, 0.3829486080694563,
     4.424592771741743, 3.9345132929884947),
    ("stuck", 61.0, 1952.0445636916613, 0.1846039617444287, 0.9908559840389962,
     2.683515690458858, 2.5016631562265452),
    ("stuck", 68.0, 2242.8445017544714, 0.2680037244056467, 0.9912457380955798,
     2.9650723467560987, 2.8180059780546225),
]  # fmt: skip

TERRAIN = default_demo_terrain()
PATH = line(1.0, 1.0, 4.5, 4.0)


def _draws() -> list:
    dist = run_distribution_from_dict("lunar-regolith-simulant", None)
    return [sample_run(dist, DynamicsParams(), 3, i) for i in range(3)]


def _values(run: object) -> tuple:
    u = run.summary  # type: ignore[attr-defined]
    return (
        run.status,  # type: ignore[attr-defined]
        *(float(u[i]) for i in (kn.U_T_EVENT, kn.U_ENERGY_J, kn.U_MAX_PITCH, kn.U_MAX_SLIP)),
        float(u[kn.U_X]),
        float(u[kn.U_Y]),
    )


def test_monte_carlo_draws_stay_within_the_step_tolerance_of_the_kernel_before() -> None:
    draws = _draws()
    # the draws do not depend on the step: drawn at the old 4 ms default they are the same
    old_step = DynamicsParams().with_sim(dt_s=0.004)
    dist = run_distribution_from_dict("lunar-regolith-simulant", None)
    for i, d in enumerate(draws):
        at_4_ms = sample_run(dist, old_step, 3, i)
        assert at_4_ms.soil == d.soil
        assert at_4_ms.params == d.params.with_sim(dt_s=0.004)
    runs = simulate_batch(TERRAIN, PATH, [d.params for d in draws], [d.soil for d in draws])
    for run, before in zip(runs, BEFORE, strict=True):
        status, t_s, energy_j, pitch_rad, slip, x_m, y_m = _values(run)
        assert status == before[0]
        # the stuck test runs on whole seconds; a reached run's time moves by a step or two
        assert t_s == pytest.approx(before[1], abs=0.05)
        assert energy_j == pytest.approx(before[2], rel=5e-3)
        assert pitch_rad == pytest.approx(before[3], abs=math.radians(0.1))
        assert slip == pytest.approx(before[4], abs=0.01)
        # where it ended: within a centimetre (0.6 mm per step of driving at 0.06 m/s)
        assert (x_m, y_m) == pytest.approx(before[5:], abs=0.01)


def test_recorded_and_sliced_runs_are_the_same_run() -> None:
    """The recorder and the slicing read the same state rows as the plain run."""
    d = _draws()[0]
    plain = simulate_batch(TERRAIN, PATH, d.params, [d.soil])[0]
    recorded = simulate_path(TERRAIN, PATH, d.params, d.soil, should_stop=lambda: False,
                             slice_steps=777)  # fmt: skip
    assert recorded.summary.tobytes() == plain.summary.tobytes()
    assert recorded.final_state.tobytes() == plain.final_state.tobytes()
    assert len(recorded.series) > 0
    direct = replace(d.params, contact=replace(d.params.contact, wheel_model="direct"))
    run = simulate_batch(TERRAIN, PATH, direct, [d.soil])[0]
    assert run.status == plain.status
    assert run.energy_wh == pytest.approx(plain.energy_wh, rel=0.01)
