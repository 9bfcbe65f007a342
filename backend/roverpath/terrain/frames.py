"""Points between the DEM frame, the map frame and longitude/latitude, given a :class:`Terrain`.

The only place the backend converts between these frames (docs/architecture.md, "Frames"):

* DEM frame — metres, origin at the centre of the lower-left cell, x east, y north.
* map frame — the DEM's own coordinate reference system (``Terrain.crs_wkt``): a terrain is
  always held north-up, so ``x_map = origin_m.x + x`` and ``y_map = origin_m.y + y``.
* lon/lat — degrees in the geographic CRS of the DEM's body, the projected CRS's own
  ``geodetic_crs`` (WGS 84 for a UTM DEM, the IAU Mars sphere for a Mars equirectangular one),
  longitude first.

A terrain without a CRS has a DEM frame only: map and lon/lat conversions refuse it.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError, ProjError

from roverpath.errors import InputError
from roverpath.terrain.model import Terrain


def require_crs(terrain: Terrain, field: str | None = None) -> str:
    """The terrain's CRS as WKT; InputError naming ``field`` when it has none."""
    if not terrain.crs_wkt:
        raise InputError(
            "this terrain is not georeferenced (its DEM has no coordinate reference system), "
            "so it has no map or longitude/latitude frame; give the points in the DEM frame "
            "(start_m, goal_m: metres from the centre of the lower-left cell).",
            field=field,
        )
    return terrain.crs_wkt


def map_xy_of_dem(terrain: Terrain, x_m: float, y_m: float) -> tuple[float, float]:
    """Map-frame (x, y) of a DEM-frame point."""
    return map_xy_of_dem_origin(terrain.origin_m, x_m, y_m)


def map_xy_of_dem_origin(
    origin_m: tuple[float, float], x_m: float, y_m: float
) -> tuple[float, float]:
    """Map-frame (x, y) of a DEM-frame point, given only the grid's ``origin_m`` (the map-frame
    centre of its lower-left cell, as a stored terrain record holds it): what a caller uses
    that has the record and not the elevation grid."""
    return (float(origin_m[0]) + float(x_m), float(origin_m[1]) + float(y_m))


def dem_xy_of_map(terrain: Terrain, x_map: float, y_map: float) -> tuple[float, float]:
    """DEM-frame (x, y) in metres of a map-frame point."""
    ox, oy = terrain.origin_m
    return (float(x_map) - ox, float(y_map) - oy)


def map_path(terrain: Terrain, path_xyz_m: ArrayLike) -> NDArray[np.float64]:
    """A DEM-frame path ``[[x, y, z], …]`` in the map frame (z, the elevation, unchanged)."""
    p = np.array(path_xyz_m, dtype=np.float64, ndmin=2)
    if p.size == 0:
        return p.reshape(0, 3)
    p[:, 0] += terrain.origin_m[0]
    p[:, 1] += terrain.origin_m[1]
    return p


def dem_path(terrain: Terrain, path_map: ArrayLike) -> NDArray[np.float64]:
    """A map-frame path ``[[x, y(, z)], …]`` in the DEM frame (:func:`map_path` undone)."""
    p = np.array(path_map, dtype=np.float64, ndmin=2)
    if p.size == 0:
        return p
    p[:, 0] -= terrain.origin_m[0]
    p[:, 1] -= terrain.origin_m[1]
    return p


def geo_transform(terrain: Terrain) -> tuple[float, float, float, float, float, float]:
    """The north-up grid's affine in GDAL order: (x of the upper-left corner, cell width, 0,
    y of the upper-left corner, 0, −cell height), map-frame metres."""
    d = terrain.resolution_m
    x0, y0 = terrain.origin_m
    return (x0 - 0.5 * d, d, 0.0, y0 + (terrain.rows - 1) * d + 0.5 * d, 0.0, -d)


@lru_cache(maxsize=32)
def _transformers(crs_wkt: str) -> tuple[Transformer, Transformer]:
    """(lon/lat → map, map → lon/lat) for a projected CRS, longitude first both ways."""
    projected = CRS.from_wkt(crs_wkt)
    geographic = projected.geodetic_crs
    if geographic is None:
        raise CRSError("the CRS has no geodetic CRS")
    forward = Transformer.from_crs(geographic, projected, always_xy=True)
    inverse = Transformer.from_crs(projected, geographic, always_xy=True)
    return forward, inverse


def geographic_crs(terrain: Terrain, field: str | None = None) -> CRS:
    """The geographic CRS of the DEM's body (its projected CRS's ``geodetic_crs``)."""
    crs = CRS.from_wkt(require_crs(terrain, field)).geodetic_crs
    if crs is None:
        raise InputError("the DEM's coordinate reference system names no body.", field=field)
    return crs


def map_xy_of_lonlat(
    terrain: Terrain, lon_deg: float, lat_deg: float, field: str | None = None
) -> tuple[float, float]:
    """Map-frame (x, y) of a longitude/latitude in degrees on the DEM's body."""
    wkt = require_crs(terrain, field)
    lon, lat = float(lon_deg), float(lat_deg)
    if not (math.isfinite(lon) and math.isfinite(lat) and -90.0 <= lat <= 90.0):
        raise InputError(
            f"({lon_deg!r}, {lat_deg!r}) is not a longitude, latitude in degrees (latitude "
            "in −90…90).",
            field=field,
        )
    try:
        x, y = _transformers(wkt)[0].transform(lon, lat, errcheck=True)
    except (CRSError, ProjError):
        x = y = math.nan
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InputError(
            f"the point lon {lon:g}°, lat {lat:g}° cannot be projected into the DEM's "
            "coordinate reference system.",
            field=field,
        )
    return (float(x), float(y))


def lonlat_of_map_xy(
    terrain: Terrain, x_map: float, y_map: float, field: str | None = None
) -> tuple[float, float]:
    """(longitude, latitude) in degrees of a map-frame point."""
    wkt = require_crs(terrain, field)
    lon, lat = _transformers(wkt)[1].transform(float(x_map), float(y_map), errcheck=True)
    return (float(lon), float(lat))


def dem_xy_of_lonlat(
    terrain: Terrain, lon_deg: float, lat_deg: float, field: str | None = None
) -> tuple[float, float]:
    """DEM-frame (x, y) in metres of a longitude/latitude in degrees."""
    return dem_xy_of_map(terrain, *map_xy_of_lonlat(terrain, lon_deg, lat_deg, field))


def lonlat_of_dem_xy(
    terrain: Terrain, x_m: float, y_m: float, field: str | None = None
) -> tuple[float, float]:
    """(longitude, latitude) in degrees of a DEM-frame point."""
    return lonlat_of_map_xy(terrain, *map_xy_of_dem(terrain, x_m, y_m), field)


def window_origin_m(
    origin_m: tuple[float, float], resolution_m: float, rows: int, last_row: int, first_col: int
) -> tuple[float, float]:
    """Map-frame (x, y) of the centre of cell ``[last_row, first_col]`` of a north-up grid of
    ``rows`` rows whose lower-left cell centre is at ``origin_m``: the ``origin_m`` of a window
    of that grid whose lower-left cell that is (DEM-frame x = col·d, y = (rows − 1 − row)·d)."""
    d = float(resolution_m)
    return (
        float(origin_m[0]) + first_col * d,
        float(origin_m[1]) + (rows - 1 - last_row) * d,
    )
