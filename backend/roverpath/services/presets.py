"""Rover and soil presets with their parameters and sources (GET /api/v1/presets)."""

from __future__ import annotations

import dataclasses
from typing import Any

from roverpath.evaluation.draws import DEFAULT_RUN_SPREADS
from roverpath.evaluation.model_parameters import PARAMETER_NAMES
from roverpath.rover import ROVER_PRESETS
from roverpath.terramechanics.soil import DEFAULT_SOIL_NAME, SOIL_PRESETS


def presets() -> dict[str, Any]:
    rovers = []
    for name, rover in sorted(ROVER_PRESETS.items()):
        fields = dataclasses.asdict(rover)
        fields["name"] = name
        fields["footprint_length_m"] = rover.footprint_length_m
        fields["footprint_width_m"] = rover.footprint_width_m
        fields["static_wheel_load_n"] = rover.static_wheel_load_n
        rovers.append(fields)
    return {
        "default_rover": "default",
        "default_soil": DEFAULT_SOIL_NAME,
        "rovers": rovers,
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
