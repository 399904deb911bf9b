"""The emergency stop of one vehicle, owned by a thread of its own so it never queues behind anything.

``StopWorker.trigger()`` only sets a ``threading.Event`` and returns the attempt at once; the worker thread, which
does nothing else, wakes and runs ``gcs.estop.EmergencyStop`` (forced disarm + HOLD straight onto the connection's
socket, retried until acknowledged, then the HEARTBEAT check). No event loop, thread pool, database or mission
transfer is on that path. The forced disarm's COMMAND_ACK is watched from the connection's receive thread, so an
attempt knows when the vehicle acknowledged (``acked``) before the HEARTBEAT confirmation ends the stop; callers wait
on ``acked_event`` / ``done_event`` (from any thread) or read ``to_dict()``.

One press is one stop in each process that runs this code: the page sends each press to the app and to the stop
process's listener (``web.stop_process``) with the same press id (made by the page); ``trigger`` returns the attempt
that press already started, so a repeated or late request of a press gets that attempt, and the app's log has one
row for it. The attempt also watches the flight controller's HEARTBEAT after it: once the boat showed
disarmed and is ARMED again, its ``rearmed_at`` is set (past: the page stops showing it as the boat's state).
"""

from __future__ import annotations

import contextlib
import itertools
import re
import threading
import time
import uuid
from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection, Message
from gcs.estop import EmergencyStop, EstopReport, is_flight_controller_heartbeat

_ids = itertools.count(1)
#: the role the emergency stop needs, in the app and in the stop process: the lowest, anyone signed in
STOP_ROLE = "viewer"
#: a press id as the page makes it (a random UUID, or 32 hex digits): the one pattern both listeners check
PRESS_ID_PATTERN = r"^[A-Za-z0-9_-]{8,64}$"
#: how long a stop request waits for the forced disarm's ACK before answering "sent, not yet acknowledged" (the
#: app's endpoint and the stop listener alike)
STOP_ANSWER_WAIT_S = 3.5
#: presses remembered per boat to join a late second request of the same press (the stop listener's, the app's)
_PRESSES_KEPT = 64


def check_press_id(value: object) -> str:
    """``value`` as a press id, or a ValueError naming what is wrong with it."""
    if not isinstance(value, str) or re.fullmatch(PRESS_ID_PATTERN, value) is None:
        raise ValueError(f"press_id: expected 8 to 64 letters, digits, '-' or '_' (a UUID), got {value!r:.80}")
    return value


def new_press_id() -> str:
    """For a caller that sends none (an API client): every request is then a press of its own."""
    return uuid.uuid4().hex


@dataclass
class StopAttempt:
    """One press of EMERGENCY STOP on one vehicle."""

    system_id: int
    username: str
    press_id: str = field(default_factory=new_press_id)
    role: str = ""
    id: int = field(default_factory=lambda: next(_ids))
    requested_at: float = field(default_factory=time.time)  # wall clock, for display
    requested_mono: float = field(default_factory=time.monotonic)
    ack_latency_s: float | None = None  # request -> the forced disarm's COMMAND_ACK ACCEPTED
    report: EstopReport | None = None
    error: str | None = None  # the stop could not be sent at all (link closed)
    acked_event: threading.Event = field(default_factory=threading.Event)
    done_event: threading.Event = field(default_factory=threading.Event)
    seen_disarmed: bool = False  # a HEARTBEAT after the ACK showed the boat disarmed
    rearmed_at: float | None = None  # wall clock: a HEARTBEAT after that showed it ARMED again (the stop is past)

    @property
    def acked(self) -> bool:
        return self.ack_latency_s is not None

    def to_dict(self) -> dict:
        report = self.report
        return {
            "id": self.id,
            "press_id": self.press_id,
            "system_id": self.system_id,
            "username": self.username,
            "role": self.role,
            "requested_at": self.requested_at,
            "age_s": time.time() - self.requested_at,
            "acked": self.acked,
            "ack_latency_ms": None if self.ack_latency_s is None else self.ack_latency_s * 1000.0,
            "done": self.done_event.is_set(),
            "disarm_confirmed": None if report is None else report.disarm_confirmed,
            "confirm_latency_ms": None if report is None or report.confirm_latency_s is None
            else report.confirm_latency_s * 1000.0,
            "heartbeat_requests": None if report is None else report.heartbeat_requests,
            "rearmed_at": self.rearmed_at,
            "hold_accepted": None if report is None else report.hold.accepted,
            "ok": None if report is None else report.ok,
            "summary": self.error or ("sent, waiting for the vehicle" if report is None else report.summary()),
        }


class StopWorker:
    """The stop thread of vehicle ``system_id`` on ``conn``. ``on_done(attempt)`` is called from that thread after
    each stop (to log it); it must not raise."""

    def __init__(
        self, conn: Connection, system_id: int, on_done: Callable[[StopAttempt], None], *, timeout_s: float = 3.0
    ) -> None:
        self._conn = conn
        self.system_id = system_id
        self._stop = EmergencyStop(conn, system_id, timeout_s=timeout_s)
        self._on_done = on_done
        self._wake = threading.Event()
        self._closing = threading.Event()
        self._lock = threading.Lock()
        self._pending: StopAttempt | None = None
        self._running: StopAttempt | None = None
        self.last: StopAttempt | None = None
        self._presses: OrderedDict[str, StopAttempt] = OrderedDict()
        self._unsubscribe = conn.subscribe(self._on_message, {"COMMAND_ACK", "HEARTBEAT"})
        self._thread = threading.Thread(target=self._loop, name=f"estop vehicle {system_id}", daemon=True)
        self._thread.start()

    def trigger(self, username: str, press_id: str | None = None, role: str = "") -> StopAttempt:
        """Start a stop now for press ``press_id`` (or join the one already starting); never blocks. A press
        already seen gets its own attempt back, whatever it is doing by now: one press is one stop."""
        with self._lock:
            seen = self._presses.get(press_id) if press_id is not None else None
            if seen is not None:
                return seen
            if self._pending is None:
                self._pending = StopAttempt(self.system_id, username, press_id or new_press_id(), role)
                self.last = self._pending
            attempt = self._pending
            if press_id is not None:
                self._presses[press_id] = attempt
                while len(self._presses) > _PRESSES_KEPT:
                    self._presses.popitem(last=False)
        self._wake.set()
        return attempt

    def close(self) -> None:
        self._closing.set()
        self._wake.set()
        self._unsubscribe()
        self._thread.join(5.0)

    def _on_message(self, msg: Message) -> None:  # receive thread: quick
        if msg.get_type() == "HEARTBEAT":
            self._on_heartbeat(msg)
        else:
            self._on_ack(msg)

    def _on_heartbeat(self, msg: Message) -> None:
        """Marks the last stop past once the boat, seen disarmed after it, shows ARMED again. Messages come in order
        on this thread, so an armed HEARTBEAT seen after ``done`` was sent after the one that confirmed the stop."""
        attempt = self.last
        if attempt is None or not attempt.acked or not is_flight_controller_heartbeat(msg, self.system_id):
            return
        if not msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
            attempt.seen_disarmed = True
        elif attempt.seen_disarmed and attempt.done_event.is_set() and attempt.rearmed_at is None:
            attempt.rearmed_at = time.time()

    def _on_ack(self, msg: Message) -> None:
        attempt = self._running
        if (attempt is None or attempt.acked or msg.get_srcSystem() != self.system_id
                or msg.command != mavlink.MAV_CMD_COMPONENT_ARM_DISARM or msg.result != mavlink.MAV_RESULT_ACCEPTED):
            return  # fmt: skip
        attempt.ack_latency_s = time.monotonic() - attempt.requested_mono
        attempt.acked_event.set()

    def _loop(self) -> None:
        while True:
            self._wake.wait()
            if self._closing.is_set():
                return
            with self._lock:
                self._wake.clear()
                attempt, self._pending = self._pending, None
                self._running = attempt
            if attempt is None:
                continue
            try:
                attempt.report = self._stop()
            except Exception as exc:  # a closed link: the attempt must still end, saying why
                attempt.report = None
                attempt.error = f"{type(exc).__name__}: {exc}"
            finally:
                if attempt.report is not None and attempt.report.disarm.accepted and not attempt.acked:
                    attempt.ack_latency_s = attempt.report.disarm.latency_s
                    attempt.acked_event.set()
                self._running = None
                attempt.done_event.set()
                attempt.acked_event.set()  # waiters wake; ``acked`` tells whether it was
            with contextlib.suppress(Exception):  # logging must never stop the stop thread
                self._on_done(attempt)


class NoStopTarget(LookupError):
    """A stop asked for a vehicle that has not been heard; the message names the ones that have."""


def no_vehicle(system_id: int, known: Iterable[int]) -> str:
    """The refusal for a vehicle not heard, naming those that are (the app's 404 and the stop listener's alike)."""
    return f"system_id: no vehicle {system_id} (known: {', '.join(str(s) for s in sorted(known)) or 'none heard yet'})"


def press(workers: Mapping[int, StopWorker], system_id: int | None, username: str, role: str,
          press_id: str | None) -> list[StopAttempt]:  # fmt: skip
    """One press of EMERGENCY STOP, as the app's endpoints and the stop listener take it: vehicle ``system_id``'s
    stop (NoStopTarget when it is not in ``workers``), or every vehicle's in system-id order when None. It only
    triggers the stop threads (never blocks); ``answers`` waits for the ACKs."""
    if system_id is None:
        return [worker.trigger(username, press_id, role) for _sid, worker in sorted(workers.items())]
    worker = workers.get(system_id)
    if worker is None:
        raise NoStopTarget(no_vehicle(system_id, workers))
    return [worker.trigger(username, press_id, role)]


def answers(attempts: list[StopAttempt], wait_s: float = STOP_ANSWER_WAIT_S) -> list[dict]:
    """The attempts as JSON once each vehicle acknowledged its forced disarm, or ``wait_s`` after the call for those
    that did not (one deadline for all: a press of every boat answers within ``wait_s`` however many). Blocking."""
    deadline = time.monotonic() + wait_s
    for attempt in attempts:
        attempt.acked_event.wait(max(0.0, deadline - time.monotonic()))
    return [attempt.to_dict() for attempt in attempts]
