"""A .tlog replayed through the live view: the rows its plots and track are drawn from, sampled from the log as the
live view samples the boat (``web.fleet.BoatEntry.sample``), and the boat's STATUSTEXTs in order with their times.

A row is ``REPLAY_COLUMNS``: ``web.live.PLOT_COLUMNS`` (time, position, the flight controller's and the
companion's cross-track error, rudder, companion command, disturbance estimate, the companion's 1-sigma on its
cross-track estimate, checked as the live view checks it) then ground speed and heading for
the replay's marker, battery voltage and satellites for the telemetry grid. The grid's words (the flight
controller's mode and arming from its HEARTBEAT, the GPS fix, the companion's presence, engagement and back-end from
component 191's HEARTBEAT) are ``states``: one at the first row and one at each row where any of them changed.

As in the live view, the companion's values (NAMED_VALUE_FLOAT of component 191), the rudder (SERVO_OUTPUT_RAW
servo1) and the companion itself (its HEARTBEAT) are None (absent) once older than ``stale_after_s``; position, the
flight controller's cross-track error (NAV_CONTROLLER_OUTPUT), mode, battery and GPS are the latest heard.
A row is taken at the first message at or after
each sampling instant, every ``1 / HISTORY_HZ`` s, or sparser for a long log so that it gives at most ``max_rows``
rows (decimation: the page gets a bounded answer whatever the trip's length).

Messages are decoded with pymavlink (CRC checked; a record that does not decode is counted and skipped, the value
before it kept); only the logged boat's, only the kinds the view shows, picked by id (and a NAMED_VALUE_FLOAT by its
sender and name) before decoding (``gcs.tlog.iter_records``). Every STATUSTEXT is decoded; of the values, only the
newest of each before a row (the rest would be overwritten unread): a one-hour log replays in a few seconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import text_field
from gcs.state import printable, severity_name
from gcs.statustext import StatusTextJoiner
from gcs.tlog import TlogRecord, iter_records
from usvcore.companion_contract import BACKEND_OF_CUSTOM_MODE, XTE_SD, xte_sd_m
from usvcore.companion_contract import COMPONENT_ID as COMPANION_COMPONENT
from usvcore.rover_modes import mode_name
from web.fleet import HISTORY_HZ, rudder_percent
from web.live import PLOT_COLUMNS
from web.tlog_export import TrackPoint, track_point

REPLAY_COLUMNS = (*PLOT_COLUMNS, "speed_m_s", "heading_deg", "battery_v", "satellites")
MAX_ROWS = 10_000
MAX_TEXTS = 2_000
#: the companion's NAMED_VALUE_FLOATs the plots show, by their column
_COMPANION_COLUMNS = {"xte_m": "xte_companion_m", "cmd_d": "companion_cmd", "yaw_dist": "yaw_dist",
                      XTE_SD: "xte_sd_m"}  # fmt: skip
_COMPANION_NAMES = {name.encode(): column for name, column in _COMPANION_COLUMNS.items()}
#: NAMED_VALUE_FLOAT's name in its payload, after time_boot_ms (uint32) and value (float)
_NAME = slice(8, 18)
#: the kinds of which only the newest before a row matters
_LATEST = frozenset({mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT,
                     mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, mavlink.MAVLINK_MSG_ID_SYS_STATUS,
                     mavlink.MAVLINK_MSG_ID_GPS_RAW_INT})  # fmt: skip


@dataclass(frozen=True)
class ReplayText:
    time_s: float  # reception time (s since the epoch)
    severity: str  # 'WARNING', 'INFO', ...
    text: str  # chunks joined, control characters escaped
    component: int


@dataclass(frozen=True)
class ReplayState:
    """The telemetry grid's words from ``time_s`` on (None: not heard yet)."""

    time_s: float
    mode: str | None  # the flight controller's, as the live view names it (usvcore.rover_modes)
    armed: bool | None
    gps_fix: str | None  # GPS_FIX_TYPE's name without its prefix, as gcs.state
    companion_present: bool  # its HEARTBEAT heard within stale_after_s
    companion_engaged: bool  # that HEARTBEAT's system_status ACTIVE
    companion_backend: str | None


@dataclass
class Replay:
    interval_s: float  # between rows (at least 1 / HISTORY_HZ)
    rows: list[list[float | None]] = field(default_factory=list)
    texts: list[ReplayText] = field(default_factory=list)
    states: list[ReplayState] = field(default_factory=list)  # in time order, one per change (at most one per row)
    texts_left_out: int = 0  # STATUSTEXTs past max_texts
    undecodable: int = 0  # records of a wanted type that pymavlink would not decode (bad CRC, bad length)


def sample_interval(duration_s: float, max_rows: int) -> float:
    """The time between rows: the live view's, or longer for a log that would give more than ``max_rows``."""
    if max_rows < 1:
        raise ValueError(f"max_rows must be at least 1, got {max_rows}")
    return max(1.0 / HISTORY_HZ, max(0.0, duration_s) / max_rows)


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


class _Sampler:
    """The latest values heard, as the live view holds them, and the row they make at a time."""

    def __init__(self, stale_after_s: float) -> None:
        self.stale_after_s = stale_after_s
        self.point: TrackPoint | None = None
        self.xte_fc: float | None = None
        self.timed: dict[str, tuple[float | None, float]] = {}  # column -> (value, time heard)
        self.battery_v: float | None = None
        self.satellites: float | None = None
        self.mode: str | None = None
        self.armed: bool | None = None
        self.gps_fix: str | None = None
        self.companion: tuple[bool, str | None, float] | None = None  # (engaged, back-end, time heard)

    def fresh(self, column: str, now: float) -> float | None:
        entry = self.timed.get(column)
        return None if entry is None or now - entry[1] > self.stale_after_s else entry[0]

    def row(self, now: float) -> list[float | None]:
        p = self.point
        return [now, None if p is None else p.lat_deg, None if p is None else p.lon_deg, self.xte_fc,
                self.fresh("xte_companion_m", now), self.fresh("rudder_pct", now), self.fresh("companion_cmd", now),
                self.fresh("yaw_dist", now), self.fresh("xte_sd_m", now), None if p is None else p.speed_m_s,
                None if p is None else p.heading_deg, self.battery_v, self.satellites]  # fmt: skip

    def state(self, now: float) -> ReplayState:
        c = self.companion
        present = c is not None and now - c[2] <= self.stale_after_s
        return ReplayState(now, self.mode, self.armed, self.gps_fix, present, present and c is not None and c[0],
                           c[1] if present and c is not None else None)  # fmt: skip


def _changed(a: ReplayState, b: ReplayState) -> bool:
    return (a.mode, a.armed, a.gps_fix, a.companion_present, a.companion_engaged, a.companion_backend) != (
        b.mode, b.armed, b.gps_fix, b.companion_present, b.companion_engaged, b.companion_backend)  # fmt: skip


def replay(path: Path, system_id: int, *, duration_s: float, stale_after_s: float, max_rows: int = MAX_ROWS,
           max_texts: int = MAX_TEXTS) -> Replay:  # fmt: skip
    """The replay of the .tlog at ``path`` for ``system_id`` (``duration_s``: the log's length, for the sampling
    interval). OSError if the file cannot be read."""
    out = Replay(interval_s=sample_interval(duration_s, max_rows))
    parser = mavlink.MAVLink(None)
    joiner = StatusTextJoiner()
    values = _Sampler(stale_after_s)
    handlers: dict[str, Callable[[mavlink.MAVLink_message, float], None]] = {}

    def position(msg: mavlink.MAVLink_message, now: float) -> None:
        point = track_point(now, msg.lat, msg.lon, msg.alt, msg.vx, msg.vy, msg.hdg)
        if point is not None:
            values.point = point

    def nav(msg: mavlink.MAVLink_message, now: float) -> None:
        values.xte_fc = _finite(float(msg.xtrack_error))

    def servo(msg: mavlink.MAVLink_message, now: float) -> None:
        rudder = rudder_percent(int(msg.servo1_raw))
        if rudder is not None:
            values.timed["rudder_pct"] = (rudder, now)

    def named(msg: mavlink.MAVLink_message, now: float) -> None:
        column = _COMPANION_COLUMNS.get(text_field(msg.name))
        if column is not None and msg.get_srcComponent() == COMPANION_COMPONENT:
            value = _finite(float(msg.value))
            if column == "xte_sd_m" and value is not None:
                try:
                    value = xte_sd_m(value)
                except ValueError:
                    value = None  # as the live view: no band from a value that is no standard deviation
            values.timed[column] = (value, now)

    def heartbeat(msg: mavlink.MAVLink_message, now: float) -> None:
        if msg.get_srcComponent() == COMPANION_COMPONENT:
            values.companion = (msg.system_status == mavlink.MAV_STATE_ACTIVE,
                                BACKEND_OF_CUSTOM_MODE.get(msg.custom_mode), now)  # fmt: skip
        elif msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID:  # the flight controller's (as gcs.state)
            values.mode = mode_name(msg.custom_mode, msg.type, msg.autopilot)
            values.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def sys_status(msg: mavlink.MAVLink_message, now: float) -> None:
        values.battery_v = None if msg.voltage_battery == 65535 else msg.voltage_battery / 1000.0

    def gps(msg: mavlink.MAVLink_message, now: float) -> None:
        entry = mavlink.enums["GPS_FIX_TYPE"].get(msg.fix_type)
        values.gps_fix = entry.name.removeprefix("GPS_FIX_TYPE_") if entry is not None else f"fix {msg.fix_type}"
        values.satellites = None if msg.satellites_visible == 255 else float(msg.satellites_visible)

    def statustext(msg: mavlink.MAVLink_message, now: float) -> None:
        line = joiner.feed(msg)
        if line is None:
            return  # a chunk of a longer text
        if len(out.texts) >= max_texts:
            out.texts_left_out += 1
            return
        out.texts.append(ReplayText(now, severity_name(msg.severity), printable(line), msg.get_srcComponent()))

    handlers.update(GLOBAL_POSITION_INT=position, NAV_CONTROLLER_OUTPUT=nav, SERVO_OUTPUT_RAW=servo,
                    NAMED_VALUE_FLOAT=named, STATUSTEXT=statustext, HEARTBEAT=heartbeat, SYS_STATUS=sys_status,
                    GPS_RAW_INT=gps)  # fmt: skip

    def decode(record: TlogRecord) -> None:
        try:
            msg = parser.decode(bytearray(record.raw))
        except (mavlink.MAVError, ValueError, TypeError, IndexError):
            out.undecodable += 1
            return
        handlers[msg.get_type()](msg, record.time_s)

    pending: dict[str | int, TlogRecord] = {}  # the newest record of each value not decoded yet
    next_row = -math.inf
    for record in iter_records(path):
        if record.system_id != system_id:
            continue
        kind = record.msg_id
        if kind == mavlink.MAVLINK_MSG_ID_STATUSTEXT:
            decode(record)  # every one: chunks are joined, each line is kept
        elif kind == mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
            column = _COMPANION_NAMES.get(record.payload[_NAME].rstrip(b"\0"))
            if column is None or record.component_id != COMPANION_COMPONENT:
                continue
            pending[column] = record
        elif kind in _LATEST:
            pending[kind] = record
        elif kind == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            pending[f"heartbeat {record.component_id}"] = record  # the FC's and the companion's apart
        else:
            continue
        now = record.time_s
        if now >= next_row and len(out.rows) < max_rows:  # a log still growing: bounded too
            for newest in pending.values():
                decode(newest)
            pending.clear()
            out.rows.append(values.row(now))
            state = values.state(now)
            if not out.states or _changed(out.states[-1], state):
                out.states.append(state)
            next_row = now if next_row == -math.inf else next_row
            while next_row <= now:  # instants on a grid from the first row: no drift (bounded: one per interval)
                next_row += out.interval_s
    return out


__all__ = ["MAX_ROWS", "MAX_TEXTS", "REPLAY_COLUMNS", "Replay", "ReplayState", "ReplayText", "replay",
           "sample_interval"]
