"""Operator paths: waypoints read, checked, densified and driven like a candidate."""

from __future__ import annotations

import json

import numpy as np
import pytest

from roverpath.errors import InputError
from roverpath.pipeline import evaluate_operator_path, run_pipeline, simulate_candidate
from roverpath.planning.operator_path import prepare_operator_path, read_waypoints
from roverpath.terrain.fractal import FractalSpec, fractal_terrain
from roverpath.terrain.model import make_terrain

TERRAIN = fractal_terrain(FractalSpec(size_m=4.0, nodes=26, sigma_m=0.05, seed=3))


def test_an_operator_path_identical_to_a_candidate_gets_the_candidates_index() -> None:
    result = run_pipeline(TERRAIN, (0.8, 0.8), (3.2, 3.0)).to_dict()
    for cand in result["candidates"]:
        xy = [p[:2] for p in cand["smoothed_xyz"]]
        evaluated = evaluate_operator_path(TERRAIN, xy)
        sim = evaluated["simulation"]
        sim.pop("trajectory")
        assert sim == cand["simulation"], cand["label"]
        assert np.allclose(np.array(evaluated["smoothed_xyz"])[:, :2], xy)


def test_the_candidate_simulation_of_the_service_is_the_same_as_the_operator_one() -> None:
    path = [[0.8, 0.8], [2.0, 1.2], [3.2, 3.0]]
    op = evaluate_operator_path(TERRAIN, path)
    again = simulate_candidate(TERRAIN, {"smoothed_xyz": op["smoothed_xyz"]})
    assert again["energy_wh"] == op["simulation"]["energy_wh"]


def test_long_segments_are_densified_and_the_given_points_kept() -> None:
    path = prepare_operator_path(TERRAIN, [[0.5, 0.5], [3.5, 0.5], [3.5, 3.5]], spacing_m=0.1)
    steps = np.hypot(*np.diff(path[:, :2], axis=0).T)
    assert steps.max() <= 0.1 + 1e-12
    for p in ([0.5, 0.5], [3.5, 0.5], [3.5, 3.5]):
        assert np.min(np.hypot(*(path[:, :2] - p).T)) < 1e-12
    assert len(path) == 61


@pytest.mark.parametrize(
    ("waypoints", "message"),
    [
        ([[1.0, 1.0]], "at least two distinct"),
        ([[1.0, 1.0], [1.0, 1.0]], "at least two distinct"),
        ([[1.0, 1.0], [9.0, 1.0]], "waypoint 1 .* outside the map"),
        ([[1.0, float("nan")], [2.0, 2.0]], "NaN"),
        ([1.0, 2.0, 3.0], "pairs"),
        ("nonsense", "pairs of numbers"),
    ],
)
def test_bad_waypoints_are_refused_with_a_sentence(waypoints: object, message: str) -> None:
    with pytest.raises(InputError, match=message):
        prepare_operator_path(TERRAIN, waypoints)


def test_a_path_over_nodata_is_refused() -> None:
    z = np.zeros((20, 20))
    z[8:12, 8:12] = np.nan
    terrain = make_terrain(z, 0.2, "npy")
    with pytest.raises(InputError, match="nodata"):
        prepare_operator_path(terrain, [[0.2, 1.9], [3.6, 1.9]])


def test_csv_with_and_without_header_and_geojson_in_map_coordinates() -> None:
    with_header = b"name,y_m,x_m\na,1.0,0.5\nb,2.0,1.5\n"
    assert read_waypoints(with_header, "p.csv", TERRAIN).tolist() == [[0.5, 1.0], [1.5, 2.0]]
    bare = b"0.5,1.0\n1.5,2.0\n"
    assert read_waypoints(bare, "p.csv", TERRAIN).tolist() == [[0.5, 1.0], [1.5, 2.0]]
    geo = make_terrain(
        np.zeros((10, 10)), 1.0, "npy", origin_m=(1000.0, 2000.0), crs_wkt="EPSG:32633"
    )
    doc = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "geometry": {"type": "Point", "coordinates": [0, 0]}},
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": [[1001, 2002], [1005, 2003]]},
            },
        ],
    }
    pts = read_waypoints(json.dumps(doc).encode(), "p.geojson", geo)
    assert pts.tolist() == [[1.0, 2.0], [5.0, 3.0]]


@pytest.mark.parametrize(
    ("data", "name", "message"),
    [
        (b"x_m,y_m\n1,a\n", "p.csv", "line 2"),
        (b"lat,lon\n1,2\n", "p.csv", "no x_m and y_m"),
        (b"", "p.csv", "empty"),
        (b"{not json", "p.geojson", "not valid JSON"),
        (b'{"type": "Polygon", "coordinates": []}', "p.geojson", "no LineString"),
        (b"\xff\xfe\x00", "p.csv", "UTF-8"),
        (b"1,2\n", "p.kml", "unsupported"),
    ],
)
def test_bad_path_files_are_refused(data: bytes, name: str, message: str) -> None:
    with pytest.raises(InputError, match=message):
        read_waypoints(data, name, TERRAIN)
