"""Planning at scale (docs/planning.md, "Planning at scale").

The lean lattice's per-edge costs against the tabulated reference (bit for bit), the striped
features against the whole-map ones, the lazy-deletion backward field against the indexed one,
the tiled corridor against the whole map, the hierarchical planner's quality and its failure
cases (a corridor that loses the path, nodata walls), ``planner.mode`` on every surface, and a
rover smaller than one cell.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from roverpath.api.schemas import PlannerOptions
from roverpath.errors import InputError
from roverpath.planning import PlannerSpec, plan_candidates
from roverpath.planning import bound_field as bf
from roverpath.planning import hierarchical as h
from roverpath.planning.features import HEADINGS, compute_edge_features, with_soil_effort
from roverpath.planning.graph import build_graph, shortest_path
from roverpath.planning.grid_search import GridSearch
from roverpath.planning.lattice import D_COL, D_ROW, tabulate_kernel
from roverpath.planning.soil_cost import soil_costs
from roverpath.planning.sweep import SweepSpec, brute_force_sweep, parametric_sweep
from roverpath.rover import Rover
from roverpath.terrain.fractal import FractalSpec, fractal_terrain
from roverpath.terrain.model import make_terrain
from roverpath.terrain.soil_map import make_soil_map

ROVER = Rover()


def rough_map(nodes: int = 120, seed: int = 3, holes: bool = True):  # type: ignore[no-untyped-def]
    terrain = fractal_terrain(FractalSpec(size_m=0.16 * nodes, nodes=nodes, sigma_m=0.3, seed=seed))
    if not holes:
        return terrain
    z = terrain.elevation_m.copy()
    z[40:46, 50:58] = np.nan  # a nodata hole
    z[90, 10] = np.nan
    return make_terrain(z, terrain.resolution_m, "npy")


def test_striped_features_are_the_whole_map_features() -> None:
    terrain = rough_map()
    whole = compute_edge_features(terrain, ROVER, stripe_rows=10**6)
    for threads in (1, 2):
        striped = compute_edge_features(terrain, ROVER, stripe_rows=7, threads=threads)
        for name in ("roughness_m", "roll_rad", "pitch_rad", "open_bits"):
            np.testing.assert_array_equal(
                getattr(striped, name), getattr(whole, name), err_msg=name
            )


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_lattice_edge_costs_equal_the_tabulated_reference(dtype: type[np.floating]) -> None:
    """Every open edge's base and slope, formed per edge from the node data (lengths from the
    elevations, and from the per-node length table the fast searches read), is the same
    float64 number as PlanningGraph.dense_costs gives (the reference's edge_costs)."""
    graph = build_graph(compute_edge_features(rough_map(), ROVER, dtype=dtype))
    w0, w1 = SweepSpec().affine()
    search = GridSearch(graph, w0, w1)
    bases, slopes = tabulate_kernel(
        search._geom, search._data, search._partial, search._w0, search._w1, search._length4
    )
    open_ = graph.features.traversable.reshape(8, -1).T
    ref_base = graph.dense_costs(w0, tie_break=True).reshape(8, -1).T
    ref_slope = graph.dense_costs(w1, tie_break=False).reshape(8, -1).T
    for base, slope in zip(bases, slopes, strict=True):
        assert np.array_equal(np.isfinite(base), open_)
        np.testing.assert_array_equal(base[open_], ref_base[open_])
        np.testing.assert_array_equal(slope[open_], ref_slope[open_])


def test_lazy_backward_field_equals_the_indexed_heap_one() -> None:
    graph = build_graph(compute_edge_features(rough_map(), ROVER))
    w0, w1 = SweepSpec().affine()
    search = GridSearch(graph, w0, w1)
    goal = 100 * graph.cols + 100
    for t in (0.0, 0.37, 0.75):
        lazy = search.backward_field(t, goal)
        indexed = search.backward_field_indexed(t, goal)
        np.testing.assert_array_equal(lazy[0], indexed[0])
        np.testing.assert_array_equal(lazy[1], indexed[1])


def _quantised_edges(search: GridSearch, t: float, scale: float):  # type: ignore[no-untyped-def]
    """Every open edge as (u, v, exact float64 cost at t, quantised integer cost), from the
    tabulated reference costs (tabulate_kernel, held bit for bit to PlanningGraph above)."""
    bases, slopes = tabulate_kernel(
        search._geom, search._data, search._partial, search._w0, search._w1, search._length4
    )
    u, k = np.nonzero(np.isfinite(bases[1]))
    cost = bases[1] + t * np.where(np.isfinite(slopes[1]), slopes[1], 0.0)
    v = u + D_ROW[k] * search.cols + D_COL[k]
    exact = cost[u, k]
    return u, v, exact, np.minimum(np.floor(exact * scale), bf.MAX_STEP)


@pytest.mark.parametrize("t", [0.0, 0.37, 0.75])
def test_bucket_distances_are_the_optimum_of_the_rounded_down_costs(t: float) -> None:
    """Dial's integer distances are scipy's Dijkstra on the quantised integer costs (integer
    sums below 2⁵³ are exact in float64), every quantised cost is at most the exact one, and
    the table the kernel reads holds those integers."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    graph = build_graph(compute_edge_features(rough_map(), ROVER))
    w0, w1 = SweepSpec().affine()
    search = GridSearch(graph, w0, w1)
    data = search._data
    wl0, wl1 = search._w0[3], search._w1[3]
    _, top = bf.in_costs_kernel(
        graph.rows, graph.cols, data, search._partial, search._length4, wl0, wl1, t, 0.0
    )
    scale = bf.quantum_scale(top)
    assert top * scale <= bf.MAX_STEP < 2 * top * scale
    u, v, exact, q = _quantised_edges(search, t, scale)
    assert top == exact.max()
    assert np.all(q / scale <= exact)
    table, _ = bf.in_costs_kernel(
        graph.rows, graph.cols, data, search._partial, search._length4, wl0, wl1, t, scale
    )
    expected = np.full((graph.n_nodes, 8), bf.CLOSED, dtype=np.uint16)
    k = np.array(
        [
            HEADINGS.index((int(a), int(b)))
            for a, b in zip(
                (v // graph.cols) - (u // graph.cols),
                (v % graph.cols) - (u % graph.cols),
                strict=True,
            )
        ]
    )
    expected[v, k] = q
    np.testing.assert_array_equal(table, expected)
    goal = 100 * graph.cols + 100
    dist, ok = bf.dial_kernel(graph.cols, table, goal)
    assert ok
    # scipy reads a zero entry of a sparse matrix as no edge: this map has no edge of
    # quantised cost 0, so the matrix holds every edge
    assert (q > 0).all()
    matrix = csr_matrix((q.astype(np.float64), (u, v)), shape=(graph.n_nodes,) * 2)
    ref = dijkstra(matrix.T, indices=goal)
    reached = dist != 0xFFFFFFFF
    np.testing.assert_array_equal(reached, np.isfinite(ref))
    np.testing.assert_array_equal(dist[reached].astype(np.float64), ref[reached])


@pytest.mark.parametrize("t", [0.0, 0.37, 0.75])
def test_bound_field_is_a_consistent_lower_bound_of_the_exact_field(t: float) -> None:
    """The sweep's heuristic: below the exact cost to the goal everywhere, inf exactly where
    that is, consistent on every open edge up to one float32 rounding, and tight."""
    graph = build_graph(compute_edge_features(rough_map(), ROVER))
    w0, w1 = SweepSpec().affine()
    search = GridSearch(graph, w0, w1)
    goal = 100 * graph.cols + 100
    bound = search.bound_field(t, goal)
    exact, _ = search.backward_field(t, goal)
    assert bound.dtype == np.float32
    ok = np.isfinite(exact)
    np.testing.assert_array_equal(np.isfinite(bound), ok)
    assert ok.sum() > graph.n_nodes // 2
    assert np.all(bound[ok] <= exact[ok])
    gap = (exact[ok] - bound[ok]) / np.maximum(exact[ok], 1.0)
    assert gap.max() < 1e-3
    u, v, exact_cost, _ = _quantised_edges(search, t, 1.0)
    hb = bound.astype(np.float64)
    both = np.isfinite(hb[u]) & np.isfinite(hb[v])
    u, v, exact_cost = u[both], v[both], exact_cost[both]
    slack = hb[u] - (exact_cost + hb[v])
    ulp = np.spacing(bound[u]).astype(np.float64)
    assert np.all(slack <= ulp)


def test_bound_field_of_a_tiled_lattice_is_the_exact_field_rounded_down() -> None:
    """A corridor (tiled lattice) takes the exact field as its bound, rounded down to float32."""
    terrain = rough_map(nodes=150)
    graph = build_graph(compute_edge_features(terrain, ROVER))
    mask = np.ones((math.ceil(150 / h.TILE), math.ceil(150 / h.TILE)), dtype=bool)
    corridor = h.build_corridor(terrain, ROVER, mask, radius=0)
    w0, w1 = SweepSpec().affine()
    search = GridSearch(
        None, w0, w1, lattice=corridor.lattice, normalisation=corridor.normalisation
    )
    goal = int(corridor.lattice.node_of(np.array([140]), np.array([135]))[0])
    bound = search.bound_field(0.3, goal)
    exact, _ = search.backward_field(0.3, goal)
    assert bound.dtype == np.float32
    ok = np.isfinite(exact)
    np.testing.assert_array_equal(np.isfinite(bound), ok)
    assert np.all(bound[ok] <= exact[ok])
    np.testing.assert_array_equal(bound, bf.round_down_32_kernel(exact))
    assert graph.n_nodes == 150 * 150


def test_sweep_does_not_depend_on_fields_or_threads() -> None:
    graph = build_graph(compute_edge_features(rough_map(holes=False, seed=5), ROVER))
    start, goal = 8 * graph.cols + 8, 110 * graph.cols + 112
    ref = brute_force_sweep(graph, SweepSpec(), start, goal)
    assert ref is not None
    for n_fields, threads in ((4, 1), (6, 2), (2, 2)):
        sweep = parametric_sweep(
            graph, SweepSpec(), start, goal, n_fields=n_fields, threads=threads
        )
        assert sweep is not None
        for i in range(len(ref.w_l_values)):
            a = sweep.paths[int(sweep.point_path_ids[i])].nodes
            b = ref.paths[int(ref.point_path_ids[i])].nodes
            np.testing.assert_array_equal(a, b)


def test_a_corridor_of_every_tile_is_the_whole_map() -> None:
    """Features, N_* and the least-cost path on a tiled lattice holding every tile equal the
    whole map's (tiles straddle the map's south and east edges: 150 is not a multiple of 64)."""
    terrain = rough_map(nodes=150)
    features = compute_edge_features(terrain, ROVER)
    graph = build_graph(features)
    mask = np.ones((math.ceil(150 / h.TILE), math.ceil(150 / h.TILE)), dtype=bool)
    corridor = h.build_corridor(terrain, ROVER, mask, radius=0)
    assert corridor.normalisation == graph.normalisation
    rows, cols = np.indices(terrain.shape)
    idx = corridor.lattice.node_of(rows.ravel(), cols.ravel())
    np.testing.assert_array_equal(corridor.lattice.open_bits[idx], features.open_bits.ravel())
    for o in range(4):
        np.testing.assert_array_equal(
            corridor.lattice.features[idx, 3 * o], features.roughness_m[o].ravel()
        )
    w = SweepSpec().weights(0.3).vector()
    found = h.refine(corridor, (10, 10), (140, 135), w)
    ref = shortest_path(graph, graph.edge_costs(w), 10 * 150 + 10, 140 * 150 + 135)
    assert found is not None and ref is not None
    np.testing.assert_array_equal(found[1], ref.nodes)
    assert found[0] == pytest.approx(ref.cost, rel=1e-12)
    assert float(
        h.path_sums(corridor, found[1]) @ (w + np.array([0, 0, 0, 1e-6]))
    ) == pytest.approx(graph.path_cost(found[1], w), rel=1e-12)


def test_hierarchical_candidates_are_near_optimal() -> None:
    """On a 400² fBm map each refined candidate costs within 1 % of the exact optimum for its
    weights (Eq. (4) on the full map's graph), and the result says which planner ran."""
    terrain = fractal_terrain(FractalSpec(size_m=64.0, nodes=400, sigma_m=1.0, seed=1))
    start, goal = (3.0, 3.0), (60.0, 60.0)
    result = plan_candidates(terrain, start, goal, spec=PlannerSpec(mode="hierarchical"))
    planner = result.to_dict()["planner"]
    assert planner["mode"] == "hierarchical" and planner["coarse_factor"] == 2
    assert planner["coarse_shape"] == [200, 200] and planner["normalisation_of"] == "map"
    assert result.candidates
    graph = build_graph(compute_edge_features(terrain, ROVER))
    s = result.start.node[0] * 400 + result.start.node[1]
    g = result.goal.node[0] * 400 + result.goal.node[1]
    for cand in result.candidates:
        w = SweepSpec().weights(cand.planning_cost_w_l).vector()
        best = shortest_path(graph, graph.edge_costs(w), s, g)
        assert best is not None
        assert graph.path_cost(cand.nodes, w) <= 1.01 * best.cost
        assert (
            tuple(cand.nodes[0]) == result.start.node and tuple(cand.nodes[-1]) == result.goal.node
        )


def holed_block_map():  # type: ignore[no-untyped-def]
    """Flat 0.1 m cells with one nodata cell 6 cells from the start, in the start's 8 × 8
    block: the full-resolution rover's footprint (3.4 cells from its centre) never touches it,
    but the coarse level's block is nodata."""
    z = np.zeros((160, 160))
    z[100 + 6, 16 + 6] = (
        np.nan
    )  # start cell [100, 16] is (1.6, 5.9) m; its block is [96:104, 16:24]
    z[100, 16] = 0.0
    return make_terrain(z, 0.1, "npy")


def test_a_coarse_level_that_cannot_plan_falls_back_to_exact() -> None:
    terrain = holed_block_map()
    start, goal = (1.6, 5.9), (14.0, 5.9)
    spec = PlannerSpec(mode="hierarchical", coarse_factor=8)
    result = plan_candidates(terrain, start, goal, spec=spec)
    planner = result.to_dict()["planner"]
    assert planner["mode"] == "exact"  # fell back: the map is small enough
    assert "coarse level" in planner["fallback"]
    assert result.candidates and result.no_path is None


def test_a_large_map_whose_coarse_level_fails_gets_a_reason(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Above the exact planner's size the failure is reported, not planned around (the size
    limit is lowered here to stand for a map too large for the exact planner)."""
    from roverpath.planning import coarse_to_fine

    monkeypatch.setattr(coarse_to_fine, "EXACT_FALLBACK_CELLS", 0)
    result = plan_candidates(
        holed_block_map(),
        (1.6, 5.9),
        (14.0, 5.9),
        spec=PlannerSpec(mode="hierarchical", coarse_factor=8),
    )
    assert result.candidates == []
    assert "coarse level (8× cells) cannot use the start or goal" in result.no_path["reason"]  # type: ignore[index]
    assert result.to_dict()["planner"]["mode"] == "hierarchical"


def test_nodata_wall_gives_a_reason_in_both_modes() -> None:
    z = np.zeros((200, 200))
    z[:, 100:103] = np.nan  # no way across
    terrain = make_terrain(z, 0.1, "npy")
    for mode in ("exact", "hierarchical"):
        result = plan_candidates(terrain, (3.0, 10.0), (17.0, 10.0), spec=PlannerSpec(mode=mode))
        assert result.candidates == []
        assert "no path" in result.no_path["reason"]  # type: ignore[index]


def test_a_map_too_small_for_a_coarse_level_is_planned_exactly() -> None:
    from roverpath.terrain.fractal import default_demo_terrain

    spec = PlannerSpec(mode="hierarchical", coarse_factor=4)  # 50 cells → 12 coarse
    result = plan_candidates(default_demo_terrain(), (1.0, 1.0), (7.0, 7.0), spec=spec)
    assert len(result.candidates) == 4
    planner = result.to_dict()["planner"]
    assert planner["mode"] == "exact" and "too small" in planner["fallback"]


def test_auto_mode_is_exact_below_the_threshold() -> None:
    terrain = rough_map(holes=False)
    result = plan_candidates(terrain, (2.0, 2.0), (17.0, 17.0))
    assert result.to_dict()["planner"]["mode"] == "exact"
    assert result.to_dict()["planner"]["mode_requested"] == "auto"


def test_planner_mode_is_checked_everywhere() -> None:
    with pytest.raises(InputError, match="planner mode must be one of"):
        PlannerSpec(mode="fast")
    with pytest.raises(InputError, match="coarse_factor"):
        PlannerSpec(coarse_factor=1)
    with pytest.raises(ValueError):
        PlannerOptions.model_validate({"mode": "fast"})
    assert PlannerOptions.model_validate({"mode": "hierarchical"}).mode == "hierarchical"


def test_block_mean_keeps_nodata_and_partial_blocks() -> None:
    z = np.arange(30, dtype=float).reshape(5, 6)
    z[0, 0] = np.nan
    coarse = h.block_mean(make_terrain(z, 1.0, "npy"), 2)
    assert coarse.shape == (3, 3) and coarse.resolution_m == 2.0
    assert math.isnan(coarse.elevation_m[0, 0])
    assert coarse.elevation_m[0, 1] == pytest.approx((2 + 3 + 8 + 9) / 4)
    assert coarse.elevation_m[2, 2] == pytest.approx((28 + 29) / 2)  # the partial south row


# --- a rover smaller than one cell ----------------------------------------------------------

SMALL = Rover().with_overrides(
    wheelbase_m=0.3, track_m=0.3, wheel_radius_m=0.06, wheel_width_m=0.08
)


def test_small_rover_on_a_coarse_dtm_samples_within_cells() -> None:
    """A 0.42 × 0.38 m rover on 1 m cells: 3 × 3 footprint samples and four contact points,
    all strictly inside the cells around the node, by bilinear interpolation. On a plane
    (which bilinear interpolation reproduces exactly) roll and pitch are the plane's own and
    the roughness is the standard deviation of the ramp over the 3 × 3 samples, exactly as for
    a rover many cells long: the sampling does not snap to cell centres."""
    assert SMALL.footprint_length_m < 1.0 and SMALL.footprint_width_m < 1.0
    slope = math.tan(math.radians(8.0))
    x = np.arange(30, dtype=float)
    z = np.tile(slope * x, (30, 1))  # rising to the east
    f = compute_edge_features(make_terrain(z, 1.0, "npy"), SMALL, dtype=np.float64)
    assert (f.n_long, f.n_lat) == (3, 3)
    inner = (slice(3, -3), slice(3, -3))
    np.testing.assert_allclose(f.pitch_rad[0][inner], math.radians(8.0), rtol=1e-12)
    np.testing.assert_allclose(f.roll_rad[0][inner], 0.0, atol=1e-12)
    np.testing.assert_allclose(f.roll_rad[2][inner], math.radians(8.0), rtol=1e-12)
    ramp = math.sqrt(2 / 3)  # population std of (-1, 0, 1)
    np.testing.assert_allclose(
        f.roughness_m[0][inner], slope * SMALL.footprint_length_m / 2 * ramp, rtol=1e-9
    )
    np.testing.assert_allclose(
        f.roughness_m[2][inner], slope * SMALL.footprint_width_m / 2 * ramp, rtol=1e-9
    )


def test_small_rover_feels_a_bump_only_through_the_cells_it_overlaps() -> None:
    """One raised cell: the footprint of a node one cell away reaches 0.21 m into the cells
    around it and takes the bump with bilinear weight 0.21; two cells away it sees nothing."""
    z = np.zeros((21, 21))
    z[10, 10] = 0.05
    f = compute_edge_features(make_terrain(z, 1.0, "npy"), SMALL, dtype=np.float64)
    assert f.roughness_m[0, 10, 11] > 0  # east neighbour, heading E: footprint reaches back
    assert f.roughness_m[0, 10, 12] == pytest.approx(0.0, abs=1e-12)
    assert f.roughness_m[0, 10, 10] > 0
    # the contact points sit 0.15 m from the node along and across: the bump at the node
    # itself raises all four wheels alike (weight 0.85·0.85 each) — no tilt
    assert f.pitch_rad[0, 10, 10] == pytest.approx(0.0, abs=1e-12)
    assert f.roll_rad[0, 10, 10] == pytest.approx(0.0, abs=1e-12)
    assert f.open_bits[10, 10] == 0xFF
    assert len(HEADINGS) == 8


def test_cli_planner_mode(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """``--planner-mode`` reaches the planner and the result says which ran; a bad value is
    one sentence on stderr and exit code 2."""
    import json

    from roverpath import cli

    z = fractal_terrain(FractalSpec(size_m=32.0, nodes=200, sigma_m=0.4, seed=2)).elevation_m
    dem = tmp_path / "dem.npy"
    np.save(dem, z)
    out = tmp_path / "plan.json"
    argv = ["plan", "--dem", str(dem), "--resolution-m", "0.16", "--start", "2,2"]
    argv += ["--goal", "30,30", "--plan-only", "--planner-mode", "hierarchical"]
    assert cli.main([*argv, "--out", str(out)]) == 0
    planner = json.loads(out.read_text())["planner"]
    assert planner["mode_requested"] == "hierarchical"
    assert planner["mode"] in ("hierarchical", "exact")
    assert planner["mode"] == "hierarchical" or planner["fallback"]
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        cli.main([*argv[:-1], "fastest"])
    assert stop.value.code == 2
    assert "invalid choice: 'fastest'" in capsys.readouterr().err


def test_request_planner_mode_reaches_the_spec() -> None:
    """The API's ``planner.mode`` goes through the request inputs into the PlannerSpec the
    worker plans with; a bad one is refused there too."""
    from roverpath.pipeline.inputs import planning_inputs

    request = {"start_m": [1.0, 1.0], "goal_m": [7.0, 7.0], "planner": {"mode": "hierarchical"}}
    assert planning_inputs(request).spec.mode == "hierarchical"
    assert planning_inputs({"start_m": [1.0, 1.0], "goal_m": [7.0, 7.0]}).spec.mode == "auto"
    with pytest.raises(InputError, match="planner mode"):
        planning_inputs({**request, "planner": {"mode": "fast"}})


def assert_same_plan(hier, exact) -> None:  # type: ignore[no-untyped-def]
    """The hierarchical plan is the exact one: the same distinct sweep paths, each sweep point
    on the same path, the same candidates node for node with the same costs."""
    assert hier.to_dict()["planner"]["mode"] == "hierarchical"
    assert hier.normalisation == exact.normalisation
    assert len(hier.sweep.paths) == len(exact.sweep.paths)
    for a, b in zip(hier.sweep.paths, exact.sweep.paths, strict=True):
        np.testing.assert_array_equal(a.nodes, b.nodes)
    np.testing.assert_array_equal(hier.sweep.point_path_ids, exact.sweep.point_path_ids)
    assert [c.label for c in hier.candidates] == [c.label for c in exact.candidates]
    for a, b in zip(hier.candidates, exact.candidates, strict=True):
        np.testing.assert_array_equal(a.nodes, b.nodes)
        assert a.path_ids == b.path_ids and a.weights == b.weights
        assert a.planning_cost == pytest.approx(b.planning_cost, rel=1e-12)
        assert a.terrain_index == b.terrain_index


def test_hierarchical_candidate_set_is_the_exact_one() -> None:
    """Issue 14: the coarse sweep's candidates, refined one weight each, were other paths than
    the exact planner's. The whole sweep now runs again at full resolution in the corridor,
    normalised by the whole map's N_*: where the corridor holds every exact sweep path (this
    map does) the plan is the exact planner's."""
    terrain = fractal_terrain(FractalSpec(size_m=64.0, nodes=400, sigma_m=1.0, seed=3))
    start, goal = (3.0, 3.0), (60.0, 60.0)
    hier = plan_candidates(terrain, start, goal, spec=PlannerSpec(mode="hierarchical"))
    exact = plan_candidates(terrain, start, goal, spec=PlannerSpec(mode="exact"))
    assert hier.mode_info["normalisation_of"] == "map" and hier.mode_info["widened"] == 0
    assert len(exact.candidates) == 6
    assert_same_plan(hier, exact)


def test_map_normalisation_is_the_features_normalisation() -> None:
    terrain = rough_map(nodes=150)
    expected = compute_edge_features(terrain, ROVER).normalisation()
    assert h.map_normalisation(terrain, ROVER, stripe_rows=37) == expected


def averaged_away_wall_map():  # type: ignore[no-untyped-def]
    """Flat 0.1 m cells, 200², and a wall across the straight route: a washboard of columns
    90–109 at +1 m and −1 m in turn (the rover's contact points cannot span it under 15°),
    open only at rows 8–39. Every 2 × 2 block holds one cell of each sign, so the coarse level
    sees flat ground and goes straight, and the first corridors hold no way across."""
    z = np.zeros((200, 200))
    z[:, 90:110:2] = 1.0
    z[:, 91:110:2] = -1.0
    z[8:40, 90:110] = 0.0
    return make_terrain(z, 0.1, "npy")


def test_a_wall_the_coarse_level_averages_away_widens_the_corridor() -> None:
    terrain = averaged_away_wall_map()
    start, goal = (2.0, 10.0), (18.0, 10.0)  # row 99, both sides of the wall
    spec = PlannerSpec(mode="hierarchical", coarse_factor=2)
    coarse = h.block_mean(terrain, 2)
    assert np.all(coarse.elevation_m == 0.0)
    hier = plan_candidates(terrain, start, goal, spec=spec)
    planner = hier.to_dict()["planner"]
    assert planner["mode"] == "hierarchical"  # not the exact fallback
    assert planner["widened"] >= 1 and planner["corridor_radius_cells"] > 12
    assert hier.candidates
    for cand in hier.candidates:
        crossing = cand.nodes[(cand.nodes[:, 1] >= 90) & (cand.nodes[:, 1] < 110)]
        assert len(crossing) and np.all((crossing[:, 0] >= 8) & (crossing[:, 0] < 40))
    exact = plan_candidates(terrain, start, goal, spec=replace(spec, mode="exact"))
    graph = build_graph(compute_edge_features(terrain, ROVER))
    s = hier.start.node[0] * 200 + hier.start.node[1]
    g = hier.goal.node[0] * 200 + hier.goal.node[1]
    assert exact.goal.node == hier.goal.node
    for cand in hier.candidates:
        w = SweepSpec().weights(cand.planning_cost_w_l).vector()
        best = shortest_path(graph, graph.edge_costs(w), s, g)
        assert best is not None
        assert graph.path_cost(cand.nodes, w) == pytest.approx(best.cost, rel=1e-9)


HEAVY = Rover().with_overrides(name="heavy", mass_kg=400.0)
FIRM, LOOSE = "lete-sand", "lunar-regolith-simulant"  # LOOSE cannot carry HEAVY


def banded_soil(terrain):  # type: ignore[no-untyped-def]
    """Firm soil with a band of loose soil the heavy rover cannot drive on across the middle
    of the map, open at columns 150–229 only (the no-soil routes cross at 127–202)."""
    classes = np.zeros(terrain.shape, dtype=np.uint8)
    classes[190:215, :150] = 1
    classes[190:215, 230:] = 1
    return make_soil_map(classes, {0: FIRM, 1: LOOSE}, terrain)


def test_block_soil_takes_the_costliest_class_of_each_block() -> None:
    terrain = make_terrain(np.zeros((5, 6)), 1.0, "npy")
    classes = np.zeros((5, 6), dtype=np.uint8)
    classes[0, 1] = 1  # one loose cell in block (0, 0)
    classes[4, 5] = 1  # in the partial block (2, 2)
    soil_map = make_soil_map(classes, {0: FIRM, 1: LOOSE}, terrain)
    coarse = h.block_soil(soil_map, 2, soil_costs((FIRM, LOOSE), HEAVY))
    expected = np.zeros((3, 3), dtype=np.uint8)
    expected[0, 0] = expected[2, 2] = 1
    np.testing.assert_array_equal(coarse.classes, expected)
    assert coarse.resolution_m == 2.0 and coarse.legend == {0: FIRM, 1: LOOSE}


def test_a_corridor_of_every_tile_has_the_whole_map_soil_effort() -> None:
    """The window form of the soil effort (factors and closed edges) is the whole map's."""
    terrain = rough_map(nodes=150, holes=False)
    classes = np.zeros(terrain.shape, dtype=np.uint8)
    classes[20:40, 30:90] = 1
    classes[100:103, :] = 2
    soil_map = make_soil_map(classes, {0: FIRM, 1: "dry-sand", 2: LOOSE}, terrain)
    costs = soil_costs(soil_map.soils_in_use, HEAVY)
    layer = h.soil_layer(soil_map, costs)
    rows_of, _ = soil_map.table()
    whole = with_soil_effort(
        compute_edge_features(terrain, HEAVY),
        HEAVY,
        terrain.resolution_m,
        layer.factor_of[rows_of],
        layer.blocked_of[rows_of],
    )
    mask = np.ones(h.tile_grid_shape(terrain.shape), dtype=bool)
    corridor = h.build_corridor(terrain, HEAVY, mask, radius=0, soil=layer)
    rows, cols = np.indices(terrain.shape)
    idx = corridor.lattice.node_of(rows.ravel(), cols.ravel())
    np.testing.assert_array_equal(corridor.lattice.open_bits[idx], whole.open_bits.ravel())
    assert whole.length_factor is not None
    for o in range(4):
        np.testing.assert_array_equal(
            corridor.lattice.length_factor[idx, o], whole.length_factor[o].ravel()
        )
    assert corridor.normalisation == build_graph(whole).normalisation
    assert h.map_normalisation(terrain, HEAVY, layer) == corridor.normalisation


def test_hierarchical_with_a_soil_map_is_the_exact_plan() -> None:
    """A soil map on both levels: the coarse level by its costliest class per block, the
    corridor by the full map; here the plan equals the exact planner's with the same map."""
    terrain = fractal_terrain(FractalSpec(size_m=64.0, nodes=400, sigma_m=1.0, seed=3))
    soil_map = banded_soil(terrain)
    start, goal = (3.0, 3.0), (60.0, 60.0)
    hier = plan_candidates(
        terrain, start, goal, HEAVY, PlannerSpec(mode="hierarchical"), soil_map=soil_map
    )
    exact = plan_candidates(
        terrain, start, goal, HEAVY, PlannerSpec(mode="exact"), soil_map=soil_map
    )
    assert hier.to_dict()["planner"]["soil"]["costs"][LOOSE]["passable"] is False
    assert_same_plan(hier, exact)
    for cand in hier.candidates:  # no candidate crosses the band
        on_band = (cand.nodes[:, 0] >= 190) & (cand.nodes[:, 0] < 215)
        assert on_band.any() and np.all(
            (cand.nodes[on_band, 1] >= 150) & (cand.nodes[on_band, 1] < 230)
        )


def test_maps_over_the_full_sweep_size_refine_each_coarse_candidate(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Above FULL_SWEEP_CELLS (lowered here) each coarse candidate is refined at its own
    weights in the corridor (the 8192² time bar): near-optimal, the coarse weight ranges."""
    from roverpath.planning import coarse_to_fine

    monkeypatch.setattr(coarse_to_fine, "FULL_SWEEP_CELLS", 0)
    terrain = fractal_terrain(FractalSpec(size_m=64.0, nodes=400, sigma_m=1.0, seed=3))
    start, goal = (3.0, 3.0), (60.0, 60.0)
    result = plan_candidates(terrain, start, goal, spec=PlannerSpec(mode="hierarchical"))
    planner = result.to_dict()["planner"]
    assert planner["mode"] == "hierarchical" and planner["dropped"] == []
    assert planner["normalisation_of"] == "corridor" and result.candidates
    graph = build_graph(compute_edge_features(terrain, ROVER))
    s = result.start.node[0] * 400 + result.start.node[1]
    g = result.goal.node[0] * 400 + result.goal.node[1]
    for cand in result.candidates:
        w = SweepSpec().weights(cand.planning_cost_w_l).vector()
        best = shortest_path(graph, graph.edge_costs(w), s, g)
        assert best is not None and graph.path_cost(cand.nodes, w) <= 1.01 * best.cost
