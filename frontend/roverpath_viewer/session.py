"""One browser tab: its GUI, its scene and its state (terrain, plan, playback).

viser gives every connected tab a :class:`viser.ClientHandle` with its own ``gui`` and
``scene``; a :class:`Session` builds the whole page on them when the tab connects, so two tabs
can look at different terrains and plans without seeing each other's. What tabs share lives in
:class:`SharedState` (the API runner, the presets, the list of plans this viewer has seen).

Page layout: the main panel (left) holds the workflow (terrain, start and goal, presets, run,
progress, earlier plans), the view options and the playback controls; a panel docked on the
right holds the comparison (recommendation, table, charts).

Typing: viser 1.1.1 defines the setter of a GUI input's ``value`` apart from its getter (a
method sits between them), which mypy reads as a read-only property; every ``handle.value = x``
here carries ``# type: ignore[misc]`` for that alone (the assignment is viser's ordinary sync).
"""

from __future__ import annotations

import contextlib
import json
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import plotly.graph_objects as go
import trimesh
import viser

from roverpath.client import TERMINAL, RoverpathClient
from roverpath_viewer import comparison as cmp
from roverpath_viewer.api_calls import ApiRunner
from roverpath_viewer.playback import (
    PLAYBACK_SPEEDS,
    RoverShape,
    Track,
    quat_about_z,
    speed_factor,
)
from roverpath_viewer.terrain_view import (
    COLOUR_MODES,
    SOIL_RGB,
    UNKNOWN_SOIL_RGB,
    DisplayMesh,
    SoilLayer,
    TerrainGrid,
    display_mesh,
    drape,
    legend_range,
    nice_scale_m,
    soil_legend_html,
    vertex_colours,
)
from roverpath_viewer.uploads import UploadGate, UploadLimit, UploadLimits, human_bytes, refusal

COMPARISON_WIDTH_PX = 600
FRAME_S = 1 / 20  # playback refresh of the rover poses
TEXT_EVERY = 4  # slider and readout every 4th frame (5 Hz): GUI re-renders cost more
PATH_LIFT_M = 0.03  # paths float this far above the surface, so the mesh never hides them
ALL_SIDE_BY_SIDE = "all side by side"
PATH_MODE = "path waypoint"
SOIL_MODE = "soil vertex"
CLICK_MODES = ("off", "start", "goal", PATH_MODE, SOIL_MODE)
PATH_DONE = ("queued", "running")  # an operator path in these is still on its way
POLL_S = 0.5
PLAN_WAIT_S = 6 * 3600.0


@dataclass
class SharedState:
    runner: ApiRunner
    limits: UploadLimits = field(default_factory=UploadLimits)
    presets: dict[str, Any] | None = None
    plans: list[dict[str, Any]] = field(default_factory=list)  # newest first
    lock: threading.Lock = field(default_factory=threading.Lock)

    def remember_plan(self, plan: dict[str, Any]) -> None:
        with self.lock:
            self.plans = [p for p in self.plans if p["id"] != plan["id"]]
            self.plans.insert(
                0,
                {
                    "id": plan["id"],
                    "status": plan.get("status", "?"),
                    "created_at": plan.get("created_at", time.time()),
                    "terrain_id": plan.get("terrain_id"),
                },
            )

    def remember_listed(self, items: list[dict[str, Any]]) -> None:
        """Plans the API lists (GET /api/v1/plans) beside the ones this viewer has seen."""
        with self.lock:
            known = {p["id"]: p for p in self.plans}
            for item in items:
                known[item["id"]] = {
                    "id": item["id"],
                    "status": item.get("status", "?"),
                    "created_at": item.get("created_at", 0.0),
                    "terrain_id": item.get("terrain_id"),
                }
            self.plans = sorted(known.values(), key=lambda p: -float(p["created_at"]))

    def plan_choices(self) -> list[str]:
        with self.lock:
            return [
                f"{p['id'][:8]} · {time.strftime('%H:%M:%S', time.localtime(p['created_at']))}"
                f" · {p['status']}"
                for p in self.plans
            ]

    def plan_id_of(self, choice: str) -> str | None:
        prefix = choice.split(" ", 1)[0]
        with self.lock:
            return next((p["id"] for p in self.plans if p["id"].startswith(prefix)), None)


@dataclass
class RoverNodes:
    frame: viser.FrameHandle
    wheels: list[viser.FrameHandle]


class Session:
    """The page of one tab."""

    def __init__(self, client: viser.ClientHandle, shared: SharedState) -> None:
        self.client = client
        self.shared = shared
        self.runner = shared.runner
        self.closed = threading.Event()
        # state
        self.terrain: dict[str, Any] | None = None
        self.grid: TerrainGrid | None = None
        self.mesh: DisplayMesh | None = None
        self.plan: dict[str, Any] | None = None
        self.result: dict[str, Any] | None = None
        self.tracks: dict[str, Track] = {}
        self.rovers: dict[str, RoverNodes] = {}
        self.paths: dict[str, viser.LineSegmentsHandle] = {}
        self.operator_paths: list[dict[str, Any]] = []  # this plan's, as the API lists them
        self.series: dict[str, dict[str, list[Any]]] = {}  # label → trajectory columns
        self.scene_extras: dict[str, Any] = {}  # operator-path labels and other plan nodes
        self.draft: list[tuple[float, float]] = []  # the operator path being drawn
        self.draft_nodes: list[Any] = []
        self.soil_layer: SoilLayer | None = None  # the soil map shown and used by the next run
        self.soil_maps: dict[str, dict[str, Any]] = {}  # this terrain's, by id
        self.soil_polygon: list[tuple[float, float]] = []  # the region being painted
        self.soil_regions: list[dict[str, Any]] = []  # added, not saved yet
        self.soil_nodes: list[Any] = []
        self.shape = RoverShape()
        self.t_s = 0.0
        self.playing = False
        self._setting_slider = False
        self._follow_token = 0
        self._view_token = 0  # bumped whenever the shown plan is cleared
        self._runs_lock = threading.RLock()  # runs arrive from several API threads
        # before the upload button exists, so that no transfer can start ungated
        self.upload_gate = UploadGate(client, shared.limits.current, self._refuse_upload)
        self.gated_uploads = self.upload_gate.install()
        self._build_gui()
        self._thread = threading.Thread(target=self._playback_loop, daemon=True)
        self._thread.start()
        self._picking = False
        self.call(lambda api: api.presets(), self._show_presets, "reading the presets")
        self._read_upload_limit()
        self._load_plan_list()

    # --- plumbing ---------------------------------------------------------------------------
    def notify(self, title: str, body: str, *, error: bool = False) -> None:
        if self.closed.is_set():
            return
        with contextlib.suppress(Exception):  # the tab may have gone meanwhile
            self.client.add_notification(
                title,
                body,
                color="red" if error else "blue",
                auto_close_seconds=12.0 if error else 5.0,
            )

    def call(
        self,
        fn: Callable[[RoverpathClient], Any],
        on_done: Callable[[Any], None],
        what: str,
        on_failure: Callable[[], None] | None = None,
    ) -> None:
        """Run an API call off the UI thread; slow calls and failures show a notification."""

        def on_error(sentence: str) -> None:
            self.notify(f"Failed: {what}", sentence, error=True)
            if on_failure is not None and not self.closed.is_set():
                on_failure()

        def on_slow() -> Callable[[], None]:
            handle = self.client.add_notification(
                "Waiting for the API", f"still {what}…", loading=True, with_close_button=True
            )
            return handle.remove

        def done(value: Any) -> None:
            if not self.closed.is_set():
                on_done(value)

        self.runner.submit(fn, on_done=done, on_error=on_error, on_slow=on_slow)

    def close(self) -> None:
        self.closed.set()

    # --- GUI --------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.client.gui
        gui.configure_theme(control_width="medium", dark_mode=False, show_logo=False)
        gui.add_markdown(f"**roverpath** · API `{self.runner.api_url}`")

        with gui.add_folder("1 · Terrain"):
            self.demo_button = gui.add_button("Demo terrain", icon=viser.Icon.MOUNTAIN)
            self.demo_button.on_click(lambda _: self._load_demo())
            self.resolution = gui.add_number(
                "cell size m", 0.0, min=0.0, step=0.01, hint="for .npy/.csv/.png (0: from file)"
            )
            self.upload = gui.add_upload_button(
                "Upload DEM",
                icon=viser.Icon.UPLOAD,
                hint="GeoTIFF, .npy, .asc, .csv, PNG, PDS3/PDS4, ISIS3",
            )
            self.upload.on_upload(lambda _: self._on_upload())
            self.upload_md = gui.add_markdown("_Reading the API's upload limit…_")
            self.terrain_md = gui.add_markdown("_No terrain yet: pick the demo or upload a DEM._")

        with gui.add_folder("2 · Start, goal, presets"):
            self.start = gui.add_vector2("start x, y m", (1.0, 1.0), step=0.01)
            self.goal = gui.add_vector2("goal x, y m", (7.0, 7.0), step=0.01)
            self.start.on_update(lambda _: self._draw_markers())
            self.goal.on_update(lambda _: self._draw_markers())
            self.click_mode = gui.add_dropdown("click sets", CLICK_MODES, initial_value="off")
            self.click_mode.on_update(lambda _: self._update_picking())
            self.rover = gui.add_dropdown("rover", ("default",), initial_value="default")
            self.soil = gui.add_dropdown("soil", ("(default)",), initial_value="(default)")
            self.samples = gui.add_number(
                "soil samples",
                0,
                min=0,
                max=500,
                step=1,
                hint="soil Monte Carlo: runs per candidate on soils drawn around the preset "
                "(0 = off; each is a full simulation)",
            )
            self.seed = gui.add_number("seed", 1, min=0, step=1, hint="seed of the soil draws")
            self.run_button = gui.add_button("Run plan", icon=viser.Icon.PLAYER_PLAY, color="teal")
            self.run_button.on_click(lambda _: self._run_plan())
            self.progress = gui.add_progress_bar(0.0, animated=False)
            self.progress_md = gui.add_markdown("_No plan running._")

        with gui.add_folder("3 · Earlier plans"):
            self.plans = gui.add_dropdown("plan", ("(none yet)",), initial_value="(none yet)")
            self.plan_id_text = gui.add_text("or plan id", "")
            open_button = gui.add_button("Open plan", icon=viser.Icon.FOLDER_OPEN)
            open_button.on_click(lambda _: self._open_chosen_plan())
            list_button = gui.add_button("Refresh list", icon=viser.Icon.REFRESH)
            list_button.on_click(lambda _: self._load_plan_list())

        with gui.add_folder("4 · Operator path"):
            gui.add_markdown(
                "**Draw path**, then click waypoints on the terrain (DEM frame, driven as "
                "drawn, no smoothing); **Evaluate path** drives it on the open plan."
            )
            self.draw_button = gui.add_button("Draw path", icon=viser.Icon.PENCIL)
            self.draw_button.on_click(lambda _: self._set_click_mode(PATH_MODE))
            self.path_name = gui.add_text("path name", "")
            self.draft_md = gui.add_markdown("_No waypoints._")
            clear_button = gui.add_button("Clear path", icon=viser.Icon.ERASER)
            clear_button.on_click(lambda _: self._clear_draft())
            self.evaluate_button = gui.add_button(
                "Evaluate path", icon=viser.Icon.ROUTE, color="teal"
            )
            self.evaluate_button.on_click(lambda _: self._evaluate_draft())
            self.path_upload = gui.add_upload_button(
                "Upload path file",
                icon=viser.Icon.UPLOAD,
                hint="CSV x_m,y_m (DEM frame) or GeoJSON",
            )
            self.path_upload.on_upload(lambda _: self._on_path_upload())
            self.paths_md = gui.add_markdown("")

        with gui.add_folder("5 · Soil map"):
            self.soil_map_choice = gui.add_dropdown("soil map", ("(none)",), initial_value="(none)")
            self.soil_map_choice.on_update(lambda _: self._choose_soil_map())
            self.soil_map_md = gui.add_markdown(
                "_No soil map: runs use the uniform soil preset. The chosen map colours the "
                "terrain (colour by soil class) and is used by the next run._"
            )
            paint_button = gui.add_button("Paint soil region", icon=viser.Icon.BRUSH)
            paint_button.on_click(lambda _: self._set_click_mode(SOIL_MODE))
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

        with gui.add_folder("Export"):
            self.export_choice = gui.add_dropdown(
                "export path", ("(none)",), initial_value="(none)"
            )
            self.waypoints_button = gui.add_button(
                "Waypoints CSV", icon=viser.Icon.DOWNLOAD, disabled=True
            )
            self.waypoints_button.on_click(lambda _: self._download("waypoints"))
            self.trajectory_button = gui.add_button(
                "Trajectory CSV", icon=viser.Icon.DOWNLOAD, disabled=True
            )
            self.trajectory_button.on_click(lambda _: self._download("trajectory"))
            self.geojson_button = gui.add_button(
                "GeoJSON of all paths", icon=viser.Icon.DOWNLOAD, disabled=True
            )
            self.geojson_button.on_click(lambda _: self._download("geojson"))
            self.export_md = gui.add_markdown("_Open a plan to export its paths._")

        with gui.add_folder("View"):
            self.colour_mode = gui.add_dropdown(
                "colour by", COLOUR_MODES, initial_value=COLOUR_MODES[0]
            )
            self.colour_mode.on_update(lambda _: self._draw_terrain())
            self.colour_md = gui.add_markdown("")
            self.show_grid = gui.add_checkbox("grid and scale bar", True)
            self.show_grid.on_update(lambda _: self._draw_grid())
            self.legend = gui.add_html("<em>no candidates yet</em>")

        with gui.add_folder("Playback"):
            self.rover_choice = gui.add_dropdown(
                "rovers", (ALL_SIDE_BY_SIDE,), initial_value=ALL_SIDE_BY_SIDE
            )
            self.rover_choice.on_update(lambda _: self._apply_visibility())
            self.play_button = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY, disabled=True)
            self.play_button.on_click(lambda _: self._toggle_play())
            self.time_slider = gui.add_slider(
                "time s", min=0.0, max=1.0, step=0.1, initial_value=0.0, disabled=True
            )
            self.time_slider.on_update(lambda _: self._on_slider())
            self.speed = gui.add_dropdown("speed", PLAYBACK_SPEEDS, initial_value="10×")
            self.time_md = gui.add_markdown("t = – (not simulated)")

        panel = gui.add_panel()
        with panel.add_tab("Comparison", viser.Icon.TABLE):
            self.recommend_md = gui.add_markdown("_Run or open a plan to compare its candidates._")
            self.table_md = gui.add_markdown("")
            self.risk_md = gui.add_markdown("")
            self.energy_plot = gui.add_plotly(
                go.Figure(),
                config={"displayModeBar": False},
                aspect=cmp.ENERGY_HEIGHT_PX / COMPARISON_WIDTH_PX,
                visible=False,
            )
            self.pareto_plot = gui.add_plotly(
                go.Figure(),
                config={"displayModeBar": False},
                aspect=cmp.PARETO_HEIGHT_PX / COMPARISON_WIDTH_PX,
                visible=False,
            )
            attitude, power = cmp.charts({}, [])
            # viser 1.1.1 sizes the plot as height = width × aspect (not width / height)
            quiet = {"displayModeBar": False}
            self.attitude_plot = gui.add_plotly(
                attitude,
                config=quiet,
                aspect=cmp.ATTITUDE_HEIGHT_PX / COMPARISON_WIDTH_PX,
                visible=False,
            )
            self.power_plot = gui.add_plotly(
                power, config=quiet, aspect=cmp.POWER_HEIGHT_PX / COMPARISON_WIDTH_PX, visible=False
            )
            self.charts_md = gui.add_markdown("")
        panel.dock_right()
        panel.set_width(COMPARISON_WIDTH_PX)
        gui.main_panel.dock_left()

    # --- presets ----------------------------------------------------------------------------
    def _show_presets(self, presets: dict[str, Any]) -> None:
        self.shared.presets = presets
        rovers = [r["name"] for r in presets.get("rovers", [])] or ["default"]
        soils = [s.get("name", "?") for s in presets.get("soils", [])]
        self.rover.options = rovers
        self.rover.value = presets.get("default_rover", rovers[0])  # type: ignore[misc]
        if soils:
            self.soil.options = soils
            self.soil.value = presets.get("default_soil", soils[0])  # type: ignore[misc]
            self.region_soil.options = soils
            self.region_soil.value = "lete-sand" if "lete-sand" in soils else soils[0]  # type: ignore[misc]
        self._update_shape()

    def _update_shape(self) -> None:
        presets = self.shared.presets or {}
        preset = next((r for r in presets.get("rovers", []) if r["name"] == self.rover.value), None)
        self.shape = RoverShape.from_preset(preset)

    # --- terrain ----------------------------------------------------------------------------
    def _load_demo(self) -> None:
        self.call(
            lambda api: api.fractal_terrain(demo=True),
            self._fetch_terrain,
            "making the demo terrain",
        )

    def _limit_line(self, problem: str = "") -> str:
        """The line under the upload button: the limit in force and where it comes from."""
        if problem:
            return (
                f"_Files up to {self.shared.limits.current().describe()}; the API's own limit "
                f"could not be read ({problem}); the API checks again._"
            )
        return f"_Files up to {self.shared.limits.current().describe()}._"

    def _read_upload_limit(self) -> None:
        """``GET /limits`` for this tab (the API may have restarted with another limit); a
        failure only leaves the line saying so (the presets call already reports an API that
        does not answer)."""

        def done(limits: dict[str, int]) -> None:
            self.shared.limits.set_api_limit(limits["max_upload_bytes"])
            if not self.closed.is_set():
                self.upload_md.content = self._limit_line()

        def failed(sentence: str) -> None:
            if not self.closed.is_set():
                self.upload_md.content = self._limit_line(sentence)

        self.runner.submit(lambda api: api.limits(), on_done=done, on_error=failed)

    def _refuse_upload(self, name: str, size: int, limit: UploadLimit) -> None:
        sentence = refusal(name, size, limit)
        self.notify("Upload refused", sentence or f"{name} is over the limit.", error=True)

    def _on_upload(self) -> None:
        file = self.upload.value
        size = len(file.content)
        limit = self.shared.limits.current()
        if refusal(file.name, size, limit) is not None:  # no gate, or the limit fell meanwhile
            self._refuse_upload(file.name, size, limit)
            return
        if size == 0:
            self.notify("Upload refused", f"{file.name} is empty.", error=True)
            return
        resolution = float(self.resolution.value) or None
        name, content = file.name, file.content
        self.notify("Uploading", f"{name} ({human_bytes(size)})")
        self.call(
            lambda api: api.upload_terrain_bytes(content, name, resolution_m=resolution),
            self._fetch_terrain,
            f"uploading {name}",
        )

    def _fetch_terrain(self, record: dict[str, Any]) -> None:
        def fetch(api: RoverpathClient) -> tuple[dict[str, Any], TerrainGrid]:
            return record, TerrainGrid.from_api(api.elevation(record["id"]))

        self.call(fetch, self._show_terrain, "reading the elevation grid")

    def _show_terrain(
        self, loaded: tuple[dict[str, Any], TerrainGrid], *, reset: bool = True
    ) -> None:
        record, grid = loaded
        same_terrain = self.terrain is not None and self.terrain["id"] == record["id"]
        self.terrain, self.grid = record, grid
        self.mesh = display_mesh(grid)
        if reset or not same_terrain:  # soil maps belong to one terrain
            self._reset_soil()
        if reset:
            self._clear_plan()
            # an eighth of the map's size in from the lower-left and upper-right corners, in the
            # DEM frame (origin at the lower-left cell centre): (1, 1) and (7, 7) m on the 8 m
            # demo, its default start and goal
            sx, sy = grid.cols * grid.resolution_m, grid.rows * grid.resolution_m
            self.start.value = (round(0.125 * sx, 2), round(0.125 * sy, 2))  # type: ignore[misc]
            self.goal.value = (round(0.875 * sx, 2), round(0.875 * sy, 2))  # type: ignore[misc]
        decimated = (
            f"shown every {self.mesh.stride} cells ({self.mesh.rows.size}×{self.mesh.cols.size})"
            if self.mesh.stride > 1
            else "shown at full resolution"
        )
        self.terrain_md.content = (
            f"**{record.get('name') or record.get('source_format', 'terrain')}** "
            f"`{record['id'][:8]}`  \n{grid.rows}×{grid.cols} cells of "
            f"{grid.resolution_m:g} m, {decimated}; z {record['z_min_m']:.2f} to "
            f"{record['z_max_m']:.2f} m"
        )
        self._draw_terrain()
        self._draw_grid()
        self._draw_markers()
        self._aim_camera()

    def _draw_terrain(self) -> None:
        if self.grid is None or self.mesh is None:
            return
        mode = self.colour_mode.value
        soil = self.soil.value if self.soil.value != "(default)" else None
        layer = self.soil_layer
        if layer is not None and layer.classes.shape != self.grid.elevation_m.shape:
            layer = None
        rgb = vertex_colours(self.grid, self.mesh, mode, soil, layer)
        rgba = np.column_stack([rgb, np.full(len(rgb), 255, np.uint8)])
        mesh = trimesh.Trimesh(
            vertices=self.mesh.vertices, faces=self.mesh.faces, vertex_colors=rgba, process=False
        )
        self.client.scene.add_mesh_trimesh("/terrain", mesh, cast_shadow=False)
        self.colour_md.content = legend_range(self.grid, mode)
        if mode == "soil class":
            self.colour_md.content += "  \n" + soil_legend_html(layer, soil)

    def _draw_grid(self) -> None:
        if self.grid is None:
            return
        visible = bool(self.show_grid.value)
        x0, x1, y0, y1 = self.grid.extent_m
        z_floor = float(np.nanmin(self.grid.elevation_m)) - 0.02
        span = max(x1 - x0, y1 - y0)
        cell = nice_scale_m(span)
        scene = self.client.scene
        scene.add_grid(
            "/grid",
            width=x1 - x0,
            height=y1 - y0,
            cell_size=cell / 2,
            section_size=cell,
            position=((x0 + x1) / 2, (y0 + y1) / 2, z_floor),
            visible=visible,
        )
        # scale bar along the southern edge, just outside the map
        y_bar = y0 - 0.04 * span
        z_bar = float(np.nanmax(self.grid.elevation_m)) + 0.01
        points = np.array([[[x0, y_bar, z_bar], [x0 + cell, y_bar, z_bar]]])
        ticks = np.array(
            [
                [[x, y_bar - 0.01 * span, z_bar], [x, y_bar + 0.01 * span, z_bar]]
                for x in (x0, x0 + cell)
            ]
        )
        scene.add_line_segments(
            "/scale/bar",
            np.concatenate([points, ticks]),
            (20, 20, 20),
            thickness=3.0,
            thickness_units="screen",
            visible=visible,
        )
        scene.add_label(
            "/scale/label",
            f"{cell:g} m",
            position=(x0 + cell / 2, y_bar - 0.03 * span, z_bar),
            visible=visible,
        )

    def _draw_markers(self) -> None:
        if self.grid is None:
            return
        scene = self.client.scene
        for name, value, rgb in (
            ("start", self.start.value, (255, 255, 255)),
            ("goal", self.goal.value, (25, 25, 25)),
        ):
            x, y = float(value[0]), float(value[1])
            z = float(self.grid.height_at(x, y))
            if not math.isfinite(z):
                z = float(np.nanmax(self.grid.elevation_m))
            scene.add_icosphere(
                f"/markers/{name}", radius=0.08, color=rgb, position=(x, y, z + 0.08)
            )
            scene.add_label(f"/markers/{name}_label", name, position=(x, y, z + 0.3))

    def _aim_camera(self) -> None:
        if self.grid is None:
            return
        x0, x1, y0, y1 = self.grid.extent_m
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        span = max(x1 - x0, y1 - y0)
        z = float(np.nanmean(self.grid.elevation_m))
        self.client.camera.up_direction = (0.0, 0.0, 1.0)
        self.client.camera.position = (cx + 0.05 * span, cy - 1.05 * span, z + 0.95 * span)
        self.client.camera.look_at = (cx, cy + 0.02 * span, z)

    def _update_picking(self) -> None:
        """Listen to scene clicks only while a click sets the start or goal (viser shows
        the picking cursor while a click callback is registered)."""
        want = self.click_mode.value != "off"
        if want and not self._picking:
            self.client.scene.on_click()(self._on_scene_click)
        elif not want and self._picking:
            self.client.scene.remove_click_callback(self._on_scene_click)
        self._picking = want

    def _on_scene_click(self, event: viser.SceneClickEvent) -> None:
        mode = self.click_mode.value
        if mode == "off" or self.grid is None:
            return
        hit = self.grid.ray_hit(event.ray_origin, event.ray_direction)
        if hit is None:
            self.notify("Not on the terrain", "that click missed the map; click on the surface.")
            return
        if mode == PATH_MODE:
            self.draft.append((round(hit[0], 3), round(hit[1], 3)))
            self._draw_draft()
            return
        if mode == SOIL_MODE:
            self._add_soil_vertex((round(hit[0], 3), round(hit[1], 3)))
            return
        target = self.start if mode == "start" else self.goal
        target.value = (round(hit[0], 2), round(hit[1], 2))  # type: ignore[misc]
        # start, then goal, then done: the usual order of picking (off this callback's thread,
        # since switching to "off" removes the callback that is running)
        following = "goal" if mode == "start" else "off"
        self.runner.run_in_background(lambda: setattr(self.click_mode, "value", following))

    # --- soil maps --------------------------------------------------------------------------
    def _reset_soil(self) -> None:
        """A new terrain: no soil map chosen, no region being painted; list its maps."""
        self.soil_layer = None
        self.soil_maps = {}
        self.soil_polygon, self.soil_regions = [], []
        self._draw_soil_polygon()
        self.soil_map_choice.options = ("(none)",)
        self.soil_map_choice.value = "(none)"  # type: ignore[misc]
        self._describe_soil_map()
        if self.terrain is not None:
            terrain_id = str(self.terrain["id"])

            def got(maps: list[dict[str, Any]]) -> None:
                if self.terrain is not None and self.terrain["id"] == terrain_id:
                    for record in maps:
                        self.soil_maps[str(record["id"])] = record
                    self._refresh_soil_choices()

            self.call(lambda api: api.soil_maps(terrain_id), got, "listing the soil maps")

    def _soil_choice_of(self, record: dict[str, Any]) -> str:
        names = "+".join(sorted(set(record.get("legend", {}).values())))
        return f"{str(record['id'])[:8]} · {record.get('name') or names}"

    def _refresh_soil_choices(self) -> None:
        options = ["(none)", *(self._soil_choice_of(r) for r in self.soil_maps.values())]
        current = self.soil_map_choice.value
        self.soil_map_choice.options = options
        if self.soil_layer is not None:
            current = self._soil_choice_of(
                self.soil_maps.get(self.soil_layer.id, {"id": self.soil_layer.id})
            )
        if current in options:
            self.soil_map_choice.value = current  # type: ignore[misc]

    def _choose_soil_map(self) -> None:
        choice = self.soil_map_choice.value
        if choice == "(none)":
            if self.soil_layer is not None:
                self.soil_layer = None
                self._describe_soil_map()
                self._draw_terrain()
            return
        prefix = choice.split(" ", 1)[0]
        sid = next((k for k in self.soil_maps if k.startswith(prefix)), None)
        if sid is None or self.terrain is None:
            return
        if self.soil_layer is None or self.soil_layer.id != sid:
            self._load_soil_map(str(self.terrain["id"]), sid)

    def _load_soil_map(self, terrain_id: str, soil_map_id: str) -> None:
        def got(record: dict[str, Any]) -> None:
            if self.terrain is None or self.terrain["id"] != terrain_id:
                return
            layer = SoilLayer.from_api(record)
            if self.grid is not None and layer.classes.shape != self.grid.elevation_m.shape:
                self.notify(
                    "Soil map not shown",
                    f"soil map {soil_map_id[:8]} is {layer.classes.shape[0]}×"
                    f"{layer.classes.shape[1]}, the terrain {self.grid.rows}×{self.grid.cols}.",
                    error=True,
                )
                return
            record = {k: v for k, v in record.items() if k != "classes"}
            self.soil_maps[str(record["id"])] = record
            self.soil_layer = layer
            self._refresh_soil_choices()
            self._describe_soil_map()
            self._draw_terrain()

        self.call(
            lambda api: api.soil_map(terrain_id, soil_map_id, classes=True),
            got,
            f"reading soil map {soil_map_id[:8]}",
        )

    def _describe_soil_map(self) -> None:
        layer = self.soil_layer
        if layer is None:
            self.soil_map_md.content = (
                "_No soil map: runs use the uniform soil preset. The chosen map colours the "
                "terrain (colour by soil class) and is used by the next run._"
            )
            return
        shares = ", ".join(f"{n} {100 * f:.0f} %" for n, f in sorted(layer.fractions().items()))
        self.soil_map_md.content = (
            f"Soil map `{layer.id[:8]}` ({shares}) colours the terrain and is used by the next run."
        )

    def _add_soil_vertex(self, xy: tuple[float, float]) -> None:
        """A vertex of the soil region being painted."""
        self.soil_polygon.append(xy)
        self._draw_soil_polygon()

    def _draw_soil_polygon(self) -> None:
        """The regions added (closed outlines in their soil's colour) and the one being
        painted (white vertices and outline)."""
        for node in self.soil_nodes:
            with contextlib.suppress(Exception):
                node.remove()
        self.soil_nodes = []
        if self.grid is None:
            return
        scene = self.client.scene
        outlines = [
            (r["polygon_m"], SOIL_RGB.get(r["soil"], UNKNOWN_SOIL_RGB)) for r in self.soil_regions
        ]
        if self.soil_polygon:
            outlines.append((self.soil_polygon, cmp.OPERATOR_RGB))
        for k, (polygon, rgb) in enumerate(outlines):
            xy = np.asarray(polygon, dtype=np.float64)
            z = self.grid.height_at(xy[:, 0], xy[:, 1])
            for i, ((x, y), h) in enumerate(zip(polygon, z, strict=True)):
                self.soil_nodes.append(
                    scene.add_icosphere(
                        f"/soil_regions/r{k}/v{i}",
                        radius=0.04,
                        color=rgb,
                        position=(float(x), float(y), float(h) + 0.04),
                    )
                )
            if len(xy) >= 2:
                ring = np.vstack([xy, xy[:1]]) if len(xy) >= 3 else xy
                points = drape(self.grid, ring, PATH_LIFT_M)
                self.soil_nodes.append(
                    scene.add_line_segments(
                        f"/soil_regions/r{k}/outline",
                        np.stack([points[:-1], points[1:]], axis=1),
                        rgb,
                        thickness=3.0,
                        thickness_units="screen",
                    )
                )
        added = "; ".join(
            f"{r['soil']} ({len(r['polygon_m'])} vertices)" for r in self.soil_regions
        )
        self.region_md.content = (
            f"painting: {len(self.soil_polygon)} vertex(es)"
            if self.soil_polygon
            else "_No region vertices._"
        ) + (f"  \nregions to save: {added}" if added else "")

    def _add_region(self) -> None:
        if len(self.soil_polygon) < 3:
            self.notify(
                "Too few vertices",
                "a region needs at least three vertices: press Paint soil region and click "
                "its corners on the terrain.",
                error=True,
            )
            return
        self.soil_regions.append(
            {"polygon_m": [list(v) for v in self.soil_polygon], "soil": self.region_soil.value}
        )
        self.soil_polygon = []
        self._draw_soil_polygon()

    def _clear_regions(self) -> None:
        self.soil_polygon, self.soil_regions = [], []
        self._draw_soil_polygon()

    def _soil_saved(self, record: dict[str, Any]) -> None:
        self.soil_maps[str(record["id"])] = record
        self._refresh_soil_choices()
        self.notify("Soil map saved", f"soil map {str(record['id'])[:8]} is used by the next run.")
        self._load_soil_map(str(record["terrain_id"]), str(record["id"]))
        self.colour_mode.value = "soil class"  # type: ignore[misc]

    def _save_soil_map(self) -> None:
        if self.terrain is None:
            self.notify("No terrain", "pick the demo terrain or upload a DEM first.", error=True)
            return
        if len(self.soil_polygon) >= 3:  # the region still being painted counts too
            self._add_region()
        if not self.soil_regions:
            self.notify(
                "No regions",
                "paint at least one region (Paint soil region, click three or more corners, "
                "Add region) before saving.",
                error=True,
            )
            return
        terrain_id = str(self.terrain["id"])
        presets = self.shared.presets or {}
        default = (
            self.soil.value
            if self.soil.value != "(default)"
            else presets.get("default_soil", "lunar-regolith-simulant")
        )
        regions = list(self.soil_regions)

        def saved(record: dict[str, Any]) -> None:
            self._clear_regions()
            self._soil_saved(record)

        self.call(
            lambda api: api.paint_soil_map(terrain_id, str(default), regions),
            saved,
            "saving the soil map",
        )

    def _on_soil_upload(self) -> None:
        file = self.soil_upload.value
        if self.terrain is None:
            self.notify("No terrain", "pick the demo terrain or upload a DEM first.", error=True)
            return
        if not file.content:
            self.notify("Upload refused", f"{file.name} is empty.", error=True)
            return
        terrain_id = str(self.terrain["id"])
        legend = self.soil_legend_text.value.strip()
        content, filename = file.content, file.name
        self.call(
            lambda api: api.upload_soil_map_bytes(terrain_id, content, filename, legend),
            self._soil_saved,
            f"uploading the soil classes {filename}",
        )

    def _set_click_mode(self, mode: str) -> None:
        self.click_mode.value = mode  # type: ignore[misc]

    # --- operator paths ---------------------------------------------------------------------
    def _draw_draft(self) -> None:
        """The waypoints being drawn: a white sphere each and a white polyline through them."""
        for node in self.draft_nodes:
            with contextlib.suppress(Exception):
                node.remove()
        self.draft_nodes = []
        if self.grid is None or not self.draft:
            self.draft_md.content = "_No waypoints._"
            return
        scene = self.client.scene
        xy = np.asarray(self.draft, dtype=np.float64)
        z = self.grid.height_at(xy[:, 0], xy[:, 1])
        for i, ((x, y), h) in enumerate(zip(self.draft, z, strict=True)):
            self.draft_nodes.append(
                scene.add_icosphere(
                    f"/draft/wp{i}",
                    radius=0.05,
                    color=cmp.OPERATOR_RGB,
                    position=(x, y, float(h) + 0.05),
                )
            )
        if len(self.draft) >= 2:
            points = drape(self.grid, xy, PATH_LIFT_M)
            self.draft_nodes.append(
                scene.add_line_segments(
                    "/draft/line",
                    np.stack([points[:-1], points[1:]], axis=1),
                    cmp.OPERATOR_RGB,
                    thickness=3.0,
                    thickness_units="screen",
                )
            )
        length = float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0
        self.draft_md.content = (
            f"{len(self.draft)} waypoint(s), {length:.2f} m: "
            + " → ".join(f"({x:.2f}, {y:.2f})" for x, y in self.draft[:6])
            + (" → …" if len(self.draft) > 6 else "")
        )

    def _clear_draft(self) -> None:
        self.draft = []
        self._draw_draft()

    def _plan_for_paths(self) -> str | None:
        if self.plan is None or self.plan.get("status") != "succeeded":
            self.notify(
                "No plan to drive it on",
                "an operator path is driven with a finished plan's rover, soil and terrain: "
                "run or open a plan first.",
                error=True,
            )
            return None
        return str(self.plan["id"])

    def _evaluate_draft(self) -> None:
        plan_id = self._plan_for_paths()
        if plan_id is None:
            return
        if len(self.draft) < 2:
            self.notify(
                "Too few waypoints",
                "click at least two waypoints on the terrain (Draw path) first.",
                error=True,
            )
            return
        waypoints = list(self.draft)
        name = self.path_name.value.strip() or None

        def submitted(path: dict[str, Any]) -> None:
            self._set_click_mode("off")
            self._clear_draft()
            self._follow_path(plan_id, path)

        self.call(
            lambda api: api.submit_path(plan_id, waypoints, name=name),
            submitted,
            "submitting the operator path",
        )

    def _on_path_upload(self) -> None:
        file = self.path_upload.value
        plan_id = self._plan_for_paths()
        if plan_id is None:
            return
        if not file.content:
            self.notify("Upload refused", f"{file.name} is empty.", error=True)
            return
        name = self.path_name.value.strip() or None
        content, filename = file.content, file.name
        self.call(
            lambda api: api.upload_path_bytes(plan_id, content, filename, name=name),
            lambda path: self._follow_path(plan_id, path),
            f"uploading the path {filename}",
        )

    def _follow_path(self, plan_id: str, path: dict[str, Any]) -> None:
        """Poll one operator path until it has been driven, then show it beside the
        candidates (only while this tab still shows its plan)."""
        self._upsert_path(path)
        self._show_path_lines()
        token = self._view_token
        path_id = str(path["id"])

        def current() -> bool:
            return token == self._view_token and not self.closed.is_set()

        def wait(api: RoverpathClient) -> tuple[dict[str, Any], dict[str, list[Any]] | None]:
            record = dict(path)
            deadline = time.monotonic() + PLAN_WAIT_S
            while record["status"] in PATH_DONE and current() and time.monotonic() < deadline:
                self.closed.wait(POLL_S)
                record = api.get_path(plan_id, path_id)
            columns = None
            if cmp.simulation_of(record):
                columns = api.operator_trajectory(plan_id, path_id)
            return record, columns

        def done(answer: tuple[dict[str, Any], dict[str, list[Any]] | None]) -> None:
            if not current():
                return
            record, columns = answer
            with self._runs_lock:
                self._upsert_path(record)
            if record["status"] == "failed":
                self.notify(
                    f"Operator path {path_id} failed",
                    record.get("message") or "the API gave no reason.",
                    error=True,
                )
            if columns is not None:
                self._add_run(path_id, columns)
            self._show_path_lines()

        self.call(wait, done, f"driving operator path {path_id}")

    def _upsert_path(self, path: dict[str, Any]) -> None:
        others = [p for p in self.operator_paths if p["id"] != path["id"]]
        self.operator_paths = sorted(
            [*others, path], key=lambda p: int(str(p["id"]).split("-")[-1] or 0)
        )

    def _show_path_lines(self) -> None:
        with self._runs_lock:
            self._show_path_lines_locked()

    def _show_path_lines_locked(self) -> None:
        """Every operator path of this plan: dashed white lines, the table, legend, exports."""
        if self.grid is None or self.result is None:
            return
        scene = self.client.scene
        for path in self.operator_paths:
            label = str(path["id"])
            xyz = path.get("smoothed_xyz") or []
            if len(xyz) < 2 or label in self.paths:
                continue
            points = drape(self.grid, np.asarray(xyz, dtype=np.float64), PATH_LIFT_M)
            segments = np.stack([points[:-1], points[1:]], axis=1)
            dashed = segments[(np.arange(len(segments)) // 2) % 2 == 0]  # 2 on, 2 off
            self.paths[label] = scene.add_line_segments(
                f"/paths/{label}",
                dashed,
                cmp.OPERATOR_RGB,
                thickness=3.0,
                thickness_units="screen",
            )
            end = points[len(points) // 2]
            self.scene_extras[label] = scene.add_label(
                f"/path_labels/{label}", label, position=(end[0], end[1], end[2] + 0.15)
            )
        self._show_tables()
        lines = [
            f"`{p['id']}`{' “' + p['name'] + '”' if p.get('name') else ''}: **{p['status']}**"
            + (f" — {p['message']}" if p.get("message") else "")
            for p in self.operator_paths
        ]
        self.paths_md.content = "  \n".join(lines)

    def _show_tables(self) -> None:
        if self.result is None or self.plan is None:
            return
        result = self.result
        progress = (self.plan.get("progress") or {}).get("candidates") or {}
        self.legend.content = cmp.legend_html(result, self.operator_paths)
        self.table_md.content = cmp.table_markdown(result, progress, self.operator_paths)
        risk = cmp.risk_table_markdown(result, self.operator_paths)
        self.risk_md.content = (
            "**Past the paper**: Pareto set over energy, time, max tilt and max slip"
            + (
                "; soil Monte Carlo: P(reach goal) with Wilson's 95 % interval and "
                "reached/samples, energy over the runs that reached the goal"
                if cmp.risk_rows(result).get("energy p50 Wh")
                else ""
            )
            + f"\n\n{risk}"
            if risk
            else ""
        )
        labels = [str(c["label"]) for c in result.get("candidates", [])]
        driven = [str(p["id"]) for p in self.operator_paths if cmp.simulation_of(p)]
        choices = [*labels, *driven] or ["(none)"]
        keep = self.export_choice.value if self.export_choice.value in choices else None
        self.export_choice.options = choices
        self.export_choice.value = keep or cmp.recommended_label(result) or choices[0]  # type: ignore[misc]
        rovers = (ALL_SIDE_BY_SIDE, *labels, *[lb for lb in driven if lb in self.tracks])
        if tuple(self.rover_choice.options) != rovers:
            choice = self.rover_choice.value
            self.rover_choice.options = rovers
            self.rover_choice.value = choice if choice in rovers else ALL_SIDE_BY_SIDE  # type: ignore[misc]

    # --- exports ----------------------------------------------------------------------------
    def _update_exports(self) -> None:
        has_plan = self.result is not None and bool(self.result.get("candidates"))
        self.waypoints_button.disabled = not has_plan
        self.trajectory_button.disabled = not has_plan
        georeferenced = bool((self.terrain or {}).get("georeferenced"))
        self.geojson_button.disabled = not (has_plan and georeferenced)
        if not has_plan:
            self.export_md.content = "_Open a plan to export its paths._"
        elif not georeferenced:
            self.export_md.content = (
                "GeoJSON is off: **this terrain is not georeferenced**, so there is no map "
                "to put the paths on. The CSVs are in the DEM frame (x east, y north, metres)."
            )
        else:
            self.export_md.content = "GeoJSON: every path in the DEM's map coordinates and CRS."

    def _download(self, what: str) -> None:
        if self.plan is None:
            return
        plan_id = str(self.plan["id"])
        label = self.export_choice.value
        if what == "geojson":
            filename = f"{plan_id[:8]}-paths.geojson"

            def fetch(api: RoverpathClient) -> bytes:
                return api.paths_geojson_bytes(plan_id)

        elif what == "waypoints" and cmp.is_operator(label):
            filename = f"{plan_id[:8]}-{label}-waypoints.json"

            def fetch(api: RoverpathClient) -> bytes:
                return json.dumps(api.waypoints(plan_id, label), indent=1).encode()

        else:
            filename = f"{plan_id[:8]}-{label}-{what}.csv"

            def fetch(api: RoverpathClient) -> bytes:
                return api.export_csv(plan_id, label, what)

        def send(content: bytes) -> None:
            self.client.send_file_download(filename, content, save_immediately=False)

        self.call(fetch, send, f"exporting {filename}")

    # --- plans ------------------------------------------------------------------------------
    def _run_plan(self) -> None:
        if self.terrain is None:
            self.notify("No terrain", "pick the demo terrain or upload a DEM first.", error=True)
            return
        terrain_id = self.terrain["id"]
        start = (float(self.start.value[0]), float(self.start.value[1]))
        goal = (float(self.goal.value[0]), float(self.goal.value[1]))
        rover = self.rover.value
        soil = None if self.soil.value == "(default)" else self.soil.value
        samples = int(self.samples.value or 0)
        uncertainty = {"samples": samples, "seed": int(self.seed.value or 0)} if samples else None
        soil_map_id = self.soil_layer.id if self.soil_layer is not None else None
        self._update_shape()
        self.run_button.disabled = True
        self.progress_md.content = "submitting…"

        def submit(api: RoverpathClient) -> dict[str, Any]:
            return dict(
                api.submit_plan(
                    terrain_id,
                    start,
                    goal,
                    rover=rover,
                    soil=soil,
                    uncertainty=uncertainty,
                    soil_map_id=soil_map_id,
                )
            )

        def submitted(plan: dict[str, Any]) -> None:
            self.run_button.disabled = False
            self._follow(plan)

        def refused() -> None:
            self.run_button.disabled = False
            self.progress_md.content = "_The plan was not submitted._"

        self.call(submit, submitted, "submitting the plan", on_failure=refused)

    def _follow(self, plan: dict[str, Any]) -> None:
        """Follow a plan's progress until it finishes, then show it."""
        self.shared.remember_plan(plan)
        self._refresh_plan_list()
        self._follow_token += 1
        token = self._follow_token
        plan_id = plan["id"]

        def following() -> bool:
            return token == self._follow_token and not self.closed.is_set()

        def wait(api: RoverpathClient) -> dict[str, Any] | None:
            """Short GETs until the plan ends, or until this tab closed or follows another
            plan (the plan goes on on the server either way)."""
            deadline = time.monotonic() + PLAN_WAIT_S
            version = -1
            while following() and time.monotonic() < deadline:
                current: dict[str, Any] = dict(api.get_plan(plan_id))
                if current["version"] != version and following():
                    self._show_progress(current)
                version = current["version"]
                if current["status"] in TERMINAL:
                    return current
                self.closed.wait(POLL_S)
            return None

        def done(final: dict[str, Any] | None) -> None:
            if final is None:
                return
            self.shared.remember_plan(final)
            self._refresh_plan_list()
            if following():
                self._show_plan(final)

        self.call(wait, done, f"following plan {plan_id[:8]}")

    def _show_progress(self, plan: dict[str, Any]) -> None:
        progress = plan.get("progress") or {}
        fraction = float(progress.get("fraction") or 0.0)
        self.progress.value = 100.0 * fraction  # type: ignore[misc]
        self.progress.animated = plan.get("status") not in TERMINAL
        candidates = progress.get("candidates") or {}
        per = " · ".join(f"{k}: {v}" for k, v in candidates.items())
        samples = progress.get("samples") or {}
        sampled = (
            f"  \nsoil samples {samples.get('done', 0)}/{samples.get('total', 0)}"
            if samples.get("total")
            else ""
        )
        self.progress_md.content = (
            f"plan `{plan['id']}` **{plan.get('status')}** — {progress.get('stage', '')} "
            f"{100 * fraction:.0f}%  \n{progress.get('message', '')}"
            + (f"  \n{per}" if per else "")
            + sampled
        )

    def _load_plan_list(self) -> None:
        """The plans the API holds for this viewer's key (newest 50), into the list."""

        def got(items: list[dict[str, Any]]) -> None:
            self.shared.remember_listed(items)
            self._refresh_plan_list()

        self.call(lambda api: api.list_plans(limit=50), got, "listing the earlier plans")

    def _refresh_plan_list(self) -> None:
        choices = self.shared.plan_choices()
        if choices:
            self.plans.options = choices
            self.plans.value = choices[0]  # type: ignore[misc]

    def _open_chosen_plan(self) -> None:
        typed = self.plan_id_text.value.strip()
        plan_id = typed or self.shared.plan_id_of(self.plans.value)
        if not plan_id:
            self.notify("No plan chosen", "choose a plan from the list or type its id.", error=True)
            return
        self.open_plan(plan_id)

    def open_plan(self, plan_id: str) -> None:
        def fetch(api: RoverpathClient) -> dict[str, Any]:
            return dict(api.get_plan(plan_id))

        def got(plan: dict[str, Any]) -> None:
            self.shared.remember_plan(plan)
            self._refresh_plan_list()
            if plan["status"] in TERMINAL:
                self._show_plan(plan)
            else:
                self._show_progress(plan)
                self._follow(plan)

        self.call(fetch, got, f"opening plan {plan_id[:8]}")

    def _show_plan(self, plan: dict[str, Any]) -> None:
        self._show_progress(plan)
        if plan["status"] != "succeeded" or not plan.get("result"):
            error = plan.get("error") or {}
            self.notify(
                f"Plan {plan['status']}",
                error.get("detail") or f"plan {plan['id'][:8]} ended {plan['status']}.",
                error=plan["status"] == "failed",
            )
            return
        request = plan.get("request") or {}
        if self.terrain is None or self.terrain["id"] != plan["terrain_id"]:
            terrain_id = plan["terrain_id"]

            def fetch(api: RoverpathClient) -> tuple[dict[str, Any], TerrainGrid]:
                record = dict(api.get_terrain(terrain_id))
                return record, TerrainGrid.from_api(api.elevation(terrain_id))

            def then(loaded: tuple[dict[str, Any], TerrainGrid]) -> None:
                self._show_terrain(loaded, reset=False)
                self._show_result(plan, request)

            self.call(fetch, then, "reading the plan's terrain")
            return
        self._show_result(plan, request)

    def _clear_plan(self) -> None:
        for label in list(self.rovers):
            self.rovers[label].frame.remove()
        self.rovers.clear()
        for handle in self.paths.values():
            handle.remove()
        self.paths.clear()
        for node in self.scene_extras.values():
            with contextlib.suppress(Exception):
                node.remove()
        self.scene_extras.clear()
        self.operator_paths, self.series = [], {}
        self._view_token += 1
        self.paths_md.content = ""
        self.risk_md.content = ""
        self.energy_plot.visible = False
        self.pareto_plot.visible = False
        self.plan, self.result, self.tracks = None, None, {}
        self.playing = False
        self.play_button.disabled = True
        self.time_slider.disabled = True
        self.time_md.content = "t = – (not simulated)"
        self.legend.content = "<em>no candidates yet</em>"
        self.recommend_md.content = "_Run or open a plan to compare its candidates._"
        self.table_md.content = ""
        self.attitude_plot.visible = False
        self.power_plot.visible = False
        self.charts_md.content = ""
        self._update_exports()

    def _show_result(self, plan: dict[str, Any], request: dict[str, Any]) -> None:
        self._clear_plan()
        assert self.grid is not None
        self.plan, self.result = plan, plan["result"]
        result = self.result
        if "start_m" in request:
            self.start.value = tuple(request["start_m"])  # type: ignore[misc]
            self.goal.value = tuple(request["goal_m"])  # type: ignore[misc]
        if request.get("rover"):
            self.rover.value = (  # type: ignore[misc]
                request["rover"] if request["rover"] in self.rover.options else self.rover.value
            )
        self._update_shape()
        candidates = result.get("candidates", [])
        recommended = cmp.recommended_label(result)
        scene = self.client.scene
        for i, candidate in enumerate(candidates):
            xyz = candidate.get("smoothed_xyz") or candidate.get("path_xyz") or []
            if len(xyz) < 2:
                continue
            points = drape(self.grid, np.asarray(xyz, dtype=np.float64), PATH_LIFT_M)
            segments = np.stack([points[:-1], points[1:]], axis=1)
            best = candidate["label"] == recommended
            self.paths[candidate["label"]] = scene.add_line_segments(
                f"/paths/{candidate['label']}",
                segments,
                cmp.colour_of(i),
                thickness=7.0 if best else 4.0,
                thickness_units="screen",
            )
        self.recommend_md.content = cmp.recommendation_markdown(result)
        plan_map = request.get("soil_map_id")
        if plan_map and (self.soil_layer is None or self.soil_layer.id != plan_map):
            self._load_soil_map(str(plan["terrain_id"]), str(plan_map))
        self._show_tables()
        self._update_exports()
        energy = cmp.energy_figure(result)
        if energy is not None:
            self.energy_plot.figure = energy
            self.energy_plot.visible = True
        pareto = cmp.pareto_figure(result)
        if pareto is not None:
            self.pareto_plot.figure = pareto
            self.pareto_plot.visible = True
        labels = [str(c["label"]) for c in candidates]
        self.rover_choice.options = (ALL_SIDE_BY_SIDE, *labels)
        self.rover_choice.value = ALL_SIDE_BY_SIDE  # type: ignore[misc]
        simulated = [str(c["label"]) for c in candidates if cmp.simulation_of(c)]
        plan_id = plan["id"]
        self._load_operator_paths(plan_id)
        if not simulated:
            self.time_md.content = "t = – (**not simulated**: no trajectories in this plan)"
            self.charts_md.content = (
                "_Charts of roll, pitch and power appear once the candidates are simulated._"
            )
            return

        def fetch(api: RoverpathClient) -> dict[str, dict[str, list[Any]]]:
            out = {}
            for label in simulated:
                try:
                    out[label] = api.trajectory(plan_id, label)
                except Exception:  # one missing series must not hide the others
                    continue
            return out

        self.call(fetch, lambda series: self._show_runs(series, labels), "reading the trajectories")

    def _load_operator_paths(self, plan_id: str) -> None:
        """The plan's operator paths (made in this tab, another, or through the API)."""

        def got(paths: list[dict[str, Any]]) -> None:
            if self.plan is None or self.plan["id"] != plan_id:
                return
            for path in paths:
                self._follow_path(plan_id, path)

        self.call(lambda api: api.paths(plan_id), got, "reading the plan's operator paths")

    def _show_runs(self, series: dict[str, dict[str, list[Any]]], labels: list[str]) -> None:
        for label, columns in series.items():
            self._add_run(label, columns)
        if not self.tracks:
            self.time_md.content = "t = – (**not simulated**: the API has no trajectory)"

    def _add_run(self, label: str, columns: dict[str, list[Any]]) -> None:
        with self._runs_lock:
            self._add_run_locked(label, columns)

    def _add_run_locked(self, label: str, columns: dict[str, list[Any]]) -> None:
        """One simulated run (a candidate or an operator path): its rover, the charts and the
        slider's range."""
        if self.result is None:
            return
        try:
            track = Track(columns)
        except ValueError:
            return
        labels = [str(c["label"]) for c in self.result.get("candidates", [])]
        self.series[label] = columns
        self.tracks[label] = track
        ops = [str(p["id"]) for p in self.operator_paths if str(p["id"]) in self.series]
        if label not in self.rovers:
            index = labels.index(label) if label in labels else ops.index(label)
            self._add_rover(label, index)
        missing = [lb for lb in labels if lb not in self.tracks]
        attitude, power = cmp.charts(self.series, labels, ops)
        self.attitude_plot.figure = attitude
        self.power_plot.figure = power
        self.attitude_plot.visible = True
        self.power_plot.visible = True
        self.charts_md.content = (
            "Roll and pitch (the paper's Fig. 7) and power (Fig. 8) against time"
            + ("; operator paths dashed" if ops else "")
            + "."
            + (f"  \nNot simulated: {', '.join(missing)}." if missing else "")
        )
        duration = max(t.duration_s for t in self.tracks.values())
        first = len(self.tracks) == 1
        self._setting_slider = True
        self.time_slider.max = max(duration, 0.1)
        self.time_slider.step = max(round(duration / 500, 2), 0.01)
        if first:
            self.time_slider.value = 0.0  # type: ignore[misc]
        self._setting_slider = False
        self.time_slider.disabled = False
        self.play_button.disabled = False
        if first:
            self.t_s = 0.0
        self._show_tables()
        self._apply_visibility()
        self._place_rovers()

    def _add_rover(self, label: str, index: int) -> None:
        scene = self.client.scene
        shape = self.shape
        colour = cmp.OPERATOR_RGB if cmp.is_operator(label) else cmp.colour_of(index)
        frame = scene.add_frame(f"/rovers/{label}", show_axes=False)
        scene.add_box(f"/rovers/{label}/body", colour, shape.body_size_m)
        scene.add_label(
            f"/rovers/{label}/label", label, position=(0.0, 0.0, shape.body_size_m[2] + 0.1)
        )
        wheels = []
        for i, centre in enumerate(shape.wheel_centres_body()):
            wheel = scene.add_frame(
                f"/rovers/{label}/wheel{i}", show_axes=False, position=tuple(centre)
            )
            # the cylinder's axis is its local z; turn it onto the body's y (the axle)
            scene.add_cylinder(
                f"/rovers/{label}/wheel{i}/tyre",
                radius=shape.wheel_radius_m,
                height=shape.wheel_width_m,
                color=(45, 45, 45),
                wxyz=(math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0),
            )
            wheels.append(wheel)
        self.rovers[label] = RoverNodes(frame, wheels)

    # --- playback ---------------------------------------------------------------------------
    def _apply_visibility(self) -> None:
        choice = self.rover_choice.value
        for label, nodes in self.rovers.items():
            nodes.frame.visible = choice in (ALL_SIDE_BY_SIDE, label)

    def _toggle_play(self) -> None:
        if not self.tracks:
            return
        if self.playing:  # pausing: the slider and readout show where it stopped
            self.playing = False
            self._setting_slider = True
            try:
                self.time_slider.value = round(self.t_s, 2)  # type: ignore[misc]
            finally:
                self._setting_slider = False
            self._place_rovers()
            self.play_button.label = "Play"
            self.play_button.icon = viser.Icon.PLAYER_PLAY
            return
        if self.t_s >= self.time_slider.max - 1e-9:
            self.t_s = 0.0  # play again from the start
        self.playing = True
        self.play_button.label = "Pause"
        self.play_button.icon = viser.Icon.PLAYER_PAUSE

    def _on_slider(self) -> None:
        if self._setting_slider:
            return
        self.t_s = float(self.time_slider.value)
        self._place_rovers()

    def _playback_loop(self) -> None:
        last = time.monotonic()
        frame = 0
        while not self.closed.wait(FRAME_S):
            now = time.monotonic()
            dt, last = now - last, now
            if not self.playing or not self.tracks:
                continue
            frame += 1
            end = float(self.time_slider.max)
            self.t_s = min(self.t_s + dt * speed_factor(self.speed.value), end)
            # poses every frame; the slider and readout (GUI re-renders) every TEXT_EVERY-th
            text = frame % TEXT_EVERY == 0 or self.t_s >= end
            if text:
                try:
                    self._setting_slider = True
                    self.time_slider.value = round(self.t_s, 2)  # type: ignore[misc]
                finally:
                    self._setting_slider = False
            self._place_rovers(text=text)
            if self.t_s >= end:
                self.playing = False
                self.play_button.label = "Play"
                self.play_button.icon = viser.Icon.PLAYER_PLAY

    def _place_rovers(self, *, text: bool = True) -> None:
        parts = []
        with self.client.atomic():
            for label, nodes in list(self.rovers.items()):
                track = self.tracks.get(label)
                if track is None:
                    continue
                pose = track.pose_at(self.t_s)
                nodes.frame.position = pose.position_m
                nodes.frame.wxyz = pose.wxyz
                for wheel, steer in zip(nodes.wheels, pose.steer_rad, strict=True):
                    wheel.wxyz = quat_about_z(steer)
                parts.append(f"{label} roll {pose.roll_deg:+.1f}° pitch {pose.pitch_deg:+.1f}°")
        if not text:
            return
        duration = float(self.time_slider.max)
        self.time_md.content = f"t = {self.t_s:.1f} s / {duration:.1f} s  \n" + " · ".join(parts)
