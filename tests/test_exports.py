"""Exports: trajectory CSV, waypoint lists and GeoJSON paths (roverpath.exports)."""

from __future__ import annotations

import csv
import io

import pytest

from roverpath.errors import InputError
from roverpath.exports import (
    paths_geojson,
    trajectory_csv,
    waypoints,
    waypoints_csv,
    with_map_columns,
)


def test_waypoint_headings_are_clockwise_from_grid_north() -> None:
    north = waypoints([[0, 0, 0], [0, 2, 0]], 0.06, spacing_m=0.5)
    east = waypoints([[0, 0, 0], [2, 0, 0]], 0.06, spacing_m=0.5)
    south_west = waypoints([[1, 1, 0], [0, 0, 0]], 0.06, spacing_m=0.5)
    assert {w["heading_deg"] for w in north} == {0.0}
    assert {w["heading_deg"] for w in east} == {90.0}
    assert {w["heading_deg"] for w in south_west} == {225.0}


def test_waypoints_are_evenly_spaced_with_both_ends_and_a_stop_at_the_goal() -> None:
    wps = waypoints([[0, 0, 1.0], [3, 0, 2.0], [3, 1, 2.0]], 0.06, spacing_m=0.5)
    assert wps[0]["x_m"] == 0 and (wps[-1]["x_m"], wps[-1]["y_m"]) == (3, 1)
    assert [w["distance_m"] for w in wps] == pytest.approx([0.5 * i for i in range(9)])
    assert wps[2]["z_m"] == pytest.approx(1.0 + 1.0 / 3.0, abs=1e-4)  # interpolated elevation
    assert [w["speed_m_s"] for w in wps[:-1]] == [0.06] * 8 and wps[-1]["speed_m_s"] == 0.0
    rows = list(csv.DictReader(io.StringIO(waypoints_csv(wps))))
    assert len(rows) == 9 and float(rows[4]["heading_deg"]) == 90.0


def test_trajectory_csv_has_a_column_per_quantity_and_a_row_per_sample() -> None:
    text = trajectory_csv({"t_s": [0.0, 0.1], "x_m": [1.0, 1.5], "note": [None, 2.0]})
    assert text.splitlines() == ["t_s,x_m,note", "0.0,1.0,", "0.1,1.5,2.0"]


def test_geojson_puts_the_paths_in_map_coordinates_of_the_dem_crs() -> None:
    paths = [
        {"label": "A", "smoothed_xyz": [[0, 0, 5], [1, 2, 6]], "simulation": {"energy_wh": 1.0}},
        {"label": "op", "source": "operator", "smoothed_xyz": [[0, 0, 5], [2, 0, 5]]},
    ]
    doc = paths_geojson(
        paths,
        crs_wkt="EPSG:32633",
        to_map=lambda x, y: (500.0 + x, 100.0 + y),
        recommended="A",
    )
    assert doc["type"] == "FeatureCollection"
    assert doc["crs"]["properties"]["name"] == "EPSG:32633"
    a, op = doc["features"]
    assert a["geometry"]["coordinates"] == [[500.0, 100.0, 5.0], [501.0, 102.0, 6.0]]
    assert a["properties"]["recommended"] is True and a["properties"]["energy_wh"] == 1.0
    assert op["properties"]["source"] == "operator" and op["properties"]["recommended"] is False


def test_geojson_is_refused_for_a_terrain_without_georeferencing() -> None:
    with pytest.raises(InputError, match="not georeferenced"):
        paths_geojson([], crs_wkt=None, to_map=lambda x, y: (x, y))


def test_waypoints_carry_map_coordinates_when_given_the_conversion() -> None:
    rows = waypoints(
        [[0, 0, 0], [0, 1, 0]], 0.06, spacing_m=0.5, to_map=lambda x, y: (500_000 + x, 10 + y)
    )
    assert [(r["x_map"], r["y_map"]) for r in rows] == [
        (500_000, 10),
        (500_000, 10.5),
        (500_000, 11),
    ]
    assert [(r["x_m"], r["y_m"]) for r in rows] == [(0, 0), (0, 0.5), (0, 1)]
    header = waypoints_csv(rows).splitlines()[0]
    assert header == "index,x_m,y_m,z_m,heading_deg,speed_m_s,distance_m,x_map,y_map"
    plain = waypoints([[0, 0, 0], [0, 1, 0]], 0.06, spacing_m=0.5)
    assert "x_map" not in plain[0] and "x_map" not in waypoints_csv(plain)


def test_map_columns_follow_y_m_and_shift_by_the_conversion() -> None:
    columns = {
        "t_s": [0.0, 0.1, 0.2],
        "x_m": [1.0, 1.5, None],
        "y_m": [2.0, 2.5, None],
        "z_m": [0, 0, 0],
    }
    out = with_map_columns(columns, lambda x, y: (x + 500000.0, y + 4000000.0))
    assert list(out) == ["t_s", "x_m", "y_m", "x_map", "y_map", "z_m"]
    assert out["x_map"] == [500001.0, 500001.5, None]  # a missing sample stays missing
    assert out["y_map"] == [4000002.0, 4000002.5, None]
    assert with_map_columns(columns, None) == columns  # no map frame: unchanged
