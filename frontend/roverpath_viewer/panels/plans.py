"""Folders "2 · Start, goal, presets" (start and goal, presets, the run and its progress) and
"3 · Earlier plans"; follows a plan until it ends and shows its result across the page."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from roverpath.client import TERMINAL, RoverpathClient, WaitStoppedError
from roverpath_viewer import comparison as cmp
from roverpath_viewer.frames import scene_point
from roverpath_viewer.panels.picking import CLICK_MODES
from roverpath_viewer.plan_links import plan_link
from roverpath_viewer.playback import RoverShape
from roverpath_viewer.state import PATH_LIFT_M, PLAN_WAIT_S, POLL_S, TabState
from roverpath_viewer.terrain_view import TerrainGrid, drape

if TYPE_CHECKING:
    from roverpath_viewer.session import Session

DEFAULT_SOIL = "(default)"


class PlansPanel:
    def __init__(self, state: TabState, page: Session) -> None:
        self.state, self.page = state, page
        self.candidate_lines: dict[str, viser.LineSegmentsHandle] = {}
        self._follow_token = 0
        self._build_run_folder()
        self._build_earlier_folder()

    def _build_run_folder(self) -> None:
        gui = self.state.client.gui
        with gui.add_folder("2 · Start, goal, presets"):
            self.start = gui.add_vector2("start x, y m", (1.0, 1.0), step=0.01)
            self.goal = gui.add_vector2("goal x, y m", (7.0, 7.0), step=0.01)
            self.start.on_update(lambda _: self.draw_markers())
            self.goal.on_update(lambda _: self.draw_markers())
            self.map_md = gui.add_markdown("")  # the start and goal in map coordinates
            self.click_mode = gui.add_dropdown("click sets", CLICK_MODES, initial_value="off")
            self.click_mode.on_update(lambda _: self.page.picker.update())
            self.rover = gui.add_dropdown("rover", ("default",), initial_value="default")
            self.soil = gui.add_dropdown("soil", (DEFAULT_SOIL,), initial_value=DEFAULT_SOIL)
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

    def _build_earlier_folder(self) -> None:
        gui = self.state.client.gui
        with gui.add_folder("3 · Earlier plans"):
            self.plans = gui.add_dropdown("plan", ("(none yet)",), initial_value="(none yet)")
            self.plan_id_text = gui.add_text("or plan id", "")
            open_button = gui.add_button("Open plan", icon=viser.Icon.FOLDER_OPEN)
            open_button.on_click(lambda _: self._open_chosen_plan())
            list_button = gui.add_button("Refresh list", icon=viser.Icon.REFRESH)
            list_button.on_click(lambda _: self.load_plan_list())

    # --- presets, start and goal ------------------------------------------------------------
    def show_presets(self, presets: dict[str, Any]) -> None:
        self.state.shared.presets = presets
        rovers = [r["name"] for r in presets.get("rovers", [])] or ["default"]
        soils = [s.get("name", "?") for s in presets.get("soils", [])]
        self.rover.options = rovers
        self.rover.value = presets.get("default_rover", rovers[0])  # type: ignore[misc]
        if soils:
            self.soil.options = soils
            self.soil.value = presets.get("default_soil", soils[0])  # type: ignore[misc]
            self.page.soil_panel.offer_soils(soils)
        self.update_shape()

    def update_shape(self) -> None:
        presets = self.state.shared.presets or {}
        preset = next((r for r in presets.get("rovers", []) if r["name"] == self.rover.value), None)
        self.state.shape = RoverShape.from_preset(preset)

    def uniform_soil(self) -> str | None:
        """The soil preset chosen, or None for the API's default."""
        return self.soil.value if self.soil.value != DEFAULT_SOIL else None

    def default_start_goal(self, grid: TerrainGrid) -> None:
        """An eighth of the map's size in from the lower-left and upper-right corners: (1, 1)
        and (7, 7) m on the 8 m demo, its default start and goal."""
        self.start.value = grid.frame.inset_xy(0.125)  # type: ignore[misc]
        self.goal.value = grid.frame.inset_xy(0.875)  # type: ignore[misc]

    def set_point(self, which: str, xy: tuple[float, float]) -> None:
        """Set the start or the goal (``which``) to a DEM-frame point."""
        target = self.start if which == "start" else self.goal
        target.value = xy  # type: ignore[misc]

    def draw_markers(self) -> None:
        grid = self.state.grid
        if grid is None:
            return
        scene = self.state.client.scene
        for name, value, rgb in (
            ("start", self.start.value, (255, 255, 255)),
            ("goal", self.goal.value, (25, 25, 25)),
        ):
            x, y = float(value[0]), float(value[1])
            z = float(grid.height_at(x, y))
            if not math.isfinite(z):
                z = float(np.nanmax(grid.elevation_m))
            scene.add_icosphere(
                f"/markers/{name}", radius=0.08, color=rgb, position=scene_point(x, y, z + 0.08)
            )
            scene.add_label(f"/markers/{name}_label", name, position=scene_point(x, y, z + 0.3))
        self.map_md.content = self.map_line()

    def map_line(self) -> str:
        """The start and goal in the terrain's map coordinates (its CRS), on a georeferenced
        terrain; empty otherwise."""
        grid, record = self.state.grid, self.state.terrain or {}
        if grid is None or not record.get("georeferenced"):
            return ""
        parts = []
        for name, value in (("start", self.start.value), ("goal", self.goal.value)):
            e, n = grid.frame.map_of_dem(float(value[0]), float(value[1]))
            parts.append(f"{name} E {float(e):.2f} N {float(n):.2f}")
        return "_map:_ " + " · ".join(parts)

    # --- running a plan ---------------------------------------------------------------------
    def _plan_request(self) -> dict[str, Any]:
        """The submission's arguments from the folder's inputs."""
        state = self.state
        assert state.terrain is not None
        samples = int(self.samples.value or 0)
        return {
            "terrain_id": state.terrain["id"],
            "start_m": (float(self.start.value[0]), float(self.start.value[1])),
            "goal_m": (float(self.goal.value[0]), float(self.goal.value[1])),
            "rover": self.rover.value,
            "soil": self.uniform_soil(),
            "uncertainty": (
                {"samples": samples, "seed": int(self.seed.value or 0)} if samples else None
            ),
            "soil_map_id": state.soil_layer.id if state.soil_layer is not None else None,
        }

    def _run_plan(self) -> None:
        if self.state.terrain is None:
            self.state.notify(
                "No terrain", "pick the demo terrain or upload a DEM first.", error=True
            )
            return
        request = self._plan_request()
        self.update_shape()
        self.run_button.disabled = True
        self.progress_md.content = "submitting…"

        def submit(api: RoverpathClient) -> dict[str, Any]:
            return dict(api.submit_plan(**request))

        def submitted(plan: dict[str, Any]) -> None:
            self.run_button.disabled = False
            self._follow(plan)

        def refused() -> None:
            self.run_button.disabled = False
            self.progress_md.content = "_The plan was not submitted._"

        self.state.call(submit, submitted, "submitting the plan", on_failure=refused)

    def _follow(self, plan: dict[str, Any]) -> None:
        """Follow a plan's progress until it finishes, then show it."""
        state = self.state
        state.shared.remember_plan(plan)
        self._refresh_plan_list()
        self._follow_token += 1
        token = self._follow_token
        plan_id = plan["id"]

        def following() -> bool:
            return token == self._follow_token and not state.closed.is_set()

        def wait(api: RoverpathClient) -> dict[str, Any] | None:
            """The plan's event stream until it ends (GET /plans/{id}/events; the client polls
            only if the API refuses a stream), or until this tab closed or follows another plan
            (the plan goes on on the server either way)."""

            def progressed(current: Any) -> None:
                if following():
                    self._show_progress(dict(current))

            try:
                final = api.wait(
                    plan_id,
                    timeout_s=PLAN_WAIT_S,
                    poll_s=POLL_S,
                    on_progress=progressed,
                    stop=lambda: not following(),
                )
            except WaitStoppedError:
                return None
            return dict(final)

        def done(final: dict[str, Any] | None) -> None:
            if final is None:
                return
            state.shared.remember_plan(final)
            self._refresh_plan_list()
            if following():
                self._show_plan(final)

        state.call(wait, done, f"following plan {plan_id[:8]}")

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
            # a link that opens this plan in a new tab (plan_links.py); copy it to share
            + f"  \n[Link to this plan]({plan_link(str(plan['id']))})"
        )

    # --- earlier plans ----------------------------------------------------------------------
    def load_plan_list(self, *, open_newest: bool = False) -> None:
        """The plans the API holds for this viewer's key (newest 50), into the list; with
        ``open_newest`` (a tab just opened) the newest of them is shown, unless the tab shows a
        plan or a terrain by then."""

        def got(items: list[dict[str, Any]]) -> None:
            self.state.shared.remember_listed(items)
            self._refresh_plan_list()
            if open_newest and items and self._untouched():
                self._open_newest(str(items[0]["id"]))

        self.state.call(lambda api: api.list_plans(limit=50), got, "listing the earlier plans")

    def _untouched(self) -> bool:
        """Nothing shown yet: no terrain, no plan (the person has not uploaded or opened)."""
        return self.state.plan is None and self.state.grid is None

    def _open_newest(self, plan_id: str) -> None:
        """The newest plan on a fresh page: read whole (plan, terrain) in the background and
        shown only if the person has not uploaded or opened something meanwhile; a plan still
        running is followed as :meth:`open_plan` does."""

        def fetch(api: RoverpathClient) -> tuple[dict[str, Any], Any]:
            plan = dict(api.get_plan(plan_id))
            if plan["status"] != "succeeded" or not plan.get("result"):
                return plan, None
            record = dict(api.get_terrain(str(plan["terrain_id"])))
            return plan, (record, TerrainGrid.fetch(api, record))

        def got(loaded: tuple[dict[str, Any], Any]) -> None:
            plan, terrain = loaded
            if not self._untouched():
                return
            self.state.shared.remember_plan(plan)
            if terrain is None:
                if plan["status"] not in TERMINAL:
                    self._show_progress(plan)
                    self._follow(plan)
                return
            self._show_progress(plan)
            self.page.terrain_panel.show_terrain(terrain, reset=False)
            self._show_result(plan, plan.get("request") or {})

        self.state.call(fetch, got, f"opening the newest plan {plan_id[:8]}")

    def _refresh_plan_list(self) -> None:
        choices = self.state.shared.plan_choices()
        if choices:
            self.plans.options = choices
            self.plans.value = choices[0]  # type: ignore[misc]

    def _open_chosen_plan(self) -> None:
        typed = self.plan_id_text.value.strip()
        plan_id = typed or self.state.shared.plan_id_of(self.plans.value)
        if not plan_id:
            self.state.notify(
                "No plan chosen", "choose a plan from the list or type its id.", error=True
            )
            return
        self.open_plan(plan_id)

    def open_plan(self, plan_id: str) -> None:
        def fetch(api: RoverpathClient) -> dict[str, Any]:
            return dict(api.get_plan(plan_id))

        def got(plan: dict[str, Any]) -> None:
            self.state.shared.remember_plan(plan)
            self._refresh_plan_list()
            if plan["status"] in TERMINAL:
                self._show_plan(plan)
            else:
                self._show_progress(plan)
                self._follow(plan)

        self.state.call(fetch, got, f"opening plan {plan_id[:8]}")

    # --- showing a finished plan ------------------------------------------------------------
    def _show_plan(self, plan: dict[str, Any]) -> None:
        """A finished plan: its result, on its own terrain (read first if another is shown)."""
        self._show_progress(plan)
        if plan["status"] != "succeeded" or not plan.get("result"):
            error = plan.get("error") or {}
            self.state.notify(
                f"Plan {plan['status']}",
                error.get("detail") or f"plan {plan['id'][:8]} ended {plan['status']}.",
                error=plan["status"] == "failed",
            )
            return
        request = plan.get("request") or {}
        if self.state.is_terrain(plan["terrain_id"]):
            self._show_result(plan, request)
            return
        terrain_id = plan["terrain_id"]

        def fetch(api: RoverpathClient) -> tuple[dict[str, Any], TerrainGrid]:
            record = dict(api.get_terrain(terrain_id))
            return record, TerrainGrid.fetch(api, record)

        def then(loaded: tuple[dict[str, Any], TerrainGrid]) -> None:
            self.page.terrain_panel.show_terrain(loaded, reset=False)
            self._show_result(plan, request)

        self.state.call(fetch, then, "reading the plan's terrain")

    def clear(self) -> None:
        for handle in self.candidate_lines.values():
            handle.remove()
        self.candidate_lines.clear()

    def _show_result(self, plan: dict[str, Any], request: dict[str, Any]) -> None:
        state, page = self.state, self.page
        page.clear_plan()
        state.plan, state.result = plan, plan["result"]
        result = plan["result"]
        self._restore_request(request)
        if isinstance(result.get("rover"), dict):  # the rover the plan ran, a file's one too
            state.shape = RoverShape.from_preset(result["rover"])
        self._draw_candidates(result)
        page.comparison_panel.show_result(result)
        plan_map = request.get("soil_map_id")
        if plan_map and (state.soil_layer is None or state.soil_layer.id != plan_map):
            page.soil_panel.load_soil_map(str(plan["terrain_id"]), str(plan_map))
        page.comparison_panel.show_tables()
        page.exports_panel.update()
        page.comparison_panel.show_figures(result)
        labels = state.candidate_labels()
        page.playback_panel.offer_rovers(labels)
        page.paths_panel.load(plan["id"])
        simulated = [str(c["label"]) for c in result.get("candidates", []) if cmp.simulation_of(c)]
        if not simulated:
            page.playback_panel.say_not_simulated("no trajectories in this plan")
            page.comparison_panel.say_not_simulated()
            return
        page.playback_panel.load_runs(plan["id"], simulated)

    def _restore_request(self, request: dict[str, Any]) -> None:
        """The plan's start, goal and rover into the inputs."""
        if "start_m" in request:
            self.start.value = tuple(request["start_m"])  # type: ignore[misc]
            self.goal.value = tuple(request["goal_m"])  # type: ignore[misc]
        if request.get("rover"):
            self.rover.value = (  # type: ignore[misc]
                request["rover"] if request["rover"] in self.rover.options else self.rover.value
            )
        self.update_shape()

    def _draw_candidates(self, result: dict[str, Any]) -> None:
        """Each candidate's path (what the rover drives) draped on the surface, the
        recommended one thicker."""
        grid = self.state.grid
        assert grid is not None
        recommended = cmp.recommended_label(result)
        scene = self.state.client.scene
        for i, candidate in enumerate(result.get("candidates", [])):
            xyz = candidate.get("smoothed_xyz") or candidate.get("path_xyz") or []
            if len(xyz) < 2:
                continue
            points = drape(grid, np.asarray(xyz, dtype=np.float64), PATH_LIFT_M)
            segments = np.stack([points[:-1], points[1:]], axis=1)
            best = candidate["label"] == recommended
            self.candidate_lines[candidate["label"]] = scene.add_line_segments(
                f"/paths/{candidate['label']}",
                segments,
                cmp.colour_of(i),
                thickness=7.0 if best else 4.0,
                thickness_units="screen",
            )
