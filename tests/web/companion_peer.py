"""A tiny scripted companion for the shore app's tests: speaks the companion's MAVLink contract (seam.md) on the
simulator's companion link, as component 191 of the flight controller's system.

HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID) at 1 Hz with system_status STANDBY / ACTIVE and
custom_mode ``backend`` (1 steering, needing MANUAL; 2 yaw-rate, needing GUIDED; anything else to test a bad
field); MAV_CMD_MISSION_START addressed to it is refused (DENIED + STATUSTEXT "companion: not engaged: vehicle not
armed", or "...: mode HOLD, needs GUIDED") while the flight controller's HEARTBEAT shows it disarmed or in another
mode than its back-end needs, or with the reason in ``refuse`` when a test sets one, accepted otherwise;
MAV_CMD_DO_PAUSE_CONTINUE 0 disengages, and so do a disarm or a mode change of the flight controller;
MAV_CMD_NAV_LOITER_UNLIM while engaged starts a "hold here" (hold_m 1.5, hold_s -1) that DO_PAUSE_CONTINUE 1
ends. ``silent`` stops it sending anything (a companion gone). While engaged it sends NAMED_VALUE_FLOAT xte_m
(0.42), xte_sd_m (``xte_sd``, 0.10 unless a test sets another), hdg_err_d, yaw_dist, drift_m_s, cmd_d, hold_m and
hold_s (-1 while not holding) at 4 Hz; ``values_paused`` stops those alone (its HEARTBEAT goes on: values going
stale). It does not steer: it only lets the shore side's display be tested before the real companion (issue 9)
exists.
"""

from __future__ import annotations

import socket
import threading
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usvcore.rover_modes import RoverMode, mode_name

COMPONENT = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
STEERING, YAW_RATE = 1, 2
NEEDS = {STEERING: RoverMode.MANUAL, YAW_RATE: RoverMode.GUIDED}


class CompanionPeer:
    def __init__(self, port: int, system_id: int = 1, backend: int = STEERING) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.dest = ("127.0.0.1", port)
        self.system_id = system_id
        self.mav = mavlink.MAVLink(self, srcSystem=system_id, srcComponent=COMPONENT)
        self.mav.robust_parsing = True
        self.engaged = False
        self.backend = backend  # may be changed while running: the next HEARTBEAT says so
        self.fc_armed = False
        self.fc_mode: int | None = None
        self.refuse: str | None = None
        self.silent = False
        self.values_paused = False
        self.xte_sd = 0.10
        self.commands: list[int] = []
        self.params: list[tuple[float, ...]] = []  # param1..param7 of each command, in order
        self.holding = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._rx, daemon=True), threading.Thread(target=self._tx, daemon=True)]
        for t in self._threads:
            t.start()

    def write(self, buf: bytes) -> None:
        self.sock.sendto(buf, self.dest)

    def send(self, msg) -> None:
        if self.silent:
            return
        with self._lock:
            self.mav.send(msg)

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(2.0)
        self.sock.close()

    def _tx(self) -> None:
        next_beat = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_beat:
                status = mavlink.MAV_STATE_ACTIVE if self.engaged else mavlink.MAV_STATE_STANDBY
                self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                                            mavlink.MAV_AUTOPILOT_INVALID, 0, self.backend, status,
                                                            3))
                next_beat = now + 1.0
            if self.engaged and not self.values_paused:
                ms = int(now * 1000) & 0xFFFFFFFF
                hold = (1.5, -1.0) if self.holding else (-1.0, -1.0)
                for name, value in (("xte_m", 0.42), ("xte_sd_m", self.xte_sd), ("hdg_err_d", -3.0),
                                    ("yaw_dist", 0.012), ("drift_m_s", 0.1), ("cmd_d", 7.5), ("hold_m", hold[0]),
                                    ("hold_s", hold[1])):  # fmt: skip
                    self.send(mavlink.MAVLink_named_value_float_message(ms, name.encode(), value))
            self._stop.wait(0.25)

    def _rx(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except (TimeoutError, OSError):
                continue
            try:
                msgs = self.mav.parse_buffer(data) or []
            except mavlink.MAVError:
                continue
            for msg in msgs:
                self._handle(msg)

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.get_srcSystem() == self.system_id and msg.get_srcComponent() == 1:
            self.fc_armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.fc_mode = int(msg.custom_mode)
            needs = NEEDS.get(self.backend)
            if self.engaged and (not self.fc_armed or (needs is not None and self.fc_mode != needs)):
                self.engaged = self.holding = False
                self.send(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, b"companion: disengaged"))
        elif kind == "COMMAND_LONG" and msg.target_system == self.system_id and msg.target_component == COMPONENT:
            self.commands.append(msg.command)
            self.params.append((msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7))
            result = mavlink.MAV_RESULT_ACCEPTED
            if msg.command == mavlink.MAV_CMD_MISSION_START:
                needs = NEEDS.get(self.backend)
                reason = None
                if not self.fc_armed:
                    reason = "vehicle not armed"
                elif needs is not None and self.fc_mode != needs:
                    reason = f"mode {mode_name(self.fc_mode or 0)}, needs {needs.name}"
                elif self.refuse is not None:
                    reason = self.refuse
                if reason is not None:
                    result = mavlink.MAV_RESULT_DENIED
                    self.send(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_WARNING,
                                                                 f"companion: not engaged: {reason}".encode()))
                else:
                    self.engaged = True
                    self.send(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, b"companion: engaged"))
            elif msg.command == mavlink.MAV_CMD_DO_PAUSE_CONTINUE and msg.param1 == 0:
                self.engaged = self.holding = False
            elif msg.command == mavlink.MAV_CMD_NAV_LOITER_UNLIM and self.engaged:
                self.holding = True
            elif msg.command == mavlink.MAV_CMD_DO_PAUSE_CONTINUE and msg.param1 == 1 and self.engaged:
                self.holding = False
            else:
                result = mavlink.MAV_RESULT_UNSUPPORTED
            self.send(mavlink.MAVLink_command_ack_message(msg.command, result, 255, 0, msg.get_srcSystem(),
                                                          msg.get_srcComponent()))
