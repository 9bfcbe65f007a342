"""Candidate grouping (roverpath.planning.candidates) and smoothing (planning.smoothing).

Grouping is checked on hand-made sweeps, where the answer is known, and on a real one; the
smoother by the Savitzky–Golay property (polynomials up to the fit order are reproduced
exactly) and the resampler by its spacing and ends.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from roverpath.planning.candidates import (
    group_candidates,
    hausdorff_m,
    hausdorff_path_m,
    label_for,
)
from roverpath.planning.features import compute_edge_features
from roverpath.planning.graph import build_graph
from roverpath.planning.smoothing import elevation_at, resample_xy, smooth_xy
from roverpath.planning.sweep import SweepPath, SweepResult, SweepSpec, parametric_sweep
from roverpath.rover import Rover
from roverpath.terrain.fractal import FractalSpec, Hill, fractal_terrain
from roverpath.terrain.model import make_terrain

# --- hand-made sweeps -----------------------------------------------------------------------

N = 20


def node_xy() -> NDArray[np.float64]:
    """Cell centres of a 20×20 map of 1 m cells: x = col, y = 19 − row."""
    rows, cols = np.indices((N, N))
    return np.stack([cols, N - 1 - rows], axis=-1).astype(np.float64)


def row_path(row: int) -> NDArray[np.int64]:
    """West to east along one row, columns 2–17."""
    return np.array([[row, c] for c in range(2, 18)], dtype=np.int64)


def sweep_of(paths_and_points: list[tuple[NDArray[np.int64], list[int]]]) -> SweepResult:
    """A SweepResult whose path i is optimal at the given sweep point indices."""
    spec = SweepSpec()
    grid = spec.w_l_values()
    ids = np.full(len(grid), -1, dtype=np.int64)
    paths = []
    for pid, (nodes, points) in enumerate(paths_and_points):
        ids[points] = pid
        paths.append(
            SweepPath(
                path_id=pid, nodes=nodes, feature_sums=np.zeros(4), point_indices=tuple(points)
            )
        )
    assert np.all(ids >= 0), "the hand-made sweep must cover every point"
    return SweepResult(
        spec=spec,
        w_l_values=grid,
        point_path_ids=ids,
        paths=paths,
        dijkstra_runs=len(paths),
        point_costs=np.zeros(len(grid)),
    )


def three_paths() -> SweepResult:
    """Rows 5 and 6 are 1 m apart; row 15 is 10 m from both. Highest W_L first: 5, 6, 15."""
    return sweep_of(
        [
            (row_path(5), list(range(60, 76))),
            (row_path(6), list(range(30, 60))),
            (row_path(15), list(range(0, 30))),
        ]
    )


def test_hausdorff_distance_of_parallel_lines_is_their_offset() -> None:
    xy = node_xy()
    a, b = row_path(5), row_path(8)
    assert hausdorff_m(xy[a[:, 0], a[:, 1]], xy[b[:, 0], b[:, 1]]) == pytest.approx(3.0)
    assert hausdorff_m(xy[a[:, 0], a[:, 1]], xy[a[:, 0], a[:, 1]]) == 0.0
    # symmetric even when one path is a sub-path of the other
    short = a[:4]
    d1 = hausdorff_m(xy[a[:, 0], a[:, 1]], xy[short[:, 0], short[:, 1]])
    d2 = hausdorff_m(xy[short[:, 0], short[:, 1]], xy[a[:, 0], a[:, 1]])
    assert d1 == d2 == pytest.approx(len(a) - 4)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_early_break_hausdorff_equals_the_readable_one(seed: int) -> None:
    """The grouping's Hausdorff (early-break scan) is scipy's, to the bit, on random walks:
    crossing, far apart, one inside the other, single points, repeated points."""
    rng = np.random.default_rng(seed)
    for _ in range(200):
        n, m = rng.integers(1, 80, 2)
        a = np.cumsum(rng.integers(-1, 2, (n, 2)), axis=0) * 0.16
        b = np.cumsum(rng.integers(-1, 2, (m, 2)), axis=0) * 0.16 + rng.integers(-4, 4, 2) * 0.16
        assert hausdorff_path_m(a, b) == hausdorff_m(a, b)
        assert hausdorff_path_m(a, a[rng.permutation(n)]) == 0.0
        assert hausdorff_path_m(a, a[: max(1, n // 2)]) == hausdorff_m(a, a[: max(1, n // 2)])


def test_paths_closer_than_the_threshold_merge_and_far_ones_stay_apart() -> None:
    groups = group_candidates(three_paths(), node_xy(), similarity_m=1.5, max_candidates=6)
    assert [g.label for g in groups] == ["A", "B"]
    assert [sorted(p.path_id for p in g.members) for g in groups] == [[0, 1], [2]]
    # the representative is the member optimal over the most sweep points: row 6 (30 points)
    assert groups[0].representative.path_id == 1
    assert groups[0].point_indices == tuple(range(30, 76))
    assert groups[1].point_indices == tuple(range(0, 30))


def test_a_huge_threshold_makes_one_group_covering_the_whole_sweep() -> None:
    groups = group_candidates(three_paths(), node_xy(), similarity_m=1e6, max_candidates=6)
    assert len(groups) == 1
    assert groups[0].point_indices == tuple(range(76))
    assert len(groups[0].members) == 3


def test_a_tiny_threshold_keeps_every_distinct_path() -> None:
    groups = group_candidates(three_paths(), node_xy(), similarity_m=1e-9, max_candidates=6)
    assert [g.representative.path_id for g in groups] == [0, 1, 2]
    assert [g.label for g in groups] == ["A", "B", "C"]


def test_max_candidates_merges_the_closest_neighbours_past_the_threshold() -> None:
    groups = group_candidates(three_paths(), node_xy(), similarity_m=1e-9, max_candidates=2)
    assert [sorted(p.path_id for p in g.members) for g in groups] == [[0, 1], [2]]
    groups = group_candidates(three_paths(), node_xy(), similarity_m=1e-9, max_candidates=1)
    assert len(groups) == 1


def test_only_neighbouring_w_l_ranges_merge() -> None:
    """Rows 5 and 15 are far apart with row 6 between them in W_L; 5 and 15 never merge
    while 6 sits between them, even though 5 and 6 could."""
    sweep = sweep_of(
        [
            (row_path(5), list(range(50, 76))),
            (row_path(15), list(range(20, 50))),
            (row_path(5)[:-1], list(range(0, 20))),  # row 5 again, one node shorter
        ]
    )
    groups = group_candidates(sweep, node_xy(), similarity_m=1.5, max_candidates=6)
    assert len(groups) == 3
    for g in groups:
        idx = g.point_indices
        assert list(idx) == list(range(idx[0], idx[-1] + 1))


def test_labels_run_a_to_z_then_aa() -> None:
    assert [label_for(i) for i in (0, 1, 25, 26, 27, 51, 52)] == [
        "A",
        "B",
        "Z",
        "AA",
        "AB",
        "AZ",
        "BA",
    ]


# --- a real sweep ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def real_sweep() -> tuple[SweepResult, NDArray[np.float64]]:
    terrain = fractal_terrain(
        FractalSpec(
            size_m=6, nodes=40, sigma_m=0.12, hurst=0.6, seed=10, hill=Hill(3.5, 2.5, 0.25, 0.7)
        )
    )
    graph = build_graph(compute_edge_features(terrain, Rover()))
    sweep = parametric_sweep(graph, SweepSpec(), 34 * 40 + 5, 5 * 40 + 34)
    assert sweep is not None
    xs, ys = terrain.node_xy_m(*np.indices(terrain.shape))
    return sweep, np.stack([xs, ys], axis=-1).astype(np.float64)


def test_real_sweep_with_a_huge_threshold_is_one_candidate(real_sweep) -> None:  # type: ignore[no-untyped-def]
    sweep, xy = real_sweep
    groups = group_candidates(sweep, xy, similarity_m=1e6, max_candidates=6)
    assert len(groups) == 1
    assert groups[0].point_indices == tuple(range(len(sweep.w_l_values)))
    assert len(groups[0].members) == len(sweep.paths)


def test_real_sweep_with_a_tiny_threshold_is_one_candidate_per_path_up_to_the_cap(  # type: ignore[no-untyped-def]
    real_sweep,
) -> None:
    sweep, xy = real_sweep
    n = len(sweep.paths)
    assert n > 6
    groups = group_candidates(sweep, xy, similarity_m=1e-9, max_candidates=26)
    assert len(groups) == n
    assert sorted(g.representative.path_id for g in groups) == list(range(n))
    capped = group_candidates(sweep, xy, similarity_m=1e-9, max_candidates=6)
    assert len(capped) == 6
    # groups tile the sweep, from the largest W_L (A) down
    covered = [i for g in capped for i in reversed(g.point_indices)]
    assert covered == list(range(len(sweep.w_l_values) - 1, -1, -1))
    for g in capped:
        assert g.representative in g.members


def test_group_members_are_within_the_threshold_of_each_other(real_sweep) -> None:  # type: ignore[no-untyped-def]
    sweep, xy = real_sweep
    threshold = 0.57
    for g in group_candidates(sweep, xy, similarity_m=threshold, max_candidates=26):
        for a in g.members:
            for b in g.members:
                pa = xy[a.nodes[:, 0], a.nodes[:, 1]]
                pb = xy[b.nodes[:, 0], b.nodes[:, 1]]
                assert hausdorff_m(pa, pb) <= threshold + 1e-12


# --- smoothing ------------------------------------------------------------------------------


def polynomial_path(n: int, degree: int, seed: int = 0) -> NDArray[np.float64]:
    rng = np.random.default_rng(seed)
    s = np.arange(n, dtype=np.float64)
    cx, cy = rng.normal(size=degree + 1), rng.normal(size=degree + 1)
    scale = np.array([10.0**-k for k in range(degree + 1)])  # keep the values moderate
    return np.stack([np.polyval(cx * scale, s), np.polyval(cy * scale, s)], axis=1)


@pytest.mark.parametrize("degree", range(6))
def test_smoothing_reproduces_a_polynomial_of_degree_up_to_five(degree: int) -> None:
    xy = polynomial_path(25, degree, seed=degree)
    np.testing.assert_allclose(smooth_xy(xy), xy, atol=1e-9 * np.abs(xy).max())


def test_smoothing_keeps_the_endpoints_and_moves_a_zigzag() -> None:
    xy = np.stack([np.arange(20.0), 0.5 * (-1.0) ** np.arange(20)], axis=1)
    out = smooth_xy(xy)
    np.testing.assert_array_equal(out[0], xy[0])
    np.testing.assert_array_equal(out[-1], xy[-1])
    assert np.abs(out[3:-3, 1]).max() < 0.5  # the zigzag is damped
    assert out.shape == xy.shape


@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_short_paths_get_a_window_that_fits(n: int) -> None:
    """Fewer than 7 nodes: the largest odd window that fits; low-degree curves stay exact."""
    xy = polynomial_path(n, 2, seed=n)
    out = smooth_xy(xy)
    assert out.shape == xy.shape
    np.testing.assert_allclose(out, xy, atol=1e-9 * np.abs(xy).max())
    np.testing.assert_array_equal(out[[0, -1]], xy[[0, -1]])


def test_seven_nodes_are_smoothed_by_the_full_window() -> None:
    """Window 7, order 5: a degree-6 wobble is not reproduced, a degree-5 curve is."""
    s = np.arange(7.0)
    wobble = np.stack([s, (s - 3) ** 6 / 100], axis=1)
    assert not np.allclose(smooth_xy(wobble)[1:-1], wobble[1:-1], atol=1e-6)
    quintic = np.stack([s, (s - 3) ** 5 / 100], axis=1)
    np.testing.assert_allclose(smooth_xy(quintic), quintic, atol=1e-12)


@pytest.mark.parametrize("n", [1, 2])
def test_paths_of_fewer_than_three_points_are_returned_as_they_are(n: int) -> None:
    xy = np.array([[0.0, 0.0], [1.0, 2.0]])[:n]
    np.testing.assert_array_equal(smooth_xy(xy), xy)


def test_resampling_spaces_points_evenly_and_keeps_both_ends() -> None:
    # collinear but unevenly spaced: arc length and chord agree, so spacing must be exact
    xy = np.array([[0.0, 0.0], [0.3, 0.4], [0.6, 0.8], [3.0, 4.0]])
    out = resample_xy(xy, 0.4)
    np.testing.assert_array_equal(out[0], xy[0])
    np.testing.assert_allclose(out[-1], xy[-1], atol=1e-12)
    steps = np.hypot(*np.diff(out, axis=0).T)
    assert len(out) == 14  # 5 m at ≤ 0.4 m: ceil(12.5) = 13 steps
    np.testing.assert_allclose(steps, 5.0 / 13, rtol=1e-12)


def test_resampling_a_bent_path_keeps_it_on_the_polyline() -> None:
    xy = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.5]])
    out = resample_xy(xy, 0.25)
    np.testing.assert_array_equal(out[0], xy[0])
    np.testing.assert_allclose(out[-1], xy[-1], atol=1e-12)
    on_first = np.isclose(out[:, 1], 0.0) & (out[:, 0] <= 2.0 + 1e-12)
    on_second = np.isclose(out[:, 0], 2.0) & (out[:, 1] >= -1e-12)
    assert np.all(on_first | on_second)
    assert np.all(np.hypot(*np.diff(out, axis=0).T) <= 0.25 + 1e-12)
    assert len(out) == 15  # 3.5 m / 0.25 m = 14 steps


def test_resampling_a_zero_length_path_gives_one_point() -> None:
    out = resample_xy(np.array([[1.0, 2.0], [1.0, 2.0]]), 0.1)
    np.testing.assert_array_equal(out, [[1.0, 2.0]])


def test_elevation_at_is_bilinear_and_exact_on_a_plane() -> None:
    rows, cols = np.indices((10, 12))
    d = 0.5
    x, y = cols * d, (10 - 1 - rows) * d
    terrain = make_terrain(1.0 + 0.3 * x - 0.2 * y, d, "test")
    px = np.array([0.0, 0.1, 2.37, 5.5])
    py = np.array([0.0, 4.5, 1.11, 0.26])
    np.testing.assert_allclose(elevation_at(terrain, px, py), 1.0 + 0.3 * px - 0.2 * py)
