"""One error hierarchy and one handler: clients get a readable ``detail``, never a trace."""

from __future__ import annotations

import logging
import math

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DBAPIError

log = logging.getLogger("navstudy.server")


class AppError(Exception):
    """An error with an HTTP status and a message for the client."""

    status_code = 400

    def __init__(self, message: str, status_code: int | None = None) -> None:
        super().__init__(message)
        self.message = message
        if status_code is not None:
            self.status_code = status_code


class NotAuthenticated(AppError):
    status_code = 401


class Forbidden(AppError):
    status_code = 403


class NotFound(AppError):
    status_code = 404


class Conflict(AppError):
    status_code = 409


class Invalid(AppError):
    status_code = 422


class TooLarge(AppError):
    status_code = 413


class TooManyRequests(AppError):
    """429 with ``Retry-After`` (whole seconds, at least 1)."""

    status_code = 429

    def __init__(self, message: str, retry_after_s: float) -> None:
        super().__init__(message)
        self.retry_after_s = max(1, math.ceil(retry_after_s))


class Unavailable(AppError):
    """503: the server cannot do its job now (database gone or read-only, disk full)."""

    status_code = 503


def database_fault(exc: BaseException) -> str | None:
    """A readable reason when ``exc`` says the database cannot be written, else None.

    (decision) A read-only or full database is a 503, not a 500: the request was fine, the
    server cannot store it; the detail says which, so an operator knows what to fix.
    """
    text = str(getattr(exc, "orig", exc)).lower()
    if "readonly" in text or "read-only" in text:
        return "the database is read-only: nothing can be saved until it is writable again"
    if "disk is full" in text or "disk full" in text or "no space" in text:
        return "the database disk is full: nothing can be saved until space is freed"
    if "disk i/o error" in text or "unable to open database" in text:
        return "the database file cannot be read or written (deleted, moved or failing disk)"
    return None


def _field(loc: tuple) -> str:
    parts = [str(p) for p in loc if p not in ("body", "query", "path")]
    return ".".join(parts) or "body"


def error_headers(exc: AppError) -> dict[str, str] | None:
    if exc.status_code == 401:
        return {"WWW-Authenticate": "Bearer"}
    if isinstance(exc, TooManyRequests):
        return {"Retry-After": str(exc.retry_after_s)}
    return None


def install_handlers(app: FastAPI) -> None:
    @app.exception_handler(AppError)
    async def _app_error(_: Request, exc: AppError) -> JSONResponse:
        headers = error_headers(exc)
        if exc.status_code >= 500:
            log.error("%s", exc.message)
        return JSONResponse({"detail": exc.message}, status_code=exc.status_code,
                            headers=headers)

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError) -> JSONResponse:
        errors = exc.errors()
        detail = "; ".join(f"{_field(tuple(e.get('loc', ())))}: {e.get('msg', 'invalid')}"
                           for e in errors[:10])
        return JSONResponse({"detail": detail, "errors": [
            {"field": _field(tuple(e.get("loc", ()))), "message": e.get("msg", "")}
            for e in errors[:50]]}, status_code=422)

    @app.exception_handler(OverflowError)
    async def _overflow(_: Request, exc: OverflowError) -> JSONResponse:
        # an id or number beyond what the database stores (e.g. 2**63): no such record
        return JSONResponse({"detail": "a number in the request is out of range"},
                            status_code=422)

    @app.exception_handler(DBAPIError)
    async def _database(_: Request, exc: DBAPIError) -> JSONResponse:
        reason = database_fault(exc)
        if reason is None:
            log.exception("unhandled database error", exc_info=exc)
            return JSONResponse({"detail": "internal error; the server log has the details"},
                                status_code=500)
        log.error("database unavailable: %s (%s)", reason, getattr(exc, "orig", exc))
        return JSONResponse({"detail": reason}, status_code=503)

    @app.exception_handler(Exception)
    async def _unexpected(_: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error", exc_info=exc)
        return JSONResponse({"detail": "internal error; the server log has the details"},
                            status_code=500)
