"""Rover and soil presets with their parameters and sources (GET /api/v1/presets)."""

from __future__ import annotations

from typing import Any

from roverpath.evaluation.draws import DEFAULT_RUN_SPREADS
from roverpath.evaluation.model_parameters import PARAMETER_NAMES
from roverpath.rover import BODY_GRAVITY_M_S2, ROVER_PRESETS
from roverpath.terramechanics.climb import DEFAULT_SLIP_LIMIT
from roverpath.terramechanics.soil import DEFAULT_SOIL_NAME, SOIL_PRESETS


def presets() -> dict[str, Any]:
    """Every rover preset as a request's rover object gives it (:meth:`Rover.to_dict`, its
    ``source`` saying what is published and what is a roverpath assumption), the bodies and
    their gravity, every soil preset, and the soil-uncertainty defaults."""
    rovers = [rover.to_dict() for _, rover in sorted(ROVER_PRESETS.items())]
    return {
        "default_rover": "default",
        "default_soil": DEFAULT_SOIL_NAME,
        "rovers": rovers,
        "bodies": {
            "gravity_m_s2": dict(BODY_GRAVITY_M_S2),
            "source": "Earth: standard gravity 9.80665 m/s² (3rd CGPM, 1901); Moon 1.62 and "
            "Mars 3.71 m/s²: NASA planetary fact sheets (NSSDCA)",
        },
        "max_inclination_auto": {
            "slip_limit": DEFAULT_SLIP_LIMIT,
            "note": "planner.max_inclination_deg 'auto': the slope where the steady-state "
            "climbing slip reaches slip_limit, capped by the static stability angles; "
            "docs/planning.md",
        },
        "soils": [soil.to_dict() for _, soil in sorted(SOIL_PRESETS.items())],
        "soil_uncertainty": {
            "default_spreads": {k: v.to_dict() for k, v in DEFAULT_RUN_SPREADS.items()},
            "parameters": list(PARAMETER_NAMES),
            "note": "lognormal std is of ln(value); normal std is in the parameter's unit; "
            "kc and kphi are the moduli of the soil's pressure-sinkage law; the last three are "
            "the rover model's (drive_gear_efficiency, idle_power_w, com_height_m); "
            "docs/uncertainty.md",
        },
    }
