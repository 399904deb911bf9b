"""Request body limits, applied before anything reads the body: before authentication, before parsing.

``BodyLimit`` is a pure ASGI middleware (nothing buffered). Each request's limit comes from its method and path
(``body_limit_for``: mission JSON and imports are larger than everything else). A ``Content-Length`` over the limit
is answered 413 at once, the body never read; a body without one (chunked) is counted as it streams and cut off at
the limit: the app's next read raises ``BodyTooLarge`` (a 413), so nothing past the limit is parsed or spooled to
disk. Either way the 413 closes the connection (what is left of the body is never read).

===============================  ============================  ======================================
route                            setting                       default
===============================  ============================  ======================================
POST /api/missions/import        ``max_import_bytes``          a 10 MB mission file and its multipart
POST /api/missions, PUT .../{id} ``max_mission_body_bytes``    2 MB (2,000 waypoints take about 150 kB)
POST /api/plans/survey           ``max_mission_body_bytes``    2 MB (its 20,000 vertices: about 800 kB)
POST /api/companion-logs         ``max_companion_log_bytes``   32 MB (8 h of 0.08 s steps, 91 B each)
every other request              ``max_body_bytes``            64 KiB (logins, commands, uploads...)
===============================  ============================  ======================================
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable

from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from web.settings import Settings

LimitFor = Callable[[str, str], int]


class BodyTooLarge(HTTPException):
    """The body went over the route's limit (an HTTPException, so FastAPI's body reading lets it through)."""

    def __init__(self, limit: int) -> None:
        super().__init__(413, f"body: over this route's limit of {limit} bytes", headers={"Connection": "close"})


def body_limit_for(settings: Settings) -> LimitFor:
    """The limit of a request by (method, path), from the settings (see the table above)."""
    rules = (
        ("POST", re.compile(r"/api/missions/import"), settings.max_import_bytes),
        ("POST", re.compile(r"/api/missions/?"), settings.max_mission_body_bytes),
        ("PUT", re.compile(r"/api/missions/\d+"), settings.max_mission_body_bytes),
        ("POST", re.compile(r"/api/plans/survey"), settings.max_mission_body_bytes),
        ("POST", re.compile(r"/api/companion-logs/?"), settings.max_companion_log_bytes),
    )

    def limit_for(method: str, path: str) -> int:
        for rule_method, pattern, limit in rules:
            if method == rule_method and pattern.fullmatch(path):
                return limit
        return settings.max_body_bytes

    return limit_for


class BodyLimit:
    def __init__(self, app: ASGIApp, limit_for: LimitFor) -> None:
        self.app = app
        self.limit_for = limit_for

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.limit_for(scope["method"], scope["path"])
        declared = _content_length(scope)
        if declared is None:
            await _answer(send, 400, "Content-Length: not a whole number of bytes")
            return
        if declared > limit:
            await _answer(send, 413, BodyTooLarge(limit).detail)
            return
        received = 0
        over = False
        started = False

        async def counted() -> Message:
            nonlocal received, over
            if over:
                raise BodyTooLarge(limit)
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    over = True
                    raise BodyTooLarge(limit)
            return message

        async def sent(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, counted, sent)
        except BodyTooLarge as exc:  # raised past the app's own handlers (a route outside FastAPI's)
            if started:
                raise
            await _answer(send, 413, exc.detail)


def _content_length(scope: Scope) -> int | None:
    """The declared length (-1 when none is given), or None when the header is not a number."""
    values = [v for k, v in scope["headers"] if k == b"content-length"]
    if not values:
        return -1
    if len(set(values)) != 1 or not values[0].isdigit() or len(values[0]) > 18:
        return None
    return int(values[0])


async def _answer(send: Send, status: int, detail: str) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send({"type": "http.response.start", "status": status, "headers": [
        (b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
        (b"connection", b"close"),
    ]})  # fmt: skip
    await send({"type": "http.response.body", "body": body})


__all__ = ["BodyLimit", "BodyTooLarge", "body_limit_for"]
