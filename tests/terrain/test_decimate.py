"""Block means of an elevation grid (terrain/decimate.py): the values, the frame, nodata."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roverpath.terrain.decimate import block_mean, decimate, decimation_step


def test_step_is_the_smallest_that_fits() -> None:
    assert decimation_step(4096, 4096, 1024) == 4
    assert decimation_step(50, 40, None) == 1
    assert decimation_step(50, 40, 64) == 1
    for rows, cols, side in ((1000, 300, 7), (4097, 10, 1024), (33, 65, 2)):
        k = decimation_step(rows, cols, side)
        assert math.ceil(max(rows, cols) / k) <= side < math.ceil(max(rows, cols) / (k - 1))
    with pytest.raises(ValueError, match="at least 1"):
        decimation_step(10, 10, 0)


def test_block_means_are_anchored_south_west_and_skip_nodata() -> None:
    rng = np.random.default_rng(3)
    z = rng.normal(size=(11, 7))
    z[0:2, 6] = np.nan  # the north-east corner block holds these two cells only
    z[8:11, 0:3] = np.nan  # a whole block of nodata (the south-west one)
    z[4, 4] = np.nan
    out = block_mean(z, 3)
    assert out.shape == (4, 3)
    for r in range(4):
        for c in range(3):
            # block row r (0 north) covers source rows from the south: 11 − 3·(4 − r) …
            top = 11 - 3 * (4 - r)
            cells = z[max(top, 0) : top + 3, 3 * c : 3 * c + 3]
            finite = cells[np.isfinite(cells)]
            if finite.size:
                assert out[r, c] == pytest.approx(finite.mean(), abs=1e-12)
            else:
                assert np.isnan(out[r, c])
    assert np.isnan(out[3, 0]) and np.isnan(out[0, 2])


def test_a_plane_stays_the_plane_at_the_block_centres() -> None:
    # z = a·x + b·y in the DEM frame; a full block's mean is the plane at its centre, which the
    # frame of the result (resolution k·d, lower-left centre at offset_m) must place right
    rows, cols, d = 64, 48, 0.5
    r, c = np.mgrid[0:rows, 0:cols].astype(float)
    x, y = c * d, (rows - 1 - r) * d
    z = 0.3 * x - 0.7 * y + 2.0
    g = decimate(z, d, 16)
    assert g.step == 4 and g.elevation_m.shape == (16, 12) and g.resolution_m == 2.0
    assert g.offset_m == (0.75, 0.75)
    rr, cc = np.mgrid[0:16, 0:12].astype(float)
    xb = g.offset_m[0] + cc * g.resolution_m
    yb = g.offset_m[1] + (16 - 1 - rr) * g.resolution_m
    np.testing.assert_allclose(g.elevation_m, 0.3 * xb - 0.7 * yb + 2.0, atol=1e-12)


def test_no_max_side_is_the_grid_itself() -> None:
    z = np.arange(12.0).reshape(3, 4)
    g = decimate(z, 1.0, None)
    assert g.step == 1 and g.offset_m == (0.0, 0.0)
    np.testing.assert_array_equal(g.elevation_m, z)
