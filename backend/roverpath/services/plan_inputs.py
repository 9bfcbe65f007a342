"""A plan request (the stored JSON) turned into the science core's inputs.

Shared by the API, which checks a request before it stores anything, and the workers, which
rebuild the same inputs from the stored request: one reading of the request for both.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from roverpath.errors import InputError
from roverpath.evaluation.uncertainty import UncertaintySpec
from roverpath.planning import PlannerSpec, SweepSpec
from roverpath.rover import Rover, rover_preset
from roverpath.terramechanics.soil import DEFAULT_SOIL_NAME, soil_preset
from roverpath.terramechanics.uncertainty import distribution_from_dict

SWEEP_FIELDS = ("w_b", "w_l_min", "w_l_max", "w_l_step", "inclination_total", "roll_share")


@dataclass(frozen=True)
class PlanningInputs:
    start_m: tuple[float, float]
    goal_m: tuple[float, float]
    rover: Rover
    rover_name: str
    soil_name: str
    spec: PlannerSpec
    simulation_options: dict[str, Any]
    uncertainty: UncertaintySpec | None = None
    soil_map_id: str | None = None


def planning_inputs(request: dict[str, Any]) -> PlanningInputs:
    """Rover, soil and planner settings of a request; InputError names what is wrong."""
    rover_name = str(request.get("rover") or "default")
    rover = rover_preset(rover_name)
    soil_name = str(request.get("soil") or DEFAULT_SOIL_NAME)
    soil_preset(soil_name)
    planner: dict[str, Any] = dict(request.get("planner") or {})
    max_inclination = planner.pop("max_inclination_deg", None)
    if max_inclination is not None:
        rover = rover.with_overrides(max_inclination_deg=float(max_inclination))
    sweep = SweepSpec(**{k: planner[k] for k in SWEEP_FIELDS if planner.get(k) is not None})
    extra = set(planner) - set(SWEEP_FIELDS) - {"similarity_m", "max_candidates"}
    if extra:
        known = (*SWEEP_FIELDS, "similarity_m", "max_candidates", "max_inclination_deg")
        raise InputError(
            f"unknown planner option(s) {', '.join(sorted(extra))}; known: {', '.join(known)}.",
            field="planner",
        )
    spec = PlannerSpec(
        sweep=sweep,
        similarity_m=planner.get("similarity_m"),
        max_candidates=int(planner.get("max_candidates") or 6),
    )
    uncertainty = None
    if request.get("uncertainty") is not None:
        uncertainty = UncertaintySpec.from_dict(dict(request["uncertainty"]))
        distribution_from_dict(soil_name, uncertainty.spreads)  # refuse bad spreads up front
    start = request["start_m"]
    goal = request["goal_m"]
    return PlanningInputs(
        start_m=(float(start[0]), float(start[1])),
        goal_m=(float(goal[0]), float(goal[1])),
        rover=rover,
        rover_name=rover_name,
        soil_name=soil_name,
        spec=spec,
        simulation_options=dict(request.get("simulation") or {}),
        uncertainty=uncertainty,
        soil_map_id=request.get("soil_map_id"),
    )
