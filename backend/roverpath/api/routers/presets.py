"""/api/v1/presets: the rover and soil presets with their parameters and sources; and
/api/v1/limits: the sizes this API accepts, so a client can check a file before sending it."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from roverpath.api.deps import SettingsDep
from roverpath.api.schemas import Limits, Presets
from roverpath.services.presets import presets

router = APIRouter(tags=["presets"])


@router.get("/presets", response_model=Presets, summary="Rover and soil presets")
async def get_presets() -> dict[str, Any]:
    return presets()


@router.get("/limits", response_model=Limits, summary="Largest upload, grid and request body")
async def get_limits(settings: SettingsDep) -> dict[str, int]:
    return {
        "max_upload_bytes": settings.max_upload_bytes,
        "max_grid_cells": settings.max_grid_cells,
        "max_json_bytes": settings.max_json_bytes,
    }
