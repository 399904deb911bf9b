"""The emergency stop's own HTTP listener, in the stop process (``web.stop_process``), in threads of its own
(``http.server``), so a stop never waits for the app: not for its event loop, its descriptors or its connections.

It listens on ``stop_port`` (the app's port + 1 unless set) on the same address and answers exactly
``POST /api/estop`` and ``POST /api/vehicles/{system_id}/estop`` with the same JSON as the main app's endpoints (the
same code: ``web.stop.press`` triggers the stop threads, ``web.stop.answers`` waits for the ACKs). Who
may: the same credentials (the session cookie, sent by the browser because cookies do not depend on the port, with
the session's CSRF token; or ``Authorization: Bearer``), checked from this process's in-memory cache, else against
the database (its own read-only connection) in this handler's own thread; anyone signed in, whatever the role (as
the app's own stop). The page sends every press to both listeners at once with the same press id in a JSON body
(``{"press_id": ...}``) and shows the first answer; each process stops the boat once for a press (a repeated request
gets the attempt it started, ``web.stop``), and the app's attempt is the one logged and shown in the live view.

Cross-origin rules: the page's origin is the main app's (other port), so the browser asks first (CORS preflight);
only the main app's own origin (its scheme, the host name the request was sent to, the main port) is allowed, with
credentials.
"""

from __future__ import annotations

import json
import re
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from http import HTTPStatus
from http.cookies import SimpleCookie
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any
from urllib.parse import urlsplit

from sqlalchemy.orm import Session, sessionmaker

from web import auth
from web.settings import Settings
from web.stop import STOP_ROLE, NoStopTarget, StopWorker, answers, check_press_id, press

MAX_BODY_BYTES = 4096  # a press id in JSON needs less than a hundred; longer is refused, never split in two
_VEHICLE_PATH = re.compile(r"^/api/vehicles/(\d{1,3})/estop$")


@dataclass
class StopSource:
    """What the listener needs: the app's settings (for the origin check), the database the credentials are checked
    against, a cache of credentials seen, and the stop thread of each boat heard (by system id)."""

    settings: Settings
    db: sessionmaker[Session]
    auth_cache: auth.PrincipalCache
    workers: Callable[[], Mapping[int, StopWorker]]


class StopServer:
    """The stop listener; ``port`` is where it listens (the OS picks one when asked for 0)."""

    def __init__(self, ctx: StopSource, host: str, port: int, main_port: int) -> None:
        self.ctx = ctx
        self.main_port = main_port
        handler = type("Handler", (_Handler,), {"server_ctx": self})
        self.httpd = ThreadingHTTPServer((host, port), handler)
        self.httpd.daemon_threads = True
        self.port = self.httpd.server_address[1]
        self._thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.2},
                                        name="estop listener", daemon=True)  # fmt: skip

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
        self._thread.join(5.0)

    def allowed_origin(self, origin: str | None, host: str | None) -> bool:
        """Only the main app's page may call from a browser: the whole origin (scheme, host, port) must be the app's
        own: the scheme the app is served by (https when ``secure_cookies`` says it is behind HTTPS, else http; either
        behind ``trusted_proxies``), the host name this request was sent to (the page calls ``location.hostname``)
        and the main port."""
        if not origin or not host:
            return False
        settings = self.ctx.settings
        schemes = {"https" if settings.secure_cookies else "http"} | ({"https"} if settings.trusted_proxies else set())
        try:
            sent, to = urlsplit(origin), urlsplit(f"//{host}")
            port = sent.port or {"http": 80, "https": 443}.get(sent.scheme)
        except ValueError:
            return False
        return (origin == f"{sent.scheme}://{sent.netloc}" and sent.scheme in schemes
                and (sent.hostname, port) == (to.hostname, self.main_port))

    def who(self, headers: Any) -> tuple[auth.Principal | None, str]:
        """(principal, why not) for a request's headers."""
        header = headers.get("Authorization", "")
        cookie_header = headers.get("Cookie", "")
        token, is_cookie = None, False
        if header:
            scheme, _, value = header.partition(" ")
            if scheme.lower() != "bearer" or not value.strip():
                return None, "Authorization: expected 'Bearer <API token>'"
            token = value.strip()
        elif cookie_header:
            jar: SimpleCookie = SimpleCookie()
            jar.load(cookie_header)
            if auth.SESSION_COOKIE in jar:
                token, is_cookie = jar[auth.SESSION_COOKIE].value, True
        if token is None:
            return None, "not logged in (or the session expired): log in, or send an API token"
        principal = self.ctx.auth_cache.get(token, is_cookie)
        if principal is None:
            generation = self.ctx.auth_cache.generation
            with self.ctx.db() as db:
                principal = auth.session_principal(db, token) if is_cookie else auth.token_principal(db, token)
            if principal is None:
                return None, "not logged in (or the session expired): log in, or send an API token"
            self.ctx.auth_cache.put(token, principal, generation)
        if principal.via_cookie and headers.get(auth.CSRF_HEADER) != principal.csrf_token:
            return None, f"{auth.CSRF_HEADER}: missing or wrong CSRF token for this session"
        if not auth.role_at_least(principal.role, STOP_ROLE):
            return None, f"role: {principal.username} is {principal.role}; this needs {STOP_ROLE}"
        return principal, ""


class _Handler(BaseHTTPRequestHandler):
    server_ctx: StopServer
    protocol_version = "HTTP/1.1"
    timeout = 30.0  # seconds a connection may stay silent mid-request or idle (http.server's socket timeout)

    def log_message(self, format: str, *args: Any) -> None:  # quiet, as the main app's uvicorn runs
        return

    def _cors(self) -> dict[str, str]:
        origin = self.headers.get("Origin")
        if not self.server_ctx.allowed_origin(origin, self.headers.get("Host")):
            return {}
        return {"Access-Control-Allow-Origin": origin or "", "Access-Control-Allow-Credentials": "true",
                "Access-Control-Allow-Methods": "POST", "Vary": "Origin",
                "Access-Control-Allow-Headers": f"{auth.CSRF_HEADER}, Authorization, Content-Type"}  # fmt: skip

    def _answer(self, status: int, body: Any, extra: dict[str, str] | None = None) -> None:
        data = json.dumps(body).encode()
        self.send_response(status)
        for key, value in {**self._cors(), **(extra or {})}.items():
            self.send_header(key, value)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(data)

    def do_OPTIONS(self) -> None:  # noqa: N802 (http.server's naming)
        if not self._cors():
            self._answer(HTTPStatus.FORBIDDEN, {"detail": "Origin: only the shore app's own page may call this"})
            return
        self.send_response(HTTPStatus.NO_CONTENT)
        for key, value in self._cors().items():
            self.send_header(key, value)
        self.send_header("Access-Control-Max-Age", "600")
        self.send_header("Content-Length", "0")
        self.end_headers()

    def do_GET(self) -> None:  # noqa: N802
        self._answer(HTTPStatus.METHOD_NOT_ALLOWED, {"detail": "method: this listener only takes POST .../estop"},
                     {"Allow": "POST"})  # fmt: skip

    def _read_body(self) -> bytes | None:
        """The whole body (b"" when none is sent; at most ``MAX_BODY_BYTES``), or None when it is longer, chunked or
        its length unreadable: then the connection is answered 413 or 400 and closed, so what is left of it is never
        read as a next request."""
        declared = self.headers.get_all("Content-Length") or []
        chunked = "transfer-encoding" in (key.lower() for key in self.headers)
        length = declared[0].strip() if len(declared) == 1 else ""
        if not chunked and not declared:
            return b""
        if chunked or not length.isdigit():
            status, why = HTTPStatus.BAD_REQUEST, "Content-Length: one plain byte count expected (no chunked body)"
        elif int(length) > MAX_BODY_BYTES:
            status, why = HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"body: over the stop's limit of {MAX_BODY_BYTES} bytes"
        else:
            return self.rfile.read(int(length))
        self.close_connection = True
        self._answer(status, {"detail": why}, {"Connection": "close"})
        return None

    @staticmethod
    def _press_id(body: bytes) -> tuple[str | None, HTTPStatus, str]:
        """(the press id from the JSON body, None when none is sent; the refusal's status and reason, or "")."""
        if not body:
            return None, HTTPStatus.OK, ""
        try:
            data = json.loads(body)
        except (ValueError, UnicodeDecodeError):
            return None, HTTPStatus.BAD_REQUEST, 'body: not JSON (expected {"press_id": "<uuid>"})'
        if not isinstance(data, dict) or set(data) - {"press_id"}:
            return None, HTTPStatus.UNPROCESSABLE_ENTITY, "body: expected a JSON object with only press_id"
        if data.get("press_id") is None:
            return None, HTTPStatus.OK, ""
        try:
            return check_press_id(data["press_id"]), HTTPStatus.OK, ""
        except ValueError as exc:
            return None, HTTPStatus.UNPROCESSABLE_ENTITY, str(exc)

    def do_POST(self) -> None:  # noqa: N802
        body = self._read_body()
        if body is None:
            return
        press_id, status, refused = self._press_id(body)
        if refused:
            self._answer(status, {"detail": refused})
            return
        path = self.path.split("?", 1)[0]
        workers = dict(self.server_ctx.ctx.workers())
        match = _VEHICLE_PATH.match(path)
        if path != "/api/estop" and match is None:
            self._answer(HTTPStatus.NOT_FOUND, {"detail": f"path: {path} is not a stop (POST /api/estop or "
                                                          "/api/vehicles/{system_id}/estop)"})  # fmt: skip
            return
        principal, why = self.server_ctx.who(self.headers)
        if principal is None:
            status = HTTPStatus.FORBIDDEN if why.startswith(("role", auth.CSRF_HEADER)) else HTTPStatus.UNAUTHORIZED
            self._answer(status, {"detail": why})
            return
        system_id = None if match is None else int(match.group(1))
        try:
            attempts = press(workers, system_id, principal.username, principal.role, press_id)
        except NoStopTarget as unknown:
            self._answer(HTTPStatus.NOT_FOUND, {"detail": str(unknown)})
            return
        answered = answers(attempts)  # the same stop, wait and JSON as the app's own endpoints (web.stop)
        self._answer(HTTPStatus.OK, answered if system_id is None else answered[0])
