"""Exports of a finished plan for other tools: trajectory CSV, GeoJSON paths, waypoint lists.

* :func:`trajectory_csv` — one run's time series, a column per quantity (the names of
  :data:`roverpath.dynamics.kernel.SERIES_COLUMNS`, SI units, angles in degrees); on a
  georeferenced DEM :func:`with_map_columns` adds ``x_map``/``y_map`` after ``y_m``.
* :func:`paths_geojson` — every candidate (and operator path) as a GeoJSON LineString Feature
  with its figures as properties. Coordinates are the DEM's *map* coordinates (the DEM frame
  shifted by the terrain's origin; the caller passes the conversion), in the DEM's own
  coordinate reference system, named in a ``crs`` member. RFC 7946 allows only WGS 84
  longitude/latitude, which does not exist on the Moon or Mars; planetary GIS tools (QGIS,
  GDAL's GeoJSON driver) read the ``crs`` member of the 2008 GeoJSON specification, so it is
  kept. Only georeferenced terrains are exported this way (a DEM without a CRS has no map to put
  the paths on).
* :func:`waypoints` / :func:`waypoints_csv` — the reference path thinned to a waypoint every
  ``spacing_m`` with, for each, the heading to drive (degrees clockwise from grid north, the
  convention of rover operations) and the commanded speed; on a georeferenced DEM also
  ``x_map``/``y_map``, the waypoint in the DEM's CRS (the caller passes the conversion,
  :func:`roverpath.terrain.frames.map_xy_of_dem` for its terrain).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from roverpath.errors import InputError

WAYPOINT_COLUMNS = ("index", "x_m", "y_m", "z_m", "heading_deg", "speed_m_s", "distance_m")
#: the waypoint's map-frame columns, on a georeferenced DEM
WAYPOINT_MAP_COLUMNS = ("x_map", "y_map")

#: DEM-frame (x, y) in metres → map-frame (x, y)
ToMap = Callable[[float, float], tuple[float, float]]


def trajectory_csv(columns: Mapping[str, Sequence[float | None]]) -> str:
    """The time series as CSV text: a header of column names, a row per sample."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    names = list(columns)
    writer.writerow(names)
    length = max((len(v) for v in columns.values()), default=0)
    for i in range(length):
        writer.writerow(
            ["" if i >= len(columns[n]) or (v := columns[n][i]) is None else v for n in names]
        )
    return out.getvalue()


def with_map_columns(
    columns: Mapping[str, Sequence[float | None]], to_map: ToMap | None
) -> dict[str, list[float | None]]:
    """The time series with ``x_map``/``y_map`` (the rover's position in the DEM's CRS) right
    after ``y_m``, when there is a map frame (``to_map``); unchanged columns otherwise."""
    out = {name: list(values) for name, values in columns.items()}
    if to_map is None or "x_m" not in out or "y_m" not in out:
        return out
    x_map: list[float | None] = []
    y_map: list[float | None] = []
    for x, y in zip(out["x_m"], out["y_m"], strict=True):
        if x is None or y is None:
            x_map.append(None)
            y_map.append(None)
            continue
        mx, my = to_map(float(x), float(y))
        x_map.append(round(mx, 4))
        y_map.append(round(my, 4))
    ordered: dict[str, list[float | None]] = {}
    for name, values in out.items():
        ordered[name] = values
        if name == "y_m":
            ordered["x_map"], ordered["y_map"] = x_map, y_map
    return ordered


def waypoints(
    path_xyz_m: Sequence[Sequence[float]],
    speed_m_s: float,
    spacing_m: float = 0.5,
    to_map: ToMap | None = None,
) -> list[dict[str, float]]:
    """Waypoints every ``spacing_m`` of horizontal arc length along the path (start and goal
    always kept; the goal carries the heading of the last leg and speed 0); with ``to_map``,
    each also has ``x_map``/``y_map``."""
    if not (math.isfinite(spacing_m) and spacing_m > 0):
        raise InputError(f"spacing_m must be positive, got {spacing_m!r}.", field="spacing_m")
    p = np.asarray(path_xyz_m, dtype=np.float64)
    if p.ndim != 2 or len(p) < 2 or p.shape[1] < 2:
        raise InputError("a path needs at least two points to give waypoints.", field="path")
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    seg = np.hypot(*np.diff(p[:, :2], axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(s[-1])
    count = max(1, math.ceil(total / spacing_m - 1e-9))
    s_new = np.linspace(0.0, total, count + 1)
    xyz = np.column_stack([np.interp(s_new, s, p[:, j]) for j in range(3)])
    out = []
    for i in range(len(xyz)):
        a, b = (xyz[i], xyz[i + 1]) if i + 1 < len(xyz) else (xyz[i - 1], xyz[i])
        # heading: clockwise from grid north (+y), 0–360°
        heading = math.degrees(math.atan2(b[0] - a[0], b[1] - a[1])) % 360.0
        out.append(
            {
                "index": i,
                "x_m": round(float(xyz[i, 0]), 4),
                "y_m": round(float(xyz[i, 1]), 4),
                "z_m": round(float(xyz[i, 2]), 4),
                "heading_deg": round(heading, 3),
                "speed_m_s": 0.0 if i == len(xyz) - 1 else float(speed_m_s),
                "distance_m": round(float(s_new[i]), 4),
            }
        )
        if to_map is not None:
            x_map, y_map = to_map(float(xyz[i, 0]), float(xyz[i, 1]))
            out[-1].update({"x_map": round(x_map, 4), "y_map": round(y_map, 4)})
    return out


def waypoints_csv(rows: Sequence[Mapping[str, float]]) -> str:
    out = io.StringIO()
    columns = list(WAYPOINT_COLUMNS)
    if rows and "x_map" in rows[0]:
        columns += WAYPOINT_MAP_COLUMNS
    writer = csv.DictWriter(out, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return out.getvalue()


_FEATURE_FIELDS = (
    "status",
    "energy_wh",
    "elapsed_s",
    "mean_power_w",
    "max_roll_deg",
    "max_pitch_deg",
    "max_slip_ratio",
    "max_slip_angle_deg",
)


def paths_geojson(
    paths: Sequence[Mapping[str, Any]],
    *,
    crs_wkt: str | None,
    to_map: ToMap,
    recommended: str | None = None,
    name: str = "roverpath paths",
) -> dict[str, Any]:
    """A FeatureCollection of the paths (each ``{"label", "path_xyz" | "smoothed_xyz",
    "length_m"?, "simulation"?, "source"?}``) in the DEM's map coordinates (``to_map``: the
    terrain's :func:`roverpath.terrain.frames.map_xy_of_dem`)."""
    if not crs_wkt:
        raise InputError(
            "this terrain is not georeferenced (its DEM has no coordinate reference system), "
            "so its paths cannot be placed on a map; use the waypoint or trajectory CSV "
            "exports, which are in the DEM frame.",
            field="terrain",
        )
    features = []
    for path in paths:
        xyz = path.get("smoothed_xyz") or path.get("path_xyz") or []
        coords = [
            [*(round(v, 4) for v in to_map(float(x), float(y))), round(z, 4)] for x, y, z in xyz
        ]
        sim = path.get("simulation") or {}
        props: dict[str, Any] = {
            "label": path.get("label"),
            "source": path.get("source", "planner"),
            "recommended": path.get("label") == recommended,
            "length_m": path.get("length_m"),
        }
        props.update({k: sim.get(k) for k in _FEATURE_FIELDS if k in sim})
        features.append(
            {
                "type": "Feature",
                "id": path.get("label"),
                "geometry": {"type": "LineString", "coordinates": coords},
                "properties": props,
            }
        )
    return {
        "type": "FeatureCollection",
        "name": name,
        "crs": {"type": "name", "properties": {"name": crs_wkt}},
        "features": features,
    }
