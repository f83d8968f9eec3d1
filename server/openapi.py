"""The OpenAPI document, made to say what the server really answers.

FastAPI documents each route's success response and a 422 of its own shape. The server answers
more than that, always with the bodies of :mod:`server.errors`: ``{"detail": str}``, and for
validation ``{"detail": str, "errors": [{"field", "message"}]}``. This adds, to every
operation, each error it can give, from what the route is (rules below, one place), and the
CSV media type of the exports, so a client generated from ``/openapi.json`` (and schemathesis in
``make test``) meets no undocumented answer.
"""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

ERROR = {"$ref": "#/components/schemas/ErrorPublic"}
VALIDATION_ERROR = {"$ref": "#/components/schemas/ValidationErrorPublic"}
SCHEMAS = {
    "ErrorPublic": {
        "title": "ErrorPublic", "type": "object", "required": ["detail"],
        "properties": {"detail": {"type": "string", "description": "what is wrong, readable"}},
    },
    "ValidationErrorPublic": {
        "title": "ValidationErrorPublic", "type": "object", "required": ["detail"],
        "properties": {
            "detail": {"type": "string", "description": "every problem, joined by '; '"},
            "errors": {"type": "array", "items": {
                "type": "object", "required": ["field", "message"],
                "properties": {"field": {"type": "string"}, "message": {"type": "string"}}}},
        },
    },
    "HealthPublic": {
        "title": "HealthPublic", "type": "object", "required": ["ok", "detail"],
        "properties": {"ok": {"type": "boolean"}, "detail": {"type": "string"},
                       "checks": {"type": "object", "additionalProperties": {
                           "type": "object", "required": ["ok", "detail"],
                           "properties": {"ok": {"type": "boolean"},
                                          "detail": {"type": "string"}}}}},
    },
}
_HEALTH = {"application/json": {"schema": {"$ref": "#/components/schemas/HealthPublic"}}}
HEALTH_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {"description": "healthy", "content": _HEALTH},
    503: {"description": "not healthy; detail says why", "content": _HEALTH},
}

DESCRIPTIONS = {
    "400": "the body cannot be parsed (not JSON, or not UTF-8)",
    "401": "no token, or an invalid, expired or revoked one",
    "403": "the token does not reach this: a participant's token reaches their own data only, "
           "and some actions need an experimenter (or an admin)",
    "404": "no such record (or not one the caller may see)",
    "409": "the request conflicts with the record's state; detail says how",
    "413": "the request body is larger than this route accepts",
    "422": "the request is invalid; detail and errors name each field and what is wrong",
    "429": "too many failed logins; wait Retry-After seconds",
    "503": "the server cannot store anything now: the database is read-only, full, deleted "
           "or replaced; detail says which",
}
# GET routes whose answer depends on a record's state (evaluation not prepared, files missing)
_STATEFUL_GETS = ("/evaluation", "/policies/", "/analysis", "/exports")


def _statuses(method: str, path: str, op: dict[str, Any]) -> list[str]:
    secured = bool(op.get("security"))
    writes = method in ("post", "put", "patch", "delete")
    out = ["503"]
    if secured or writes:
        out += ["401"] if secured else []
        out += ["403"] if secured else []
    if "{" in path or secured:
        out.append("404")
    if writes or any(part in path for part in _STATEFUL_GETS):
        out.append("409")
    if "requestBody" in op:
        out += ["400", "413"]
    if op.get("parameters") or "requestBody" in op:
        out.append("422")
    if path.endswith("/auth/login"):
        out += ["401", "429"]
    return sorted(set(out))


def _error_response(status: str) -> dict[str, Any]:
    schema = VALIDATION_ERROR if status == "422" else ERROR
    response: dict[str, Any] = {"description": DESCRIPTIONS[status],
                                "content": {"application/json": {"schema": schema}}}
    if status == "429":
        response["headers"] = {"Retry-After": {
            "description": "seconds until a login is accepted again",
            "schema": {"type": "integer", "minimum": 1}}}
    return response


def complete(schema: dict[str, Any]) -> dict[str, Any]:
    """Add the error responses, error schemas and CSV media types to a generated document."""
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    components.update(SCHEMAS)
    for name in ("HTTPValidationError", "ValidationError"):
        components.pop(name, None)
    for path, item in schema.get("paths", {}).items():
        for method, op in item.items():
            if not isinstance(op, dict) or "responses" not in op:
                continue
            responses = op["responses"]
            for status in _statuses(method, path, op):
                documented = responses.get(status, {})
                merged = _error_response(status)
                if documented.get("description") and status not in ("422",):
                    merged["description"] = documented["description"]
                responses[status] = merged
            formats = [p for p in op.get("parameters", []) if p.get("name") == "format"
                       and "csv" in (p.get("schema", {}).get("enum") or [])]
            ok = responses.get("200")
            if formats and ok is not None:
                ok.setdefault("content", {})["text/csv"] = {
                    "schema": {"type": "string",
                               "description": "CSV, CRLF line ends, one header row"}}
                ok["description"] = "JSON (format=json) or CSV (format=csv, the default)"
    return schema


def document_errors(app: FastAPI) -> None:
    """Serve the completed document at /openapi.json (built once, on first use)."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = complete(get_openapi(
                title=app.title, version=app.version, description=app.description,
                routes=app.routes, tags=app.openapi_tags))
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
