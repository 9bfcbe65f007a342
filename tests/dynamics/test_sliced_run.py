"""A run in slices (with ``should_stop``) is the run in one call, bit for bit; and it stops.

The jobs pass a ``should_stop`` so that a cancelled plan's simulation ends within a slice; the
numbers of a run that is not stopped must not depend on that.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest
from dynamics_scenes import east, line, plane

from roverpath.dynamics import DynamicsParams, simulate_path
from roverpath.errors import StopRequestedError
from roverpath.terrain.fractal import FractalSpec, fractal_terrain


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _params(**sim: float) -> DynamicsParams:
    p = DynamicsParams()
    return replace(p, sim=replace(p.sim, **sim))


@pytest.mark.parametrize("slice_steps", [1, 7, 1000, 2000])
def test_a_sliced_run_equals_the_run_in_one_call_exactly(slice_steps: int) -> None:
    terrain = plane(4.0, 2.0)
    params = _params(max_drive_s=25.0)  # 2,600 steps of 10 ms
    whole = simulate_path(terrain, east(), params)
    asked = []

    def never() -> bool:
        asked.append(1)
        return False

    sliced = simulate_path(terrain, east(), params, should_stop=never, slice_steps=slice_steps)
    assert len(asked) >= 2  # it did run in several slices
    assert sliced.status == whole.status
    assert _same(sliced.series, whole.series)
    assert _same(sliced.summary, whole.summary)
    assert _same(sliced.final_state, whole.final_state)
    assert sliced.event == whole.event


def test_a_sliced_run_on_rough_ground_to_its_outcome_equals_the_whole_run() -> None:
    # a run that reaches its goal (not a timeout) on a rough map: every carried value matters
    terrain = fractal_terrain(FractalSpec(size_m=6.4, nodes=40, hurst=0.8, sigma_m=0.12, seed=7))
    path = line(1.0, 1.0, 5.0, 5.0)
    whole = simulate_path(terrain, path, DynamicsParams())
    sliced = simulate_path(terrain, path, DynamicsParams(), should_stop=lambda: False)
    assert whole.status == sliced.status
    assert _same(sliced.series, whole.series)
    assert _same(sliced.summary, whole.summary)
    assert _same(sliced.final_state, whole.final_state)


def test_should_stop_stops_the_run_between_slices() -> None:
    terrain = plane()
    params = _params(dt_s=1e-4, max_drive_s=3600.0)  # 36 million steps if it ran to the end
    calls = []

    def third_time() -> bool:
        calls.append(time.perf_counter())
        return len(calls) >= 3

    started = time.perf_counter()
    with pytest.raises(StopRequestedError):
        simulate_path(terrain, east(), params, should_stop=third_time, slice_steps=2000)
    assert len(calls) == 3
    assert time.perf_counter() - started < 5.0
