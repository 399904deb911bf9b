"""A scripted MAVLink peer for the simulator's system tests: a UDP socket, a pymavlink codec, a receive thread that
records every message, an optional 1 Hz GCS heartbeat that can be stopped, and raw-byte sending for the bad-input
tests. Everything that waits is bounded."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TypeAlias

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usvcore.mission import MissionItem

Message: TypeAlias = mavlink.MAVLink_message  # Any to mypy: pymavlink ships no types


class PeerTimeout(AssertionError):
    """The awaited message did not come in time (the message says what was awaited and what did come)."""


@dataclass(frozen=True)
class Received:
    """One recorded message, its index in ``Peer.received`` and the wall-clock instant (time.monotonic) it came."""

    index: int
    at_s: float
    msg: Message


class Peer:
    """A UDP MAVLink endpoint on 127.0.0.1.

    ``Peer(sim_port)`` talks to the simulator's ``udpin:127.0.0.1:PORT`` link from an ephemeral port;
    ``Peer(bind_port=P)`` listens on P (for a ``udpout:127.0.0.1:P`` link, or MAVProxy's ``--out``) and sends to
    whoever sent to it last.
    """

    def __init__(
        self,
        sim_port: int | None = None,
        *,
        bind_port: int = 0,
        system: int = 255,
        component: int = mavlink.MAV_COMP_ID_MISSIONPLANNER,
    ) -> None:
        self.address = ("127.0.0.1", sim_port) if sim_port is not None else None
        self._listening = sim_port is None
        self.system = system
        self.component = component
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", bind_port))
        self._sock.settimeout(0.1)
        self.mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
        self.mav.robust_parsing = True
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._cond = threading.Condition()
        self.received: list[Received] = []
        self._stop = threading.Event()
        self._heartbeat_on = threading.Event()
        self._send_lock = threading.Lock()
        self.last_heartbeat_s: float | None = None  # time.monotonic() of our last HEARTBEAT
        self._threads = [
            threading.Thread(target=self._receive_loop, name="peer-rx", daemon=True),
            threading.Thread(target=self._heartbeat_loop, name="peer-hb", daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    # --- sending ----------------------------------------------------------------------------------------------
    def send(self, msg: Message) -> None:
        with self._send_lock:
            self.send_bytes(msg.pack(self.mav))

    def send_bytes(self, data: bytes) -> None:
        if self.address is None:
            raise PeerTimeout("nothing has sent to this listening peer yet, so it has no address to send to")
        self._sock.sendto(data, self.address)

    def heartbeats(self, on: bool) -> None:
        """Start (at once, then 1 Hz) or stop sending GCS HEARTBEATs."""
        if on:
            self._heartbeat_on.set()
        else:
            self._heartbeat_on.clear()

    def _heartbeat_loop(self) -> None:
        while not self._stop.is_set():
            if self._heartbeat_on.wait(0.1):
                self.send(
                    mavlink.MAVLink_heartbeat_message(
                        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
                    )
                )
                self.last_heartbeat_s = time.monotonic()
                self._stop.wait(1.0)

    # --- receiving --------------------------------------------------------------------------------------------
    def _receive_loop(self) -> None:
        while not self._stop.is_set():
            try:
                data, source = self._sock.recvfrom(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            if self.address is None or self._listening:
                self._listening, self.address = True, source
            messages = self._parser.parse_buffer(data) or []
            now = time.monotonic()
            with self._cond:
                for m in messages:
                    if m.get_type() != "BAD_DATA":
                        self.received.append(Received(len(self.received), now, m))
                self._cond.notify_all()

    def mark(self) -> int:
        """An index into ``received``: ``wait(..., since=mark)`` only looks at messages after it."""
        with self._cond:
            return len(self.received)

    def wait(
        self,
        msg_type: str | tuple[str, ...],
        predicate: Callable[[Message], bool] = lambda _m: True,
        timeout_s: float = 5.0,
        since: int = 0,
    ) -> Received:
        """The first message of ``msg_type`` (one name or several) at or after index ``since`` satisfying
        ``predicate``; PeerTimeout after ``timeout_s``."""
        types = (msg_type,) if isinstance(msg_type, str) else msg_type
        deadline = time.monotonic() + timeout_s
        with self._cond:
            index = since
            while True:
                while index < len(self.received):
                    rec = self.received[index]
                    index += 1
                    if rec.msg.get_type() in types and predicate(rec.msg):
                        return rec
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    seen = sorted({r.msg.get_type() for r in self.received[since:]})
                    raise PeerTimeout(f"no matching {msg_type} within {timeout_s} s; saw {seen}")
                self._cond.wait(min(remaining, 0.2))

    # --- the mission protocol, as a plain ground station does it ------------------------------------------------
    def request(
        self, msg: Message, reply_type: str, predicate=lambda _m: True, timeout_s: float = 5.0, retries: int = 0
    ) -> Message:
        """Send ``msg`` and wait for the first ``reply_type`` after it; send it again up to ``retries`` times."""
        for attempt in range(retries + 1):
            since = self.mark()
            self.send(msg)
            try:
                return self.wait(reply_type, predicate, timeout_s, since).msg
            except PeerTimeout:
                if attempt == retries:
                    raise
        raise AssertionError("unreachable")

    def upload_mission(
        self, items: Sequence[MissionItem], use_int: bool = True, retry_s: float = 1.5, retries: int = 5
    ) -> Message:
        """Upload ``items`` (MISSION type) and return the vehicle's final MISSION_ACK.

        Each MISSION_REQUEST_INT / MISSION_REQUEST is answered with MISSION_ITEM_INT (or the deprecated
        MISSION_ITEM if not ``use_int``). The vehicle drives the transfer; on a lossy link this side only repeats
        MISSION_COUNT until the first request comes, and its last item when the ACK does not (spec behaviour). A
        MISSION_ACK INVALID_SEQUENCE (ArduPilot's answer to an item it was not waiting for) is not the end.
        """
        count = mavlink.MAVLink_mission_count_message(1, 1, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
        since = self.mark()
        self.send(count)
        last_sent, silent = count, 0
        while True:
            try:
                rec = self.wait(
                    ("MISSION_ACK", "MISSION_REQUEST_INT", "MISSION_REQUEST"), timeout_s=retry_s, since=since
                )
            except PeerTimeout:
                silent += 1
                if silent > retries:
                    raise
                self.send(last_sent)
                continue
            silent, since = 0, rec.index + 1
            if rec.msg.get_type() == "MISSION_ACK":
                if rec.msg.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
                    continue  # ArduPilot's answer to an item it was not waiting for (a duplicate): it goes on
                return rec.msg
            item = items[rec.msg.seq]
            last_sent = item.to_int_message(1, 1) if use_int else item.to_float_message(1, 1)
            self.send(last_sent)

    def download_mission(self, timeout_s: float = 5.0, retries: int = 0) -> list[MissionItem]:
        """The vehicle's MISSION list, item by item with MISSION_REQUEST_INT (each asked up to 1 + ``retries``
        times)."""
        request_list = mavlink.MAVLink_mission_request_list_message(1, 1, 0)
        count = self.request(request_list, "MISSION_COUNT", timeout_s=timeout_s, retries=retries).count
        items = []
        for seq in range(count):
            request = mavlink.MAVLink_mission_request_int_message(1, 1, seq, 0)
            reply = self.request(request, "MISSION_ITEM_INT", lambda m, s=seq: m.seq == s, timeout_s, retries)
            items.append(MissionItem.from_message(reply))
        return items

    def close(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(2.0)
        self._sock.close()

    def __enter__(self) -> Peer:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
