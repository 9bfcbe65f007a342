"""Folder "4 · Operator path": draw waypoints on the terrain or upload a path file, have the
API drive it on the open plan, and show every operator path of that plan beside its
candidates (dashed white lines, the tables, the rovers)."""

from __future__ import annotations

import contextlib
import time
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from roverpath.client import RoverpathClient
from roverpath_viewer import comparison as cmp
from roverpath_viewer.frames import scene_point
from roverpath_viewer.panels.picking import PATH_MODE
from roverpath_viewer.state import PATH_LIFT_M, PLAN_WAIT_S, POLL_S, TabState
from roverpath_viewer.terrain_view import drape

if TYPE_CHECKING:
    from roverpath_viewer.session import Session

PATH_DONE = ("queued", "running")  # an operator path in these is still on its way
# the path record, its trajectory, and the plan's result read again once it was driven (the
# API merges driven operator paths into the Pareto view and the least-energy shares)
Driven = tuple[dict[str, Any], dict[str, list[Any]] | None, dict[str, Any] | None]


class OperatorPathsPanel:
    def __init__(self, state: TabState, page: Session) -> None:
        self.state, self.page = state, page
        self.draft: list[tuple[float, float]] = []  # the operator path being drawn
        self.draft_nodes: list[Any] = []
        self.lines: dict[str, viser.LineSegmentsHandle] = {}  # this plan's paths, by id
        self.labels: dict[str, Any] = {}
        gui = state.client.gui
        with gui.add_folder("4 · Operator path"):
            gui.add_markdown(
                "**Draw path**, then click waypoints on the terrain (DEM frame, driven as "
                "drawn, no smoothing); **Evaluate path** drives it on the open plan."
            )
            self.draw_button = gui.add_button("Draw path", icon=viser.Icon.PENCIL)
            self.draw_button.on_click(lambda _: page.picker.set_mode(PATH_MODE))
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

    # --- the path being drawn ---------------------------------------------------------------
    def add_waypoint(self, xy: tuple[float, float]) -> None:
        """A DEM-frame waypoint clicked on the terrain."""
        self.draft.append(xy)
        self._draw_draft()

    def _draw_draft(self) -> None:
        """The waypoints being drawn: a white sphere each and a white polyline through them."""
        for node in self.draft_nodes:
            with contextlib.suppress(Exception):
                node.remove()
        self.draft_nodes = []
        grid = self.state.grid
        if grid is None or not self.draft:
            self.draft_md.content = "_No waypoints._"
            return
        scene = self.state.client.scene
        xy = np.asarray(self.draft, dtype=np.float64)
        z = grid.height_at(xy[:, 0], xy[:, 1])
        for i, ((x, y), h) in enumerate(zip(self.draft, z, strict=True)):
            self.draft_nodes.append(
                scene.add_icosphere(
                    f"/draft/wp{i}",
                    radius=0.05,
                    color=cmp.OPERATOR_RGB,
                    position=scene_point(x, y, float(h) + 0.05),
                )
            )
        if len(self.draft) >= 2:
            points = drape(grid, xy, PATH_LIFT_M)
            self.draft_nodes.append(
                scene.add_line_segments(
                    "/draft/line",
                    np.stack([points[:-1], points[1:]], axis=1),
                    cmp.OPERATOR_RGB,
                    thickness=3.0,
                    thickness_units="screen",
                )
            )
        self.draft_md.content = self._draft_line(xy)

    def _draft_line(self, xy: np.ndarray[Any, Any]) -> str:
        length = float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0
        return (
            f"{len(self.draft)} waypoint(s), {length:.2f} m: "
            + " → ".join(f"({x:.2f}, {y:.2f})" for x, y in self.draft[:6])
            + (" → …" if len(self.draft) > 6 else "")
        )

    def _clear_draft(self) -> None:
        self.draft = []
        self._draw_draft()

    # --- sending a path ---------------------------------------------------------------------
    def _plan_for_paths(self) -> str | None:
        plan = self.state.plan
        if plan is None or plan.get("status") != "succeeded":
            self.state.notify(
                "No plan to drive it on",
                "an operator path is driven with a finished plan's rover, soil and terrain: "
                "run or open a plan first.",
                error=True,
            )
            return None
        return str(plan["id"])

    def _evaluate_draft(self) -> None:
        plan_id = self._plan_for_paths()
        if plan_id is None:
            return
        if len(self.draft) < 2:
            self.state.notify(
                "Too few waypoints",
                "click at least two waypoints on the terrain (Draw path) first.",
                error=True,
            )
            return
        waypoints = list(self.draft)
        name = self.path_name.value.strip() or None

        def submitted(path: dict[str, Any]) -> None:
            self.page.picker.set_mode("off")
            self._clear_draft()
            self.follow(plan_id, path)

        self.state.call(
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
            self.state.notify("Upload refused", f"{file.name} is empty.", error=True)
            return
        name = self.path_name.value.strip() or None
        content, filename = file.content, file.name
        self.state.call(
            lambda api: api.upload_path_bytes(plan_id, content, filename, name=name),
            lambda path: self.follow(plan_id, path),
            f"uploading the path {filename}",
        )

    # --- the plan's paths -------------------------------------------------------------------
    def load(self, plan_id: str) -> None:
        """The plan's operator paths (made in this tab, another, or through the API)."""

        def got(paths: list[dict[str, Any]]) -> None:
            if self.state.plan is None or self.state.plan["id"] != plan_id:
                return
            for path in paths:
                self.follow(plan_id, path)

        self.state.call(lambda api: api.paths(plan_id), got, "reading the plan's operator paths")

    def follow(self, plan_id: str, path: dict[str, Any]) -> None:
        """Poll one operator path until it has been driven, then show it beside the
        candidates (only while this tab still shows its plan)."""
        state = self.state
        self._upsert(path)
        self.show_lines()
        token = state.view_token
        path_id = str(path["id"])

        def current() -> bool:
            return token == state.view_token and not state.closed.is_set()

        def wait(api: RoverpathClient) -> Driven:
            record = dict(path)
            deadline = time.monotonic() + PLAN_WAIT_S
            while record["status"] in PATH_DONE and current() and time.monotonic() < deadline:
                state.closed.wait(POLL_S)
                record = api.get_path(plan_id, path_id)
            columns = None
            result = None
            if cmp.simulation_of(record):
                columns = api.operator_trajectory(plan_id, path_id)
                plan = api.get_plan(plan_id)
                if plan.get("status") == "succeeded" and isinstance(plan.get("result"), dict):
                    result = plan["result"]
            return record, columns, result

        def done(answer: Driven) -> None:
            if current():
                self._driven(path_id, *answer)

        state.call(wait, done, f"driving operator path {path_id}")

    def _driven(
        self, path_id: str, record: dict[str, Any], columns: Any, result: Any = None
    ) -> None:
        with self.state.runs_lock:
            self._upsert(record)
            if result is not None:  # the result with this path in its comparisons
                self.state.result = result
        if result is not None:
            self.page.comparison_panel.show_result(result)
            self.page.comparison_panel.show_figures(result)
        if record["status"] == "failed":
            self.state.notify(
                f"Operator path {path_id} failed",
                record.get("message") or "the API gave no reason.",
                error=True,
            )
        if columns is not None:
            self.page.playback_panel.add_run(path_id, columns)
        self.show_lines()

    def _upsert(self, path: dict[str, Any]) -> None:
        others = [p for p in self.state.operator_paths if p["id"] != path["id"]]
        self.state.operator_paths = sorted(
            [*others, path], key=lambda p: int(str(p["id"]).split("-")[-1] or 0)
        )

    def clear(self) -> None:
        for handle in self.lines.values():
            handle.remove()
        self.lines.clear()
        for node in self.labels.values():
            with contextlib.suppress(Exception):
                node.remove()
        self.labels.clear()
        self.paths_md.content = ""

    def show_lines(self) -> None:
        with self.state.runs_lock:
            self._show_lines_locked()

    def _show_lines_locked(self) -> None:
        """Every operator path of this plan: dashed white lines, the table, legend, exports."""
        state = self.state
        if state.grid is None or state.result is None:
            return
        scene = state.client.scene
        for path in state.operator_paths:
            label = str(path["id"])
            xyz = path.get("smoothed_xyz") or []
            if len(xyz) < 2 or label in self.lines:
                continue
            points = drape(state.grid, np.asarray(xyz, dtype=np.float64), PATH_LIFT_M)
            segments = np.stack([points[:-1], points[1:]], axis=1)
            dashed = segments[(np.arange(len(segments)) // 2) % 2 == 0]  # 2 on, 2 off
            self.lines[label] = scene.add_line_segments(
                f"/paths/{label}",
                dashed,
                cmp.OPERATOR_RGB,
                thickness=3.0,
                thickness_units="screen",
            )
            middle = points[len(points) // 2]
            self.labels[label] = scene.add_label(
                f"/path_labels/{label}", label, position=(middle[0], middle[1], middle[2] + 0.15)
            )
        self.page.comparison_panel.show_tables()
        self.paths_md.content = "  \n".join(
            f"`{p['id']}`{' “' + p['name'] + '”' if p.get('name') else ''}: **{p['status']}**"
            + (f" — {p['message']}" if p.get("message") else "")
            for p in state.operator_paths
        )
