"""Folder "5 · Soil map": choose one of the terrain's soil maps, paint regions on the terrain
and save them as a new map, or upload a class raster. The chosen map colours the terrain
("soil class") and is used by the next run."""

from __future__ import annotations

import contextlib
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from roverpath_viewer import comparison as cmp
from roverpath_viewer.frames import scene_point
from roverpath_viewer.panels.picking import SOIL_MODE
from roverpath_viewer.state import PATH_LIFT_M, TabState
from roverpath_viewer.terrain_view import SOIL_RGB, UNKNOWN_SOIL_RGB, SoilLayer, drape

if TYPE_CHECKING:
    from roverpath_viewer.session import Session

NO_MAP = "(none)"
NO_MAP_TEXT = (
    "_No soil map: runs use the uniform soil preset. The chosen map colours the terrain "
    "(colour by soil class) and is used by the next run._"
)
Outline = tuple[list[Any], tuple[int, int, int]]  # a polygon (DEM frame) and its colour


class SoilPanel:
    def __init__(self, state: TabState, page: Session) -> None:
        self.state, self.page = state, page
        self.polygon: list[tuple[float, float]] = []  # the region being painted
        self.regions: list[dict[str, Any]] = []  # added, not saved yet
        self.nodes: list[Any] = []
        gui = state.client.gui
        with gui.add_folder("5 · Soil map"):
            self.soil_map_choice = gui.add_dropdown("soil map", (NO_MAP,), initial_value=NO_MAP)
            self.soil_map_choice.on_update(lambda _: self._choose_soil_map())
            self.soil_map_md = gui.add_markdown(NO_MAP_TEXT)
            paint_button = gui.add_button("Paint soil region", icon=viser.Icon.BRUSH)
            paint_button.on_click(lambda _: page.picker.set_mode(SOIL_MODE))
            self.region_soil = gui.add_dropdown(
                "region soil", ("lete-sand",), initial_value="lete-sand"
            )
            self.region_md = gui.add_markdown("_No region vertices._")
            add_region = gui.add_button("Add region", icon=viser.Icon.POLYGON)
            add_region.on_click(lambda _: self._add_region())
            clear_regions = gui.add_button("Clear regions", icon=viser.Icon.ERASER)
            clear_regions.on_click(lambda _: self._clear_regions())
            self.save_soil_button = gui.add_button(
                "Save soil map", icon=viser.Icon.DEVICE_FLOPPY, color="teal"
            )
            self.save_soil_button.on_click(lambda _: self._save_soil_map())
            self.soil_legend_text = gui.add_text(
                "class legend", "0=lete-sand,1=lunar-regolith-simulant"
            )
            self.soil_upload = gui.add_upload_button(
                "Upload soil classes",
                icon=viser.Icon.UPLOAD,
                hint="integer class raster of the DEM's shape (.npy, .tif, .csv, .png), "
                "row 0 north",
            )
            self.soil_upload.on_upload(lambda _: self._on_soil_upload())

    def offer_soils(self, soils: list[str]) -> None:
        """The soil presets a region can be painted with."""
        self.region_soil.options = soils
        self.region_soil.value = "lete-sand" if "lete-sand" in soils else soils[0]  # type: ignore[misc]

    # --- the terrain's maps -----------------------------------------------------------------
    def reset(self) -> None:
        """A new terrain: no soil map chosen, no region being painted; list its maps."""
        state = self.state
        state.soil_layer = None
        state.soil_maps = {}
        self.polygon, self.regions = [], []
        self._draw_regions()
        self.soil_map_choice.options = (NO_MAP,)
        self.soil_map_choice.value = NO_MAP  # type: ignore[misc]
        self._describe()
        if state.terrain is None:
            return
        terrain_id = str(state.terrain["id"])

        def got(maps: list[dict[str, Any]]) -> None:
            if state.is_terrain(terrain_id):
                for record in maps:
                    state.soil_maps[str(record["id"])] = record
                self._refresh_choices()

        state.call(lambda api: api.soil_maps(terrain_id), got, "listing the soil maps")

    @staticmethod
    def _choice_of(record: dict[str, Any]) -> str:
        names = "+".join(sorted(set(record.get("legend", {}).values())))
        return f"{str(record['id'])[:8]} · {record.get('name') or names}"

    def _refresh_choices(self) -> None:
        state = self.state
        options = [NO_MAP, *(self._choice_of(r) for r in state.soil_maps.values())]
        current = self.soil_map_choice.value
        self.soil_map_choice.options = options
        if state.soil_layer is not None:
            layer_id = state.soil_layer.id
            current = self._choice_of(state.soil_maps.get(layer_id, {"id": layer_id}))
        if current in options:
            self.soil_map_choice.value = current  # type: ignore[misc]

    def _choose_soil_map(self) -> None:
        state = self.state
        choice = self.soil_map_choice.value
        if choice == NO_MAP:
            if state.soil_layer is not None:
                state.soil_layer = None
                self._describe()
                self.page.terrain_panel.draw_terrain()
            return
        prefix = choice.split(" ", 1)[0]
        sid = next((k for k in state.soil_maps if k.startswith(prefix)), None)
        if sid is None or state.terrain is None:
            return
        if state.soil_layer is None or state.soil_layer.id != sid:
            self.load_soil_map(str(state.terrain["id"]), sid)

    def load_soil_map(self, terrain_id: str, soil_map_id: str) -> None:
        """Read a map's classes and show it (if this tab still shows its terrain)."""
        state = self.state

        def got(record: dict[str, Any]) -> None:
            if not state.is_terrain(terrain_id):
                return
            layer = SoilLayer.from_api(record)
            grid = state.grid
            if grid is not None and grid.step > 1:  # a terrain read in blocks: block modes
                layer = layer.on_blocks(grid.step)
            if grid is not None and layer.classes.shape != grid.elevation_m.shape:
                rows, cols = layer.classes.shape
                state.notify(
                    "Soil map not shown",
                    f"soil map {soil_map_id[:8]} is {rows}×{cols}, the terrain "
                    f"{grid.rows}×{grid.cols}.",
                    error=True,
                )
                return
            record = {k: v for k, v in record.items() if k != "classes"}
            state.soil_maps[str(record["id"])] = record
            state.soil_layer = layer
            self._refresh_choices()
            self._describe()
            self.page.terrain_panel.draw_terrain()

        state.call(
            lambda api: api.soil_map(terrain_id, soil_map_id, classes=True),
            got,
            f"reading soil map {soil_map_id[:8]}",
        )

    def _describe(self) -> None:
        layer = self.state.soil_layer
        if layer is None:
            self.soil_map_md.content = NO_MAP_TEXT
            return
        shares = ", ".join(f"{n} {100 * f:.0f} %" for n, f in sorted(layer.fractions().items()))
        self.soil_map_md.content = (
            f"Soil map `{layer.id[:8]}` ({shares}) colours the terrain and is used by the next run."
        )

    # --- painting regions -------------------------------------------------------------------
    def add_vertex(self, xy: tuple[float, float]) -> None:
        """A DEM-frame vertex of the soil region being painted."""
        self.polygon.append(xy)
        self._draw_regions()

    def _draw_regions(self) -> None:
        """The regions added (closed outlines in their soil's colour) and the one being
        painted (white vertices and outline)."""
        for node in self.nodes:
            with contextlib.suppress(Exception):
                node.remove()
        self.nodes = []
        if self.state.grid is None:
            return
        outlines: list[Outline] = [
            (r["polygon_m"], SOIL_RGB.get(r["soil"], UNKNOWN_SOIL_RGB)) for r in self.regions
        ]
        if self.polygon:
            outlines.append((self.polygon, cmp.OPERATOR_RGB))
        for k, outline in enumerate(outlines):
            self._draw_outline(k, outline)
        added = "; ".join(f"{r['soil']} ({len(r['polygon_m'])} vertices)" for r in self.regions)
        self.region_md.content = (
            f"painting: {len(self.polygon)} vertex(es)" if self.polygon else "_No region vertices._"
        ) + (f"  \nregions to save: {added}" if added else "")

    def _draw_outline(self, k: int, outline: Outline) -> None:
        grid = self.state.grid
        assert grid is not None
        scene = self.state.client.scene
        polygon, rgb = outline
        xy = np.asarray(polygon, dtype=np.float64)
        z = grid.height_at(xy[:, 0], xy[:, 1])
        for i, ((x, y), h) in enumerate(zip(polygon, z, strict=True)):
            self.nodes.append(
                scene.add_icosphere(
                    f"/soil_regions/r{k}/v{i}",
                    radius=0.04,
                    color=rgb,
                    position=scene_point(float(x), float(y), float(h) + 0.04),
                )
            )
        if len(xy) >= 2:
            ring = np.vstack([xy, xy[:1]]) if len(xy) >= 3 else xy
            points = drape(grid, ring, PATH_LIFT_M)
            self.nodes.append(
                scene.add_line_segments(
                    f"/soil_regions/r{k}/outline",
                    np.stack([points[:-1], points[1:]], axis=1),
                    rgb,
                    thickness=3.0,
                    thickness_units="screen",
                )
            )

    def _add_region(self) -> None:
        if len(self.polygon) < 3:
            self.state.notify(
                "Too few vertices",
                "a region needs at least three vertices: press Paint soil region and click "
                "its corners on the terrain.",
                error=True,
            )
            return
        self.regions.append(
            {"polygon_m": [list(v) for v in self.polygon], "soil": self.region_soil.value}
        )
        self.polygon = []
        self._draw_regions()

    def _clear_regions(self) -> None:
        self.polygon, self.regions = [], []
        self._draw_regions()

    # --- saving a map -----------------------------------------------------------------------
    def _saved(self, record: dict[str, Any]) -> None:
        self.state.soil_maps[str(record["id"])] = record
        self._refresh_choices()
        self.state.notify(
            "Soil map saved", f"soil map {str(record['id'])[:8]} is used by the next run."
        )
        self.load_soil_map(str(record["terrain_id"]), str(record["id"]))
        self.page.terrain_panel.colour_by_soil()

    def _save_soil_map(self) -> None:
        state = self.state
        if state.terrain is None:
            state.notify("No terrain", "pick the demo terrain or upload a DEM first.", error=True)
            return
        if len(self.polygon) >= 3:  # the region still being painted counts too
            self._add_region()
        if not self.regions:
            state.notify(
                "No regions",
                "paint at least one region (Paint soil region, click three or more corners, "
                "Add region) before saving.",
                error=True,
            )
            return
        terrain_id = str(state.terrain["id"])
        presets = state.shared.presets or {}
        default = self.page.plans_panel.uniform_soil() or presets.get(
            "default_soil", "lunar-regolith-simulant"
        )
        regions = list(self.regions)

        def saved(record: dict[str, Any]) -> None:
            self._clear_regions()
            self._saved(record)

        state.call(
            lambda api: api.paint_soil_map(terrain_id, str(default), regions),
            saved,
            "saving the soil map",
        )

    def _on_soil_upload(self) -> None:
        state = self.state
        file = self.soil_upload.value
        if state.terrain is None:
            state.notify("No terrain", "pick the demo terrain or upload a DEM first.", error=True)
            return
        if not file.content:
            state.notify("Upload refused", f"{file.name} is empty.", error=True)
            return
        terrain_id = str(state.terrain["id"])
        legend = self.soil_legend_text.value.strip()
        content, filename = file.content, file.name
        state.call(
            lambda api: api.upload_soil_map_bytes(terrain_id, content, filename, legend),
            self._saved,
            f"uploading the soil classes {filename}",
        )
