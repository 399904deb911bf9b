"""Serving the app: uvicorn with a connection budget, so idle or slow clients cannot use up the process's file
descriptors (which the emergency stop's listener shares).

* ``max_connections`` open at once (HTTP and WebSocket); one more is closed as soon as it is accepted, and uvicorn
  answers 503 past the same number of requests in flight (``limit_concurrency``).
* A connection must send a whole request head within ``header_timeout_s`` of opening (or of its last answer): an
  idle socket, or one trickling its headers, is closed. Between requests ``keep_alive_s`` applies.
* Request heads over ``max_header_bytes`` are refused by h11 (431/400).
* At start the soft ``RLIMIT_NOFILE`` is raised to the hard one (``raise_fd_limit``), and the connection budget is
  cut to fit under it, leaving ``FD_RESERVE`` descriptors for the stop listener, the database and the links.
* "Too many open files" is logged once a minute at most, with the count of the ones left out.
"""

from __future__ import annotations

import errno
import logging
import time
from typing import Any

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

from web.settings import Settings

FD_RESERVE = 200


def raise_fd_limit() -> int:
    """Raise the soft descriptor limit to the hard one where allowed; the soft limit now in force."""
    import resource

    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard == resource.RLIM_INFINITY or hard > soft:
        target = hard if hard != resource.RLIM_INFINITY else max(soft, 65536)
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
            soft = target
        except (ValueError, OSError):
            pass
    return soft


def connection_budget(wanted: int, fd_limit: int) -> int:
    """How many connections the app may hold: ``wanted``, cut to leave ``FD_RESERVE`` descriptors (at least 16)."""
    return max(16, min(wanted, fd_limit - FD_RESERVE))


class BoundedH11Protocol(H11Protocol):
    """uvicorn's h11 protocol with a cap on open connections and a deadline for each request head."""

    max_connections = 512
    header_timeout_s = 10.0

    def connection_made(self, transport: Any) -> None:
        super().connection_made(transport)
        if len(self.connections) > self.max_connections:
            transport.abort()  # over the budget: its descriptor is freed at once
            return
        self._arm_header_deadline()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        self._arm_header_deadline()

    def _arm_header_deadline(self) -> None:
        self._deadlines = getattr(self, "_deadlines", 0) + 1  # a later deadline replaces this one
        self.loop.call_later(self.header_timeout_s, self._header_deadline, self._deadlines)

    def _header_deadline(self, which: int) -> None:
        transport = self.transport
        if which != self._deadlines or transport.is_closing() or transport.get_protocol() is not self:
            return  # superseded, closed, or now a WebSocket
        if self.conn.their_state is h11.IDLE:  # no whole request head since the connection opened or last answer
            transport.close()


class RateLimitedFilter(logging.Filter):
    """Lets a record about running out of descriptors through once per ``every_s``; counts the others."""

    def __init__(self, every_s: float = 60.0) -> None:
        super().__init__()
        self.every_s = every_s
        self.last = -float("inf")
        self.dropped = 0

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if not (isinstance(exc, OSError) and exc.errno in (errno.EMFILE, errno.ENFILE)) and \
                "Too many open files" not in record.getMessage():  # fmt: skip
            return True
        now = time.monotonic()
        if now - self.last < self.every_s:
            self.dropped += 1
            return False
        self.last = now
        if self.dropped:
            record.msg = f"{record.msg} ({self.dropped} more like it in the last {self.every_s:.0f} s not logged)"
            self.dropped = 0
        return True


def serve(app: Any, settings: Settings) -> None:
    """Run ``app`` with the limits above until it is stopped."""
    import uvicorn

    fd_limit = raise_fd_limit()
    budget = connection_budget(settings.max_connections, fd_limit)
    if budget < settings.max_connections:
        print(f"usv-shore: max_connections {settings.max_connections} cut to {budget}: the descriptor limit is "
              f"{fd_limit} (raise it with ulimit -n)", flush=True)  # fmt: skip
    protocol = type("ShoreH11Protocol", (BoundedH11Protocol,),
                    {"max_connections": budget, "header_timeout_s": settings.header_timeout_s})  # fmt: skip
    quiet = RateLimitedFilter()
    for name in ("asyncio", "uvicorn.error"):
        logging.getLogger(name).addFilter(quiet)
    uvicorn.run(app, host=settings.host, port=settings.port, log_level="warning", ws="websockets-sansio",
                http=protocol, limit_concurrency=budget, timeout_keep_alive=settings.keep_alive_s,
                proxy_headers=False,  # uvicorn would trust loopback's X-Forwarded-*: the app's trusted_proxies do
                h11_max_incomplete_event_size=settings.max_header_bytes)  # fmt: skip


__all__ = ["BoundedH11Protocol", "RateLimitedFilter", "connection_budget", "raise_fd_limit", "serve"]
