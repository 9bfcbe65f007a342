"""Reading part of a raster: ``bbox`` and ``resample_m`` (roverpath.terrain.window, io).

GDAL's windowed, average-resampled read is held to the readable numpy reference
(:func:`area_average`) and to a plain slice of the whole read; map coordinates survive the
window exactly on a far-from-origin UTM GeoTIFF; every refusal is one sentence."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import rasterio
from rasterio.crs import CRS
from rasterio.transform import from_origin

from roverpath.errors import InputError, TerrainTooLargeError
from roverpath.terrain import read_dem
from roverpath.terrain.frames import geo_transform, map_xy_of_dem
from roverpath.terrain.window import ReadWindow, area_average, parse_bbox, plan_window

X0, Y0 = 500_000.0, 4_000_000.0  # west and south edges of the UTM test raster
D = 2.0
ROWS, COLS = 60, 80


def _holed(rows: int = ROWS, cols: int = COLS) -> np.ndarray:
    z = np.random.default_rng(3).normal(10.0, 2.0, size=(rows, cols)).astype(np.float32)
    z[4:12, 6:20] = np.nan  # a hole larger than a coarse cell: some coarse cells have none
    z[rows // 2, cols // 2] = np.nan
    z[::7, 3] = np.nan
    return z


def _geotiff(path: Path, z: np.ndarray, *, south_up: bool = False, crs: bool = True) -> Path:
    rows, cols = z.shape
    transform = from_origin(X0, Y0 + rows * D, D, D)
    data = z
    if south_up:  # row 0 the southern edge, positive y pixel size
        transform = rasterio.Affine(D, 0.0, X0, 0.0, D, Y0)
        data = z[::-1]
    profile = {
        "driver": "GTiff",
        "width": cols,
        "height": rows,
        "count": 1,
        "dtype": "float32",
        "nodata": float("nan"),
        "transform": transform,
    }
    if crs:
        profile["crs"] = CRS.from_epsg(32633)
    with rasterio.open(path, "w", **profile) as dataset:
        dataset.write(data, 1)
    return path


@pytest.fixture()
def utm(tmp_path: Path) -> Path:
    return _geotiff(tmp_path / "utm.tif", _holed())


def test_whole_read_says_no_window(utm: Path) -> None:
    terrain = read_dem(utm)
    assert terrain.summary()["source"] is None
    assert terrain.origin_m == (X0 + 1.0, Y0 + 1.0)


def test_bbox_reads_the_cells_whose_centres_lie_in_it_and_keeps_map_coordinates(
    utm: Path,
) -> None:
    whole = read_dem(utm)
    bbox = (X0 + 10.0, Y0 + 20.0, X0 + 40.0, Y0 + 60.0)  # edges between centres
    part = read_dem(utm, bbox=bbox)
    # x centres X0+1, X0+3, ...: 11..39 → 15 columns; y centres 21..59 → 20 rows
    assert part.shape == (20, 15)
    source = part.metadata["source"]
    assert source == part.summary()["source"]
    row0, col0, rows, cols = source["window_rc"]
    assert (rows, cols) == part.shape and source["source_shape"] == [ROWS, COLS]
    assert source["bbox"] == list(bbox) and source["bbox_frame"] == "map"
    assert source["resample_m"] is None and source["source_resolution_m"] == D
    np.testing.assert_array_equal(
        part.elevation_m, whole.elevation_m[row0 : row0 + rows, col0 : col0 + cols]
    )
    assert part.crs_wkt == whole.crs_wkt
    # every cell keeps its map coordinates, exactly (cell sizes and origins exact in binary)
    for r, c in [(0, 0), (rows - 1, cols - 1), (7, 3)]:
        x, y = part.node_xy_m(r, c)
        wx, wy = whole.node_xy_m(row0 + r, col0 + c)
        assert map_xy_of_dem(part, x, y) == map_xy_of_dem(whole, wx, wy)
    assert geo_transform(part) == (X0 + 10.0, D, 0.0, Y0 + 60.0, 0.0, -D)


def test_resample_equals_the_numpy_reference_on_a_raster_with_holes(utm: Path) -> None:
    whole = read_dem(utm)
    bbox = (X0 + 4.0, Y0 + 6.0, X0 + 150.0, Y0 + 110.0)
    part = read_dem(utm, bbox=bbox, resample_m=5.0)  # factor 2.5: fine cells cut by edges
    row0, col0, rows, cols = part.metadata["source"]["window_rc"]
    plan = plan_window(ROWS, COLS, D, ReadWindow(bbox, 5.0), bbox_origin_m=whole.origin_m)
    reference = area_average(whole.elevation_m[row0 : row0 + rows, col0 : col0 + cols], plan)
    assert part.shape == reference.shape == (plan.out_rows, plan.out_cols)
    assert part.resolution_m == 5.0
    np.testing.assert_array_equal(np.isnan(part.elevation_m), np.isnan(reference))
    assert np.isnan(part.elevation_m).any(), "the test's hole should leave a coarse cell empty"
    np.testing.assert_allclose(part.elevation_m, reference, rtol=1e-6, equal_nan=True)
    # the coarse grid tiles the window from its north-west corner
    west, north = X0 + (col0 * D), Y0 + (ROWS - row0) * D
    assert geo_transform(part)[:4] == (west, 5.0, 0.0, north)


def test_reference_is_the_plain_mean_of_whole_blocks() -> None:
    z = np.arange(81.0).reshape(9, 9)
    z[0, 0] = np.nan
    z[6:9, 6:9] = np.nan
    plan = plan_window(9, 9, 1.0, ReadWindow(None, 3.0))
    out = area_average(z, plan)
    assert out.shape == (3, 3)
    assert out[0, 0] == pytest.approx(np.nanmean(z[0:3, 0:3]))
    assert out[2, 0] == pytest.approx(z[6:9, 0:3].mean())
    assert np.isnan(out[2, 2])


def test_a_south_up_file_windows_like_its_north_up_twin(tmp_path: Path) -> None:
    z = _holed()
    north = _geotiff(tmp_path / "north.tif", z)
    south = _geotiff(tmp_path / "south.tif", z, south_up=True)
    bbox = (X0 + 4.0, Y0 + 6.0, X0 + 150.0, Y0 + 110.0)
    for resample in (None, 5.0):
        a = read_dem(north, bbox=bbox, resample_m=resample)
        b = read_dem(south, bbox=bbox, resample_m=resample)
        assert a.origin_m == b.origin_m and a.resolution_m == b.resolution_m
        np.testing.assert_allclose(a.elevation_m, b.elevation_m, rtol=1e-6, equal_nan=True)


def test_formats_read_whole_are_windowed_the_same_as_geotiff(tmp_path: Path) -> None:
    """.npy (a memory map) and CSV are cut and averaged after the read, by the reference; a
    DEM without a CRS takes its bbox in the DEM frame of the whole file."""
    z = _holed(30, 40)
    tif = _geotiff(tmp_path / "plain.tif", z, crs=False)
    npy = tmp_path / "plain.npy"
    np.save(npy, z)
    csv = tmp_path / "plain.csv"
    csv.write_text("\n".join(",".join("" if v != v else repr(float(v)) for v in r) for r in z))
    bbox = (3.0, 5.0, 61.0, 50.0)  # DEM frame: metres from the lower-left cell centre
    for resample in (None, 5.0):
        base = read_dem(tif, bbox=bbox, resample_m=resample)
        assert base.metadata["source"]["bbox_frame"] == "dem"
        for path in (npy, csv):
            other = read_dem(path, resolution_m=D, bbox=bbox, resample_m=resample)
            assert other.metadata["source"] == base.metadata["source"]
            assert other.shape == base.shape and other.resolution_m == base.resolution_m
            np.testing.assert_allclose(
                other.elevation_m, base.elevation_m, rtol=1e-6, equal_nan=True
            )


def test_a_window_of_a_file_over_max_cells_is_read(utm: Path) -> None:
    with pytest.raises(TerrainTooLargeError):
        read_dem(utm, max_cells=1000)
    part = read_dem(utm, max_cells=1000, resample_m=8.0)  # 15 × 20 cells
    assert part.shape == (15, 20)
    with pytest.raises(TerrainTooLargeError):
        read_dem(utm, max_cells=100, resample_m=8.0)


@pytest.mark.parametrize(
    ("bbox", "resample_m", "field", "words"),
    [
        ((X0 - 50.0, Y0, X0 + 10.0, Y0 + 10.0), None, "bbox", "not inside the raster"),
        ((X0 + 1e6, Y0, X0 + 2e6, Y0 + 10.0), None, "bbox", "not inside the raster"),
        ((X0 + 10.0, Y0 + 10.0, X0 + 13.0, Y0 + 30.0), None, "bbox", "at least 3×3"),
        ((X0 + 20.0, Y0, X0 + 10.0, Y0 + 10.0), None, "bbox", "empty or inverted"),
        ((X0, Y0, X0, Y0 + 10.0), None, "bbox", "empty or inverted"),
        ((X0, Y0, float("inf"), Y0 + 10.0), None, "bbox", "finite"),
        ((X0, Y0, float("nan"), Y0 + 10.0), None, "bbox", "finite"),
        (None, 1.0, "resample_m", "finer than the file's cells"),
        (None, 50.0, "resample_m", "at least 3×3"),
        (None, float("nan"), "resample_m", "positive, finite"),
        (None, -2.0, "resample_m", "positive, finite"),
    ],
)
def test_refusals_are_one_sentence_naming_the_field(
    utm: Path,
    bbox: tuple[float, float, float, float] | None,
    resample_m: float | None,
    field: str,
    words: str,
) -> None:
    with pytest.raises(InputError) as refused:
        read_dem(utm, bbox=bbox, resample_m=resample_m)
    message = str(refused.value)
    assert refused.value.field == field
    assert words in message and message.endswith(".") and message.count(". ") == 0, message


def test_a_window_without_a_cell_size_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "z.npy"
    np.save(path, np.zeros((10, 10)))
    with pytest.raises(InputError, match="give resolution_m"):
        read_dem(path, bbox=(0.0, 0.0, 5.0, 5.0))


@pytest.mark.parametrize(
    ("text", "expected"),
    [("-10,-10,10,10", (-10.0, -10.0, 10.0, 10.0)), (" 1, 2 ,3,4e1", (1.0, 2.0, 3.0, 40.0))],
)
def test_parse_bbox(text: str, expected: tuple[float, ...]) -> None:
    assert parse_bbox(text) == expected


@pytest.mark.parametrize("text", ["1,2,3", "a,b,c,d", "1,2,3,4,5", "", "1,2,nan,4"])
def test_parse_bbox_refuses(text: str) -> None:
    with pytest.raises(InputError) as refused:
        parse_bbox(text)
    assert refused.value.field == "bbox"
