"""What every HTTP request passes before a route sees it: size, token, and response headers.

An ASGI middleware (below FastAPI's routing, so nothing is parsed yet):

- **Body size per route**, the dashboard's form posts included. A declared
  ``Content-Length`` above the route's limit is refused at once (413); a body sent without
  one (chunked) is read up to the limit and refused as soon as it passes it. Only then does
  the route get the (buffered) body.
- **Authentication before the body.** A request with a body to any API route except login
  must carry a live token; otherwise it gets its 401 without one byte of the body being read.
  (An anonymous 50 MB body used to be read and parsed first: 11 s to its 401, with every other
  request, ``/healthz`` included, waiting behind it.)
- **The stroke's point cap while reading.** A stroke body is counted for points before any
  JSON is decoded, so a stroke over ``demos.processing.MAX_POINTS`` never becomes 10^6 Python
  lists.
- **Security headers** on every response: ``X-Content-Type-Options: nosniff``, a
  content-security policy (unless the page set its own), no framing, and ``Cache-Control:
  no-store`` on every API response: they carry tokens (login, invites) and personal data, which
  no browser or proxy cache should keep.
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

from starlette.concurrency import run_in_threadpool
from starlette.datastructures import Headers

from demos.processing import MAX_POINTS
from server.db import session_factory
from server.deps import CALLER_STATE, INVALID_TOKEN, MISSING_TOKEN
from server.errors import AppError
from server.security import token_hash
from server.services import accounts
from server.settings import Settings

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]

API = "/api/v1/"
# routes that take a body from anyone (the token comes from them)
PUBLIC_BODY_ROUTES = {("POST", "/api/v1/auth/login")}
STROKE_ROUTE = re.compile(r"^/api/v1/participants/[^/]+/demonstrations/?$")
# a drawn point is at most ``[-123.4567890123, -123.4567890123, 0.2500000000],`` (~50 bytes);
# 64 per point leaves room for spacing, plus the layout and view fields
STROKE_BODY_MAX = MAX_POINTS * 64 + 4096

# API responses are JSON or CSV: nothing in them may run, load or be framed
API_CSP = "default-src 'none'; frame-ancestors 'none'"
# pages (docs, dashboard) load their scripts and styles from this server only
PAGE_CSP = ("default-src 'self'; img-src 'self' data:; style-src 'self' 'unsafe-inline'; "
            "worker-src 'self' blob:; frame-ancestors 'none'; form-action 'self'")


def body_limit(method: str, path: str, settings: Settings) -> int:
    """The largest body (bytes) this route accepts."""
    if method == "POST" and STROKE_ROUTE.match(path):
        return max(STROKE_BODY_MAX, settings.max_body_bytes)
    return settings.max_body_bytes


def stroke_points_over_cap(body: bytes) -> bool:
    """True when a stroke body holds more than MAX_POINTS points, told before decoding it.

    Every point is one ``[``; the points list and strings add a few more, so the count is an
    upper bound that only a stroke near the cap could be wrong about; those are decoded and
    counted exactly.
    """
    brackets = body.count(b"[")
    if brackets <= MAX_POINTS:
        return False
    try:
        points = json.loads(body).get("points")
    except (ValueError, AttributeError):
        return False  # not a JSON object: the route's validation says what is wrong
    return isinstance(points, list) and len(points) > MAX_POINTS


def _bearer(headers: Headers) -> str | None:
    scheme, _, token = headers.get("authorization", "").partition(" ")
    return token.strip() or None if scheme.lower() == "bearer" else None


class RequestGuard:
    """The middleware; ``settings`` are the app's."""

    def __init__(self, app: Callable, settings: Settings) -> None:
        self.app, self.settings = app, settings

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        send = self._with_headers(scope, send, time.perf_counter())
        path, method = scope["path"], scope["method"]
        headers = Headers(scope=scope)
        declared = headers.get("content-length")
        chunked = "chunked" in headers.get("transfer-encoding", "").lower()
        try:
            length = int(declared) if declared is not None else None
        except ValueError:
            await _reply(send, 400, "Content-Length is not a number")
            return
        has_body = chunked or (length or 0) > 0
        if not has_body:
            await self.app(scope, receive, send)
            return
        # (decision) a page's form (the dashboard's, outside /api/v1) is size-limited like an
        # API body, before anything parses it; its sign-in and CSRF checks stay the page's
        # own, and its refusal is plain text: a person reads it in the browser
        api = path.startswith(API)
        if api and (method, path.rstrip("/")) not in PUBLIC_BODY_ROUTES:  # anonymous: 401 first
            try:
                refusal = await run_in_threadpool(self._token_refusal, _bearer(headers), scope)
            except AppError as err:  # the database is gone: the same 503 as the routes give
                await _reply(send, err.status_code, err.message)
                return
            if refusal is not None:
                await _reply(send, 401, refusal, {"WWW-Authenticate": "Bearer"})
                return
        limit = body_limit(method, path, self.settings)
        if length is not None and length > limit:
            await _reply(send, 413, _too_large(length, limit), text=not api)
            return
        body = bytearray()
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            body += message.get("body", b"")
            if len(body) > limit:
                await _reply(send, 413, _too_large(None, limit), text=not api)
                return
            if not message.get("more_body", False):
                break
        if api and method == "POST" and STROKE_ROUTE.match(path) \
                and stroke_points_over_cap(body):
            await _reply(send, 422, f"points: a stroke has at most {MAX_POINTS} points. "
                                    "Draw it again in one go.")
            return
        await self.app(scope, _replay(bytes(body), receive), send)

    def _token_refusal(self, token: str | None, scope: Scope) -> str | None:
        """Why the token is refused (None: it is live). Whom it belongs to (the row, loaded)
        is left in the request's state for :func:`server.deps._caller`, which takes that row
        into the route's session instead of looking the token up again."""
        if token is None:
            return MISSING_TOKEN
        db = session_factory(self.settings.db_url)()
        try:
            who = accounts.principal_for_token(db, token, self.settings)
        finally:
            db.close()  # the row stays loaded (expire_on_commit=False), detached
        if who is None:
            return INVALID_TOKEN
        scope.setdefault("state", {})[CALLER_STATE] = (token_hash(token), who)
        return None

    @staticmethod
    def _with_headers(scope: Scope, send: Send, t_in: float) -> Send:
        api = scope["path"].startswith(API) or scope["path"] in ("/healthz", "/readyz")

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                raw = list(message.get("headers", []))
                if any(k.lower() == b"navstudy-timing" for k, _ in raw):
                    # a route that reports its parts' times: add the whole request's own
                    app = f", app;dur={(time.perf_counter() - t_in) * 1e3:.2f}".encode()
                    raw = [(k, v + app if k.lower() == b"navstudy-timing" else v)
                           for k, v in raw]
                have = {k.lower() for k, _ in raw}
                extra = {b"x-content-type-options": b"nosniff",
                         b"x-frame-options": b"DENY",
                         b"referrer-policy": b"no-referrer",
                         b"content-security-policy": (API_CSP if api else PAGE_CSP).encode()}
                if api:
                    extra[b"cache-control"] = b"no-store"
                raw += [(k, v) for k, v in extra.items() if k not in have]
                message["headers"] = raw
            await send(message)

        return send_with_headers


def _too_large(length: int | None, limit: int) -> str:
    got = f"{length} bytes" if length is not None else "more"
    return f"request body too large: {got}, this route accepts at most {limit} bytes"


async def _reply(send: Send, status: int, detail: str,
                 headers: dict[str, str] | None = None, *, text: bool = False) -> None:
    """Answer without reading the body; the connection is closed after it.

    ``{"detail": ...}`` as the API's errors are, or (``text``, for pages) the detail alone.
    """
    body = (detail + "\n").encode() if text else json.dumps({"detail": detail}).encode()
    kind = b"text/plain; charset=utf-8" if text else b"application/json"
    raw = [(b"content-type", kind), (b"content-length", str(len(body)).encode()),
           (b"connection", b"close")]
    raw += [(k.lower().encode(), v.encode()) for k, v in (headers or {}).items()]
    await send({"type": "http.response.start", "status": status, "headers": raw})
    await send({"type": "http.response.body", "body": body})


def _replay(body: bytes, receive: Receive) -> Receive:
    sent = False

    async def replay() -> Message:
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()  # after the body: wait for the disconnect, as the server would

    return replay
