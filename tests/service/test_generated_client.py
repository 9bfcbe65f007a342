"""A client generated from the live ``/openapi.json`` by a third-party generator
(openapi-python-client, offline) builds without warnings and drives the real API: it uploads
the demo terrain through its multipart model, submits the demo plan, polls it with its
``get_plan`` and reads the recommendation as typed objects (docs/operations.md, "A generated
client")."""

from __future__ import annotations

import importlib
import inspect
import json
import subprocess
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import httpx

from roverpath.api.results import PlanResult
from roverpath.terrain import write_dem
from roverpath.terrain.fractal import (
    DEFAULT_DEMO_GOAL_M,
    DEFAULT_DEMO_START_M,
    default_demo_terrain,
)

GENERATOR = [sys.executable, "-m", "openapi_python_client"]
PACKAGE = "roverpath_generated_client"
#: The generator's settings, as docs/operations.md gives them. openapi-python-client reads
#: only JSON, text and application/octet-stream bodies; the binary types the API answers
#: (PNG, .npy) are mapped to bytes with its ``content_type_overrides``, so the pixel and
#: elevation operations are generated too rather than dropped with a warning.
GENERATOR_CONFIG = {
    "post_hooks": [],
    "content_type_overrides": {
        "image/png": "application/octet-stream",
        "application/x-npy": "application/octet-stream",
    },
}


def generate(http: httpx.Client, out: Path) -> subprocess.CompletedProcess[str]:
    """Run the generator on the live document into ``out/PACKAGE``; no post hooks (ruff may
    be missing), nothing fetched from the network."""
    spec = out / "openapi.json"
    spec.write_text(json.dumps(http.get("/openapi.json").json()))
    config = out / "config.json"  # YAML the generator reads; JSON is YAML
    config.write_text(json.dumps(GENERATOR_CONFIG))
    return subprocess.run(
        [
            *GENERATOR,
            "generate",
            "--path",
            str(spec),
            "--output-path",
            str(out / PACKAGE),
            "--meta",
            "none",
            "--config",
            str(config),
            "--fail-on-warning",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )


def import_generated(root: Path) -> ModuleType:
    sys.path.insert(0, str(root))
    try:
        return importlib.import_module(PACKAGE)
    finally:
        sys.path.remove(str(root))


def test_a_generated_client_builds_without_warnings_and_runs_the_demo_plan(
    http: httpx.Client, stack: Any, tmp_path: Path
) -> None:
    done = generate(http, tmp_path)
    output = done.stdout + done.stderr
    assert done.returncode == 0, output
    assert "warning" not in output.lower(), output
    assert "error" not in output.lower(), output

    gen = import_generated(tmp_path)
    models = importlib.import_module(f"{PACKAGE}.models")
    types = importlib.import_module(f"{PACKAGE}.types")
    upload_terrain = importlib.import_module(f"{PACKAGE}.api.terrains.upload_terrain")
    submit_plan = importlib.import_module(f"{PACKAGE}.api.plans.submit_plan")
    get_plan = importlib.import_module(f"{PACKAGE}.api.plans.get_plan")
    # the binary answers are generated as bytes, not dropped
    pixels = importlib.import_module(f"{PACKAGE}.api.terrains.get_image_pixels")
    assert "File(" in inspect.getsource(pixels._parse_response)  # a File holding the bytes

    dem = tmp_path / "demo.tif"
    write_dem(default_demo_terrain(), dem)
    # the service runs without keys here: a token is sent and not needed
    client = gen.AuthenticatedClient(base_url=stack.base_url, token="unused", timeout=30.0)
    with client, dem.open("rb") as f:
        body = models.BodyUploadTerrain(
            file=types.File(payload=f, file_name="demo.tif", mime_type="image/tiff")
        )
        terrain = upload_terrain.sync(client=client, body=body)
        assert isinstance(terrain, models.Terrain), terrain
        assert (terrain.rows, terrain.cols) == (50, 50)

        request = models.PlanRequest(
            terrain_id=terrain.id,
            start_m=list(DEFAULT_DEMO_START_M),
            goal_m=list(DEFAULT_DEMO_GOAL_M),
        )
        queued = submit_plan.sync_detailed(client=client, body=request)
        assert queued.status_code == 202, queued.content
        assert isinstance(queued.parsed, models.Plan)
        plan_id = queued.parsed.id

        deadline = time.monotonic() + 240
        plan = get_plan.sync(plan_id, client=client)
        while isinstance(plan, models.Plan) and plan.status not in (
            "succeeded",
            "failed",
            "cancelled",
        ):
            assert time.monotonic() < deadline, f"plan {plan_id} still {plan.status}"
            time.sleep(0.2)
            plan = get_plan.sync(plan_id, client=client)
        assert isinstance(plan, models.Plan), plan
        assert plan.status == "succeeded", plan.error

        # the typed result: the recommended candidate and its simulation as objects
        result = plan.result
        assert isinstance(result, models.PlanResult)
        assert isinstance(result.recommended, str)
        assert result.recommendation.startswith(f"Path {result.recommended} needs the least")
        by_label = {c.label: c for c in result.candidates}
        chosen = by_label[result.recommended]
        assert isinstance(chosen, models.Candidate)
        assert isinstance(chosen.simulation, models.Simulation)
        assert chosen.simulation.status == "reached"
        assert isinstance(chosen.simulation.event, models.RunEvent)

    # what the API's own JSON says, and the same JSON held to the schema with nothing extra
    raw = http.get(f"/api/v1/plans/{plan_id}").json()["result"]
    assert result.recommended == raw["recommended"]
    want = next(c["simulation"] for c in raw["candidates"] if c["label"] == raw["recommended"])
    assert chosen.simulation.energy_wh == want["energy_wh"]
    assert [c.label for c in result.candidates] == [c["label"] for c in raw["candidates"]]
    PlanResult.model_validate(raw, extra="forbid")
