"""Telemetry of the simulated flight controller: message builders and per-link stream schedules.

Builders are pure: a ``Snapshot`` of the vehicle in, a pymavlink message out. Timestamps (``time_boot_ms``,
``time_usec``) are *simulated* time since boot.

Streams follow ArduPilot: messages are grouped as its ``SRn_*`` parameters group them (and as REQUEST_DATA_STREAM
ids name them); a group rate in Hz applies to every message of the group, and MAV_CMD_SET_MESSAGE_INTERVAL
overrides one message. Rates are in simulated time (a 4 Hz stream at speed-up 10 is 40 messages per wall second).

Two wall-clock caps keep a high speed-up from flooding a 2-core CI box without starving a controller:

- group streams (SRn_ parameters, REQUEST_DATA_STREAM), which every ground station gets whether it reads them or
  not, are sent at most ``max_wall_hz`` (default 50) times per wall second each: at speed-up 20 a 4 Hz group is
  80 Hz wall, capped to 50 Hz wall = 2.5 Hz simulated;
- a message a peer asked for by MAV_CMD_SET_MESSAGE_INTERVAL keeps its simulated rate up to
  ``max_requested_wall_hz`` (default 1000) per wall second. A companion that runs its controller on fresh
  ATTITUDE / GLOBAL_POSITION_INT every 0.08 s of simulated time asks for 12.5 Hz and gets 12.5 Hz simulated up to
  speed-up 80 (250 wall Hz per stream at speed-up 20); only the link that asked pays for it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim import ekf_status
from sim.cli_defaults import DEFAULT_MAX_REQUESTED_WALL_HZ, DEFAULT_MAX_WALL_HZ
from sim.geofence import FenceStatus
from sim.modes import Mode
from usvcore.companion_contract import PWM_TRIM, stick_to_pwm

M = mavlink

#: ArduPilot Rover's stream groups (GCS_Mavlink.cpp), restricted to the messages we produce
STREAM_GROUP_MESSAGES: dict[str, tuple[int, ...]] = {
    "RAW_SENS": (),
    "EXT_STAT": (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_MISSION_CURRENT, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                 M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT, M.MAVLINK_MSG_ID_FENCE_STATUS),  # FENCE_STATUS while enabled
    "RC_CHAN": (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, M.MAVLINK_MSG_ID_RC_CHANNELS),
    "RAW_CTRL": (),
    "POSITION": (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    "EXTRA1": (M.MAVLINK_MSG_ID_ATTITUDE,),
    "EXTRA2": (M.MAVLINK_MSG_ID_VFR_HUD,),
    "EXTRA3": (M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_EKF_STATUS_REPORT),
}  # fmt: skip
#: MAV_DATA_STREAM id -> groups (ALL = every group)
DATA_STREAM_GROUPS: dict[int, tuple[str, ...]] = {
    M.MAV_DATA_STREAM_ALL: tuple(STREAM_GROUP_MESSAGES),
    M.MAV_DATA_STREAM_RAW_SENSORS: ("RAW_SENS",),
    M.MAV_DATA_STREAM_EXTENDED_STATUS: ("EXT_STAT",),
    M.MAV_DATA_STREAM_RC_CHANNELS: ("RC_CHAN",),
    M.MAV_DATA_STREAM_RAW_CONTROLLER: ("RAW_CTRL",),
    M.MAV_DATA_STREAM_POSITION: ("POSITION",),
    M.MAV_DATA_STREAM_EXTRA1: ("EXTRA1",),
    M.MAV_DATA_STREAM_EXTRA2: ("EXTRA2",),
    M.MAV_DATA_STREAM_EXTRA3: ("EXTRA3",),
}
GROUP_OF = {msg_id: group for group, ids in STREAM_GROUP_MESSAGES.items() for msg_id in ids}
HEARTBEAT_INTERVAL_S = 1.0

#: MAV_PROTOCOL_CAPABILITY bits we support (MAVSDK needs MISSION_INT, or every mission transfer fails)
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
USB_VENDOR_ID, USB_PRODUCT_ID_BASE = 0x1209, 0x5BF0  # pid.codes test ids: no real board claims them
FIRMWARE_VERSION = (4 << 24) | (5 << 16) | (0 << 8) | 255  # "4.5.0 official", the Rover generation we mimic


@dataclass(frozen=True)
class Snapshot:
    """What telemetry needs to know about the vehicle at one instant (SI units, radians)."""

    time_s: float  # simulated time since boot
    unix_time_s: float  # wall-clock epoch of boot + simulated time
    lat_deg: float
    lon_deg: float
    alt_m: float
    north_m: float
    east_m: float
    heading_rad: float
    yaw_rate_rad_s: float
    ground_speed_m_s: float
    course_rad: float
    rudder_norm: float  # commanded steering, -1..1
    throttle: float  # commanded throttle, -1..1
    mode: Mode
    armed: bool
    failsafe: bool
    mission_seq: int
    mission_count: int
    xtrack_error_m: float = 0.0  # ArduPilot's sign: + = left of the track
    nav_bearing_rad: float = 0.0
    target_bearing_rad: float = 0.0
    wp_dist_m: float = 0.0
    rc_channels: tuple[int, ...] = ()
    home_lat_deg: float = 0.0
    home_lon_deg: float = 0.0
    home_north_m: float = 0.0
    home_east_m: float = 0.0
    # the receiver's grade as GPS_RAW_INT reports it (sim.sensors): fix type, accuracies (0 = unknown)
    gps_fix_type: int = M.GPS_FIX_TYPE_3D_FIX
    gps_h_acc_mm: int = 0
    gps_vel_acc_mm_s: int = 0
    gps_hdg_acc_deg_e5: int = 0
    # the last fix's horizontal innovations (sim.sensors), for EKF_STATUS_REPORT's test ratios (sim.ekf_status)
    gps_position_innovation_m: float = 0.0
    gps_velocity_innovation_m_s: float = 0.0
    fence: FenceStatus = FenceStatus()  # sim.geofence: SYS_STATUS's GEOFENCE bits and FENCE_STATUS


def _ms(t: float) -> int:
    """Simulated seconds as a uint32 millisecond stamp, rounded: 0.22 s of 0.02 s steps is 0.21999..., not 219 ms."""
    return round(t * 1000.0) & 0xFFFFFFFF


def _us(t: float) -> int:
    return round(t * 1e6)


def _deg100(angle_rad: float) -> int:
    return int(round(math.degrees(angle_rad) % 360.0 * 100.0)) % 36000


def heartbeat(s: Snapshot) -> mavlink.MAVLink_heartbeat_message:
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if s.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    if s.mode is Mode.MANUAL:
        base |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    elif s.mode in (Mode.AUTO, Mode.RTL):
        base |= M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
    elif s.mode in (Mode.GUIDED, Mode.LOITER, Mode.HOLD):
        base |= M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    state = M.MAV_STATE_CRITICAL if s.failsafe else M.MAV_STATE_ACTIVE if s.armed else M.MAV_STATE_STANDBY
    return M.MAVLink_heartbeat_message(
        M.MAV_TYPE_SURFACE_BOAT, M.MAV_AUTOPILOT_ARDUPILOTMEGA, base, int(s.mode), state, 3
    )


_SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_GPS
            | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_SENSOR_BATTERY)  # fmt: skip


# a healthy boat's constant readings (the simulator has no battery model; the GPS quality comes from sim.sensors)
LOAD_PERMILLE = 150  # SYS_STATUS.load, 0.1 %
BATTERY_MV = 12600  # a full 3S pack
BATTERY_REMAINING_PCT = 90
CURRENT_AT_FULL_THROTTLE_CA = 500  # 5 A at full throttle, in 10 mA units
GPS_HDOP_X100, GPS_VDOP_X100, GPS_SATELLITES = 80, 120, 14
BATTERY_TEMPERATURE_CDEG = 2500
UINT16_UNUSED = 0xFFFF
WALL_BURST = 4.0  # sends a stream may save up under its wall cap (see StreamSchedule)
DUE_SLACK_S = 1e-6  # simulated time is a float sum of control steps; a due time on a step must not slip a step


def _current_ca(s: Snapshot) -> int:
    return int(abs(s.throttle) * CURRENT_AT_FULL_THROTTLE_CA)


def sys_status(s: Snapshot) -> mavlink.MAVLink_sys_status_message:
    """The sensors, and the geofence's bits as Rover sets them (``AC_Fence::sys_status_*``): present when a fence is
    stored, enabled when it is on with an action, healthy unless breached."""
    fence = M.MAV_SYS_STATUS_GEOFENCE
    present = _SENSORS | (fence if s.fence.present else 0)
    enabled = _SENSORS | (fence if s.fence.enforcing else 0)
    health = _SENSORS | (0 if s.fence.present and s.fence.breached else fence)
    return M.MAVLink_sys_status_message(
        present, enabled, health, LOAD_PERMILLE, BATTERY_MV, _current_ca(s), BATTERY_REMAINING_PCT,
        0, 0, 0, 0, 0, 0,
    )  # fmt: skip


#: Rover stops counting breaches here (``AC_Fence::record_breach``)
MAX_BREACH_COUNT = 65500


def fence_status(s: Snapshot) -> mavlink.MAVLink_fence_status_message:
    """FENCE_STATUS as Rover sends it (``GCS_MAVLINK::send_fence_status``): the breach in force (type BOUNDARY for a
    polygon or circle, NONE when inside), breaches so far, the latest's time in ms since boot."""
    f = s.fence
    kind = M.FENCE_BREACH_BOUNDARY if f.breached else M.FENCE_BREACH_NONE
    return M.MAVLink_fence_status_message(int(f.breached), min(f.breach_count, MAX_BREACH_COUNT), kind,
                                          _ms(f.breach_time_s), M.FENCE_MITIGATE_UNKNOWN)  # fmt: skip


def gps_raw_int(s: Snapshot) -> mavlink.MAVLink_gps_raw_int_message:
    """The fix and its accuracies as ArduPilot's AP_GPS sends them (h_acc mm, vel_acc mm/s, hdg_acc degE5; the
    simulator has no altitude error, so v_acc is 0 = unknown)."""
    return M.MAVLink_gps_raw_int_message(
        _us(s.time_s), s.gps_fix_type, int(round(s.lat_deg * 1e7)), int(round(s.lon_deg * 1e7)),
        int(s.alt_m * 1000), GPS_HDOP_X100, GPS_VDOP_X100, int(round(s.ground_speed_m_s * 100)),
        _deg100(s.course_rad), GPS_SATELLITES, int(s.alt_m * 1000), s.gps_h_acc_mm, 0, s.gps_vel_acc_mm_s,
        s.gps_hdg_acc_deg_e5,
    )  # fmt: skip


def ekf_status_report(s: Snapshot) -> mavlink.MAVLink_ekf_status_report_message:
    """As Rover's EKF3 sends it in the EXTRA3 stream: flags and normalised test ratios (``sim.ekf_status``)."""
    return ekf_status.ekf_status_report(s.gps_fix_type, s.gps_h_acc_mm, s.gps_vel_acc_mm_s,
                                        s.gps_position_innovation_m, s.gps_velocity_innovation_m_s)  # fmt: skip


def _vel_ne(s: Snapshot) -> tuple[float, float]:
    return s.ground_speed_m_s * math.cos(s.course_rad), s.ground_speed_m_s * math.sin(s.course_rad)


def global_position_int(s: Snapshot) -> mavlink.MAVLink_global_position_int_message:
    vn, ve = _vel_ne(s)
    return M.MAVLink_global_position_int_message(
        _ms(s.time_s), int(round(s.lat_deg * 1e7)), int(round(s.lon_deg * 1e7)), int(s.alt_m * 1000), 0,
        int(round(vn * 100)), int(round(ve * 100)), 0, _deg100(s.heading_rad),
    )  # fmt: skip


def local_position_ned(s: Snapshot) -> mavlink.MAVLink_local_position_ned_message:
    vn, ve = _vel_ne(s)
    return M.MAVLink_local_position_ned_message(_ms(s.time_s), s.north_m, s.east_m, 0.0, vn, ve, 0.0)


def attitude(s: Snapshot) -> mavlink.MAVLink_attitude_message:
    yaw = math.atan2(math.sin(s.heading_rad), math.cos(s.heading_rad))
    return M.MAVLink_attitude_message(_ms(s.time_s), 0.0, 0.0, yaw, 0.0, 0.0, s.yaw_rate_rad_s)


def vfr_hud(s: Snapshot) -> mavlink.MAVLink_vfr_hud_message:
    heading_deg = int(math.degrees(s.heading_rad) % 360.0) % 360
    return M.MAVLink_vfr_hud_message(
        s.ground_speed_m_s, s.ground_speed_m_s, heading_deg, int(round(abs(s.throttle) * 100)), s.alt_m, 0.0
    )


def servo_output_raw(s: Snapshot) -> mavlink.MAVLink_servo_output_raw_message:
    """Steering on servo1, throttle on servo3 (Rover's default SERVOn_FUNCTION 26 and 70); disarmed = trim."""
    steer = stick_to_pwm(s.rudder_norm) if s.armed else PWM_TRIM
    throttle = stick_to_pwm(s.throttle) if s.armed else PWM_TRIM
    return M.MAVLink_servo_output_raw_message(_us(s.time_s) & 0xFFFFFFFF, 0, steer, 0, throttle, 0, 0, 0, 0, 0)


def rc_channels(s: Snapshot) -> mavlink.MAVLink_rc_channels_message:
    chans = list(s.rc_channels[:18]) + [0] * (18 - len(s.rc_channels[:18]))
    return M.MAVLink_rc_channels_message(_ms(s.time_s), len(s.rc_channels), *chans, 255)


def mission_current(s: Snapshot) -> mavlink.MAVLink_mission_current_message:
    return M.MAVLink_mission_current_message(s.mission_seq, s.mission_count)


def nav_controller_output(s: Snapshot) -> mavlink.MAVLink_nav_controller_output_message:
    return M.MAVLink_nav_controller_output_message(
        0.0, 0.0, int(round(math.degrees(s.nav_bearing_rad))), int(round(math.degrees(s.target_bearing_rad))),
        min(65535, int(round(max(0.0, s.wp_dist_m)))), 0.0, 0.0, s.xtrack_error_m,
    )  # fmt: skip


def system_time(s: Snapshot) -> mavlink.MAVLink_system_time_message:
    return M.MAVLink_system_time_message(int(s.unix_time_s * 1e6), _ms(s.time_s))


def battery_status(s: Snapshot) -> mavlink.MAVLink_battery_status_message:
    cells = [BATTERY_MV // 3] * 3 + [UINT16_UNUSED] * 7  # three cells; the rest "not present"
    return M.MAVLink_battery_status_message(
        0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, BATTERY_TEMPERATURE_CDEG, cells, _current_ca(s),
        -1, -1, BATTERY_REMAINING_PCT,
    )  # fmt: skip


def home_position(s: Snapshot) -> mavlink.MAVLink_home_position_message:
    """Home; x/y are its place in the local frame (the origin is the start-up home)."""
    return M.MAVLink_home_position_message(
        int(round(s.home_lat_deg * 1e7)), int(round(s.home_lon_deg * 1e7)), int(s.alt_m * 1000),
        s.home_north_m, s.home_east_m, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, _us(s.time_s),
    )  # fmt: skip


@dataclass(frozen=True)
class Truth:
    """What only a simulator knows, for checking a disturbance observer and measuring a track under sensor noise:
    the paper's d(t), the current, and the boat's true position (North-East metres from home)."""

    time_s: float
    yaw_disturbance_rad_s2: float
    current_north_m_s: float
    current_east_m_s: float
    north_m: float = 0.0
    east_m: float = 0.0


@dataclass
class Periodic:
    """One extra stream: due every ``interval_s`` simulated seconds, at most every ``min_wall_gap_s`` of wall."""

    interval_s: float
    min_wall_gap_s: float
    _next_s: float | None = None
    _last_wall_s: float | None = None

    def due(self, now_s: float, wall_s: float) -> bool:
        now_s += DUE_SLACK_S
        if self._next_s is not None and now_s < self._next_s:
            return False
        if self._last_wall_s is not None and wall_s - self._last_wall_s < self.min_wall_gap_s:
            return False
        last_due = self._next_s
        late = last_due is None or now_s - last_due > self.interval_s
        self._next_s = now_s + self.interval_s if late or last_due is None else last_due + self.interval_s
        self._last_wall_s = wall_s
        return True


#: NAMED_VALUE_FLOAT names of the truth stream (``python -m sim --truth-hz``), at most 10 characters
TRUTH_NAMES = ("SIM_D", "SIM_CUR_N", "SIM_CUR_E", "SIM_N", "SIM_E")


def truth_values(t: Truth) -> list[mavlink.MAVLink_named_value_float_message]:
    values = (t.yaw_disturbance_rad_s2, t.current_north_m_s, t.current_east_m_s, t.north_m, t.east_m)
    return [M.MAVLink_named_value_float_message(_ms(t.time_s), name.encode(), value)
            for name, value in zip(TRUTH_NAMES, values, strict=True)]  # fmt: skip


def autopilot_version(system_id: int) -> mavlink.MAVLink_autopilot_version_message:
    return M.MAVLink_autopilot_version_message(
        CAPABILITIES,
        FIRMWARE_VERSION,
        0,
        0,
        0,
        b"\0" * 8,
        b"\0" * 8,
        b"\0" * 8,
        USB_VENDOR_ID,
        USB_PRODUCT_ID_BASE + system_id,
        0,
    )


BUILDERS: dict[int, Callable[[Snapshot], mavlink.MAVLink_message]] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    M.MAVLINK_MSG_ID_ATTITUDE: attitude,
    M.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: servo_output_raw,
    M.MAVLINK_MSG_ID_RC_CHANNELS: rc_channels,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: mission_current,
    M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: nav_controller_output,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: ekf_status_report,
    M.MAVLINK_MSG_ID_FENCE_STATUS: fence_status,  # sent only while the fence is enabled (FlightController)
    M.MAVLINK_MSG_ID_HOME_POSITION: home_position,  # in no group: sent on change, on request, or by interval
}
STREAMABLE = frozenset(BUILDERS)


@dataclass
class StreamSchedule:
    """Which messages one link gets and when (simulated seconds), capped in wall time.

    ``group_hz`` are the link's SRn_ rates; ``overrides`` hold SET_MESSAGE_INTERVAL intervals in seconds
    (``None`` = disabled). HEARTBEAT is always on at 1 Hz unless overridden.

    The wall cap is a token bucket per message: it earns ``max_wall_hz`` sends per wall second
    (``max_requested_wall_hz`` for a message with a SET_MESSAGE_INTERVAL interval), holds at most
    ``WALL_BURST`` of them, and a message due in simulated time waits for a token. A bucket, not a minimum gap,
    because the loop steps the boat in bursts (several control steps in one turn, at one wall instant): with a gap
    the second sample of a burst would be held a step and every stream at 20x would jitter by a step. The caps use
    the wall clock itself, not the requested speed-up, so they stay right when the simulator cannot keep up.
    """

    max_wall_hz: float = DEFAULT_MAX_WALL_HZ
    max_requested_wall_hz: float = DEFAULT_MAX_REQUESTED_WALL_HZ
    group_hz: dict[str, float] = field(default_factory=dict)
    overrides: dict[int, float | None] = field(default_factory=dict)
    _next_due: dict[int, float] = field(default_factory=dict)
    _tokens: dict[int, tuple[float, float]] = field(default_factory=dict)  # msg id -> (tokens, wall s) at last send
    # cheap early-outs for ``due`` (the loop asks 50 times per simulated second): nothing can be due before
    # ``_earliest_sim`` (simulated) nor before ``_earliest_wall`` (wall); reset to -inf on every change
    _earliest_sim: float = -math.inf
    _earliest_wall: float = -math.inf

    def interval_s(self, msg_id: int) -> float | None:
        """Requested interval in simulated seconds (``None``: not sent)."""
        if msg_id in self.overrides:
            return self.overrides[msg_id]
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return HEARTBEAT_INTERVAL_S
        hz = self.group_hz.get(GROUP_OF.get(msg_id, ""), 0.0)
        return 1.0 / hz if hz > 0 else None

    def set_group_hz(self, group: str, hz: float) -> None:
        self.group_hz[group] = max(0.0, float(hz))
        for msg_id in STREAM_GROUP_MESSAGES[group]:
            self.overrides.pop(msg_id, None)  # REQUEST_DATA_STREAM resets per-message intervals, as ArduPilot
            self._next_due.pop(msg_id, None)
        self._earliest_sim = self._earliest_wall = -math.inf

    def set_interval(self, msg_id: int, interval_us: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL: >0 interval in us, -1 disable, 0 back to the default."""
        if interval_us == 0:
            self.overrides.pop(msg_id, None)
        elif interval_us < 0:
            self.overrides[msg_id] = None
        else:
            self.overrides[msg_id] = interval_us / 1e6
        self._next_due.pop(msg_id, None)
        self._earliest_sim = self._earliest_wall = -math.inf

    def due(self, now_s: float, wall_s: float) -> list[int]:
        """Message ids due at simulated ``now_s`` (and allowed by the wall-rate cap at ``wall_s``)."""
        now_s += DUE_SLACK_S  # a message due at 0.36 s is due at the step whose float sum is 0.35999...
        if now_s < self._earliest_sim or wall_s < self._earliest_wall:
            return []
        group_gap, requested_gap = 1.0 / self.max_wall_hz, 1.0 / self.max_requested_wall_hz
        earliest_sim = earliest_wall = math.inf
        due: list[int] = []
        for msg_id in BUILDERS:
            interval = self.interval_s(msg_id)
            if interval is None:
                continue
            gap = requested_gap if msg_id in self.overrides else group_gap  # wall seconds per token
            next_due = self._next_due.get(msg_id)
            tokens, at = self._tokens.get(msg_id, (WALL_BURST, -math.inf))
            tokens = min(WALL_BURST, tokens + (wall_s - at) / gap)
            if (next_due is None or now_s >= next_due) and tokens >= 1.0:
                # one interval on from when it was due, or from now after a stall (no bursts to catch up)
                late = next_due is None or now_s - next_due > interval
                next_due = now_s + interval if late or next_due is None else next_due + interval
                self._next_due[msg_id] = next_due
                self._tokens[msg_id] = (tokens - 1.0, wall_s)
                due.append(msg_id)
            earliest_sim = min(earliest_sim, next_due if next_due is not None else -math.inf)
            stored, at = self._tokens.get(msg_id, (WALL_BURST, -math.inf))
            earliest_wall = min(earliest_wall, at + (1.0 - stored) * gap if stored < 1.0 else -math.inf)
        self._earliest_sim, self._earliest_wall = earliest_sim, earliest_wall
        return due
