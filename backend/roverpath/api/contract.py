"""The OpenAPI document as a contract a client generator can use.

FastAPI's own document lists, for most operations, a 422 in its default JSON shape
(``HTTPValidationError``) although the API answers every error as an RFC 9457 problem; it does
not list the statuses the middleware and the shared dependencies give (401 from the key gate,
413 from the body limit, 429 from the rate limiter, 503 while Redis is away); it names no
security scheme, and its operation ids read ``submit_plan_api_v1_plans_post``.
:func:`install_contract` fixes each of these where the document is built:

- operation ids are the route functions' names (``submit_plan``, ``get_plan``, …; unique);
- every 4xx/5xx answer of an ``/api/v1`` operation is ``application/problem+json`` with the
  ``Problem`` schema, and each operation lists the statuses every such request can meet (400
  malformed request, 401 key, 413 body too large, 422 invalid input, 429 rate limit, 503 store
  unavailable), beside its own;
- ``X-API-Key`` and ``Authorization: Bearer`` are ``securitySchemes``; an ``/api/v1`` operation
  takes either, or none on a server without keys (``ROVERPATH_API_KEYS`` unset);
- a ``201``/``202`` answer documents its ``Location`` header;
- a tuple of one type (``origin_m``, ``size_m``, a bbox …) is an array of that type with its
  length fixed (``items`` and ``minItems``/``maxItems``), not Draft 2020-12 ``prefixItems``, which
  OpenAPI 3.0 tools and some 3.1 ones (schemathesis's response validation among them) misread;
- a multipart form field is never ``null`` (a form has no null: leave the field out), so an
  optional one is its type alone.

Together with the ``Allow`` of every 405 (api/problems.py; HEAD beside every GET, answered by
api/head.py) this is what ``st run --checks all``
(schemathesis) holds the live API to; tests/service/test_schema_fuzz.py runs it.
"""

from __future__ import annotations

import functools
import re
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi.routing import APIRoute

PROBLEM_JSON = "application/problem+json"
PROBLEM_REF = {"$ref": "#/components/schemas/Problem"}

#: what every /api/v1 request can be answered, whichever operation it is
COMMON_ERRORS = {
    "400": "The request is malformed (e.g. a broken multipart body or JSON)",
    "401": "An API key is needed (the server has keys) and this one is missing or wrong",
    "413": "The body is larger than the server takes (ROVERPATH_MAX_JSON_BYTES / uploads)",
    "422": "The input is invalid: `detail` says which and why, `field` names it",
    "429": "Too many requests for this key or address; `Retry-After` says when to try again",
    "431": "Too many request header fields (ROVERPATH_MAX_HEADER_COUNT)",
    "500": "An internal failure; report it with the problem's `request_id`",
    "503": "The store or queue does not answer for a moment (nothing was changed); "
    "`Retry-After` says when to try again",
}
#: what every /api/v1 request with a body can be answered beside COMMON_ERRORS
BODY_ERRORS = {
    "408": "The request body stopped arriving (ROVERPATH_BODY_READ_TIMEOUT_S); send it again",
}
SECURITY_SCHEMES = {
    "ApiKeyHeader": {
        "type": "apiKey",
        "in": "header",
        "name": "X-API-Key",
        "description": "One of the server's ROVERPATH_API_KEYS; each key sees only what it made.",
    },
    "BearerAuth": {
        "type": "http",
        "scheme": "bearer",
        "description": "The same key as `Authorization: Bearer KEY`.",
    },
}
LOCATION_HEADER = {
    "Location": {
        "description": "The URL of the record made (or of the plan queued)",
        "schema": {"type": "string"},
    }
}


#: the order methods are listed in an ``Allow`` header
METHOD_ORDER = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS")


def allowed_methods(doc: dict[str, Any], path: str) -> list[str]:
    """The methods ``doc`` documents on the concrete ``path``, for the ``Allow`` of a 405
    (RFC 9110 §15.5.6: the target resource's methods, all of them); empty for a path the
    document does not have. Where several templates match, the one with the fewest parameters
    names the resource (``/terrains/fractal``, not ``/terrains/{terrain_id}``). HEAD is
    listed wherever GET is: api/head.py answers it as the GET without the body, though the
    document has no HEAD operations."""
    matching = [
        (template.count("{"), item)
        for template, item in doc["paths"].items()
        if _template_regex(template).fullmatch(path)
    ]
    fewest = min((n for n, _ in matching), default=0)
    methods = {m.upper() for n, item in matching if n == fewest for m in item}
    if "GET" in methods:
        methods.add("HEAD")
    return sorted(methods, key=lambda m: (*METHOD_ORDER, m).index(m))


@functools.lru_cache(maxsize=256)
def _template_regex(template: str) -> re.Pattern[str]:
    """``/plans/{plan_id}`` → a pattern of the paths it names (a parameter is one segment)."""
    parts = re.split(r"(\{[^}]+\})", template)
    return re.compile("".join("[^/]+" if p.startswith("{") else re.escape(p) for p in parts))


def operation_id(route: APIRoute) -> str:
    """The route function's name: ``submit_plan``, ``get_plan``, …"""
    return route.name


def contract(app: FastAPI, api_prefix: str) -> dict[str, Any]:
    """FastAPI's document for ``app`` with the contract's corrections."""
    doc = get_openapi(
        title=app.title,
        version=app.version,
        description=app.description,
        routes=app.routes,
        tags=app.openapi_tags,
    )
    components = doc.setdefault("components", {})
    components.setdefault("securitySchemes", {}).update(SECURITY_SCHEMES)
    for path, item in doc["paths"].items():
        for operation in item.values():
            responses = operation.setdefault("responses", {})
            if path.startswith(api_prefix):
                common = COMMON_ERRORS | (BODY_ERRORS if "requestBody" in operation else {})
                for status, description in common.items():
                    responses.setdefault(status, {"description": description})
                operation["security"] = [{"ApiKeyHeader": []}, {"BearerAuth": []}, {}]
            for status, response in responses.items():
                if status.startswith(("4", "5")) and path.startswith(api_prefix):
                    if status == "422" and response.get("description") == "Validation Error":
                        response["description"] = COMMON_ERRORS["422"]
                    response["content"] = {PROBLEM_JSON: {"schema": PROBLEM_REF}}
                elif status in ("201", "202"):
                    response.setdefault("headers", {}).update(LOCATION_HEADER)
    schemas = components.get("schemas", {})
    _homogeneous_tuples_as_arrays(doc)
    for name in _multipart_schemas(doc):
        _no_null_form_fields(schemas[name])
    for unused in ("HTTPValidationError", "ValidationError"):
        if unused in schemas and unused not in _refs(doc, exclude=unused):
            del schemas[unused]
    return doc


def _homogeneous_tuples_as_arrays(node: Any) -> None:
    """Every ``prefixItems`` tuple whose positions share one schema (and that takes no more
    items) becomes ``items`` of that schema with the tuple's length, in place."""
    if isinstance(node, dict):
        prefix = node.get("prefixItems")
        if (
            isinstance(prefix, list)
            and prefix
            and "items" not in node
            and prefix.count(prefix[0]) == len(prefix)
        ):
            del node["prefixItems"]
            node["items"] = prefix[0]
            node["minItems"] = node["maxItems"] = len(prefix)
        for value in node.values():
            _homogeneous_tuples_as_arrays(value)
    elif isinstance(node, list):
        for value in node:
            _homogeneous_tuples_as_arrays(value)


def _multipart_schemas(doc: dict[str, Any]) -> set[str]:
    """Names of the component schemas that are multipart/form-data request bodies."""
    names = set()
    for item in doc["paths"].values():
        for operation in item.values():
            content = operation.get("requestBody", {}).get("content", {})
            ref = content.get("multipart/form-data", {}).get("schema", {}).get("$ref")
            if isinstance(ref, str):
                names.add(ref.rsplit("/", 1)[-1])
    return names


def _no_null_form_fields(schema: dict[str, Any]) -> None:
    """An optional form field is its type: ``anyOf [T, null]`` becomes ``T``, in place."""
    for field in schema.get("properties", {}).values():
        alternatives = field.get("anyOf")
        if isinstance(alternatives, list):
            kept = [a for a in alternatives if a.get("type") != "null"]
            if len(kept) == 1:
                del field["anyOf"]
                field.update(kept[0])
            else:
                field["anyOf"] = kept
            if "default" in field and field["default"] is None:
                del field["default"]  # absent means "none", which is not a value of the type


def _refs(doc: dict[str, Any], exclude: str) -> set[str]:
    """Names of the component schemas referenced anywhere but in ``exclude`` itself."""
    found: set[str] = set()

    def walk(node: Any, inside: str | None) -> None:
        if isinstance(node, dict):
            ref = node.get("$ref")
            if isinstance(ref, str) and inside != exclude:
                found.add(ref.rsplit("/", 1)[-1])
            for key, value in node.items():
                walk(value, key if node is doc.get("components", {}).get("schemas") else inside)
        elif isinstance(node, list):
            for value in node:
                walk(value, inside)

    walk(doc, None)
    return found


def install_contract(app: FastAPI, api_prefix: str) -> None:
    """``app.openapi()`` builds (once) and returns :func:`contract`'s document."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = contract(app, api_prefix)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
