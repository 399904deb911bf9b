"""The companion's MAVLink side, on ``gcs``: one ``Connection`` as component 191 of the flight controller's system,
mission download (``MissionClient``), commands with ACK (``CommandSender``, ``Commands``), parameters
(``ParamClient``); plus the checks of telemetry fields where they enter (wire units -> SI, refused with the field
named).

The companion's identity (the MAVLink contract): system id = the flight controller's, component 191
(MAV_COMP_ID_ONBOARD_COMPUTER), HEARTBEAT type ONBOARD_CONTROLLER, autopilot INVALID, 1 Hz, ``system_status``
ACTIVE while engaged and STANDBY otherwise, ``custom_mode`` 1 (steering) or 2 (yaw-rate).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.ekf_health import EkfStatus, EkfStatusError, ekf_status
from autopilot.gnss_quality import GnssReport, GnssReportError, gnss_report
from gcs.commands import Commands, CommandSender, CommandTimeouts
from gcs.connection import Connection, Message
from gcs.errors import GcsError
from gcs.mission_transfer import MissionClient
from gcs.params import ParamClient
from usvcore.companion_contract import COMPONENT_ID, STATUSTEXT_PREFIX
from usvcore.mission import MissionItem
from usvcore.text_chunks import TextChunker

FC_COMPONENT = mavlink.MAV_COMP_ID_AUTOPILOT1
#: a yaw rate beyond this (rad/s, ~570 deg/s) is not a boat's: the ATTITUDE is refused
MAX_YAW_RATE_RAD_S = 10.0
#: a speed over ground beyond this (m/s) is not a boat's
MAX_SPEED_M_S = 50.0


class TelemetryError(ValueError):
    """A telemetry message whose fields cannot be a boat's (NaN, out of range); the message names the field."""


def position_fields(msg: Message) -> tuple[float, float, float, float]:
    """GLOBAL_POSITION_INT -> (lat_deg, lon_deg, velocity north m/s, velocity east m/s), checked."""
    lat, lon = msg.lat / 1e7, msg.lon / 1e7
    if not -90.0 <= lat <= 90.0:
        raise TelemetryError(f"GLOBAL_POSITION_INT.lat {msg.lat} is not a latitude (1e7 deg in [-90, 90])")
    if not -180.0 <= lon <= 180.0:
        raise TelemetryError(f"GLOBAL_POSITION_INT.lon {msg.lon} is not a longitude (1e7 deg in [-180, 180])")
    if lat == 0.0 and lon == 0.0:
        raise TelemetryError("GLOBAL_POSITION_INT is at 0, 0: no position fix")
    vn, ve = msg.vx / 100.0, msg.vy / 100.0
    if math.hypot(vn, ve) > MAX_SPEED_M_S:
        raise TelemetryError(f"GLOBAL_POSITION_INT.vx/vy {msg.vx}, {msg.vy} cm/s is faster than {MAX_SPEED_M_S:g} m/s")
    return lat, lon, vn, ve


def attitude_fields(msg: Message) -> tuple[float, float]:
    """ATTITUDE -> (heading rad, yaw rate rad/s), checked (finite, a heading within one turn, a boat's yaw rate)."""
    yaw, rate = msg.yaw, msg.yawspeed
    if not (math.isfinite(yaw) and abs(yaw) <= 2.0 * math.pi):
        raise TelemetryError(f"ATTITUDE.yaw {yaw!r} is not a heading in radians")
    if not (math.isfinite(rate) and abs(rate) <= MAX_YAW_RATE_RAD_S):
        raise TelemetryError(f"ATTITUDE.yawspeed {rate!r} rad/s is not a boat's yaw rate "
                             f"(|r| <= {MAX_YAW_RATE_RAD_S:g})")  # fmt: skip
    return math.remainder(yaw, 2.0 * math.pi), rate


def gnss_fields(msg: Message) -> GnssReport:
    """GPS_RAW_INT / GPS2_RAW -> the receiver's fix type and accuracies, checked (``autopilot.gnss_quality``)."""
    kind = msg.get_type()
    try:
        return gnss_report(msg.time_usec, msg.fix_type, getattr(msg, "h_acc", 0), getattr(msg, "vel_acc", 0),
                           getattr(msg, "hdg_acc", 0), source=kind)  # fmt: skip
    except GnssReportError as exc:
        raise TelemetryError(str(exc)) from None


def ekf_fields(msg: Message, time_s: float | None) -> EkfStatus:
    """EKF_STATUS_REPORT -> its flags and test ratios, checked (``autopilot.ekf_health``), stamped ``time_s``."""
    try:
        return ekf_status(msg.flags, msg.velocity_variance, msg.pos_horiz_variance, msg.pos_vert_variance,
                          msg.compass_variance, msg.terrain_alt_variance, time_s)  # fmt: skip
    except EkfStatusError as exc:
        raise TelemetryError(str(exc)) from None


class FcLink:
    """The companion's link to its flight controller.

    Parameters
    ----------
    url
        pymavlink connection string (``udpout:127.0.0.1:14551``, ``/dev/ttyAMA0,921600``...)
    system_id
        the flight controller's system id (ours too)
    heartbeat_status
        ``() -> (MAV_STATE, custom_mode)`` for every HEARTBEAT
    lost_after_s
        no flight-controller HEARTBEAT for this long: its link is LOST
    signing_key
        MAVLink 2 signing key: everything sent is signed, unsigned and replayed frames are dropped
    """

    def __init__(self, url: str, system_id: int, heartbeat_status: Callable[[], tuple[int, int]],
                 lost_after_s: float, *, signing_key: bytes | None = None) -> None:  # fmt: skip
        self.system_id = system_id
        self.conn = Connection(url, source_system=system_id, source_component=COMPONENT_ID,
                               heartbeat_type=mavlink.MAV_TYPE_ONBOARD_CONTROLLER, heartbeat_status=heartbeat_status,
                               lost_after_s=lost_after_s, signing_key=signing_key)  # fmt: skip
        timeouts = CommandTimeouts(ack_timeout_s=0.5, attempts=3, confirm_timeout_s=3.0)
        self.commands = Commands(self.conn, system_id, FC_COMPONENT, timeouts=timeouts)
        self.sender = CommandSender(self.conn, system_id, FC_COMPONENT, timeouts=timeouts)
        self.missions = MissionClient(self.conn, system_id, FC_COMPONENT)
        self.params = ParamClient(self.conn, system_id, FC_COMPONENT)
        self._chunker = TextChunker()

    # --- sending ----------------------------------------------------------------------------------------------
    def send(self, msg: Message, *, source_system: int | None = None) -> None:
        self.conn.send(msg, source_system=source_system)

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT from 191, prefixed "companion: ", in 50-character chunks sharing an id when longer."""
        if not text.startswith(STATUSTEXT_PREFIX):
            text = STATUSTEXT_PREFIX + text
        for text_id, seq, chunk in self._chunker.parts(text):
            self.conn.send(mavlink.MAVLink_statustext_message(severity, chunk, text_id, seq))

    def named_values(self, time_boot_ms: int, values: Sequence[tuple[str, float]]) -> None:
        for name, value in values:
            if math.isfinite(value):
                self.conn.send(mavlink.MAVLink_named_value_float_message(time_boot_ms & 0xFFFFFFFF, name.encode(),
                                                                         float(value)))  # fmt: skip

    def ack(self, command: int, result: int, to: Message) -> None:
        self.conn.send(mavlink.MAVLink_command_ack_message(command, result, 0, 0, to.get_srcSystem(),
                                                           to.get_srcComponent()))  # fmt: skip

    def set_current(self, seq: int) -> None:
        """MISSION_SET_CURRENT (no ACK; the flight controller answers with MISSION_CURRENT to every link)."""
        self.conn.send(mavlink.MAVLink_mission_set_current_message(self.system_id, FC_COMPONENT, seq))

    def item_reached(self, seq: int) -> None:
        self.conn.send(mavlink.MAVLink_mission_item_reached_message(seq))

    # --- blocking requests (never from the receive thread) -----------------------------------------------------
    def request_streams(self, intervals_s: dict[int, float]) -> list[str]:
        """MAV_CMD_SET_MESSAGE_INTERVAL per message id; returns what failed (message names and why)."""
        failed = []
        for msg_id, interval in intervals_s.items():
            try:
                self.sender.send(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval * 1e6)
            except GcsError as exc:  # refused or unanswered: reported, not fatal
                name = mavlink.mavlink_map[msg_id].msgname if msg_id in mavlink.mavlink_map else str(msg_id)
                failed.append(f"{name}: {exc}")
        return failed

    def download_mission(self) -> list[MissionItem]:
        return self.missions.download()

    def read_params(self, names: Sequence[str]) -> dict[str, float]:
        """The named parameters that the flight controller has (missing ones are left out)."""
        values = {}
        for name in names:
            try:
                values[name] = self.params.get(name)
            except GcsError:  # unknown or unanswered: the caller falls back to its defaults
                continue
        return values

    def set_mode(self, mode: str) -> None:
        self.commands.set_mode(mode)

    def close(self) -> None:
        self.conn.close()
