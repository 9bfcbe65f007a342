"""Operator paths of a plan: check and store the waypoints, queue their simulation, read them.

An operator path is driven with the plan's rover, soil and simulation settings on the plan's
terrain, by the same model and index as the candidates (:func:`roverpath.pipeline.
evaluate_operator_path`). The waypoints are checked against the terrain before anything is
stored, so a bad path is a 422 at once, not a failed job later.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from roverpath.planning.operator_path import prepare_operator_path, read_waypoints
from roverpath.services.errors import ConflictError, NotFoundError
from roverpath.services.plans import API_PREFIX, PlanService, as_columns
from roverpath.store.keys import PATH_ID_PATTERN
from roverpath.store.records import CANCELLED, CANDIDATE_QUEUED, FAILED

#: The most operator paths one plan keeps.
MAX_OPERATOR_PATHS = 50


class OperatorPathService:
    def __init__(self, plans: PlanService) -> None:
        self.plans = plans
        self.store = plans.store

    def submit(self, plan_id: str, name: str | None, waypoints_m: Any) -> dict[str, Any]:
        record = self.plans.get(plan_id)
        if record.status in (FAILED, CANCELLED):
            raise ConflictError(
                f"plan {plan_id} has {record.status}; submit a new plan to evaluate paths on "
                "its terrain."
            )
        terrain = self.store.terrains.load(record.terrain_id)
        if terrain is None:
            raise NotFoundError(
                f"the terrain {record.terrain_id} of plan {plan_id} expired; upload it again "
                "and submit a new plan."
            )
        path = prepare_operator_path(terrain, waypoints_m)  # InputError → 422
        given = np.round(np.asarray(waypoints_m, dtype=np.float64)[:, :2], 6)  # µm, as paths
        stored = self.store.operator_paths.create(
            plan_id,
            {
                "plan_id": plan_id,
                "name": name or None,
                "source": "operator",
                "status": CANDIDATE_QUEUED,
                # as given; the job densifies them again the same way (the driven path comes
                # back as smoothed_xyz with the run)
                "waypoints_m": [[float(x), float(y)] for x, y in given],
                "waypoint_count": len(given),
                "path_point_count": len(path),
            },
            max_paths=MAX_OPERATOR_PATHS,
        )
        if stored is None:
            raise ConflictError(
                f"plan {plan_id} already has {MAX_OPERATOR_PATHS} operator paths, the most one "
                "plan keeps; submit a new plan for more."
            )
        self.plans.jobs.submit_operator_path(plan_id, stored["id"])
        return self.view(stored)

    def submit_file(
        self, plan_id: str, name: str | None, data: bytes, filename: str
    ) -> dict[str, Any]:
        record = self.plans.get(plan_id)
        terrain = self.store.terrains.load(record.terrain_id)
        if terrain is None:
            raise NotFoundError(
                f"the terrain {record.terrain_id} of plan {plan_id} expired; upload it again "
                "and submit a new plan."
            )
        points = read_waypoints(data, filename, terrain)
        return self.submit(plan_id, name or (filename or None), points)

    def get(self, plan_id: str, path_id: str) -> dict[str, Any]:
        self.plans.get(plan_id)
        found = (
            self.store.operator_paths.get(plan_id, path_id)
            if PATH_ID_PATTERN.match(path_id)
            else None
        )
        if found is None:
            known = ", ".join(p["id"] for p in self.store.operator_paths.of_plan(plan_id)) or "none"
            raise NotFoundError(
                f"plan {plan_id} has no operator path {path_id!r}; its paths are: {known}."
            )
        return found

    def list_paths(self, plan_id: str) -> list[dict[str, Any]]:
        self.plans.get(plan_id)
        return [self.view(p) for p in self.store.operator_paths.of_plan(plan_id)]

    def trajectory(self, plan_id: str, path_id: str) -> dict[str, list[Any]]:
        path = self.get(plan_id, path_id)
        data = self.store.plans.get_trajectory(plan_id, path_id)
        if data is None:
            status = path.get("status")
            if status in ("queued", "running"):
                why = f"no trajectory yet: operator path {path_id} is {status}."
            else:
                why = f"no trajectory: operator path {path_id} ended as {status!r} without one."
            raise NotFoundError(why)
        return self.plans.in_map_frame(self.plans.get(plan_id).terrain_id, as_columns(data))

    @staticmethod
    def view(path: dict[str, Any]) -> dict[str, Any]:
        base = f"{API_PREFIX}/plans/{path['plan_id']}/paths/{path['id']}"
        return {
            **{k: v for k, v in path.items() if k != "samples"},  # the summary, not each run
            "label": path["id"],
            "links": {
                "self": base,
                "trajectory": f"{base}/trajectory",
                "waypoints": f"{base}/waypoints",
            },
        }
