"""GET /api/v1/limits reports the limits the API itself enforces (a client checks a file
against them before sending it, as the viewer does)."""

from __future__ import annotations

import httpx
import pytest
from service_helpers import MAX_GRID_CELLS, MAX_UPLOAD_BYTES

from roverpath.client import ApiError, RoverpathClient
from roverpath.settings import Settings


def test_limits_are_the_settings_the_api_runs_with(http: httpx.Client) -> None:
    response = http.get("/api/v1/limits")
    assert response.status_code == 200
    assert response.json() == {
        "max_upload_bytes": MAX_UPLOAD_BYTES,
        "max_grid_cells": MAX_GRID_CELLS,
        "max_json_bytes": Settings().max_json_bytes,
    }


def test_an_upload_one_byte_over_the_reported_limit_is_refused(stack) -> None:  # type: ignore[no-untyped-def]
    with RoverpathClient(stack.base_url) as api:
        limit = api.limits()["max_upload_bytes"]
        with pytest.raises(ApiError) as refused:
            api.upload_terrain_bytes(b"0" * (limit + 1), "too_big.asc")
    assert refused.value.status == 413, refused.value.problem
    assert "ROVERPATH_MAX_UPLOAD_BYTES" in str(refused.value.problem.get("detail"))
