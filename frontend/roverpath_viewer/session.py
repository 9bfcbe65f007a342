"""One browser tab: its page, made of panels over one :class:`~roverpath_viewer.state.TabState`.

viser gives every connected tab a :class:`viser.ClientHandle` with its own ``gui`` and
``scene``; a :class:`Session` builds the whole page on them when the tab connects, so two tabs
can look at different terrains and plans without seeing each other's. What tabs share lives in
:class:`~roverpath_viewer.state.SharedState` (the API runner, the presets, the list of plans
this viewer has seen).

Page layout: the main panel (left) holds the workflow (terrain, start and goal, presets, run,
progress, earlier plans, operator paths, soil maps, exports), the view options and the playback
controls; a panel docked on the right holds the comparison (recommendation, table, charts).
Each part is a panel of :mod:`roverpath_viewer.panels`; the session builds them in page order
and is the page through which one reaches another.
"""

from __future__ import annotations

import viser

from roverpath_viewer.panels.comparison import ComparisonPanel
from roverpath_viewer.panels.exports import ExportsPanel
from roverpath_viewer.panels.operator_paths import OperatorPathsPanel
from roverpath_viewer.panels.picking import ScenePicker
from roverpath_viewer.panels.plans import PlansPanel
from roverpath_viewer.panels.playback import PlaybackPanel
from roverpath_viewer.panels.soil import SoilPanel
from roverpath_viewer.panels.terrain import TerrainPanel
from roverpath_viewer.state import SharedState, TabState
from roverpath_viewer.uploads import UploadGate, UploadLimit, refusal

__all__ = ["Session", "SharedState"]


class Session:
    """The page of one tab."""

    def __init__(
        self, client: viser.ClientHandle, shared: SharedState, linked_plan: str | None = None
    ) -> None:
        self.client = client
        self.shared = shared
        self.state = TabState(client, shared)
        # before the upload button exists, so that no transfer can start ungated
        self.upload_gate = UploadGate(client, shared.limits.current, self.refuse_upload)
        self.gated_uploads = self.upload_gate.install()
        self._build_page()
        self.playback_panel.start()
        self.state.call(
            lambda api: api.presets(), self.plans_panel.show_presets, "reading the presets"
        )
        self.terrain_panel.read_upload_limit()
        # a plan link (/plan/ID, plan_links.py) opens that plan; otherwise the page opens on
        # the caller's newest plan (the demo's, after make run)
        self.plans_panel.load_plan_list(open_newest=shared.open_newest and linked_plan is None)
        if linked_plan is not None:
            self.plans_panel.open_plan(linked_plan)

    def _build_page(self) -> None:
        """The panels, in the order they appear on the page."""
        state = self.state
        gui = self.client.gui
        gui.configure_theme(control_width="medium", dark_mode=False, show_logo=False)
        gui.add_markdown(f"**roverpath** · API `{state.runner.api_url}`")
        self.picker = ScenePicker(state, self)
        self.terrain_panel = TerrainPanel(state, self, self.refuse_upload)
        self.plans_panel = PlansPanel(state, self)
        self.paths_panel = OperatorPathsPanel(state, self)
        self.soil_panel = SoilPanel(state, self)
        self.exports_panel = ExportsPanel(state)
        self.terrain_panel.build_view_folder()
        self.playback_panel = PlaybackPanel(state, self)
        self.comparison_panel = ComparisonPanel(state, self)
        gui.main_panel.dock_left()
        self.upload = self.terrain_panel.upload  # the DEM upload button (tests/viewer)

    def notify(self, title: str, body: str, *, error: bool = False) -> None:
        self.state.notify(title, body, error=error)

    def refuse_upload(self, name: str, size: int, limit: UploadLimit) -> None:
        sentence = refusal(name, size, limit)
        self.notify("Upload refused", sentence or f"{name} is over the limit.", error=True)

    def clear_plan(self) -> None:
        """Drop the plan shown: its result and runs from the state, its parts from every
        panel."""
        state = self.state
        state.operator_paths, state.series = [], {}
        state.view_token += 1
        state.plan, state.result, state.tracks = None, None, {}
        self.plans_panel.clear()
        self.paths_panel.clear()
        self.playback_panel.clear()
        self.comparison_panel.clear()
        self.exports_panel.update()

    def close(self) -> None:
        self.state.closed.set()
