"""Folder "1 · Terrain" (the demo terrain, DEM uploads, the terrain line, the orthoimage) and
folder "View" (colour layer, grid and scale bar, the candidates' legend); draws the terrain
mesh."""

from __future__ import annotations

import io
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import trimesh
import viser

from roverpath.client import RoverpathClient
from roverpath_viewer.frames import scene_point
from roverpath_viewer.state import TabState
from roverpath_viewer.terrain_view import (
    COLOUR_MODES,
    MAX_FETCH_SIDE,
    TerrainGrid,
    display_mesh,
    legend_range,
    nice_scale_m,
    soil_legend_html,
    vertex_colours,
)
from roverpath_viewer.uploads import UploadLimit, human_bytes, refusal

if TYPE_CHECKING:
    from roverpath_viewer.session import Session

NO_CANDIDATES_HTML = "<em>no candidates yet</em>"
Loaded = tuple[dict[str, Any], TerrainGrid]  # a terrain's API record and its full grid


class TerrainPanel:
    def __init__(
        self,
        state: TabState,
        page: Session,
        refuse_upload: Callable[[str, int, UploadLimit], None],
    ) -> None:
        self.state, self.page = state, page
        self.refuse_upload = refuse_upload
        gui = state.client.gui
        with gui.add_folder("1 · Terrain"):
            self.demo_button = gui.add_button("Demo terrain", icon=viser.Icon.MOUNTAIN)
            self.demo_button.on_click(lambda _: self._load_demo())
            self.resolution = gui.add_number(
                "cell size m (0 = from the file)",
                0.0,
                min=0.0,
                step=0.01,
                hint="for .npy/.csv/.png, which carry no cell size; 0 takes the file's own "
                "(GeoTIFF, PDS, ISIS, .asc)",
            )
            self.upload = gui.add_upload_button(
                "Upload DEM",
                icon=viser.Icon.UPLOAD,
                hint="GeoTIFF, .npy, .asc, .csv, PNG, PDS3/PDS4, ISIS3",
            )
            self.upload.on_upload(lambda _: self._on_upload())
            self.upload_md = gui.add_markdown("_Reading the API's upload limit…_")
            self.terrain_md = gui.add_markdown("_No terrain yet: pick the demo or upload a DEM._")
            self.image_upload = gui.add_upload_button(
                "Upload orthoimage",
                icon=viser.Icon.PHOTO,
                hint="GeoTIFF (grey or RGB) in the DTM's CRS or one it can be reprojected from",
                disabled=True,
            )
            self.image_upload.on_upload(lambda _: self._on_image_upload())
            self.image_md = gui.add_markdown("")
        self.last_rgb: np.ndarray | None = None  # the mesh's vertex colours as last sent

    def build_view_folder(self) -> None:
        """Folder "View", further down the page (after "Export")."""
        gui = self.state.client.gui
        with gui.add_folder("View"):
            self.colour_mode = gui.add_dropdown(
                "colour by", COLOUR_MODES, initial_value=COLOUR_MODES[0]
            )
            self.colour_mode.on_update(lambda _: self.draw_terrain())
            self.colour_md = gui.add_markdown("")
            self.show_grid = gui.add_checkbox("grid and scale bar", True)
            self.show_grid.on_update(lambda _: self._draw_grid())
            self.legend = gui.add_html(NO_CANDIDATES_HTML)

    def colour_by_soil(self) -> None:
        self.colour_mode.value = "soil class"  # type: ignore[misc]

    # --- getting a terrain ------------------------------------------------------------------
    def _load_demo(self) -> None:
        self.state.call(
            lambda api: api.fractal_terrain(demo=True),
            self.fetch_terrain,
            "making the demo terrain",
        )

    def _limit_line(self, problem: str = "") -> str:
        """The line under the upload button: the limit in force and where it comes from."""
        limit = self.state.shared.limits.current().describe()
        if problem:
            return (
                f"_Files up to {limit}; the API's own limit could not be read ({problem}); "
                "the API checks again._"
            )
        return f"_Files up to {limit}._"

    def read_upload_limit(self) -> None:
        """``GET /limits`` for this tab (the API may have restarted with another limit); a
        failure only leaves the line saying so (the presets call already reports an API that
        does not answer)."""
        state = self.state

        def done(limits: dict[str, int]) -> None:
            state.shared.limits.set_api_limit(limits["max_upload_bytes"])
            if not state.closed.is_set():
                self.upload_md.content = self._limit_line()

        def failed(sentence: str) -> None:
            if not state.closed.is_set():
                self.upload_md.content = self._limit_line(sentence)

        state.runner.submit(lambda api: api.limits(), on_done=done, on_error=failed)

    def _on_upload(self) -> None:
        file = self.upload.value
        size = len(file.content)
        limit = self.state.shared.limits.current()
        if refusal(file.name, size, limit) is not None:  # no gate, or the limit fell meanwhile
            self.refuse_upload(file.name, size, limit)
            return
        if size == 0:
            self.state.notify("Upload refused", f"{file.name} is empty.", error=True)
            return
        resolution = float(self.resolution.value) or None
        name, content = file.name, file.content
        self.state.notify("Uploading", f"{name} ({human_bytes(size)})")
        self.state.call(
            lambda api: api.upload_terrain_bytes(content, name, resolution_m=resolution),
            self.fetch_terrain,
            f"uploading {name}",
        )

    # --- orthoimages ---------------------------------------------------------------------------
    def _on_image_upload(self) -> None:
        state = self.state
        file = self.image_upload.value
        size = len(file.content)
        limit = state.shared.limits.current()
        if refusal(file.name, size, limit) is not None:
            self.refuse_upload(file.name, size, limit)
            return
        if state.terrain is None or size == 0:
            state.notify("Upload refused", f"{file.name}: no terrain shown, or an empty file.")
            return
        terrain_id, name, content = str(state.terrain["id"]), file.name, file.content

        def send(api: RoverpathClient) -> tuple[dict[str, Any], Any]:
            record = api.upload_image_bytes(terrain_id, content, name)
            return record, self._fetch_pixels(api, terrain_id, record)

        def shown(loaded: tuple[dict[str, Any], Any]) -> None:
            self._show_image(terrain_id, *loaded)
            self.colour_mode.value = "orthoimage"  # type: ignore[misc]

        state.call(send, shown, f"uploading the orthoimage {name}")

    def _fetch_pixels(self, api: RoverpathClient, terrain_id: str, record: dict[str, Any]) -> Any:
        """The image's RGBA on the tab's grid (the same ``max_side`` as its elevations)."""
        content, _ = api.image_npy(terrain_id, str(record["id"]), max_side=MAX_FETCH_SIDE)
        return np.load(io.BytesIO(content), allow_pickle=False)

    def _load_images(self, terrain_id: str) -> None:
        """The newest orthoimage of the terrain, if it has one, for the "orthoimage" layer."""

        def fetch(api: RoverpathClient) -> tuple[dict[str, Any], Any] | None:
            images = api.images(terrain_id)
            if not images:
                return None
            return images[-1], self._fetch_pixels(api, terrain_id, images[-1])

        def got(loaded: tuple[dict[str, Any], Any] | None) -> None:
            if loaded is not None:
                self._show_image(terrain_id, *loaded)

        self.state.call(fetch, got, "reading the terrain's orthoimages")

    def _show_image(self, terrain_id: str, record: dict[str, Any], rgba: Any) -> None:
        state, grid = self.state, self.state.grid
        if not state.is_terrain(terrain_id) or grid is None:
            return
        if rgba.shape[:2] != grid.elevation_m.shape or rgba.shape[2] != 4:
            state.notify("Orthoimage not shown", "its pixels do not match the terrain's grid.")
            return
        state.ortho, state.ortho_id = rgba, str(record["id"])
        self.image_md.content = (
            f"orthoimage **{record.get('name') or 'image'}** `{record['id'][:8]}`: covers "
            f"{100 * float(record['coverage']):.0f} % of the terrain (colour by *orthoimage*)"
        )
        if self.colour_mode.value == "orthoimage":
            self.draw_terrain()

    def fetch_terrain(self, record: dict[str, Any]) -> None:
        def fetch(api: RoverpathClient) -> Loaded:
            return record, TerrainGrid.fetch(api, record)

        self.state.call(fetch, self.show_terrain, "reading the elevation grid")

    # --- showing it -------------------------------------------------------------------------
    def show_terrain(self, loaded: Loaded, *, reset: bool = True) -> None:
        """Show a terrain; ``reset`` (a terrain picked here, not a plan's) also drops the plan
        shown and puts the start and goal at their defaults."""
        state, page = self.state, self.page
        record, grid = loaded
        same_terrain = state.is_terrain(record["id"])
        state.terrain, state.grid = record, grid
        state.mesh = display_mesh(grid)
        if not same_terrain:
            state.ortho, state.ortho_id = None, None
            self.image_md.content = ""
            self._load_images(str(record["id"]))
        self.image_upload.disabled = False
        if reset or not same_terrain:  # soil maps belong to one terrain
            page.soil_panel.reset()
        if reset:
            page.clear_plan()
            page.plans_panel.default_start_goal(grid)
        self._describe(record, grid)
        self.draw_terrain()
        self._draw_grid()
        page.plans_panel.draw_markers()
        self._aim_camera()

    def _describe(self, record: dict[str, Any], grid: TerrainGrid) -> None:
        mesh = self.state.mesh
        assert mesh is not None
        read = (
            f"read as means of {grid.step}×{grid.step} cells ({grid.rows}×{grid.cols} of "
            f"{grid.resolution_m:g} m), "
            if grid.step > 1
            else ""
        )
        decimated = (
            f"shown every {mesh.stride} cells ({mesh.rows.size}×{mesh.cols.size})"
            if mesh.stride > 1
            else "shown at full resolution"
            if grid.step == 1
            else "shown at that resolution"
        )
        rows, cols = record.get("rows", grid.rows), record.get("cols", grid.cols)
        cell = record.get("resolution_m", grid.resolution_m)
        self.terrain_md.content = (
            f"**{record.get('name') or record.get('source_format', 'terrain')}** "
            f"`{record['id'][:8]}`  \n{rows}×{cols} cells of "
            f"{cell:g} m, {read}{decimated}; z {record['z_min_m']:.2f} to "
            f"{record['z_max_m']:.2f} m"
        )

    def draw_terrain(self) -> None:
        """The mesh in the colour layer chosen (the soil map shown, for "soil class")."""
        grid, display = self.state.grid, self.state.mesh
        if grid is None or display is None:
            return
        mode = self.colour_mode.value
        soil = self.page.plans_panel.uniform_soil()
        layer = self.state.soil_layer
        if layer is not None and layer.classes.shape != grid.elevation_m.shape:
            layer = None
        ortho = self.state.ortho
        rgb = vertex_colours(grid, display, mode, soil, layer, ortho)
        self.last_rgb = rgb
        rgba = np.column_stack([rgb, np.full(len(rgb), 255, np.uint8)])
        mesh = trimesh.Trimesh(
            vertices=display.vertices, faces=display.faces, vertex_colors=rgba, process=False
        )
        self.state.client.scene.add_mesh_trimesh("/terrain", mesh, cast_shadow=False)
        self.colour_md.content = legend_range(grid, mode)
        if mode == "soil class":
            self.colour_md.content += "  \n" + soil_legend_html(layer, soil)
        if mode == "orthoimage" and ortho is None:
            self.colour_md.content += (
                "  \n_This terrain has no orthoimage yet: upload one (1 · Terrain)._"
            )

    def _draw_grid(self) -> None:
        """The grid under the map and a scale bar along its southern edge, just outside."""
        grid = self.state.grid
        if grid is None:
            return
        visible = bool(self.show_grid.value)
        x0, x1, y0, y1 = grid.extent_m
        z_floor = float(np.nanmin(grid.elevation_m)) - 0.02
        span = max(x1 - x0, y1 - y0)
        cell = nice_scale_m(span)
        scene = self.state.client.scene
        scene.add_grid(
            "/grid",
            width=x1 - x0,
            height=y1 - y0,
            cell_size=cell / 2,
            section_size=cell,
            position=scene_point((x0 + x1) / 2, (y0 + y1) / 2, z_floor),
            visible=visible,
        )
        y_bar = y0 - 0.04 * span
        z_bar = float(np.nanmax(grid.elevation_m)) + 0.01
        bar = [scene_point(x0, y_bar, z_bar), scene_point(x0 + cell, y_bar, z_bar)]
        ticks = [
            [scene_point(x, y_bar - 0.01 * span, z_bar), scene_point(x, y_bar + 0.01 * span, z_bar)]
            for x in (x0, x0 + cell)
        ]
        scene.add_line_segments(
            "/scale/bar",
            np.array([bar, *ticks]),
            (20, 20, 20),
            thickness=3.0,
            thickness_units="screen",
            visible=visible,
        )
        scene.add_label(
            "/scale/label",
            f"{cell:g} m",
            position=scene_point(x0 + cell / 2, y_bar - 0.03 * span, z_bar),
            visible=visible,
        )

    def _aim_camera(self) -> None:
        grid = self.state.grid
        if grid is None:
            return
        x0, x1, y0, y1 = grid.extent_m
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        span = max(x1 - x0, y1 - y0)
        z = float(np.nanmean(grid.elevation_m))
        camera = self.state.client.camera
        camera.up_direction = (0.0, 0.0, 1.0)
        camera.position = scene_point(cx + 0.05 * span, cy - 1.05 * span, z + 0.95 * span)
        camera.look_at = scene_point(cx, cy + 0.02 * span, z)
