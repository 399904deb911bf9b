"""A hostile vehicle: well-formed MAVLink whose values and behaviour are everything a faulty or malicious flight
controller can send, to show that no ``usv-gcs`` command waits for ever, shows a non-value or writes a bad file.

It is a ``tests.gcs.udp_peer.UdpPeer`` (HEARTBEAT as an ArduPilot boat) with scripted answers:

- telemetry: a position of 214.7483647, -214.7483648 degrees (int32 extremes), ground speed +inf, yaw NaN,
  cross-track error NaN, a NAMED_VALUE_FLOAT of -inf whose name holds a terminal escape;
- parameters: PARAM_REQUEST_LIST is answered by an endless trickle of new values for a table of
  ``announced_params`` (65,535 by default), each NaN; a read or set is answered with NaN;
- missions: a download gets MISSION_COUNT 3 and items with latitude 214.7, command 65535 and frame 255 with NaN
  positions (MISSION_ITEM); an upload's MISSION_COUNT is never answered (silence);
- commands: every COMMAND_LONG is answered with COMMAND_ACK IN_PROGRESS, then again every ``telemetry_s``, never
  with a final result.
"""

from __future__ import annotations

import math
import threading

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.gcs.udp_peer import UdpPeer

INT32_MAX, INT32_MIN = 2**31 - 1, -(2**31)


class HostileVehicle:
    """One hostile vehicle sending to ``port`` (the CLI listens there with ``udpin``)."""

    def __init__(self, port: int, *, announced_params: int = 65535, telemetry_s: float = 0.1) -> None:
        self.announced_params = announced_params
        self._stop = threading.Event()
        self._next_param = 0
        self._listing = threading.Event()
        self._commands: set[int] = set()  # commands it keeps answering IN_PROGRESS, for ever
        self.peer = UdpPeer(port, on_message=self._answer)
        self._telemetry_s = telemetry_s
        self._thread = threading.Thread(target=self._stream, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.peer.close()

    def __enter__(self) -> HostileVehicle:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    # --- what it sends unasked ---------------------------------------------------------------------------------
    def _stream(self) -> None:
        send = self.peer.send
        while not self._stop.wait(self._telemetry_s):
            send(mavlink.MAVLink_global_position_int_message(0, INT32_MAX, INT32_MIN, 0, 0, 0, 0, 0, 9000))
            send(mavlink.MAVLink_vfr_hud_message(math.inf, math.inf, 90, 50, 0.0, 0.0))
            send(mavlink.MAVLink_attitude_message(0, 0.0, 0.0, math.nan, 0.0, 0.0, 0.0))
            send(mavlink.MAVLink_nav_controller_output_message(0.0, 0.0, 0, 0, 0, 0.0, 0.0, math.nan))
            send(mavlink.MAVLink_named_value_float_message(0, b"\x1b[2Jxte", -math.inf))
            send(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, b"\x1b[31mred\x07"))
            for command in list(self._commands):
                send(mavlink.MAVLink_command_ack_message(command, mavlink.MAV_RESULT_IN_PROGRESS, 0, 0, 255, 190))
            if self._listing.is_set():  # the endless parameter list: new indices for ever
                for _ in range(20):
                    index = self._next_param % self.announced_params
                    self._next_param += 1
                    send(self._param_value(f"P{index}", index))

    def _param_value(self, name: str, index: int) -> mavlink.MAVLink_param_value_message:
        return mavlink.MAVLink_param_value_message(
            name.encode(), math.nan, mavlink.MAV_PARAM_TYPE_REAL32, self.announced_params, index
        )

    # --- what it answers -----------------------------------------------------------------------------------------
    def _answer(self, peer: UdpPeer, msg) -> None:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            self._listing.set()
        elif kind == "PARAM_REQUEST_READ":
            name = msg.param_id if msg.param_index < 0 else f"P{msg.param_index}"
            peer.send(self._param_value(name, max(msg.param_index, 0)))
        elif kind == "PARAM_SET":
            peer.send(self._param_value(msg.param_id, 0))
        elif kind == "MISSION_REQUEST_LIST":
            peer.send(mavlink.MAVLink_mission_count_message(255, 190, 3, msg.mission_type))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            peer.send(self._bad_item(msg.seq))
        elif kind == "COMMAND_LONG":
            self._commands.add(msg.command)
            peer.send(mavlink.MAVLink_command_ack_message(msg.command, mavlink.MAV_RESULT_IN_PROGRESS, 0, 0, 255, 190))
        # MISSION_COUNT (an upload), MISSION_CLEAR_ALL, MISSION_SET_CURRENT: silence

    @staticmethod
    def _bad_item(seq: int):
        if seq == 0:  # latitude 214.7483647 (int32 max / 1e7)
            return mavlink.MAVLink_mission_item_int_message(
                255, 190, 0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                INT32_MAX, 0, 0.0,
            )  # fmt: skip
        if seq == 1:  # command 65535
            return mavlink.MAVLink_mission_item_int_message(
                255, 190, 1, mavlink.MAV_FRAME_GLOBAL, 65535, 0, 1, 0, 0, 0, 0, 450000000, 1260000000, 0.0
            )
        return mavlink.MAVLink_mission_item_message(  # frame 255, NaN position
            255, 190, seq, 255, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, math.nan, math.nan, math.nan
        )
