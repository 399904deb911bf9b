"""The simulated flight controller's MAVLink commands (COMMAND_LONG and COMMAND_INT), one handler per MAV_CMD.

Each handler takes the request in one shape (``IncomingCommand``) and where the answer goes (``Reply``) and returns
an ``Outcome``: the MAV_RESULT and, if refused, why (the flight controller sends it as STATUSTEXT, then the
COMMAND_ACK). Arming runs the pre-arm checks (unless ARMING_CHECK=0 or forced with param2 = FORCE_ARM_MAGIC) and
names the first that fails in Rover's ``PreArm:`` words. The handlers drive the vehicle through ``CommandTarget``
(what ``sim.flight_controller.FlightController`` offers them).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim import telemetry
from sim.geofence import Geofence
from sim.manual_input import RcOverride
from sim.mission_server import MissionServer, MissionStore
from sim.modes import ARMABLE_MODES, Mode
from sim.navigator import Navigator
from sim.params import ParamStore
from sim.sensors import Measurement
from sim.statustext import Send, Severity
from usvcore.geo import check_lat_lon
from usvcore.mission import GLOBAL_FRAMES, command_name

M = mavlink
FORCE_ARM_MAGIC = 21196  # param2 of COMPONENT_ARM_DISARM that skips checks (ArduPilot)


@dataclass(frozen=True)
class Reply:
    """Where an answer goes: the link a request came in on and the requester's ids."""

    link: int
    system: int
    component: int

    @classmethod
    def to(cls, link: int, msg: mavlink.MAVLink_message) -> Reply:
        return cls(link, msg.get_srcSystem(), msg.get_srcComponent())


@dataclass(frozen=True)
class IncomingCommand:
    """COMMAND_LONG and COMMAND_INT in one shape; ``x``/``y`` are degrees for COMMAND_INT's 1e7 integers."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None  # None: came as COMMAND_LONG

    @classmethod
    def from_message(cls, msg: mavlink.MAVLink_message) -> IncomingCommand:
        p = (msg.param1, msg.param2, msg.param3, msg.param4)
        if msg.get_type() == "COMMAND_INT":
            scale = 1e-7 if msg.frame in GLOBAL_FRAMES else 1.0  # terrain frames 10 / 11 too
            return cls(msg.command, (*p, msg.x * scale, msg.y * scale, msg.z), msg.frame)
        return cls(msg.command, (*p, msg.param5, msg.param6, msg.param7), None)


@dataclass(frozen=True)
class Outcome:
    """A command's result and, if refused, why (sent as STATUSTEXT)."""

    result: int
    reason: str = ""


ACCEPTED = Outcome(M.MAV_RESULT_ACCEPTED)


class CommandTarget(Protocol):
    """What the handlers read and drive: the flight controller."""

    armed: bool
    mode: Mode
    failsafe_active: bool
    measurement: Measurement
    rc: RcOverride
    params: ParamStore
    navigator: Navigator
    mission: MissionServer
    mission_store: MissionStore
    geofence: Geofence
    fence_enabled: bool
    schedules: list[telemetry.StreamSchedule]
    system_id: int

    def statustext(self, severity: Severity, text: str, link: int | None = None) -> None: ...
    def set_mode(self, mode: Mode, reason: str = "") -> Outcome: ...
    def mode_request(self, base_mode: float, custom_mode: float) -> Outcome: ...
    def enter_mode(self, mode: Mode) -> None: ...
    def mission_current_set(self, seq: int) -> None: ...
    def announce_home(self) -> None: ...
    def snapshot(self) -> telemetry.Snapshot: ...


class CommandHandlers:
    """``handle(request, reply)``: the command's Outcome; answers a command asks for go out through ``send``."""

    def __init__(self, fc: CommandTarget, send: Send) -> None:
        self._fc = fc
        self._send = send
        self._handlers: dict[int, Callable[[IncomingCommand, Reply], Outcome]] = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            M.MAV_CMD_DO_SET_MODE: self._set_mode,
            M.MAV_CMD_MISSION_START: self._mission_start,
            M.MAV_CMD_DO_CHANGE_SPEED: self._change_speed,
            M.MAV_CMD_DO_SET_HOME: self._set_home,
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: self._rtl,
            M.MAV_CMD_DO_SET_MISSION_CURRENT: self._set_mission_current,
            M.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_message_interval,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: self._get_message_interval,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._request_capabilities,
            M.MAV_CMD_DO_FENCE_ENABLE: self._fence_enable,
        }

    def handle(self, request: IncomingCommand, reply: Reply) -> Outcome:
        """UNSUPPORTED for a command we do not know; DENIED naming the command for bad arguments from the wire."""
        handler = self._handlers.get(request.command)
        if handler is None:
            return Outcome(M.MAV_RESULT_UNSUPPORTED)
        try:
            return handler(request, reply)
        except (ValueError, OverflowError) as exc:  # bad arguments from the wire (NaN, inf, out of range)
            return Outcome(M.MAV_RESULT_DENIED, f"{command_name(request.command)} refused: {exc}")

    def _arm_disarm(self, req: IncomingCommand, reply: Reply) -> Outcome:
        fc = self._fc
        arm = req.params[0]
        forced = int(req.params[1]) == FORCE_ARM_MAGIC
        if arm == 0:
            if fc.armed:
                fc.armed = False
                fc.statustext(Severity.INFO, "Disarming motors" + (" (forced)" if forced else ""))
            return ACCEPTED
        if arm != 1:
            return Outcome(M.MAV_RESULT_DENIED, f"Arm refused: param1 {arm:g} is neither 1 (arm) nor 0 (disarm)")
        if fc.armed:
            return ACCEPTED
        if not forced and fc.params.get_int("ARMING_CHECK"):
            failure = self.prearm_failure()
            if failure:
                return Outcome(M.MAV_RESULT_FAILED, f"PreArm: {failure}")
        fc.armed = True
        fc.enter_mode(fc.mode)  # start the mode afresh (AUTO from the current item, etc.)
        fc.statustext(Severity.INFO, "Arming motors" + (" (forced)" if forced else ""))
        return ACCEPTED

    def prearm_failure(self) -> str:
        """The first failing pre-arm check's text (Rover's wording where Rover has the check), or ""."""
        fc = self._fc
        m = fc.measurement
        checks = (
            (fc.mode not in ARMABLE_MODES, "Mode not armable"),  # Rover: RTL and SmartRTL refuse arming
            (not all(map(math.isfinite, (m.lat_deg, m.lon_deg, m.heading_rad))), "Need Position Estimate"),
            (fc.mode is Mode.MANUAL and abs(fc.rc.throttle) > 0.05, "Throttle not neutral"),
            (fc.failsafe_active, "GCS failsafe active"),
            (fc.mission.upload_in_progress, "Mission upload in progress"),
            (fc.fence_enabled
             and fc.geofence.outside(fc.mission_store, (m.lat_deg, m.lon_deg)) is not None,
             "vehicle outside fence"),  # fmt: skip
        )
        return next((text for failed, text in checks if failed), "")

    def _fence_enable(self, req: IncomingCommand, reply: Reply) -> Outcome:
        """MAV_CMD_DO_FENCE_ENABLE as Rover's ``handle_command_do_fence_enable``: 0 disables (and clears a breach),
        1 enables, FAILED when no fence is stored (Rover's "none present": the simulator has no circle round home),
        2 (disable the floor, which a boat has not) is accepted and changes nothing. FENCE_ENABLE is not changed."""
        fc = self._fc
        action = req.params[0]
        if action == 0:
            fc.fence_enabled = False
            return ACCEPTED
        if action == 1:
            if not fc.geofence.present(fc.mission_store):
                return Outcome(M.MAV_RESULT_FAILED, "Fence enable failed: no fence uploaded")
            fc.fence_enabled = True
            return ACCEPTED
        if action == 2:
            return ACCEPTED
        return Outcome(M.MAV_RESULT_FAILED, f"Fence enable failed: param1 {action:g} is not 0 (disable), 1 (enable) "
                       "or 2 (disable floor)")  # fmt: skip

    def _set_mode(self, req: IncomingCommand, reply: Reply) -> Outcome:
        return self._fc.mode_request(req.params[0], req.params[1])

    def _mission_start(self, req: IncomingCommand, reply: Reply) -> Outcome:
        fc = self._fc
        first = int(req.params[0])
        count = len(fc.mission_store.mission)
        if count <= 1:
            return Outcome(M.MAV_RESULT_FAILED, "Mission start failed: no mission loaded")
        if req.params[1] and int(req.params[1]) < count - 1:  # ArduPilot ignores the last-item bound too
            fc.statustext(Severity.INFO, f"Mission start: last item {int(req.params[1])} ignored, flying to the end")
        if first > 0:
            if first >= count:
                return Outcome(M.MAV_RESULT_DENIED, f"Mission start: first item {first} is not in 1..{count - 1}")
            fc.mission.set_current(first)
        if fc.mode is Mode.AUTO:  # already flying it: restart from the (new) current item
            fc.enter_mode(Mode.AUTO)
            return ACCEPTED
        return fc.set_mode(Mode.AUTO)

    def _change_speed(self, req: IncomingCommand, reply: Reply) -> Outcome:
        speed = req.params[1]
        if speed == -1 or math.isnan(speed):
            return ACCEPTED  # -1: no change (MAVLink spec)
        if not (math.isfinite(speed) and 0 <= speed <= 20):
            return Outcome(M.MAV_RESULT_DENIED, f"Change speed refused: {speed:g} m/s is not in 0..20")
        self._fc.navigator.set_speed(speed)
        return ACCEPTED

    def _set_home(self, req: IncomingCommand, reply: Reply) -> Outcome:
        fc = self._fc
        if req.params[0] == 1:
            lat, lon = fc.measurement.lat_deg, fc.measurement.lon_deg
        else:
            lat, lon = req.params[4], req.params[5]
            try:
                check_lat_lon(lat, lon)
            except ValueError as exc:
                return Outcome(M.MAV_RESULT_DENIED, f"Set home refused: {exc}")
            if lat == 0 and lon == 0:
                return Outcome(M.MAV_RESULT_DENIED, "Set home refused: 0,0 is not a home")
        fc.navigator.home = (lat, lon)
        fc.announce_home()
        fc.statustext(Severity.INFO, f"Home set to {lat:.7f}, {lon:.7f}")
        return ACCEPTED

    def _rtl(self, req: IncomingCommand, reply: Reply) -> Outcome:
        return self._fc.set_mode(Mode.RTL)

    def _set_mission_current(self, req: IncomingCommand, reply: Reply) -> Outcome:
        fc = self._fc
        seq = int(req.params[0])
        count = len(fc.mission_store.mission)
        if not 0 <= seq < max(count, 1):
            return Outcome(M.MAV_RESULT_DENIED, f"Set mission current: item {seq} is not in 0..{count - 1}")
        fc.mission.set_current(seq)
        fc.mission_current_set(seq)
        return ACCEPTED

    def _one_message(self, msg_id: int) -> mavlink.MAVLink_message | None:
        """The message REQUEST_MESSAGE asks for, or None if we cannot produce it."""
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return telemetry.autopilot_version(self._fc.system_id)
        builder = telemetry.BUILDERS.get(msg_id)
        return builder(self._fc.snapshot()) if builder else None

    def _request_message(self, req: IncomingCommand, reply: Reply) -> Outcome:
        msg_id = int(req.params[0])
        if msg_id == M.MAVLINK_MSG_ID_FENCE_STATUS and not self._fc.fence_enabled:
            return ACCEPTED  # Rover accepts and sends nothing: FENCE_STATUS exists only while the fence is enabled
        msg = self._one_message(msg_id)
        if msg is None:
            return Outcome(M.MAV_RESULT_UNSUPPORTED)
        self._send(reply.link, msg)
        return ACCEPTED

    def _request_capabilities(self, req: IncomingCommand, reply: Reply) -> Outcome:
        if req.params[0] != 1:
            return ACCEPTED
        self._send(reply.link, telemetry.autopilot_version(self._fc.system_id))
        return ACCEPTED

    def _set_message_interval(self, req: IncomingCommand, reply: Reply) -> Outcome:
        msg_id, interval_us = int(req.params[0]), req.params[1]
        if msg_id not in telemetry.STREAMABLE:
            return Outcome(M.MAV_RESULT_UNSUPPORTED)
        if not math.isfinite(interval_us) or (interval_us < 0 and interval_us != -1):
            return Outcome(M.MAV_RESULT_DENIED, f"Message interval {interval_us:g} us is not >= 0 or -1")
        self._fc.schedules[reply.link].set_interval(msg_id, interval_us)
        return ACCEPTED

    def _get_message_interval(self, req: IncomingCommand, reply: Reply) -> Outcome:
        msg_id = int(req.params[0])
        if msg_id not in telemetry.STREAMABLE:
            return Outcome(M.MAV_RESULT_UNSUPPORTED)
        interval = self._fc.schedules[reply.link].interval_s(msg_id)
        self._send(
            reply.link, M.MAVLink_message_interval_message(msg_id, -1 if interval is None else int(interval * 1e6))
        )
        return ACCEPTED


__all__ = ["ACCEPTED", "FORCE_ARM_MAGIC", "CommandHandlers", "IncomingCommand", "CommandTarget", "Outcome", "Reply"]
