"""The soil-class layer (roverpath.terrain.soil_map): validation, readers, painted regions."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
import rasterio
from numpy.typing import NDArray
from PIL import Image
from rasterio.transform import Affine

from roverpath.errors import InputError, TerrainFormatError, TerrainTooLargeError
from roverpath.terrain import soil_map as soil_map_module
from roverpath.terrain.model import Terrain, make_terrain
from roverpath.terrain.soil_map import (
    SoilMap,
    cells_inside_polygon,
    make_soil_map,
    parse_legend,
    read_soil_classes_bytes,
    read_soil_map,
    soil_grid,
    soil_map_from_regions,
    uniform_soil_map,
)

ROWS, COLS, CELL = 6, 7, 0.5
LEGEND = {0: "lete-sand", 1: "dry-sand", 3: "lunar-regolith-simulant"}


@pytest.fixture
def terrain() -> Terrain:
    return make_terrain(np.zeros((ROWS, COLS)), CELL, "synthetic")


def classes() -> NDArray[np.uint8]:
    """Class 0 in the south, 1 in the north half, a 3 in the north-east corner (row 0)."""
    c = np.zeros((ROWS, COLS), dtype=np.uint8)
    c[: ROWS // 2] = 1
    c[0, COLS - 1] = 3
    return c


def test_soil_map_keeps_classes_read_only_with_the_dem_row_convention(terrain: Terrain) -> None:
    m = make_soil_map(classes(), LEGEND, terrain)
    assert m.classes.dtype == np.uint8 and not m.classes.flags.writeable
    # row 0 is the northern edge: the north-east corner cell [0, 6] sits at (3.0, 2.5) m
    assert m.class_at_xy(3.0, 2.5) == 3
    assert m.soil_name_at_xy(3.0, 2.5) == "lunar-regolith-simulant"
    assert m.class_at_xy(0.0, 0.0) == 0  # south-west
    assert m.class_at_xy(0.0, 2.5) == 1
    # nearest cell, clamped beyond the edges
    assert m.class_at_xy(0.0, 1.26) == 1 and m.class_at_xy(0.0, 1.24) == 0
    assert m.class_at_xy(99.0, 99.0) == 3 and m.class_at_xy(-5.0, -5.0) == 0
    assert m.soil_at_xy(0.0, 0.0).name == "lete-sand"


def test_to_dict_gives_legend_and_counts_and_the_classes_only_when_asked(
    terrain: Terrain,
) -> None:
    m = make_soil_map(classes(), LEGEND, terrain)
    d = json.loads(json.dumps(m.to_dict()))
    assert d["legend"] == {"0": "lete-sand", "1": "dry-sand", "3": "lunar-regolith-simulant"}
    assert d["class_counts"] == {"0": 21, "1": 20, "3": 1}
    assert d["soil_fractions"]["lete-sand"] == pytest.approx(0.5)
    assert "classes" not in d
    full = m.to_dict(include_classes=True)
    assert np.array_equal(np.array(full["classes"]), classes())


def test_float_rasters_of_whole_numbers_and_string_legend_keys_are_accepted(
    terrain: Terrain,
) -> None:
    m = make_soil_map(classes().astype(np.float64), {str(k): v for k, v in LEGEND.items()}, terrain)
    assert m.legend == LEGEND
    assert np.array_equal(m.classes, classes())


@pytest.mark.parametrize(
    ("grid", "legend", "match"),
    [
        (np.zeros((ROWS, COLS + 1)), LEGEND, r"6×8 cells but the DEM is 6×7"),
        (np.zeros((ROWS, COLS, 2)), LEGEND, "2-D grid"),
        (np.full((ROWS, COLS), 0.5), LEGEND, r"cell \[0, 0\] holds 0.5; class ids are whole"),
        (np.full((ROWS, COLS), np.nan), LEGEND, r"cell \[0, 0\] has no class"),
        (np.full((ROWS, COLS), -1), LEGEND, "class ids run from 0 to 255"),
        (np.full((ROWS, COLS), 256), LEGEND, "class ids run from 0 to 255"),
        (np.full((ROWS, COLS), "a"), LEGEND, "integer class ids"),
        (np.full((ROWS, COLS), 2), LEGEND, r"class\(es\) 2 have no legend entry"),
        (np.zeros((ROWS, COLS)), {}, "needs a legend"),
        (np.zeros((ROWS, COLS)), {0: "mud"}, "'mud', which is not a soil preset"),
        (np.zeros((ROWS, COLS)), {-1: "dry-sand"}, "not a class id"),
        (np.zeros((ROWS, COLS)), {"x": "dry-sand"}, "not a class id"),
        (np.zeros((ROWS, COLS)), {0: 7}, "names the soil 7"),
    ],
)
def test_bad_soil_map_is_an_input_error_naming_the_problem(
    terrain: Terrain, grid: object, legend: dict[object, object], match: str
) -> None:
    with pytest.raises(InputError, match=match):
        make_soil_map(grid, legend, terrain)  # type: ignore[arg-type]


def test_parse_legend_reads_the_cli_form_and_refuses_malformed_items() -> None:
    assert parse_legend("0=lete-sand, 1=dry-sand") == {0: "lete-sand", 1: "dry-sand"}
    with pytest.raises(InputError, match="not CLASS=SOIL"):
        parse_legend("0:lete-sand")
    with pytest.raises(InputError, match="twice"):
        parse_legend("0=lete-sand,0=dry-sand")
    with pytest.raises(InputError, match="needs a legend"):
        parse_legend(" , ")


def test_uniform_soil_map_is_one_class_everywhere(terrain: Terrain) -> None:
    m = uniform_soil_map(terrain, "dry-sand")
    assert m.is_uniform and m.soils_in_use == ("dry-sand",)
    assert m.class_counts == {0: ROWS * COLS}
    with pytest.raises(InputError, match="not a soil preset"):
        uniform_soil_map(terrain, "mud")


def test_two_classes_of_one_preset_count_as_uniform_but_keep_their_rows(
    terrain: Terrain,
) -> None:
    m = make_soil_map(classes() % 2, {0: "dry-sand", 1: "dry-sand"}, terrain)
    assert m.is_uniform
    rows, names = m.table()
    assert names == ("dry-sand", "dry-sand") and set(np.unique(rows)) == {0, 1}


# --- readers -------------------------------------------------------------------------------------
def _write_tif(path: Path, data: NDArray[np.generic], cell: float = CELL) -> None:
    transform = Affine(cell, 0.0, -0.5 * cell, 0.0, -cell, (ROWS - 0.5) * cell)
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        height=data.shape[0],
        width=data.shape[1],
        count=1,
        dtype=data.dtype,
        transform=transform,
    ) as ds:
        ds.write(data, 1)


def _png_bytes(data: NDArray[np.uint8]) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(data, mode="L").save(buffer, format="PNG")
    return buffer.getvalue()


def test_read_soil_map_from_npy_tif_csv_and_png(terrain: Terrain, tmp_path: Path) -> None:
    c = classes()
    np.save(tmp_path / "soil.npy", c)
    _write_tif(tmp_path / "soil.tif", c)
    (tmp_path / "soil.csv").write_text("\n".join(",".join(map(str, row)) for row in c) + "\n")
    (tmp_path / "soil.png").write_bytes(_png_bytes(c))
    for name in ("soil.npy", "soil.tif", "soil.csv", "soil.png"):
        m = read_soil_map(tmp_path / name, None, terrain, LEGEND)
        assert np.array_equal(m.classes, c), name
        upload = read_soil_map((tmp_path / name).read_bytes(), name, terrain, LEGEND)
        assert np.array_equal(upload.classes, c), name


def test_read_soil_map_refuses_a_raster_larger_than_the_dem_before_reading_it(
    terrain: Terrain, tmp_path: Path
) -> None:
    np.save(tmp_path / "big.npy", np.zeros((ROWS + 1, COLS + 1), dtype=np.uint8))
    with pytest.raises(TerrainTooLargeError, match="more cells than the DEM"):
        read_soil_map(tmp_path / "big.npy", None, terrain, LEGEND)


def test_read_soil_map_refuses_a_smaller_raster_naming_both_shapes(
    terrain: Terrain, tmp_path: Path
) -> None:
    np.save(tmp_path / "small.npy", np.zeros((ROWS, COLS - 1), dtype=np.uint8))
    with pytest.raises(InputError, match=r"6×6 cells but the DEM is 6×7"):
        read_soil_map(tmp_path / "small.npy", None, terrain, LEGEND)


def test_read_soil_map_refuses_a_geotiff_with_other_cells(terrain: Terrain, tmp_path: Path) -> None:
    _write_tif(tmp_path / "coarse.tif", classes(), cell=2 * CELL)
    with pytest.raises(InputError, match=r"cells of 1 map units but the DEM's are 0\.5 m"):
        read_soil_map(tmp_path / "coarse.tif", None, terrain, LEGEND)


@pytest.mark.parametrize(
    ("data", "name", "error", "match"),
    [
        (b"", "soil.npy", TerrainFormatError, "empty"),
        (b"not a raster at all \x00\x01", "soil.bin", TerrainFormatError, "soil"),
        (b"ncols 7\nnrows 6\ncellsize 0.5\n" + b"0 " * 42, "soil.asc", TerrainFormatError, "esri"),
        (b"0,1\n0,1,1\n", "soil.csv", TerrainFormatError, "same number of cells"),
    ],
)
def test_read_soil_map_refuses_unreadable_or_unsupported_files(
    terrain: Terrain, data: bytes, name: str, error: type[Exception], match: str
) -> None:
    with pytest.raises(error, match=match):
        read_soil_map(data, name, terrain, LEGEND)


def test_read_soil_map_messages_speak_of_the_soil_map_not_a_dem(
    terrain: Terrain, tmp_path: Path
) -> None:
    np.save(tmp_path / "tiny.npy", np.zeros((2, 2), dtype=np.uint8))
    with pytest.raises(InputError, match="the soil map is 2×2 cells") as info:
        read_soil_map(tmp_path / "tiny.npy", None, terrain, LEGEND)
    assert "DEM" not in str(info.value)
    with pytest.raises(InputError, match="there is no soil map file"):
        read_soil_map(tmp_path / "missing.npy", None, terrain, LEGEND)


def test_read_soil_map_refuses_a_bad_legend_before_reading(
    terrain: Terrain, tmp_path: Path
) -> None:
    with pytest.raises(InputError, match="not a soil preset"):
        read_soil_map(tmp_path / "missing.npy", None, terrain, {0: "mud"})


def test_read_soil_map_refuses_an_rgb_png(terrain: Terrain) -> None:
    buffer = io.BytesIO()
    Image.fromarray(np.zeros((ROWS, COLS, 3), dtype=np.uint8), mode="RGB").save(buffer, "PNG")
    with pytest.raises(InputError, match="RGB"):
        read_soil_map(buffer.getvalue(), "soil.png", terrain, LEGEND)


# --- painted regions -----------------------------------------------------------------------------
def test_regions_paint_cell_centres_inside_later_over_earlier(terrain: Terrain) -> None:
    # a square over x 0.9–2.1, y 0.4–1.6 (cells x 1.0, 1.5, 2.0; y 0.5, 1.0, 1.5), then a
    # triangle over part of it
    square = [[0.9, 0.4], [2.1, 0.4], [2.1, 1.6], [0.9, 1.6]]
    triangle = [[0.9, 0.4], [2.1, 0.4], [0.9, 1.7]]
    m = soil_map_from_regions(
        terrain,
        "lunar-regolith-simulant",
        [{"polygon_m": square, "soil": "lete-sand"}, {"polygon_m": triangle, "soil": "dry-sand"}],
    )
    assert m.legend == {0: "lunar-regolith-simulant", 1: "lete-sand", 2: "dry-sand"}
    assert m.class_counts == {0: ROWS * COLS - 9, 1: 3, 2: 6}
    assert m.soil_name_at_xy(2.0, 1.5) == "lete-sand"  # above the triangle's hypotenuse
    assert m.soil_name_at_xy(1.0, 0.5) == "dry-sand"
    assert m.soil_name_at_xy(3.0, 2.5) == "lunar-regolith-simulant"


def test_a_region_of_the_default_soil_paints_class_zero(terrain: Terrain) -> None:
    everything = [[-1.0, -1.0], [10.0, -1.0], [10.0, 10.0], [-1.0, 10.0]]
    m = soil_map_from_regions(
        terrain,
        "dry-sand",
        [
            {"polygon_m": everything, "soil": "lete-sand"},
            {"polygon_m": everything, "soil": "dry-sand"},
        ],
    )
    assert m.class_counts == {0: ROWS * COLS, 1: 0} and m.is_uniform


def test_adjacent_polygons_share_their_edge_cells_without_overlap(terrain: Terrain) -> None:
    # the shared edge x = 1.5 runs through a column of cell centres: each cell goes to one side
    west = np.array([[-1.0, -1.0], [1.5, -1.0], [1.5, 9.0], [-1.0, 9.0]])
    east = np.array([[1.5, -1.0], [9.0, -1.0], [9.0, 9.0], [1.5, 9.0]])
    a = cells_inside_polygon(terrain, west)
    b = cells_inside_polygon(terrain, east)
    assert not (a & b).any() and (a | b).all()


@pytest.mark.parametrize(
    ("regions", "match"),
    [
        ("square", "must be a list"),
        ([42], "must be an object"),
        ([{"polygon_m": [[0, 0], [1, 1]], "soil": "dry-sand"}], "at least three"),
        ([{"polygon_m": [[0, 0], [1, "x"], [1, 1]], "soil": "dry-sand"}], "at least three"),
        ([{"polygon_m": [[0, 0], [1, np.nan], [1, 1]], "soil": "dry-sand"}], "NaN"),
        ([{"polygon_m": [[0, 0], [1, 0], [1, 1]], "soil": "mud"}], "region 0 names the soil"),
        ([{"polygon_m": [[0, 0], [1, 0], [1, 1]]}], "names the soil None"),
        ([{"polygon_m": [[0, 0], [1, 0], [1, 1]], "soil": "dry-sand"}] * 300, "limit of 256"),
        ([{"polygon_m": [[0.0, 0.0]] * 10_001, "soil": "dry-sand"}], "vertices"),
    ],
)
def test_bad_regions_are_input_errors(terrain: Terrain, regions: object, match: str) -> None:
    with pytest.raises(InputError, match=match):
        soil_map_from_regions(terrain, "lete-sand", regions)  # type: ignore[arg-type]


def test_bad_default_soil_is_an_input_error(terrain: Terrain) -> None:
    with pytest.raises(InputError, match="default soil"):
        soil_map_from_regions(terrain, "mud", [])


def test_soil_map_is_a_frozen_value(terrain: Terrain) -> None:
    m = make_soil_map(classes(), LEGEND, terrain)
    assert isinstance(m, SoilMap)
    with pytest.raises(AttributeError):
        m.legend = {}  # type: ignore[misc]
    with pytest.raises(ValueError):
        m.classes[0, 0] = 1


@pytest.mark.parametrize(
    ("cell", "value", "words"),
    [((4, 2), np.nan, "has no class"), ((5, 6), 2.5, "whole numbers"), ((3, 0), 300.0, "0 to")],
)
def test_banded_checks_name_the_cell_in_the_whole_grid(
    terrain: Terrain,
    monkeypatch: pytest.MonkeyPatch,
    cell: tuple[int, int],
    value: float,
    words: str,
) -> None:
    """The grid is checked a band of rows at a time (bounded temporaries): with bands of two
    rows, a bad cell in a later band is still named by its row and column in the grid, and a
    good grid converts to the same classes as in one piece."""
    good = classes().astype(np.float64)
    whole = make_soil_map(good, LEGEND, terrain).classes
    monkeypatch.setattr(soil_map_module, "_BAND_CELLS", 2 * COLS)
    np.testing.assert_array_equal(make_soil_map(good, LEGEND, terrain).classes, whole)
    bad = good.copy()
    bad[cell] = value
    with pytest.raises(InputError, match=rf"cell \[{cell[0]}, {cell[1]}\].*{words}"):
        make_soil_map(bad, LEGEND, terrain)


def test_read_soil_map_hands_a_stream_to_the_reader_unread(
    terrain: Terrain, tmp_path: Path
) -> None:
    """An upload's stream goes to the class reader as it is (the service's copies it in
    chunks to its confined child), never read whole here first; the reader gets the
    terrain's grid, not its elevations."""
    path = tmp_path / "soil.npy"
    np.save(path, classes())
    seen: list[object] = []

    def reader(data: object, name: str, grid: object) -> NDArray[np.uint8]:
        seen.append(data)
        assert hasattr(data, "read") and data.tell() == 0  # type: ignore[attr-defined]
        assert grid == soil_grid(terrain)
        return read_soil_classes_bytes(data, name, grid)  # type: ignore[arg-type]

    with path.open("rb") as stream:
        soil_map = read_soil_map(stream, "soil.npy", terrain, LEGEND, read_classes=reader)
        assert seen == [stream]
    np.testing.assert_array_equal(soil_map.classes, classes())
