"""The one bilinear sampler, and the fast copies held to it (kernel, planner stencil)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from roverpath.dynamics import kernel
from roverpath.planning.features import _ShiftedSampler
from roverpath.terrain.sampling import bilinear_elevation

RNG = np.random.default_rng(3)
DEM = RNG.normal(0.0, 0.3, (23, 31))
D = 0.25


def test_cell_centres_give_the_cell_values() -> None:
    rows, cols = DEM.shape
    row, col = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    z = bilinear_elevation(DEM, D, col * D, (rows - 1 - row) * D)
    np.testing.assert_array_equal(z, DEM)


def test_a_plane_is_reproduced_exactly_between_the_centres() -> None:
    rows, cols = 9, 12
    row, col = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    x, y = col * D, (rows - 1 - row) * D
    plane = 0.3 * x - 0.7 * y + 2.0
    px = RNG.uniform(0, (cols - 1) * D, 500)
    py = RNG.uniform(0, (rows - 1) * D, 500)
    np.testing.assert_allclose(
        bilinear_elevation(plane, D, px, py), 0.3 * px - 0.7 * py + 2.0, rtol=0, atol=1e-12
    )


def test_off_the_map_continues_the_edge() -> None:
    rows, cols = DEM.shape
    assert bilinear_elevation(DEM, D, -5.0, (rows - 1) * D + 3.0) == DEM[0, 0]
    assert bilinear_elevation(DEM, D, (cols - 1) * D + 1.0, -1.0) == DEM[-1, -1]


def test_nodata_makes_the_four_cells_around_it_unknown() -> None:
    z = DEM.copy()
    z[5, 5] = np.nan
    rows = z.shape[0]
    assert np.isnan(bilinear_elevation(z, D, 5.5 * D, (rows - 1 - 5.5) * D))
    # the centre of [4, 4]: [5, 5] is one of its four corners, at weight 0, and still NaN
    assert np.isnan(bilinear_elevation(z, D, 4.0 * D, (rows - 1 - 4.0) * D))
    # the centre of [3, 3]: [5, 5] is not among its corners
    assert np.isfinite(bilinear_elevation(z, D, 3.0 * D, (rows - 1 - 3.0) * D))


@settings(derandomize=True, max_examples=300, deadline=None)
@given(
    st.floats(-1.0, 9.0, allow_nan=False),
    st.floats(-1.0, 7.0, allow_nan=False),
)
def test_the_compiled_kernel_equals_the_readable_sampler(x_m: float, y_m: float) -> None:
    fast = kernel.terrain_height(DEM, D, x_m, y_m)
    assert fast == float(bilinear_elevation(DEM, D, x_m, y_m))  # same arithmetic, bit for bit


@settings(derandomize=True, max_examples=60, deadline=None)
@given(st.floats(-2.0, 2.0, allow_nan=False), st.floats(-2.0, 2.0, allow_nan=False))
def test_the_planners_stencil_equals_the_readable_sampler(d_row: float, d_col: float) -> None:
    """The stencil samples every cell at one offset (NaN off the map); inside the map it is the
    same bilinear surface."""
    sampler = _ShiftedSampler.of_map(DEM, pad=3)
    stencil = sampler.sample(d_row, d_col)
    rows, cols = DEM.shape
    row, col = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    r, c = row + d_row, col + d_col
    inside = (r >= 0) & (r <= rows - 1) & (c >= 0) & (c <= cols - 1)
    readable = bilinear_elevation(DEM, D, c * D, (rows - 1 - r) * D)
    np.testing.assert_allclose(stencil[inside], readable[inside], rtol=0, atol=1e-12)
    assert np.isnan(stencil[~inside & ((r < -1e-9) | (c < -1e-9) | (r > rows - 1 + 1e-9))]).all()
