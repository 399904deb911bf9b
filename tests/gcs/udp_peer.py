"""A minimal MAVLink peer on real UDP for connection-level tests: it beats like a flight controller and records.

Only the link layer is exercised with it (heartbeat, link state, several system ids, signing, tlog, concurrent
sends); commands, missions and the emergency stop are tested against the simulator process. It plays the vehicle
side (autopilot HEARTBEAT, signing, scripted answers), which is why it is not ``tests/sim/peer.Peer``: that one
plays a ground station talking to the simulator.
"""

from __future__ import annotations

import socket
import threading

from pymavlink.dialects.v20 import ardupilotmega as mavlink


class UdpPeer:
    """Sends to ``port`` on 127.0.0.1 from its own socket; records what comes back."""

    def __init__(
        self, port: int, system_id: int = 1, *, signing_key: bytes | None = None, beat_s: float = 0.2, on_message=None
    ):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)  # bursts must not overflow the buffer
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.dest = ("127.0.0.1", port)
        self.mav = mavlink.MAVLink(self, srcSystem=system_id, srcComponent=1)
        self.mav.robust_parsing = True
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = 1
        self.received: list = []
        self.bad = 0
        self.beating = threading.Event()
        self.beating.set()
        self.beat_s = beat_s
        self.base_mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED  # | MAV_MODE_FLAG_SAFETY_ARMED to beat armed
        self.on_message = on_message  # called with (peer, msg) for each message received, to script answers
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._threads = [
            threading.Thread(target=self._rx, daemon=True),
            threading.Thread(target=self._beat, daemon=True),
        ]
        for t in self._threads:
            t.start()

    def write(self, buf: bytes) -> None:  # the codec's file
        self.sock.sendto(buf, self.dest)

    def send(self, msg) -> None:
        with self._lock:
            self.mav.send(msg)

    def heartbeat(self) -> None:
        self.send(self.mav.heartbeat_encode(
            mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
            self.base_mode, 4, mavlink.MAV_STATE_STANDBY,
        ))  # fmt: skip

    def of_type(self, msg_type: str) -> list:
        return [m for m in list(self.received) if m.get_type() == msg_type]

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(2.0)
        self.sock.close()

    def _beat(self) -> None:
        while not self._stop.wait(self.beat_s):
            if self.beating.is_set():
                self.heartbeat()

    def _rx(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except (TimeoutError, OSError):
                continue
            for msg in self.mav.parse_buffer(data) or []:
                if msg.get_type() == "BAD_DATA":
                    self.bad += 1
                else:
                    self.received.append(msg)
                    if self.on_message is not None:
                        self.on_message(self, msg)
