"""The OpenAPI document as a contract (roverpath/api/contract.py): readable unique operation ids,
every error answer of the API documented as an RFC 9457 problem, the key as a security scheme,
``Location`` on what creates."""

from __future__ import annotations

import re
from typing import Any

import pytest

from roverpath.api.app import create_app
from roverpath.api.contract import COMMON_ERRORS, PROBLEM_JSON, allowed_methods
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


def _walk(node: Any) -> Any:
    if isinstance(node, dict):
        yield node
        for value in node.values():
            yield from _walk(value)
    elif isinstance(node, list):
        for value in node:
            yield from _walk(value)


def test_a_tuple_of_one_type_is_an_array_of_fixed_length() -> None:
    """origin_m, offset_m, a bbox …: ``items`` with min = max, which every OpenAPI tool reads;
    ``prefixItems`` stays only where the positions differ (longitude, latitude)."""
    elevation = DOC["components"]["schemas"]["Elevation"]["properties"]
    for name in ("origin_m", "offset_m"):
        assert elevation[name]["items"] == {"type": "number"}
        assert elevation[name]["minItems"] == elevation[name]["maxItems"] == 2
    for schema in _walk(DOC):
        prefix = schema.get("prefixItems")
        if prefix is not None:
            assert any(p != prefix[0] for p in prefix), schema
        assert not isinstance(schema.get("items"), list), schema


def test_an_optional_form_field_is_never_null() -> None:
    """A multipart form has no null: an optional field is its type, left out when not given."""
    body = DOC["components"]["schemas"]["Body_upload_terrain"]["properties"]
    assert body["resolution_m"]["type"] == "number" and "anyOf" not in body["resolution_m"]
    assert body["bbox"]["type"] == "string"
    soil_map = DOC["components"]["schemas"]["Body_upload_soil_map"]
    assert soil_map["properties"]["legend"]["minLength"] == 1


def test_soil_and_rover_presets_are_enumerated() -> None:
    region = DOC["components"]["schemas"]["SoilRegion"]["properties"]["soil"]
    assert "lunar-regolith-simulant" in region["enum"]
    rover = DOC["components"]["schemas"]["PlanRequest"]["properties"]["rover"]
    assert any("default" in alt.get("enum", []) for alt in rover["oneOf"]), rover


def test_a_path_with_several_methods_allows_them_all() -> None:
    """The 405 ``Allow`` lists every method of the path (Starlette named the first route's)."""
    # HEAD wherever GET: api/head.py answers it
    assert allowed_methods(DOC, "/api/v1/plans") == ["GET", "HEAD", "POST"]
    assert allowed_methods(DOC, "/api/v1/plans/abc") == ["GET", "HEAD", "DELETE"]
    assert allowed_methods(DOC, "/api/v1/plans/abc/paths.geojson") == ["GET", "HEAD"]
    assert allowed_methods(DOC, "/api/v1/terrains/t/soil-maps/s") == ["GET", "HEAD", "DELETE"]
    assert allowed_methods(DOC, "/api/v1/nothing") == []
    # a literal segment names its own resource, not the template it also fits
    assert allowed_methods(DOC, "/api/v1/terrains/fractal") == ["POST"]
    assert allowed_methods(DOC, "/api/v1/plans/p/paths/upload") == ["POST"]


def test_every_operation_documents_the_statuses_any_request_can_meet() -> None:
    for method, path, op in API:
        assert {"431", "500"} <= set(op["responses"]), (method, path)
        if "requestBody" in op:
            assert "408" in op["responses"], (method, path)


def test_the_description_lists_the_refusals_the_schema_cannot_express() -> None:
    text = DOC["info"]["description"]
    assert "Idempotency-Key" in text and "409" in text and "422" in text
    assert "ROVERPATH_MAX_ACTIVE_PLANS_PER_KEY" in text and "storage quota" in text
