"""The state of the viewer: what every tab shares (:class:`SharedState`) and what one tab holds
(:class:`TabState`: its API calls, the terrain, plan and result it shows, its selections).

The panels of :mod:`roverpath_viewer.panels` read and write a tab's :class:`TabState`; none of
them keeps a copy of the terrain, the plan or the result. viser handles (GUI inputs, scene
nodes) belong to the panel that made them.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import viser
from numpy.typing import NDArray

from roverpath.client import RoverpathClient
from roverpath_viewer.api_calls import ApiRunner
from roverpath_viewer.playback import RoverShape, Track
from roverpath_viewer.terrain_view import DisplayMesh, SoilLayer, TerrainGrid
from roverpath_viewer.uploads import UploadLimits

POLL_S = 0.5  # between the GETs that follow a plan or an operator path
PLAN_WAIT_S = 6 * 3600.0  # the longest a tab follows one
PATH_LIFT_M = 0.03  # paths float this far above the surface, so the mesh never hides them


@dataclass
class SharedState:
    """What every tab of one viewer shares: the API runner, the upload limit, the presets and
    the plans this viewer has seen."""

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
class TabState:
    """One tab: its connection, its API calls and what it shows."""

    client: viser.ClientHandle
    shared: SharedState
    closed: threading.Event = field(default_factory=threading.Event)
    # the terrain shown (its API record, the full grid, the decimated mesh)
    terrain: dict[str, Any] | None = None
    grid: TerrainGrid | None = None
    mesh: DisplayMesh | None = None
    # the orthoimage shown in the "orthoimage" colour layer: RGBA on the grid's cells, its id
    ortho: NDArray[np.uint8] | None = None
    ortho_id: str | None = None
    # the soil map shown and used by the next run, and the terrain's maps by id
    soil_layer: SoilLayer | None = None
    soil_maps: dict[str, dict[str, Any]] = field(default_factory=dict)
    # the plan shown, its result and its simulated runs (candidates and operator paths)
    plan: dict[str, Any] | None = None
    result: dict[str, Any] | None = None
    operator_paths: list[dict[str, Any]] = field(default_factory=list)  # as the API lists them
    series: dict[str, dict[str, list[Any]]] = field(default_factory=dict)  # label → columns
    tracks: dict[str, Track] = field(default_factory=dict)
    shape: RoverShape = field(default_factory=RoverShape)
    view_token: int = 0  # bumped whenever the shown plan is cleared
    runs_lock: threading.RLock = field(default_factory=threading.RLock)  # several API threads

    @property
    def runner(self) -> ApiRunner:
        return self.shared.runner

    def is_terrain(self, terrain_id: str) -> bool:
        """True while this tab shows the terrain ``terrain_id``."""
        return self.terrain is not None and self.terrain["id"] == terrain_id

    def candidate_labels(self) -> list[str]:
        return [str(c["label"]) for c in (self.result or {}).get("candidates", [])]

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
