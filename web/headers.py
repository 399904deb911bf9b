"""Security headers on every answer of the app (a pure ASGI middleware): the page can be framed by no one (no
clickjacking of Arm or Start AUTO), runs only its own scripts, and connects only to itself and its stop listener.

The Content-Security-Policy allows scripts from the app only (no inline script, no eval); inline styles stay allowed
(Leaflet and the page set element styles). Images may come from the app, ``data:``/``blob:`` and the configured tile
server; connections go to the app (HTTP and WebSocket) and to the emergency stop's own listener, on the host name
the browser used.
"""

from __future__ import annotations

import re
from urllib.parse import urlsplit

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from web.settings import Settings

_HOST = re.compile(r"([A-Za-z0-9.-]{1,253}|\[[0-9A-Fa-f:.]{2,45}\])(:\d{1,5})?")
_FIXED = ((b"x-frame-options", b"DENY"), (b"x-content-type-options", b"nosniff"),
          (b"referrer-policy", b"no-referrer"), (b"cross-origin-opener-policy", b"same-origin"))  # fmt: skip


def tile_origin(tile_url: str | None) -> str:
    """The origin of an absolute tile URL ("" for none or a path on the app)."""
    if not tile_url:
        return ""
    parts = urlsplit(tile_url)
    if parts.scheme in ("http", "https") and parts.netloc and re.fullmatch(r"[A-Za-z0-9.:\[\]-]+", parts.netloc):
        return f"{parts.scheme}://{parts.netloc}"
    return ""


def content_security_policy(host: str | None, scheme: str, stop_port: int | None, tiles: str) -> str:
    """The policy for a page the browser loaded from ``scheme://host``."""
    connect = ["'self'"]
    match = _HOST.fullmatch(host or "")
    if match is not None:
        ws = "wss" if scheme == "https" else "ws"
        connect.append(f"{ws}://{match.group(0)}")
        if stop_port:
            connect.append(f"{scheme}://{match.group(1)}:{stop_port}")
    images = " ".join(x for x in ("'self'", "data:", "blob:", tiles) if x)
    return (f"default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src {images}; "
            f"connect-src {' '.join(connect)}; font-src 'self'; object-src 'none'; base-uri 'none'; "
            "form-action 'self'; frame-ancestors 'none'")  # fmt: skip


class SecurityHeaders:
    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.tiles = tile_origin(settings.tile_url)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                host = next((v.decode("latin-1") for k, v in scope["headers"] if k == b"host"), None)
                app = scope.get("app")
                stop_port = getattr(getattr(app, "state", None), "stop_port", None)
                policy = content_security_policy(host, scope.get("scheme", "http"), stop_port, self.tiles)
                sent = {k.lower() for k, _ in message.get("headers", [])}
                extra = [(k, v) for k, v in _FIXED if k not in sent]
                extra.append((b"content-security-policy", policy.encode("latin-1")))
                message = {**message, "headers": [*message.get("headers", []), *extra]}
            await send(message)

        await self.app(scope, receive, with_headers)


__all__ = ["SecurityHeaders", "content_security_policy", "tile_origin"]
