"""The terrain as displayed: decimation, the mesh, colour layers, heights, picking, draping."""

from __future__ import annotations

import numpy as np
import pytest
from roverpath_viewer.terrain_view import (
    COLOUR_MODES,
    SOIL_RGB,
    SoilLayer,
    TerrainGrid,
    display_mesh,
    display_stride,
    drape,
    nice_scale_m,
    soil_legend_html,
    vertex_colours,
)


def plane(rows: int = 20, cols: int = 30, d: float = 0.5) -> TerrainGrid:
    """z = 0.1·x + 0.2·y in the DEM frame (row 0 the northern edge)."""
    r, c = np.mgrid[0:rows, 0:cols].astype(float)
    x, y = c * d, (rows - 1 - r) * d
    return TerrainGrid(0.1 * x + 0.2 * y, d)


def test_stride_is_the_smallest_that_fits() -> None:
    assert display_stride(50, 50, 250_000) == 1
    k = display_stride(1000, 1000, 250_000)
    assert ((999 // k + 1) ** 2) <= 250_000 < ((999 // (k - 1) + 1) ** 2)


def test_decimated_mesh_spans_the_whole_map_and_keeps_full_grid() -> None:
    grid = plane(101, 77)
    mesh = display_mesh(grid, max_cells=500)
    assert mesh.cells <= 600 and mesh.stride > 1
    assert mesh.rows[0] == 0 and mesh.rows[-1] == 100
    assert mesh.cols[0] == 0 and mesh.cols[-1] == 76
    assert grid.elevation_m.shape == (101, 77)  # the analysis grid stays at full resolution
    v = mesh.vertices.astype(float)
    np.testing.assert_allclose(v[:, 2], 0.1 * v[:, 0] + 0.2 * v[:, 1], atol=1e-5)


def test_faces_face_up_and_skip_nodata() -> None:
    grid = plane(6, 6)
    z = grid.elevation_m.copy()
    z[2, 3] = np.nan
    holed = TerrainGrid(z, grid.resolution_m)
    full, mesh = display_mesh(grid), display_mesh(holed)
    assert len(full.faces) == 2 * 5 * 5
    assert len(mesh.faces) == len(full.faces) - 6  # a vertex has six triangles around it
    v = full.vertices.astype(float)
    a, b, c = (v[full.faces[:, i]] for i in range(3))
    normals = np.cross(b - a, c - a)
    assert (normals[:, 2] > 0).all()


def test_height_at_is_exact_on_a_plane_and_nan_off_the_map() -> None:
    grid = plane()
    x, y = np.array([0.0, 3.3, 14.5]), np.array([0.0, 7.1, 9.5])
    np.testing.assert_allclose(grid.height_at(x, y), 0.1 * x + 0.2 * y)
    assert np.isnan(grid.height_at(-0.1, 1.0))
    assert np.isnan(grid.height_at(1.0, 9.6))


def test_ray_from_above_hits_the_surface_below_it() -> None:
    grid = plane()
    hit = grid.ray_hit((4.0, 3.0, 10.0), (0.0, 0.0, -1.0))
    assert hit is not None
    assert hit[:2] == pytest.approx((4.0, 3.0))
    assert hit[2] == pytest.approx(0.1 * 4.0 + 0.2 * 3.0, abs=1e-6)
    slanted = grid.ray_hit((-5.0, 3.0, 5.0), (1.0, 0.0, -0.5))
    assert slanted is not None
    x, y, z = slanted
    assert z == pytest.approx(0.1 * x + 0.2 * y, abs=1e-4)
    assert z == pytest.approx(5.0 - 0.5 * (x + 5.0), abs=1e-4)  # and on the ray


def test_ray_that_misses_the_map_is_none() -> None:
    assert plane().ray_hit((-5.0, -5.0, 10.0), (0.0, 0.0, -1.0)) is None
    assert plane().ray_hit((4.0, 3.0, 10.0), (0.0, 0.0, 1.0)) is None


@pytest.mark.parametrize("mode", COLOUR_MODES)
def test_every_colour_mode_colours_every_vertex(mode: str) -> None:
    grid = plane()
    mesh = display_mesh(grid)
    rgb = vertex_colours(grid, mesh, mode, soil="dry-sand")
    assert rgb.shape == (len(mesh.vertices), 3) and rgb.dtype == np.uint8
    if mode == "elevation":  # low is dark, high is light
        z = mesh.vertices[:, 2]
        assert rgb[z.argmin()].sum() < rgb[z.argmax()].sum()


def test_unknown_colour_mode_is_refused() -> None:
    grid = plane()
    with pytest.raises(ValueError, match="unknown colour mode"):
        vertex_colours(grid, display_mesh(grid), "temperature")


def test_draped_path_floats_just_above_the_surface() -> None:
    grid = plane()
    points = drape(grid, np.array([[1.0, 1.0], [9.0, 6.0]]), lift_m=0.03)
    assert len(points) > 10
    np.testing.assert_allclose(points[:, 2], 0.1 * points[:, 0] + 0.2 * points[:, 1] + 0.03)


@pytest.mark.parametrize(("span", "bar"), [(8.0, 2.0), (100.0, 20.0), (0.7, 0.2), (30.0, 10.0)])
def test_scale_bar_is_a_round_length(span: float, bar: float) -> None:
    assert nice_scale_m(span) == pytest.approx(bar)


def test_soil_layer_colours_each_cell_by_its_class_preset() -> None:
    grid = plane()
    classes = np.zeros(grid.elevation_m.shape, dtype=np.int64)
    classes[: grid.rows // 2] = 1  # the northern half
    layer = SoilLayer.from_api(
        {"id": "s1", "classes": classes.tolist(), "legend": {"0": "lete-sand", "1": "dry-sand"}}
    )
    mesh = display_mesh(grid)
    rgb = vertex_colours(grid, mesh, "soil class", soil_layer=layer)
    rr, _ = np.meshgrid(mesh.rows, mesh.cols, indexing="ij")
    north = (rr < grid.rows // 2).ravel()
    assert (rgb[north] == SOIL_RGB["dry-sand"]).all()
    assert (rgb[~north] == SOIL_RGB["lete-sand"]).all()
    shares = layer.fractions()
    assert shares["dry-sand"] + shares["lete-sand"] == pytest.approx(1.0)
    html = soil_legend_html(layer, None)
    assert "lete-sand" in html and "dry-sand" in html and "%" in html
    assert "everywhere" in soil_legend_html(None, "lete-sand")


def test_soil_layer_of_another_shape_is_refused() -> None:
    grid = plane()
    layer = SoilLayer("s", np.zeros((2, 2), dtype=np.int64), {0: "lete-sand"})
    with pytest.raises(ValueError, match="soil map"):
        vertex_colours(grid, display_mesh(grid), "soil class", soil_layer=layer)


def test_a_grid_read_in_blocks_keeps_the_dem_frame() -> None:
    """The viewer's grid of block means (``max_side``) puts every height where the DEM has it:
    on a plane, the bilinear height at any DEM-frame point inside the full blocks is the
    plane's, and a click's ray meets it at the DEM-frame point it aims at."""
    from roverpath.terrain.decimate import decimate

    rows, cols, d = 96, 80, 0.25
    r, c = np.mgrid[0:rows, 0:cols].astype(float)
    z = 0.1 * (c * d) + 0.2 * ((rows - 1 - r) * d)
    g = decimate(z, d, 20)
    grid = TerrainGrid(g.elevation_m, g.resolution_m, (5e5, 4e6), g.offset_m, g.step)
    x = np.linspace(g.offset_m[0], g.offset_m[0] + (grid.cols - 1) * g.resolution_m, 37)
    assert g.step == 5 and grid.rows == 20  # 96 rows: the northern row of blocks is partial
    y = np.linspace(g.offset_m[1], g.offset_m[1] + (grid.rows - 2) * g.resolution_m, 41)
    xx, yy = np.meshgrid(x, y)
    np.testing.assert_allclose(grid.height_at(xx, yy), 0.1 * xx + 0.2 * yy, atol=1e-9)
    target = (7.3, 11.9, 0.1 * 7.3 + 0.2 * 11.9)
    hit = grid.ray_hit((target[0] + 3.0, target[1] - 4.0, target[2] + 12.0), (-3.0, 4.0, -12.0))
    assert hit is not None
    np.testing.assert_allclose(hit, target, atol=1e-6)
    e, n = grid.frame.map_of_dem(hit[0], hit[1])
    assert (float(e), float(n)) == pytest.approx((5e5 + 7.3, 4e6 + 11.9), abs=1e-6)
    mesh = display_mesh(grid)
    assert mesh.vertices[:, 0].min() == pytest.approx(g.offset_m[0])
    assert mesh.vertices[:, 1].min() == pytest.approx(g.offset_m[1])


def test_the_orthoimage_layer_takes_the_image_where_it_covers() -> None:
    grid = plane(20, 30)
    mesh = display_mesh(grid, max_cells=200)  # decimated: the vertices pick their cells
    rgba = np.zeros((20, 30, 4), np.uint8)
    rgba[..., 0] = np.arange(30)[None, :] * 8  # red grows to the east
    rgba[..., 2] = 200
    rgba[:, :15, 3] = 255  # the western half is covered
    got = vertex_colours(grid, mesh, "orthoimage", ortho=rgba).reshape(
        mesh.rows.size, mesh.cols.size, 3
    )
    elevation = vertex_colours(grid, mesh, "elevation").reshape(got.shape)
    for j, col in enumerate(mesh.cols):
        if col < 15:
            assert (got[:, j] == [col * 8, 0, 200]).all()
        else:
            assert (got[:, j] == elevation[:, j]).all()
    # without an image the layer is the elevation colours; a wrong shape is refused
    np.testing.assert_array_equal(
        vertex_colours(grid, mesh, "orthoimage"), elevation.reshape(-1, 3)
    )
    with pytest.raises(ValueError, match="the image is"):
        vertex_colours(grid, mesh, "orthoimage", ortho=rgba[:10])


def test_soil_layer_on_blocks_takes_each_blocks_most_common_class() -> None:
    """A soil map on a terrain read in blocks (over 1024 cells a side) is drawn by block
    modes on the elevations' blocks: anchored south-west, partial blocks in the north and
    east, ties to the lowest class id, the DEM's shares kept."""
    from roverpath.terrain.decimate import block_mean

    classes = np.zeros((5, 7), dtype=np.int64)
    classes[3:5, 0:3] = 2  # block (1, 0) of 3 × 3 cells below: 6 of its 9 cells
    classes[0, 6] = 1  # the partial north-east block (DEM rows 0–1, col 6): a tie 1 to 1
    classes[1, 5] = 1  # one cell of block (0, 1): outvoted
    layer = SoilLayer("s", classes, {0: "lete-sand", 1: "dry-sand", 2: "apollo-lunar-soil"})
    blocks = layer.on_blocks(3)
    assert blocks.classes.shape == block_mean(np.zeros((5, 7)), 3).shape == (2, 3)
    # block rows: padded north by one row, so block row 0 = DEM rows 0–1, row 1 = rows 2–4
    expected = np.array([[0, 0, 0], [2, 0, 0]])
    np.testing.assert_array_equal(blocks.classes, expected)
    assert blocks.fractions() == layer.fractions()
    assert layer.on_blocks(1) is layer
