"""``python -m web.stop_process``: the emergency stop's own process, and the router of the vehicle links.

The shore app starts it (``web.stop_supervisor``) and gives it its settings as one JSON line on standard input
(the same ``Settings``: one source of truth). Nothing the app does can delay a stop here: another process, with its
own interpreter lock, connections, descriptors (the soft limit raised to the hard one at start), database
connection (read-only) and, where the system allows, a higher CPU priority (``STOP_NICE``).

* Router: it owns each ``--vehicle`` link (a radio on a serial port has one owner) with a ``gcs.Connection`` of its
  own, and routes every frame both ways, unchanged, between that link and a UDP port on 127.0.0.1 the app's own
  ``Connection`` reaches (``web.mavlink_router``). Signatures pass through untouched: the app signs its own frames
  with the stack's key; this process signs its own with the same key on another signing link id (a stream of its
  own), and sends no HEARTBEAT (the flight controller's GCS failsafe watches the app, not the stop path).
* Stop: one ``web.stop.StopWorker`` per boat heard (the very stop the app's own endpoint runs: forced disarm + HOLD,
  retried until acknowledged, then the HEARTBEAT check), behind ``web.stop_server``'s listener on ``stop_port``.
  Each stop is printed as a line (``usv-stop: stop ...``); the app logs the press it receives itself.

It prints ``usv-stop: ready pid=N stop_port=N app_ports=P,... nice=N`` once it listens, and runs until SIGTERM or
SIGINT. It does not end with the app: while the app hangs, or after it died, the boat can still be stopped.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import os
import signal
import sys
import threading
from collections.abc import Mapping

from gcs.connection import Connection, VehicleLink
from usvcore.priority import raise_priority
from web.mavlink_router import AppEndpoint
from web.stop import StopAttempt, StopWorker
from web.stop_pidfile import pid_file, write_pid

#: the signing link id of the stop process's own frames (the app's are 0): two streams, never taken for replays
STOP_SIGNING_LINK_ID = 1
#: the CPU priority (niceness) taken at start where the system allows (root, or CAP_SYS_NICE): on a loaded machine a
#: stop then waits less for a processor behind the app's work; elsewhere the process keeps the one it was given
STOP_NICE = -5
READY = "usv-stop: ready"


def say(text: str) -> None:
    """A line on standard output that never blocks or fails (the app reading it may be hung or gone)."""
    with contextlib.suppress(OSError, ValueError):
        print(text, flush=True)


class RoutedLink:
    """One vehicle link owned here, routed to the app through ``endpoint``."""

    def __init__(self, url: str, app_port: int, signing_key: bytes | None) -> None:
        self.endpoint = AppEndpoint(app_port)
        try:
            self.conn = Connection(url, signing_key=signing_key, heartbeat=False,
                                   signing_link_id=STOP_SIGNING_LINK_ID, on_raw=self.endpoint.forward)  # fmt: skip
        except Exception:
            self.endpoint.close()
            raise
        self.endpoint.write = self.conn.write_raw
        self.endpoint.start()

    def close(self) -> None:
        self.endpoint.close()
        self.conn.close()


class StopFleet:
    """A stop thread for each boat heard on the links (by system id; the first link it is heard on keeps it)."""

    def __init__(self, links: list[RoutedLink]) -> None:
        self._lock = threading.Lock()
        self._workers: dict[int, StopWorker] = {}
        for link in links:
            link.conn.subscribe_link(functools.partial(self._on_link, link.conn))
            for heard in link.conn.vehicles().values():
                self._on_link(link.conn, heard)

    def workers(self) -> Mapping[int, StopWorker]:
        with self._lock:
            return dict(self._workers)

    def _on_link(self, conn: Connection, link: VehicleLink) -> None:
        with self._lock:
            if link.system_id not in self._workers:
                self._workers[link.system_id] = StopWorker(conn, link.system_id, _print_stop)

    def close(self) -> None:
        for worker in self.workers().values():
            worker.close()


def _print_stop(attempt: StopAttempt) -> None:
    summary = attempt.to_dict()["summary"]
    say(f"usv-stop: stop of vehicle {attempt.system_id} by {attempt.username} (press {attempt.press_id[:8]}): "
        f"{summary}")  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m web.stop_process", description="The emergency stop's own "
                                     "process and the vehicle links' router (started by the shore app; its "
                                     "settings come as one JSON line on standard input).")  # fmt: skip
    parser.add_argument("--app-port", type=int, action="append", default=[], metavar="PORT",
                        help="the UDP port on 127.0.0.1 the app reaches each vehicle link through, in the order of "
                             "the settings' vehicles (0 or none: any free port)")  # fmt: skip
    parser.add_argument("--stop-port", type=int, help="where the stop listener listens (default: the settings')")
    return parser


def main(argv: list[str] | None = None) -> int:
    nice = raise_priority(STOP_NICE)  # before any thread starts (usvcore.priority)
    args = build_parser().parse_args(argv)
    from web.server import raise_fd_limit
    from web.settings import SettingsError, load_settings

    raise_fd_limit()
    try:
        settings = load_settings(**json.loads(sys.stdin.readline() or "{}"))
    except (SettingsError, ValueError) as exc:
        print(f"usv-stop: settings on standard input: {exc}", file=sys.stderr, flush=True)
        return 2
    ports = list(args.app_port) + [0] * (len(settings.vehicles) - len(args.app_port))
    if len(ports) != len(settings.vehicles) or not all(0 <= p <= 65535 for p in ports):
        print(f"usv-stop: --app-port: {len(args.app_port)} given for {len(settings.vehicles)} vehicle links, or "
              "not a port", file=sys.stderr, flush=True)  # fmt: skip
        return 2
    from gcs.errors import LinkError, SigningKeyError
    from web import auth
    from web.db import DatabaseError, open_read_only
    from web.stop_server import StopServer, StopSource

    key = None
    links: list[RoutedLink] = []
    try:
        if settings.signing_key is not None:
            from gcs.signing import load_signing_key

            key = load_signing_key(settings.signing_key)
        db = open_read_only(settings.db)
        for url, port in zip(settings.vehicles, ports, strict=True):
            links.append(RoutedLink(url, port, key))
        fleet = StopFleet(links)
        stop_port = args.stop_port if args.stop_port is not None else settings.stop_listen_port
        # no cached credentials here: the app's logout, revocation or disabled user clears only the app's own cache,
        # so each stop reads its credential from the database (its own read-only connection; SQLite's WAL readers
        # never wait for the app's writes)
        server = StopServer(StopSource(settings, db, auth.PrincipalCache(ttl_s=0.0), fleet.workers), settings.host,
                            stop_port, settings.port)  # fmt: skip
    except (DatabaseError, LinkError, SigningKeyError, OSError) as exc:
        for link in links:
            link.close()
        print(f"usv-stop: {exc}", file=sys.stderr, flush=True)
        return 1
    ending = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: ending.set())
    server.start()
    app_ports = ",".join(str(link.endpoint.port) for link in links)
    write_pid(pid_file(settings.db), os.getpid())  # an app started again ends this one first (web.stop_pidfile)
    say(f"{READY} pid={os.getpid()} stop_port={server.port} app_ports={app_ports} nice={nice}")
    with contextlib.suppress(OSError, ValueError):  # a hung reader must never block a stop's log line
        os.set_blocking(sys.stdout.fileno(), False)
    while not ending.wait(1.0):
        pass
    server.close()
    fleet.close()
    for link in links:
        link.close()
    db.kw["bind"].dispose()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
