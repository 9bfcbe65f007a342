"""Schema-driven fuzzing of the live API with schemathesis: no 5xx, every 4xx problem+json.

Schemathesis reads the running API's /openapi.json and, for every operation, generates requests
that fit the schema (positive) and requests that break it (negative), with a fixed example
budget per operation and mode and derandomised Hypothesis, so a run is repeatable. Each answer
must be below 500, and every 4xx must be an RFC 9457 document (``application/problem+json``
with ``type``, ``title``, ``detail``, and ``status`` equal to the HTTP status).

The cases come from ``APIOperation.as_strategy`` under a plain ``@given``: schemathesis's own
pytest fixture loader (``schemathesis.pytest.from_fixture``) does not run under pytest 9 in the
pinned version, and the live schema is only known once the session's service is up.
"""

from __future__ import annotations

from typing import Any

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis import GenerationMode

from roverpath.api.app import create_app
from roverpath.settings import Settings

#: examples per operation and mode; with 15 operations the run stays around a minute here
EXAMPLES = 40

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
    return schemathesis.openapi.from_url(f"{stack.base_url}/openapi.json", timeout=30)


@pytest.fixture(scope="module")
def real_terrain(stack: Any) -> str:
    """A stored terrain, so generated plans get past the terrain lookup to the deeper checks."""
    with stack.client() as http:
        r = http.post("/api/v1/terrains/fractal", json={"size_m": 6.4, "nodes": 40, "seed": 4})
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def check(case: Any, base_url: str) -> Any:
    response = case.call(base_url=base_url, timeout=60)
    status = response.status_code
    where = f"{case.method} {case.path} {case.path_parameters or ''} {case.query or ''}"
    assert status < 500, f"{where} answered {status}: {response.text[:500]}"
    if 400 <= status < 500:
        kind = response.headers.get("content-type") or ""
        kind = kind[0] if isinstance(kind, list) else kind  # schemathesis: name → values
        assert kind.startswith("application/problem+json"), f"{where} {status}: {kind}"
        body = response.json()
        assert body["status"] == status, (where, body)
        for key in ("type", "title", "detail"):
            assert isinstance(body.get(key), str) and body[key], (where, body)
    return response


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


@pytest.mark.parametrize(("label", "mode"), CASES)
def test_no_5xx_and_every_error_is_problem_json(
    live_schema: Any, stack: Any, real_terrain: str, label: str, mode: GenerationMode
) -> None:
    operation = next(
        r.ok()
        for r in live_schema.get_all_operations()
        if f"{r.ok().method.upper()} {r.ok().path}" == label
    )
    if label.endswith("/events"):  # a stream: only unknown ids, which answer 404 at once
        operation_strategy = operation.as_strategy(mode, path_parameters={"plan_id": "0" * 32})
    else:
        operation_strategy = operation.as_strategy(mode)

    @given(case=operation_strategy)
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
        response = check(case, stack.base_url)
        if on_real_terrain and response.status_code == 202:  # keep the worker free
            plan_id = response.json()["id"]
            httpx.delete(f"{stack.base_url}/api/v1/plans/{plan_id}", timeout=30)

    fuzz()
