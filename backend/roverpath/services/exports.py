"""Exports of a plan: GeoJSON of its paths, waypoint lists, trajectory CSV (roverpath.exports)."""

from __future__ import annotations

from functools import partial
from typing import Any

from roverpath.exports import paths_geojson, waypoints
from roverpath.services.errors import ConflictError, NotFoundError
from roverpath.services.operator_paths import OperatorPathService
from roverpath.services.plans import PlanService
from roverpath.store.keys import PATH_ID_PATTERN
from roverpath.store.records import SUCCEEDED
from roverpath.terrain.frames import map_xy_of_dem


class ExportService:
    def __init__(self, plans: PlanService) -> None:
        self.plans = plans
        self.paths = OperatorPathService(plans)

    def _result(self, plan_id: str) -> dict[str, Any]:
        record = self.plans.get(plan_id)
        result = self.plans.store.plans.get_result(plan_id) if record.status == SUCCEEDED else None
        if result is None:
            raise ConflictError(
                f"plan {plan_id} is {record.status}; its paths can be exported once it has "
                "succeeded (follow /events)."
            )
        return result

    def geojson(self, plan_id: str) -> dict[str, Any]:
        result = self._result(plan_id)
        record = self.plans.get(plan_id)
        terrain = self.plans.store.terrains.frame(record.terrain_id)  # no elevation needed
        if terrain is None:
            raise NotFoundError(f"the terrain {record.terrain_id} of plan {plan_id} expired.")
        operator = [p for p in self.paths.list_paths(plan_id) if p.get("smoothed_xyz")]
        return paths_geojson(
            [*result.get("candidates", []), *operator],
            to_map=partial(map_xy_of_dem, terrain),
            crs_wkt=terrain.crs_wkt,
            recommended=result.get("recommended"),
            name=f"roverpath plan {plan_id}",
        )

    def waypoints(self, plan_id: str, label: str, spacing_m: float) -> list[dict[str, float]]:
        if PATH_ID_PATTERN.match(label):
            path = self.paths.get(plan_id, label)
            xyz = path.get("smoothed_xyz")
            if not xyz:
                raise ConflictError(
                    f"operator path {label} is {path.get('status')}; its waypoints come with "
                    "its result."
                )
        else:
            result = self._result(plan_id)
            cand = next((c for c in result.get("candidates", []) if c["label"] == label), None)
            if cand is None:
                known = ", ".join(c["label"] for c in result.get("candidates", [])) or "none"
                raise NotFoundError(
                    f"plan {plan_id} has no candidate {label!r}; its candidates are: {known}."
                )
            xyz = cand["smoothed_xyz"]
        speed = self._speed(plan_id)
        terrain = self.plans.store.terrains.frame(self.plans.get(plan_id).terrain_id)
        to_map = (
            partial(map_xy_of_dem, terrain) if terrain is not None and terrain.crs_wkt else None
        )
        return waypoints(xyz, speed, spacing_m, to_map)

    def _speed(self, plan_id: str) -> float:
        inputs = self.plans.inputs(self.plans.get(plan_id))
        return float(inputs.dynamics_params().follower.speed_m_s)
