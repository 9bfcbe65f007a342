"""The OpenAPI document as a contract (roverpath/api/contract.py): readable unique operation ids,
every error answer of the API documented as an RFC 9457 problem, the key as a security scheme,
``Location`` on what creates."""

from __future__ import annotations

import re
from typing import Any

import pytest

from roverpath.api.app import create_app
from roverpath.api.contract import COMMON_ERRORS, PROBLEM_JSON
from roverpath.settings import Settings

DOC = create_app(Settings()).openapi()
OPERATIONS = [
    (method.upper(), path, op) for path, item in DOC["paths"].items() for method, op in item.items()
]
API = [(m, p, op) for m, p, op in OPERATIONS if p.startswith("/api/v1")]


def test_operation_ids_are_the_route_names_and_unique() -> None:
    ids = [op["operationId"] for _, _, op in OPERATIONS]
    assert len(ids) == len(set(ids))
    assert all(re.fullmatch(r"[a-z][a-z0-9_]*", i) and "api_v1" not in i for i in ids), ids
    by_route = {(m, p): op["operationId"] for m, p, op in OPERATIONS}
    assert by_route[("POST", "/api/v1/plans")] == "submit_plan"
    assert by_route[("GET", "/api/v1/plans/{plan_id}")] == "get_plan"
    assert by_route[("POST", "/api/v1/terrains")] == "upload_terrain"


@pytest.mark.parametrize(("method", "path", "op"), API, ids=[f"{m} {p}" for m, p, _ in API])
def test_every_error_answer_is_a_documented_problem(method: str, path: str, op: Any) -> None:
    responses = op["responses"]
    assert set(COMMON_ERRORS) <= set(responses)
    for status, response in responses.items():
        if status[0] in "45":
            content = response["content"]
            assert list(content) == [PROBLEM_JSON], (status, content)
            assert content[PROBLEM_JSON]["schema"] == {"$ref": "#/components/schemas/Problem"}
        if status in ("201", "202"):
            assert "Location" in response["headers"]
    # either key form, or none on a server without keys
    assert op["security"] == [{"ApiKeyHeader": []}, {"BearerAuth": []}, {}]


def test_the_schemes_and_no_default_validation_shape() -> None:
    components = DOC["components"]
    assert components["securitySchemes"]["ApiKeyHeader"]["name"] == "X-API-Key"
    assert components["securitySchemes"]["BearerAuth"]["scheme"] == "bearer"
    assert "HTTPValidationError" not in components["schemas"]
    assert "request_id" in components["schemas"]["Problem"]["properties"]
