"""The hostile load of issue 20 against a real ``python -m web``, and emergency stops sent through the stop process
meanwhile: shared by ``tests/web/test_stop_process.py`` (every stop answered and confirmed) and
``benchmarks/bench_stop_process.py`` (how fast).

The load, all at once, each part in threads of its own until ``close()``:

* a 100 MB body streaming to the app, again and again (a multipart companion-log upload, the route with the largest
  limit, raised for the rig: the app reads all of it, then refuses the file);
* ``idle`` idle sockets held open to the app's port (reopened, at most ``REOPEN_PER_S`` a second, as the app closes
  them), under the app's own descriptor limit;
* ``logins`` concurrent logins, one thread each, again and again;
* ``clients`` WebSocket clients streaming ``/api/live``;
* a mission upload through the app, again and again (a pause between two, in which the boat can be armed).

``LoadProcess`` runs it in a process of its own. ``StopCycle`` arms the boat through a link of its own to the
simulator (not through the app, which the load may hold up), sends one stop to the stop listener, and reads that
press's attempt to its end (the stop listener gives a press's attempt back when asked again with its id) and the
flight controller's next HEARTBEAT.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import errno
import multiprocessing
import queue
import selectors
import socket
import statistics
import threading
import time
import uuid
from dataclasses import dataclass, field
from typing import Any

import httpx
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection, Message
from gcs.vehicle import Vehicle
from usvcore.rover_modes import RoverMode

BODY_BYTES = 100_000_000
BODY_LIMIT_CONFIG = "max_companion_log_bytes = 110000000\n"  # the rig's config: the whole body is read
REOPEN_PER_S = 200
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))]


def address(url: str) -> tuple[str, int]:
    host, port = url.removeprefix("http://").split(":")
    return host, int(port)


@dataclass
class LoadCounts:
    body_bytes: int = 0
    bodies_done: int = 0
    idle_open: int = 0
    idle_reopened: int = 0
    logins: dict[str, int] = field(default_factory=dict)
    ws_frames: int = 0
    ws_connects: int = 0
    uploads_started: int = 0

    def summary(self) -> str:
        return (f"{self.body_bytes / 1e6:.0f} MB streamed ({self.bodies_done} bodies ended), {self.idle_open} idle "
                f"sockets open ({self.idle_reopened} reopened), logins {dict(sorted(self.logins.items()))}, "
                f"{self.ws_connects} WebSocket connects and {self.ws_frames} frames, "
                f"{self.uploads_started} uploads started")  # fmt: skip


class Load:
    """The load above on the app at ``url`` (``token``: an API token of an operator; ``mission_id``: a mission to
    upload to vehicle 1)."""

    def __init__(self, url: str, token: str, password: str, mission_id: int, *, idle: int = 1100,
                 logins: int = 100, clients: int = 50) -> None:  # fmt: skip
        self.url, self.token, self.password, self.mission_id = url, token, password, mission_id
        self.counts = LoadCounts()
        self._lock = threading.Lock()
        self._ending = threading.Event()
        # first the ones whose connections then stay open (the flood that follows leaves new ones little room)
        self._first = [threading.Thread(target=self._websockets, args=(clients,), name="load ws", daemon=True),
                       threading.Thread(target=self._uploads, name="load upload", daemon=True)]  # fmt: skip
        self._then = [threading.Thread(target=self._bodies, name="load body", daemon=True),
                      threading.Thread(target=self._idle, args=(idle,), name="load idle", daemon=True)]  # fmt: skip
        self._then += [threading.Thread(target=self._logins, name=f"load login {i}", daemon=True)
                       for i in range(logins)]  # fmt: skip
        self._threads = self._first + self._then

    def start(self, settle_s: float = 60.0) -> Load:
        """Start the WebSocket clients and the uploads, wait (bounded) until an upload started and the clients
        connected, then the rest."""
        for thread in self._first:
            thread.start()
        deadline = time.monotonic() + settle_s
        while time.monotonic() < deadline and not (self.counts.uploads_started and self.counts.ws_connects >= 40):
            time.sleep(0.1)
        for thread in self._then:
            thread.start()
        return self

    def close(self) -> None:
        self._ending.set()
        for thread in self._threads:
            thread.join(30)

    # --- a 100 MB body
    def _bodies(self) -> None:
        boundary = "usvloadboundary"
        head = (f"--{boundary}\r\nContent-Disposition: form-data; name=\"csv\"; filename=\"engagement-load.csv\"\r\n"
                "Content-Type: text/csv\r\n\r\n").encode()  # fmt: skip
        tail = f"\r\n--{boundary}--\r\n".encode()
        chunk = b"t,x,y\n" * 10_000
        length = len(head) + BODY_BYTES + len(tail)
        while not self._ending.is_set():
            with contextlib.suppress(OSError), socket.create_connection(address(self.url), timeout=30) as sock:
                sock.sendall(f"POST /api/companion-logs?system_id=1 HTTP/1.1\r\nHost: load\r\nAuthorization: Bearer "
                             f"{self.token}\r\nContent-Type: multipart/form-data; boundary={boundary}\r\n"
                             f"Content-Length: {length}\r\nConnection: close\r\n\r\n".encode() + head)  # fmt: skip
                sent = 0
                while sent < BODY_BYTES and not self._ending.is_set():
                    piece = chunk[: BODY_BYTES - sent]
                    sock.sendall(piece)
                    sent += len(piece)
                    with self._lock:
                        self.counts.body_bytes += len(piece)
                sock.sendall(tail)
                sock.recv(4096)  # its answer (a 422: not a companion log), or the close
            with self._lock:
                self.counts.bodies_done += 1
            self._ending.wait(0.2)

    # --- idle sockets
    def _idle(self, count: int) -> None:
        selector = selectors.DefaultSelector()
        target = address(self.url)

        def open_one() -> None:
            sock = socket.socket()
            sock.setblocking(False)
            code = sock.connect_ex(target)
            if code not in (0, errno.EINPROGRESS):
                sock.close()
                return
            selector.register(sock, selectors.EVENT_READ)

        try:
            for _ in range(count):
                open_one()
            while not self._ending.is_set():
                closed = 0
                for key, _events in selector.select(0.2):
                    sock = key.fileobj
                    assert isinstance(sock, socket.socket)
                    try:
                        data = sock.recv(1024)
                    except BlockingIOError:
                        continue
                    except OSError:
                        data = b""
                    if not data:  # closed by the app (its header timeout, or over its budget)
                        selector.unregister(sock)
                        sock.close()
                        closed += 1
                reopen = min(count - len(selector.get_map()), max(1, REOPEN_PER_S // 5))
                for _ in range(reopen):
                    open_one()
                with self._lock:
                    self.counts.idle_open = len(selector.get_map())
                    self.counts.idle_reopened += max(0, reopen)
        finally:
            for key in list(selector.get_map().values()):
                with contextlib.suppress(OSError):
                    if isinstance(key.fileobj, socket.socket):  # all of them: only sockets are registered
                        key.fileobj.close()
            selector.close()

    # --- logins
    def _logins(self) -> None:
        while not self._ending.is_set():
            try:
                with httpx.Client(base_url=self.url, timeout=30) as client:
                    r = client.post("/api/auth/login", json={"username": "admin", "password": self.password})
                    outcome = str(r.status_code)
            except httpx.HTTPError as exc:
                outcome = type(exc).__name__
            with self._lock:
                self.counts.logins[outcome] = self.counts.logins.get(outcome, 0) + 1
            self._ending.wait(0.05)

    # --- WebSocket clients
    def _websockets(self, count: int) -> None:
        asyncio.run(self._stream_all(count))

    async def _stream_all(self, count: int) -> None:
        from websockets.asyncio.client import connect

        uri = self.url.replace("http://", "ws://") + f"/api/live?token={self.token}"

        async def one() -> None:
            while not self._ending.is_set():
                try:
                    async with connect(uri, max_size=2**24, open_timeout=20) as ws:
                        with self._lock:
                            self.counts.ws_connects += 1
                        while not self._ending.is_set():
                            with contextlib.suppress(TimeoutError):
                                await asyncio.wait_for(ws.recv(), timeout=0.5)
                                with self._lock:
                                    self.counts.ws_frames += 1
                except Exception:  # refused or closed under the load: connect again
                    await asyncio.sleep(0.5)

        await asyncio.gather(*(one() for _ in range(count)))

    # --- mission uploads
    def _uploads(self) -> None:
        headers = {"Authorization": f"Bearer {self.token}"}
        # one client, its connection kept alive by requests every 0.2 s (the app's keep-alive is longer)
        with httpx.Client(base_url=self.url, headers=headers, timeout=30) as api:
            while not self._ending.is_set():
                try:
                    if api.post("/api/vehicles/1/upload", json={"mission_id": self.mission_id}).status_code == 202:
                        with self._lock:
                            self.counts.uploads_started += 1
                    deadline = time.monotonic() + 120
                    while not self._ending.is_set() and time.monotonic() < deadline and \
                            api.get("/api/vehicles/1/upload").json().get("state") == "running":  # fmt: skip
                        self._ending.wait(0.2)
                    for _ in range(5):  # a window in which the boat can be armed (not while an upload runs)
                        if self._ending.wait(0.3):
                            break
                        api.get("/api/vehicles/1/upload")
                except (httpx.HTTPError, ValueError):
                    self._ending.wait(0.5)


class LoadProcess:
    """``Load(*args, **kwargs)`` in a process of its own, so the stops are sent and timed by an interpreter the load
    does not share; ``refresh()`` reads its newest counts."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        context = multiprocessing.get_context("spawn")
        self._queue = context.Queue()
        self._ending = context.Event()
        self._process = context.Process(target=_run_load, args=(args, kwargs, self._queue, self._ending),
                                        name="stop load", daemon=True)  # fmt: skip
        self.counts = LoadCounts()

    def start(self) -> LoadProcess:
        self._process.start()
        return self

    def refresh(self) -> LoadCounts:
        with contextlib.suppress(queue.Empty):
            while True:
                self.counts = LoadCounts(**self._queue.get_nowait())
        return self.counts

    def close(self) -> None:
        self._ending.set()
        deadline = time.monotonic() + 60.0
        while self._process.is_alive() and time.monotonic() < deadline:
            self.refresh()  # drained while it ends: a full queue would keep it from exiting
            self._process.join(0.2)
        if self._process.is_alive():
            self._process.kill()
            self._process.join(10.0)
        self.refresh()


def _run_load(args: tuple, kwargs: dict, counts: Any, ending: Any) -> None:
    load = Load(*args, **kwargs).start()
    try:
        while not ending.wait(0.5):
            counts.put(dataclasses.asdict(load.counts))
    finally:
        load.close()
        counts.put(dataclasses.asdict(load.counts))


@dataclass
class StopResult:
    rtt_ms: float  # the stop listener's HTTP round trip: sent -> answered (at the forced disarm's ACK)
    armed_before: bool
    answer: dict  # the attempt as first answered
    final: dict  # the same press's attempt at its end
    heartbeat_disarmed: bool  # the flight controller's next HEARTBEAT after the stop: disarmed
    heartbeat_hold: bool  # ...and in HOLD


class StopCycle:
    """Arm vehicle 1 through ``arm_link`` (a simulator link of its own), stop it through ``stop_url``."""

    def __init__(self, arm_link: str, stop_url: str, token: str) -> None:
        self._beats: list[tuple[float, Message]] = []  # (wall time received, the FC's HEARTBEAT)
        # its own system id: its HEARTBEAT (which tells the simulator where it is) never feeds the GCS failsafe
        self.conn = Connection(arm_link, source_system=200)
        self.conn.subscribe(self._on_heartbeat, {"HEARTBEAT"})
        self.vehicle = Vehicle(self.conn, 1)
        self.conn.wait_vehicle(1, timeout_s=30.0)
        self.http = httpx.Client(base_url=stop_url, headers={"Authorization": f"Bearer {token}"}, timeout=30)

    def close(self) -> None:
        self.http.close()
        self.vehicle.close()
        self.conn.close()

    def _on_heartbeat(self, msg: Message) -> None:
        if msg.get_srcSystem() == 1 and msg.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1:
            self._beats = [*self._beats[-20:], (time.time(), msg)]

    def _heartbeat(self, after: float, timeout_s: float) -> Message | None:
        """The first HEARTBEAT of the flight controller received after wall time ``after``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            later = [msg for at, msg in self._beats if at > after]
            if later:
                return later[0]
            time.sleep(0.05)
        return None

    def arm(self, timeout_s: float = 30.0) -> bool:
        """MANUAL + arm, retried (refused while an upload runs) until the HEARTBEAT says armed, or False."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with contextlib.suppress(Exception):
                self.vehicle.set_mode(RoverMode.MANUAL)
                self.vehicle.arm()
            hb = self._heartbeat(time.time(), 3.0)
            if hb is not None and hb.base_mode & ARMED:
                return True
            time.sleep(0.3)
        return False

    def stop(self) -> StopResult:
        armed = self.arm()
        press = uuid.uuid4().hex
        started = time.perf_counter()
        r = self.http.post("/api/vehicles/1/estop", json={"press_id": press})
        rtt = (time.perf_counter() - started) * 1000.0
        r.raise_for_status()
        answer = r.json()
        sent_at = time.time()
        final = answer
        deadline = time.monotonic() + 20.0
        while not final["done"] and time.monotonic() < deadline:
            time.sleep(0.1)
            final = self.http.post("/api/vehicles/1/estop", json={"press_id": press}).json()  # the same press
        hb = self._heartbeat(sent_at, 10.0)
        disarmed = hb is not None and not hb.base_mode & ARMED
        hold = hb is not None and int(hb.custom_mode) == int(RoverMode.HOLD)
        return StopResult(rtt, armed, answer, final, disarmed, hold)


def describe(results: list[StopResult]) -> str:
    rtts = [r.rtt_ms for r in results]
    return (f"{len(results)} stops ({sum(r.armed_before for r in results)} of an armed boat): answered median "
            f"{statistics.median(rtts):.1f} ms, p99 {percentile(rtts, 99):.1f} ms, max {max(rtts):.1f} ms")


__all__ = ["BODY_LIMIT_CONFIG", "Load", "LoadProcess", "StopCycle", "StopResult", "describe", "percentile"]
