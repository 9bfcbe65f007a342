"""Orthoimages onto a terrain's grid (terrain/orthoimage.py): placement by the CRS rules,
values, alpha and coverage, the coarser grid."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rasterio
from rasterio.crs import CRS
from rasterio.transform import Affine, from_origin

from roverpath.errors import InputError
from roverpath.terrain.decimate import block_mean
from roverpath.terrain.orthoimage import ImageGrid, fit_rgba, read_orthoimage_at

UTM = CRS.from_epsg(32633)
GRID = ImageGrid(8, 10, 1.0, (500_000.5, 4_000_000.5), UTM.to_wkt())  # 10 m × 8 m
LOCAL = ImageGrid(8, 10, 1.0, (0.0, 0.0), None)


def tif(path: Path, data: np.ndarray, crs: Any, transform: Affine | None) -> Path:
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        height=data.shape[1],
        width=data.shape[2],
        count=data.shape[0],
        dtype=data.dtype,
        crs=crs,
        transform=transform or Affine.identity(),
    ) as dst:
        dst.write(data)
    return path


def test_an_image_on_the_grid_itself_is_copied_cell_for_cell(tmp_path: Path) -> None:
    rgb = np.random.default_rng(1).integers(0, 256, (3, 8, 10)).astype(np.uint8)
    path = tif(tmp_path / "a.tif", rgb, UTM, from_origin(500_000, 4_000_008, 1.0, 1.0))
    image = read_orthoimage_at(path, "a.tif", GRID)
    np.testing.assert_array_equal(image.rgba[..., :3], rgb.transpose(1, 2, 0))
    assert (image.rgba[..., 3] == 255).all() and image.coverage == 1.0


def test_a_finer_image_is_averaged_and_alpha_marks_what_it_lacks(tmp_path: Path) -> None:
    # grey + alpha at 0.5 m over the western 6 m; its southern half-row of cells transparent
    grey = np.tile(np.arange(12, dtype=np.uint8)[None, :] * 20, (16, 1))
    alpha = np.full((16, 12), 255, np.uint8)
    alpha[-2:] = 0
    path = tif(
        tmp_path / "g.tif", np.stack([grey, alpha]), UTM, from_origin(500_000, 4_000_008, 0.5, 0.5)
    )
    rgba = read_orthoimage_at(path, "g.tif", GRID).rgba
    assert (rgba[:7, :6, 3] == 255).all()
    assert (rgba[7, :, 3] == 0).all() and (rgba[:, 6:, 3] == 0).all()
    expected = (grey[:14].reshape(7, 2, 6, 2).astype(float).mean(axis=(1, 3))).round()
    np.testing.assert_array_equal(rgba[:7, :6, 0], expected)
    assert (rgba[..., 0] == rgba[..., 2]).all()  # grey in R, G and B


def test_uint16_is_stretched_from_the_2nd_to_the_98th_percentile(tmp_path: Path) -> None:
    values = np.linspace(1000, 3000, 80).reshape(1, 8, 10).astype(np.uint16)
    path = tif(tmp_path / "u.tif", values, UTM, from_origin(500_000, 4_000_008, 1.0, 1.0))
    red = read_orthoimage_at(path, "u.tif", GRID).rgba[..., 0].astype(float)
    lo, hi = np.percentile(values.astype(float), [2, 98])
    expected = np.clip((values[0] - lo) / (hi - lo) * 255, 0, 255).round()
    np.testing.assert_allclose(red, expected, atol=1)


def test_on_a_terrain_without_crs(tmp_path: Path) -> None:
    rgb = np.full((3, 4, 5), 77, np.uint8)
    plain = tif(tmp_path / "p.tif", rgb, None, None)  # no transform: stretched over the map
    assert read_orthoimage_at(plain, "p.tif", LOCAL).coverage == 1.0
    placed = tif(tmp_path / "t.tif", rgb, None, from_origin(-0.5, 7.5, 1.0, 1.0))  # 5 × 4 m
    rgba = read_orthoimage_at(placed, "t.tif", LOCAL).rgba
    assert (rgba[:4, :5, 3] == 255).all() and rgba[..., 3].sum() == 20 * 255
    with_crs = tif(tmp_path / "c.tif", rgb, UTM, from_origin(0, 8, 1.0, 1.0))
    with pytest.raises(InputError, match="the terrain has none"):
        read_orthoimage_at(with_crs, "c.tif", LOCAL)


def test_fit_rgba_is_the_block_mean_of_covered_cells() -> None:
    rgba = np.zeros((9, 10, 4), np.uint8)
    rgba[..., 1] = np.arange(10)[None, :] * 10
    rgba[:, :5, 3] = 255
    out = fit_rgba(rgba, 3)
    assert out.shape == (3, 4, 4)
    covered = np.where(rgba[..., 3] > 0, rgba[..., 1].astype(float), np.nan)
    mean = block_mean(covered, 3)
    np.testing.assert_array_equal(out[..., 3] > 0, np.isfinite(mean))
    np.testing.assert_array_equal(out[..., 1][np.isfinite(mean)], mean[np.isfinite(mean)].round())
