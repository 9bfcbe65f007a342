"""A georeferenced site far from the origin (UTM 33N, 500 000 m E, 4 000 000 m N) in headless
Chromium: the mesh, the candidates and a click are all in one frame.

The viewer runs in this process (a :class:`~roverpath_viewer.app.ViewerApp` on the session's
service stack) so that the test can read the scene it sent to the browser: the mesh's vertices
and each candidate's line segments, exactly as viser holds them. The browser does what a person
does: upload the GeoTIFF through the page, run the plan, click on the terrain.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rasterio
from rasterio.crs import CRS
from rasterio.transform import from_origin
from rasterio.transform import xy as transform_xy
from roverpath_viewer.app import ViewerApp
from roverpath_viewer.session import Session
from roverpath_viewer.state import PATH_LIFT_M
from stack_launcher import ServiceStack
from viewer_cdp import Browser
from viewer_helpers import (
    ARTIFACTS,
    _button,
    canvas_rect,
    choose,
    click_button,
    notifications,
    page_text,
    poll,
    vector_value,
)

from roverpath.devstack import free_port

pytestmark = pytest.mark.slow

ROWS, COLS, CELL_M = 40, 48, 0.25
WEST_M, SOUTH_M = 500_000.0, 4_000_000.0  # the map position of the south-west corner


def utm_geotiff(path: Path) -> Path:
    """Gentle hills (±0.25 m) in UTM zone 33N, written with rasterio, row 0 north."""
    r, c = np.mgrid[0:ROWS, 0:COLS].astype(float)
    x, y = c * CELL_M, (ROWS - 1 - r) * CELL_M
    z = 0.25 * np.sin(x / 2.0) * np.cos(y / 2.5) + 0.02 * x + 100.0
    transform = from_origin(WEST_M, SOUTH_M + ROWS * CELL_M, CELL_M, CELL_M)
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        height=ROWS,
        width=COLS,
        count=1,
        dtype="float32",
        crs=CRS.from_epsg(32633),
        transform=transform,
    ) as dst:
        dst.write(z.astype(np.float32), 1)
    return path


def mesh_height(vertices: np.ndarray, rows: int, cols: int, x: np.ndarray, y: np.ndarray) -> Any:
    """Height of the mesh's own triangles at (x, y): the regular vertex grid (row 0 north),
    each quad split along its north-east → south-west diagonal as ``display_mesh`` does."""
    v = vertices.reshape(rows, cols, 3).astype(np.float64)
    xs, ys = v[0, :, 0], v[::-1, 0, 1]  # increasing x; increasing y (from the south)
    j = np.clip(np.searchsorted(xs, x) - 1, 0, cols - 2)
    i_s = np.clip(np.searchsorted(ys, y) - 1, 0, rows - 2)  # cell index from the south
    u = (x - xs[j]) / (xs[j + 1] - xs[j])
    w = (y - ys[i_s]) / (ys[i_s + 1] - ys[i_s])
    row_s, row_n = rows - 1 - i_s, rows - 2 - i_s  # the cell's south and north vertex rows
    z_sw, z_se = v[row_s, j, 2], v[row_s, j + 1, 2]
    z_nw, z_ne = v[row_n, j, 2], v[row_n, j + 1, 2]
    # south-east triangle (sw, se, ne) where u >= w, north-west one (sw, ne, nw) elsewhere
    lower = z_sw + u * (z_se - z_sw) + w * (z_ne - z_se)
    upper = z_sw + w * (z_nw - z_sw) + u * (z_ne - z_nw)
    twist = np.abs(z_sw + z_ne - z_se - z_nw)
    return np.where(u >= w, lower, upper), twist


@pytest.fixture(scope="module")
def app(stack: ServiceStack) -> Iterator[ViewerApp]:
    viewer = ViewerApp(port=free_port(), api_url=stack.base_url)
    try:
        yield viewer
    finally:
        viewer.stop()


@pytest.fixture(scope="module")
def site(app: ViewerApp, browser: Browser, tmp_path_factory: pytest.TempPathFactory) -> Session:
    """The page with the UTM GeoTIFF uploaded through it and the default plan run on it."""
    tif = utm_geotiff(tmp_path_factory.mktemp("georef") / "utm.tif")
    browser.navigate(app.url)
    browser.wait_for(f"!!({_button('Demo terrain')})", 90, "the viser GUI")
    session = poll(lambda: list(app.sessions.values()), bool, 30, "the tab's session")[0]
    browser.wait_for("document.body.innerText.includes('Files up to')", 30, "the upload limit")
    browser.set_files("input[type=file]", [tif])
    try:
        browser.wait_for(
            f"document.body.innerText.includes('{ROWS}×{COLS} cells of {CELL_M:g} m')",
            60,
            "the uploaded terrain",
        )
    except TimeoutError:
        pytest.fail(f"the terrain did not show:\n{page_text(browser)}")
    click_button(browser, "Run plan")
    poll(lambda: session.state.result, lambda r: r is not None, 240, "the plan's result")
    poll(lambda: session.plans_panel.candidate_lines, bool, 30, "the candidates drawn")
    return session


def test_the_mesh_is_the_geotiff_in_the_dem_frame(site: Session, tmp_path: Path) -> None:
    """Every mesh vertex is a cell of the file: its map position (the viewer's frame module)
    is rasterio's pixel centre, its height the file's value; the scene is near 0, not 500 km."""
    state = site.state
    assert state.grid is not None and state.mesh is not None and state.terrain is not None
    assert state.mesh.stride == 1 and state.grid.step == 1  # small: shown as it is
    tif = utm_geotiff(tmp_path / "again.tif")
    with rasterio.open(tif) as src:
        z = src.read(1).astype(np.float64)
        rr, cc = np.mgrid[0:ROWS, 0:COLS]
        east, north = transform_xy(src.transform, rr.ravel(), cc.ravel())
    vertices = state.mesh.vertices.astype(np.float64)
    assert np.abs(vertices[:, :2]).max() < 20.0  # metres from the DEM frame's origin
    e, n = state.grid.frame.map_of_dem(vertices[:, 0], vertices[:, 1])
    np.testing.assert_allclose(e, np.asarray(east), atol=1e-4)
    np.testing.assert_allclose(n, np.asarray(north), atol=1e-4)
    np.testing.assert_allclose(vertices[:, 2], z.ravel(), atol=1e-4)


def test_the_candidates_lie_on_the_mesh(site: Session) -> None:
    """Each candidate's segments, as the browser got them, lie inside the mesh's xy extent and
    ``PATH_LIFT_M`` above the mesh's own triangles. The paths are draped on the bilinear
    surface of the grid; a triangle departs from it by at most a quarter of its cell's twist
    |z_sw + z_ne − z_se − z_nw| (the bilinear term at the cell centre), plus float32 rounding of
    the vertices (≈ 1e-5 m at 100 m): that is the tolerance, cell by cell. The API's
    ``path_map`` of each candidate is the viewer's DEM-frame path moved by the frame module."""
    state = site.state
    mesh, grid, result = state.mesh, state.grid, state.result
    assert mesh is not None and grid is not None and result is not None
    x0, y0 = mesh.vertices[:, 0].min(), mesh.vertices[:, 1].min()
    x1, y1 = mesh.vertices[:, 0].max(), mesh.vertices[:, 1].max()
    lines = site.plans_panel.candidate_lines
    assert set(lines) == {c["label"] for c in result["candidates"]}
    for label, handle in lines.items():
        points = np.asarray(handle.points, dtype=np.float64).reshape(-1, 3)
        assert (points[:, 0] >= x0 - 1e-6).all() and (points[:, 0] <= x1 + 1e-6).all(), label
        assert (points[:, 1] >= y0 - 1e-6).all() and (points[:, 1] <= y1 + 1e-6).all(), label
        surface, twist = mesh_height(
            mesh.vertices, mesh.rows.size, mesh.cols.size, points[:, 0], points[:, 1]
        )
        gap = points[:, 2] - PATH_LIFT_M - surface
        assert (np.abs(gap) <= twist / 4 + 5e-5).all(), (label, float(np.abs(gap).max()))
    for candidate in result["candidates"]:
        xyz = np.asarray(candidate["path_xyz"], dtype=np.float64)
        e, n = grid.frame.map_of_dem(xyz[:, 0], xyz[:, 1])
        path_map = np.asarray(candidate["path_map"], dtype=np.float64)
        np.testing.assert_allclose(np.column_stack([e, n]), path_map[:, :2], atol=1e-6)
        assert path_map[:, 0].min() > WEST_M and path_map[:, 1].min() > SOUTH_M


def screen_of(camera: Any, rect: tuple[int, int, int, int], point: Any) -> tuple[float, float]:
    """The page pixel (CSS) where the browser's camera shows a scene point: viser reports the
    camera's pose (``wxyz``: the OpenCV camera frame, x right, y down, z forward) and its
    vertical field of view; the canvas is ``rect``."""
    w_, x_, y_, z_ = (float(v) for v in camera.wxyz)
    rotation = np.array(
        [
            [1 - 2 * (y_ * y_ + z_ * z_), 2 * (x_ * y_ - w_ * z_), 2 * (x_ * z_ + w_ * y_)],
            [2 * (x_ * y_ + w_ * z_), 1 - 2 * (x_ * x_ + z_ * z_), 2 * (y_ * z_ - w_ * x_)],
            [2 * (x_ * z_ - w_ * y_), 2 * (y_ * z_ + w_ * x_), 1 - 2 * (x_ * x_ + y_ * y_)],
        ]
    )
    cx, cy, cz = rotation.T @ (np.asarray(point) - np.asarray(camera.position, dtype=np.float64))
    x, y, w, h = rect
    focal = (h / 2) / math.tan(float(camera.fov) / 2)
    return x + w / 2 + focal * cx / cz, y + h / 2 + focal * cy / cz


def test_a_click_on_a_mesh_point_picks_that_map_point(site: Session, browser: Browser) -> None:
    """A click where the browser shows one mesh vertex sets the start there: the start field
    reads the vertex's DEM-frame x, y and the map line its easting and northing. The pixel
    comes from the camera the browser reports (pose and field of view). Tolerance 0.1 m (0.4
    of a cell): the click lands on a whole pixel (about 2 cm across at this distance, 3 cm on
    the ground seen at this slant) and the field keeps 2 decimals."""
    state = site.state
    mesh, grid = state.mesh, state.grid
    assert mesh is not None and grid is not None
    target = mesh.vertices[12 * mesh.cols.size + 30].astype(np.float64)  # row 12, column 30
    rect = canvas_rect(browser)
    px, py = screen_of(state.client.camera, rect, target)
    assert rect[0] < px < rect[0] + rect[2] and rect[1] < py < rect[1] + rect[3], (px, py)
    before = vector_value(browser, "start x, y m")
    choose(browser, "click sets", "start")
    start = before
    for _ in range(3):  # the page turns scene clicks on once it hears the mode changed
        time.sleep(1.0)
        browser.click_at(px, py)
        with contextlib.suppress(TimeoutError):
            start = poll(
                lambda: vector_value(browser, "start x, y m"), lambda v: v != before, 5, "start"
            )
            break
    if start == before:
        browser.screenshot(ARTIFACTS / "georef_click.png")
        pytest.fail(f"the click set no start; notifications: {notifications(browser)!r}")
    assert start == pytest.approx((target[0], target[1]), abs=0.1)
    e, n = (float(v) for v in grid.frame.map_of_dem(target[0], target[1]))
    assert abs(e - 500_007.625) < 1e-6 and abs(n - 4_000_006.875) < 1e-6  # cell [12, 30]
    line = str(site.plans_panel.map_line())
    east = float(line.split("start E ")[1].split()[0])
    north = float(line.split(" N ")[1].split()[0])
    assert (east, north) == pytest.approx((e, n), abs=0.1)
    browser.wait_for(f"document.body.innerText.includes('start E {east:.2f}')", 10, "map line")


def blue_pixels(browser: Browser, path: Path) -> int:
    """Canvas pixels that are clearly blue (the orthoimage's hue; no terrain ramp has it)."""
    from PIL import Image

    x, y, w, h = canvas_rect(browser)
    shot = browser.screenshot(path, clip=(x, y, w, h))
    rgb = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    return int(((rgb[..., 2] > rgb[..., 0] + 60) & (rgb[..., 2] > rgb[..., 1] + 30)).sum())


def test_an_orthoimage_uploaded_through_the_page_colours_the_mesh(
    site: Session, browser: Browser, tmp_path: Path
) -> None:
    """An RGB GeoTIFF in the DTM's CRS over the western half of the site, uploaded through the
    page: the colour layer turns to *orthoimage*, each mesh vertex it covers takes the API's
    pixel of its cell (the rest keep the elevation colours), and the canvas turns blue there."""
    state = site.state
    mesh = state.mesh
    assert mesh is not None
    half = COLS // 2
    image = np.zeros((3, ROWS, half), np.uint8)
    image[0] = (np.arange(half) * 4)[None, :]
    image[1], image[2] = 60, 230  # blue, red growing to the east
    path = tmp_path / "ortho.tif"
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        height=ROWS,
        width=half,
        count=3,
        dtype="uint8",
        crs=CRS.from_epsg(32633),
        transform=from_origin(WEST_M, SOUTH_M + ROWS * CELL_M, CELL_M, CELL_M),
    ) as dst:
        dst.write(image)
    before = blue_pixels(browser, ARTIFACTS / "georef_before_ortho.png")
    elevation = np.array(site.terrain_panel.last_rgb)
    browser.evaluate(  # tag the upload button's hidden file input, to select it
        f"{_button('Upload orthoimage')}.parentElement.querySelector('input[type=file]')"
        ".setAttribute('data-test', 'upload-ortho')"
    )
    browser.set_files("input[data-test=upload-ortho]", [path])
    poll(lambda: site.terrain_panel.colour_mode.value, lambda v: v == "orthoimage", 60, "layer")
    browser.wait_for(
        "[...document.querySelectorAll('input')].some(i => i.value === 'orthoimage')",
        20,
        "the colour dropdown to read orthoimage",
    )
    rgb = poll(
        lambda: site.terrain_panel.last_rgb,
        lambda v: v is not None and not np.array_equal(v, elevation),
        30,
        "the mesh recoloured",
    )
    assert state.ortho is not None and state.ortho_id is not None
    got = np.asarray(rgb).reshape(mesh.rows.size, mesh.cols.size, 3)
    covered = mesh.cols < half
    np.testing.assert_array_equal(got[:, covered], state.ortho[:, covered][..., :3])
    np.testing.assert_array_equal(
        got[:, covered], image[:, :, mesh.cols[covered]].transpose(1, 2, 0)
    )
    np.testing.assert_array_equal(got[:, ~covered], elevation.reshape(got.shape)[:, ~covered])
    browser.wait_for("document.body.innerText.includes('covers 50 %')", 20, "the image line")
    time.sleep(1.0)  # a rendered frame with the new colours
    after = blue_pixels(browser, ARTIFACTS / "georef_ortho.png")
    assert after > before + 20_000, (before, after)
