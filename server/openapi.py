"""The OpenAPI document, made to say what the server really answers.

FastAPI documents each route's success response and a 422 of its own shape. The server answers
more than that, always with the bodies of :mod:`server.errors`: ``{"detail": str}``, and for
validation ``{"detail": str, "errors": [{"field", "message"}]}``. This adds, to every
operation, each error it can give, from what the route is (rules below, one place), and the
CSV media type of the exports, so a client generated from ``/openapi.json`` (and schemathesis in
``make test``) meets no undocumented answer.
"""

from __future__ import annotations

import ast
import inspect
import textwrap
import types
from collections.abc import Callable
from functools import cache
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi.routing import iter_route_contexts

from server import errors
from sim.layout import get_layout, layout_names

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
_ERROR_CLASSES = {name: cls.status_code for name, cls in vars(errors).items()
                  if isinstance(cls, type) and issubclass(cls, errors.AppError)
                  and cls is not errors.AppError}


@cache
def raised_statuses(fn: Callable[..., Any], depth: int = 0) -> frozenset[int]:
    """The statuses of the :mod:`server.errors` errors that ``fn``'s code raises, itself or
    through the navstudy functions it calls by name (``svc.func(...)``, ``func(...)``), up to
    five calls deep: what a route's code can answer, read from the code rather than declared.

    It reads source, so a call through a variable or an object's method is not followed; the
    rules of :func:`_statuses` cover what every route shares (auth, validation, the database).
    """
    fn = inspect.unwrap(fn)
    if depth > 5 or not getattr(fn, "__module__", "").startswith("server"):
        return frozenset()
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
    except (OSError, TypeError, SyntaxError):
        return frozenset()
    names = getattr(fn, "__globals__", {})
    out: set[int] = set()
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        f, target, name = node.func, None, None
        if isinstance(f, ast.Name):
            name, target = f.id, names.get(f.id)
        elif isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name):
            module = names.get(f.value.id)
            if isinstance(module, types.ModuleType):
                name, target = f.attr, getattr(module, f.attr, None)
        if name in _ERROR_CLASSES:
            out.add(_ERROR_CLASSES[name])
        elif isinstance(target, type) and issubclass(target, errors.AppError):
            out.add(target.status_code)  # a service's own error class
        elif name == "AppError" and len(node.args) > 1 and isinstance(node.args[1],
                                                                      ast.Constant):
            out.add(int(node.args[1].value))
        elif callable(target) and not isinstance(target, type) and target is not fn:
            out |= raised_statuses(target, depth + 1)
    return frozenset(out)


def route_statuses(app: FastAPI) -> dict[tuple[str, str], frozenset[int]]:
    """``{(method, path): statuses}`` that each route's endpoint and its dependencies raise."""
    out: dict[tuple[str, str], frozenset[int]] = {}
    for ctx in iter_route_contexts(app.routes):
        dependant = getattr(ctx.original_route, "dependant", None)
        if dependant is None or ctx.endpoint is None:
            continue
        found = set(raised_statuses(ctx.endpoint))
        stack = list(dependant.dependencies)
        while stack:
            dep = stack.pop()
            if dep.call is not None:
                found |= raised_statuses(dep.call)
            stack += dep.dependencies
        for method in ctx.methods or ():
            out[(method.lower(), ctx.path_format)] = frozenset(found)
    return out


def _statuses(method: str, path: str, op: dict[str, Any],
              raised: frozenset[int] = frozenset()) -> list[str]:
    """What the operation can answer besides success: the rules every route shares, and what
    its own code raises (``raised``; 409 only from there: a conflict is a route's own rule)."""
    secured = bool(op.get("security"))
    out = ["503"] + [str(s) for s in raised]
    if secured:
        out += ["401", "403"]
    if "{" in path or secured:
        out.append("404")
    if "requestBody" in op:
        out += ["400", "413"]
    if op.get("parameters") or "requestBody" in op:
        out.append("422")
    if path.endswith("/auth/login"):
        out += ["401", "429"]
    return sorted(set(out) & set(DESCRIPTIONS))


def _error_response(status: str) -> dict[str, Any]:
    schema = VALIDATION_ERROR if status == "422" else ERROR
    response: dict[str, Any] = {"description": DESCRIPTIONS[status],
                                "content": {"application/json": {"schema": schema}}}
    if status == "429":
        response["headers"] = {"Retry-After": {
            "description": "seconds until a login is accepted again",
            "schema": {"type": "integer", "minimum": 1}}}
    return response


def complete(schema: dict[str, Any],
             raised: dict[tuple[str, str], frozenset[int]] | None = None) -> dict[str, Any]:
    """Add the error responses, error schemas and CSV media types to a generated document
    (``raised``: :func:`route_statuses` of its app)."""
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    components.update(SCHEMAS)
    for name in ("HTTPValidationError", "ValidationError"):
        components.pop(name, None)
    for path, item in schema.get("paths", {}).items():
        for method, op in item.items():
            if not isinstance(op, dict) or "responses" not in op:
                continue
            responses = op["responses"]
            for status in _statuses(method, path, op, (raised or {}).get((method, path),
                                                                         frozenset())):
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


# Request bodies whose ``layout`` must name an available layout (the services refuse any other
# with 422), and whose ``scenario`` must be one of its scenarios.
LAYOUT_BODIES = ("StrokeCreate", "JobCreate")


def layout_constraints(schema: dict[str, Any]) -> dict[str, Any]:
    """The layouts available now as schema constraints (issue 19 item 12): ``layout`` of the
    request bodies an ``enum`` of their names, ``scenario`` at most the largest scenario id.
    (decision) Built with the document, not at import: a lab's own layouts
    (``NAVSTUDY_LAYOUT_DIR``) count, and a scenario id valid in one layout but not in another
    stays the service's 422 with its reason (JSON Schema cannot tie the two fields here)."""
    names = layout_names()
    top = max((s.id for name in names for s in get_layout(name).scenarios), default=0)
    components = schema.get("components", {}).get("schemas", {})
    for model in LAYOUT_BODIES:
        props = components.get(model, {}).get("properties", {})
        if "layout" in props:
            props["layout"]["enum"] = names
        if "scenario" in props:
            props["scenario"]["maximum"] = top
    return schema


def document_errors(app: FastAPI) -> None:
    """Serve the completed document at /openapi.json (built once, on first use)."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = layout_constraints(complete(get_openapi(
                title=app.title, version=app.version, description=app.description,
                routes=app.routes, tags=app.openapi_tags), route_statuses(app)))
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
