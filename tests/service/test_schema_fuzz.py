"""Schema-driven fuzzing of the live API with schemathesis and every check it has.

Schemathesis reads the running API's /openapi.json and, for every operation, generates requests
that fit the schema (positive) and requests that break it (negative), with a fixed example
budget per operation and mode and derandomised Hypothesis, so a run is repeatable. Each answer
goes through all of schemathesis's checks (what ``st run --checks all`` runs: no 5xx, status
code, content type, headers and body conform to the document, schema-violating requests are
refused and schema-valid ones accepted, ignored auth, use after free, …) with the expectations
of the repository's ``schemathesis.toml`` (the refusals the schema cannot express); every 4xx
must also be an RFC 9457 document (``application/problem+json`` with ``type``, ``title``,
``detail``, and ``status`` equal to the HTTP status).

The cases come from ``APIOperation.as_strategy`` under a plain ``@given``: schemathesis's own
pytest fixture loader (``schemathesis.pytest.from_fixture``) does not run under pytest 9 in the
pinned version, and the live schema is only known once the session's service is up. Operations
on a terrain or a plan get real ids (a stored terrain, a cancelled plan) so that their
generated requests reach the route's own checks and their answers, not only the 404.

``test_st_cli_with_every_check_and_phase_finds_nothing`` runs the ``st`` command line itself,
every check and phase (examples, coverage, fuzzing, stateful) with a small budget, against a
stack with API keys, which the session's stack has not (so ``ignored_auth`` has something to
hold).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis import GenerationMode
from schemathesis.config import SchemathesisConfig
from stack_launcher import ServiceStack, launched_stack

from roverpath.api.app import create_app
from roverpath.settings import Settings

#: examples per operation and mode; the 57 (operation, mode) pairs take under 2 minutes here
EXAMPLES = 12
REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "schemathesis.toml"

_OFFLINE = create_app(Settings()).openapi()  # the same app the live service runs
#: the operations, for the test ids
OPERATIONS = sorted(
    f"{method.upper()} {path}" for path, item in _OFFLINE["paths"].items() for method in item
)


def _breakable(label: str) -> bool:
    """Whether the schema constrains any input of the operation, so that a request can break
    it (negative mode): a body, or a parameter with more than "any string"."""
    method, path = label.split(" ", 1)
    operation = _OFFLINE["paths"][path][method.lower()]
    if "requestBody" in operation:
        return True
    for parameter in operation.get("parameters", []):
        schema = parameter.get("schema", {})
        loose = {"title", "description", "type"}
        plain = schema.get("type") == "string" and set(schema) <= loose
        optional_plain = set(schema) <= {"anyOf", "title", "description"} and all(
            alt.get("type") in ("string", "null") and set(alt) <= loose
            for alt in schema.get("anyOf", [])
        )
        if not (plain or optional_plain):
            return True
    return False


#: (operation, mode) pairs; negative mode only where the schema leaves something to break
CASES = [(label, GenerationMode.POSITIVE) for label in OPERATIONS] + [
    (label, GenerationMode.NEGATIVE) for label in OPERATIONS if _breakable(label)
]


@pytest.fixture(scope="module")
def live_schema(stack: Any) -> Any:
    return schemathesis.openapi.from_url(
        f"{stack.base_url}/openapi.json", config=SchemathesisConfig.from_path(CONFIG), timeout=30
    )


@pytest.fixture(scope="module")
def real_terrain(stack: Any) -> str:
    """A stored terrain, so generated plans get past the terrain lookup to the deeper checks."""
    with stack.client() as http:
        r = http.post("/api/v1/terrains/fractal", json={"size_m": 6.4, "nodes": 40, "seed": 4})
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


@pytest.fixture(scope="module")
def real_plan(stack: Any, real_terrain: str) -> str:
    """A plan on it, cancelled at once: its reads answer a real plan (and its exports 409)."""
    body = {"terrain_id": real_terrain, "start_m": [1.0, 1.0], "goal_m": [5.0, 5.0]}
    with stack.client() as http:
        r = http.post("/api/v1/plans", json=body)
        assert r.status_code == 202, r.text
        plan_id = str(r.json()["id"])
        assert http.post(f"/api/v1/plans/{plan_id}/cancel").status_code in (200, 409)
    return plan_id


def check_problem(response: Any, where: str) -> None:
    """A 4xx is an RFC 9457 document whose ``status`` is the HTTP status."""
    status = response.status_code
    if 400 <= status < 500:
        kind = response.headers.get("content-type") or ""
        kind = kind[0] if isinstance(kind, list) else kind  # schemathesis: name → values
        assert kind.startswith("application/problem+json"), f"{where} {status}: {kind}"
        body = response.json()
        assert body["status"] == status, (where, body)
        for key in ("type", "title", "detail"):
            assert isinstance(body.get(key), str) and body[key], (where, body)


def test_the_live_schema_has_every_operation(live_schema: Any) -> None:
    live = sorted(
        f"{result.ok().method.upper()} {result.ok().path}"
        for result in live_schema.get_all_operations()
    )
    assert live == OPERATIONS
    assert "GET /api/v1/plans" in live and "GET /api/v1/terrains" in live


def test_negative_cases_cover_the_writes() -> None:
    negative = {label for label, mode in CASES if mode == GenerationMode.NEGATIVE}
    assert {"POST /api/v1/plans", "POST /api/v1/terrains", "POST /api/v1/terrains/fractal"} <= (
        negative
    )
    assert "GET /api/v1/plans" in negative  # limit is bounded


def test_the_config_relaxes_only_what_the_schema_cannot_say() -> None:
    """schemathesis.toml lets a schema-valid request be refused (422, 415, 413) on the creating
    POSTs only, and a schema-violating one be refused for its size (413); reads stay strict."""
    config = SchemathesisConfig.from_path(CONFIG).projects.get_default()
    schema = schemathesis.openapi.from_dict(_OFFLINE, config=SchemathesisConfig.from_path(CONFIG))
    by_label = {
        f"{r.ok().method.upper()} {r.ok().path}": r.ok() for r in schema.get_all_operations()
    }
    post = config.checks_config_for(operation=by_label["POST /api/v1/plans"], phase=None)
    get = config.checks_config_for(operation=by_label["GET /api/v1/plans/{plan_id}"], phase=None)
    assert "422" in post.positive_data_acceptance.expected_statuses
    assert "422" not in get.positive_data_acceptance.expected_statuses
    assert "413" in get.negative_data_rejection.expected_statuses


@pytest.mark.parametrize(("label", "mode"), CASES)
def test_every_check_passes_and_every_error_is_problem_json(
    live_schema: Any,
    stack: Any,
    real_terrain: str,
    real_plan: str,
    label: str,
    mode: GenerationMode,
) -> None:
    operation = next(
        r.ok()
        for r in live_schema.get_all_operations()
        if f"{r.ok().method.upper()} {r.ok().path}" == label
    )
    known: dict[str, str] = {}
    if "{terrain_id}" in operation.path:
        known["terrain_id"] = real_terrain
    if "{plan_id}" in operation.path:
        # a stream of a real plan lasts; an unknown id answers 404 at once
        known["plan_id"] = "0" * 32 if label.endswith("/events") else real_plan
    if "{label}" in operation.path:
        known["label"] = "A"
    strategy = operation.as_strategy(mode, path_parameters=known or None)

    @given(case=strategy)
    @settings(
        max_examples=EXAMPLES,
        derandomize=True,
        database=None,
        deadline=None,
        suppress_health_check=list(HealthCheck),
    )
    def fuzz(case: Any) -> None:
        on_real_terrain = (
            label == "POST /api/v1/plans"
            and mode == GenerationMode.POSITIVE
            and isinstance(case.body, dict)
        )
        if on_real_terrain:
            case.body["terrain_id"] = real_terrain
        response = case.call_and_validate(base_url=stack.base_url, timeout=60)
        check_problem(response, f"{case.method} {case.path} {case.path_parameters or ''}")
        if on_real_terrain and response.status_code == 202:  # keep the worker free
            plan_id = response.json()["id"]
            httpx.delete(f"{stack.base_url}/api/v1/plans/{plan_id}", timeout=30)

    fuzz()


KEY = "fuzz-key-for-the-tests-0123456789"


@pytest.fixture(scope="module")
def keyed_stack(redis_url: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    env = {
        "ROVERPATH_API_KEYS": f"{KEY},another-key-for-the-tests-0123",
        # schemathesis sends requests without the key on purpose (ignored_auth)
        "ROVERPATH_AUTH_FAILURES_PER_WINDOW": "100000",
        "ROVERPATH_MAX_ACTIVE_PLANS_PER_KEY": "1000",
        "ROVERPATH_MAX_GRID_CELLS": "40000",
    }
    logs = tmp_path_factory.mktemp("schema-fuzz-keyed")
    with launched_stack(redis_url, logs, env, concurrency=1) as launched:
        yield launched.stack


@pytest.mark.slow  # its coverage phase alone sends a few thousand requests
def test_st_cli_with_every_check_and_phase_finds_nothing(
    keyed_stack: ServiceStack, tmp_path: Path
) -> None:
    st = shutil.which("st", path=str(Path(sys.executable).parent)) or shutil.which("st")
    assert st is not None, "the schemathesis command line (st) is a test dependency"
    report = tmp_path / "report"
    command = [
        st,
        "--config-file",
        str(CONFIG),
        "--no-color",
        "run",
        f"{keyed_stack.base_url}/openapi.json",
        "--checks",
        "all",
        "--phases",
        "examples,coverage,fuzzing,stateful",
        "--max-examples",
        "3",
        "--seed",
        "1",
        "--workers",
        "1",
        "--request-timeout",
        "60",
        "--header",
        f"X-API-Key: {KEY}",
        "--report",
        "json",
        "--report-dir",
        str(report),
    ]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    (found,) = report.glob("*.json")
    summary = json.loads(found.read_text())
    assert result.returncode == 0, result.stdout[-6000:]
    assert summary["failures"] == [] and summary["errors"] == [], summary
    assert summary["test_cases"]["generated"] > 0
    phases = summary["phases"]
    assert all(phases[p]["status"] == "success" for p in ("coverage", "fuzzing", "stateful"))
