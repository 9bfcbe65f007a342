"""The compiled run gives the numbers it gave before the run loop was made faster.

The values below were printed by the kernel as it was before its arrays were borrowed, its
state rows indexed in place and its helpers inlined (the change that took the reference counts
and views out of the step). That change reorders no arithmetic, so on the machine that printed
them the runs agree bit for bit; the tolerance here only allows for another platform's libm.
The drawn model parameters (gear efficiency, idle power, centre-of-mass height) and soils are
the Monte Carlo's own (:func:`roverpath.evaluation.draws.sample_run`), two of the three runs
end stuck, so the outcome checks are covered as well as the drive.
"""

from __future__ import annotations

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


def test_monte_carlo_draws_give_the_values_of_the_kernel_before() -> None:
    draws = _draws()
    runs = simulate_batch(TERRAIN, PATH, [d.params for d in draws], [d.soil for d in draws])
    for run, before in zip(runs, BEFORE, strict=True):
        got = _values(run)
        assert got[0] == before[0]
        assert got[1:] == pytest.approx(before[1:], rel=1e-9, abs=1e-12)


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
