"""Vehicle state kept from telemetry, as frozen snapshots with the age of every value.

``StateTracker`` listens on a ``Connection`` for one system id and folds these messages in (units as on the
wire, converted at this edge):

====================  =================================================================================
HEARTBEAT             mode name (Rover custom modes), armed (from the flight controller, autopilot != INVALID)
GLOBAL_POSITION_INT   lat_deg / lon_deg (1e7 deg), alt_m (relative, mm), heading_deg (cdeg), speed_m_s (cm/s)
VFR_HUD               speed_m_s (ground speed), heading_deg
ATTITUDE              heading_deg from yaw (rad) when nothing better has come
SYS_STATUS            battery_voltage_v (mV), battery_remaining_pct; geofence_present / _enabled / _healthy (the
                      MAV_SYS_STATUS_GEOFENCE bits: ArduPilot's "enabled" is on with an action, not report-only)
FENCE_STATUS          fence_breached, fence_breach_count, fence_breach_type (FENCE_BREACH name without prefix),
                      fence_breach_time_ms (the vehicle's ms since boot); ArduPilot sends it only while the fence is
                      enabled (``gcs.fence_status`` makes one fence state of both)
GPS_RAW_INT           gps_fix (GPS_FIX_TYPE name without prefix), satellites
MISSION_CURRENT       mission_seq
NAV_CONTROLLER_OUTPUT cross_track_error_m (ArduPilot's sign: + = left of the track), wp_dist_m
NAMED_VALUE_FLOAT     named_values by name (what the companion publishes: xte, disturbance, rudder...)
STATUSTEXT            messages, the last ``max_messages`` with severity names (chunked texts joined)
====================  =================================================================================

``snapshot()`` returns a ``VehicleState``; ``subscribe(callback)`` calls back on every change of telemetry or link
state (connection threads); ``updates()`` is an async iterator of snapshots (rate limited), made for a WebSocket
stream: a link that goes LOST yields a snapshot saying so even though no telemetry arrives.
"""

from __future__ import annotations

import asyncio
import math
import threading
import time
from collections import deque
from collections.abc import AsyncIterator, Callable
from dataclasses import asdict, dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection, LinkState, Message, VehicleLink, text_field
from gcs.statustext import StatusTextJoiner
from usvcore.rover_modes import mode_name

TELEMETRY_TYPES = frozenset(
    {
        "HEARTBEAT", "GLOBAL_POSITION_INT", "VFR_HUD", "ATTITUDE", "SYS_STATUS", "GPS_RAW_INT", "MISSION_CURRENT",
        "NAV_CONTROLLER_OUTPUT", "NAMED_VALUE_FLOAT", "STATUSTEXT", "FENCE_STATUS",
    }
)  # fmt: skip


#: most NAMED_VALUE_FLOAT names kept (a vehicle sending ever new names must not grow the state without end)
MAX_NAMED_VALUES = 64




def printable(text: str) -> str:
    """``text`` with control characters (terminal escapes from a hostile vehicle) shown as escapes."""
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)


def severity_name(severity: int) -> str:
    """A STATUSTEXT's severity as its name without the prefix ('WARNING', 'INFO'), or 'severity N' if unknown."""
    entry = mavlink.enums["MAV_SEVERITY"].get(severity)
    return entry.name.removeprefix("MAV_SEVERITY_") if entry is not None else f"severity {severity}"


def _json_safe(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None, recursively (strict JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


@dataclass(frozen=True)
class NamedValue:
    """A NAMED_VALUE_FLOAT (e.g. the companion's cross-track error) and how old it is; ``value`` None when the
    vehicle sent NaN or an infinity."""

    name: str
    value: float | None
    component: int
    age_s: float


@dataclass(frozen=True)
class StatusText:
    """A STATUSTEXT line: severity name ('WARNING', 'INFO'...), text, sender component, age."""

    severity: str
    text: str
    component: int
    age_s: float


@dataclass(frozen=True)
class VehicleState:
    """What is known about one vehicle at ``time_s`` (time.monotonic). None = never received.

    Each group of values carries ``*_age_s``: seconds since the message that set it arrived.
    """

    system_id: int
    time_s: float
    link: LinkState | None = None
    mode: str | None = None
    armed: bool | None = None
    heartbeat_age_s: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_m: float | None = None
    position_age_s: float | None = None
    heading_deg: float | None = None
    heading_age_s: float | None = None
    speed_m_s: float | None = None
    speed_age_s: float | None = None
    battery_voltage_v: float | None = None
    battery_remaining_pct: int | None = None
    battery_age_s: float | None = None
    geofence_present: bool | None = None
    geofence_enabled: bool | None = None
    geofence_healthy: bool | None = None
    geofence_age_s: float | None = None
    fence_breached: bool | None = None
    fence_breach_count: int | None = None
    fence_breach_type: str | None = None
    fence_breach_time_ms: int | None = None
    fence_age_s: float | None = None
    gps_fix: str | None = None
    satellites: int | None = None
    gps_age_s: float | None = None
    mission_seq: int | None = None
    mission_age_s: float | None = None
    cross_track_error_m: float | None = None  # as NAV_CONTROLLER_OUTPUT: ArduPilot's sign, + = left of track
    wp_dist_m: float | None = None
    nav_age_s: float | None = None
    named_values: tuple[NamedValue, ...] = ()
    messages: tuple[StatusText, ...] = ()
    #: values the vehicle sent that are not values (NaN, infinite, |lat| > 90...), dropped: "MESSAGE field value"
    invalid: tuple[str, ...] = ()

    def named(self, name: str) -> NamedValue | None:
        """The latest NAMED_VALUE_FLOAT called ``name``."""
        return next((v for v in self.named_values if v.name == name), None)

    def to_dict(self) -> dict[str, Any]:
        """Strict-JSON-ready dict (enums as their values; any non-finite number as None, never NaN / Infinity)."""
        out = asdict(self)
        out["link"] = self.link.value if self.link is not None else None
        return _json_safe(out)


@dataclass
class _Timed:
    value: dict[str, Any]
    at_s: float


class StateTracker:
    """Keeps ``VehicleState`` for ``system_id`` from a connection's telemetry."""

    def __init__(
        self, conn: Connection, system_id: int, *, max_messages: int = 50, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.conn = conn
        self.system_id = system_id
        self._clock = clock
        self._lock = threading.Lock()
        self._groups: dict[str, _Timed] = {}
        self._named: dict[str, tuple[float | None, int, float]] = {}  # name -> (value, component, at_s)
        self._texts: deque[tuple[str, str, int, float]] = deque(maxlen=max_messages)
        self._invalid: dict[str, str] = {}  # "MESSAGE field" -> the last value dropped, as text
        self._joiner = StatusTextJoiner()
        self._callbacks: list[Callable[[VehicleState], None]] = []
        self._unsubscribe = conn.subscribe(self.handle, TELEMETRY_TYPES)
        # a lost link brings no telemetry at all: without this, a stream would go silent instead of saying LOST
        self._unsubscribe_link = conn.subscribe_link(self._on_link)
        heartbeat, link = conn.last_heartbeat(system_id), conn.link(system_id)
        if heartbeat is not None and link is not None:  # heard before we subscribed: start from it
            self._fold(heartbeat, link.last_heartbeat_s)

    def close(self) -> None:
        self._unsubscribe()
        self._unsubscribe_link()

    # --- input ----------------------------------------------------------------------------------------------
    def handle(self, msg: Message) -> None:
        """Fold one message in (called by the connection's receive thread; public for tests)."""
        self._fold(msg, self._clock())

    def _fold(self, msg: Message, now: float) -> None:
        if msg.get_srcSystem() != self.system_id:
            return
        handler = _HANDLERS.get(msg.get_type())
        if handler is None:
            return
        with self._lock:
            changed = handler(self, msg, now)
        if changed:
            self._notify()

    def _on_link(self, link: VehicleLink) -> None:
        if link.system_id == self.system_id:
            self._notify()

    def _notify(self) -> None:
        callbacks = self._callbacks  # copy-on-write list: iterate without the lock
        if callbacks:
            snap = self.snapshot()
            for callback in callbacks:
                callback(snap)

    def _set(self, group: str, now: float, **values: Any) -> bool:
        self._groups[group] = _Timed(values, now)
        return True

    def _finite(self, msg: Message, field: str) -> float | None:
        """``msg.field`` as a float, or None (and noted in ``invalid``) when it is NaN or infinite."""
        number = float(getattr(msg, field))
        if math.isfinite(number):
            return number
        self._note_invalid(f"{msg.get_type()} {field}", repr(number))
        return None

    def _lat_lon(self, msg: Message, lat: float, lon: float) -> tuple[float | None, float | None]:
        """A position from the vehicle, or (None, None) (noted in ``invalid``) when it is no WGS84 position."""
        if -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0:
            return lat, lon
        self._note_invalid(f"{msg.get_type()} lat/lon", f"{lat:g},{lon:g}")
        return None, None

    def _note_invalid(self, what: str, value: str) -> None:
        if what in self._invalid or len(self._invalid) < MAX_NAMED_VALUES:
            self._invalid[what] = value

    def _on_heartbeat(self, msg: Message, now: float) -> bool:
        if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
            return False  # a companion's or gimbal's heartbeat says nothing about the vehicle's mode
        return self._set(
            "heartbeat", now, mode=mode_name(msg.custom_mode, msg.type, msg.autopilot),
            armed=bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
        )  # fmt: skip

    def _on_global_position(self, msg: Message, now: float) -> bool:
        lat, lon = self._lat_lon(msg, msg.lat / 1e7, msg.lon / 1e7)
        self._set("position", now, lat_deg=lat, lon_deg=lon, alt_m=msg.relative_alt / 1000.0)
        if msg.hdg != 65535:  # UINT16_MAX: unknown
            self._set("heading", now, heading_deg=msg.hdg / 100.0)
        if "speed" not in self._groups or self._groups["speed"].value.get("source") != "VFR_HUD":
            self._set("speed", now, speed_m_s=math.hypot(msg.vx, msg.vy) / 100.0, source="GLOBAL_POSITION_INT")
        return True

    def _on_vfr_hud(self, msg: Message, now: float) -> bool:
        self._set("speed", now, speed_m_s=self._finite(msg, "groundspeed"), source="VFR_HUD")
        return self._set("heading", now, heading_deg=float(msg.heading % 360))

    def _on_attitude(self, msg: Message, now: float) -> bool:
        old = self._groups.get("heading")
        if old is not None and now - old.at_s < 2.0 and old.value.get("source") != "ATTITUDE":
            return False  # a position-derived heading is fresh: keep it
        yaw = self._finite(msg, "yaw")
        return self._set("heading", now, heading_deg=None if yaw is None else math.degrees(yaw) % 360.0,
                         source="ATTITUDE")  # fmt: skip

    def _on_sys_status(self, msg: Message, now: float) -> bool:
        voltage = None if msg.voltage_battery == 65535 else msg.voltage_battery / 1000.0
        remaining = None if msg.battery_remaining < 0 else int(msg.battery_remaining)
        fence = mavlink.MAV_SYS_STATUS_GEOFENCE
        self._set("geofence", now, geofence_present=bool(msg.onboard_control_sensors_present & fence),
                  geofence_enabled=bool(msg.onboard_control_sensors_enabled & fence),
                  geofence_healthy=bool(msg.onboard_control_sensors_health & fence))  # fmt: skip
        return self._set("battery", now, battery_voltage_v=voltage, battery_remaining_pct=remaining)

    def _on_fence_status(self, msg: Message, now: float) -> bool:
        entry = mavlink.enums["FENCE_BREACH"].get(msg.breach_type)
        kind = entry.name.removeprefix("FENCE_BREACH_") if entry is not None else f"type {msg.breach_type}"
        return self._set("fence", now, fence_breached=bool(msg.breach_status), fence_breach_count=int(msg.breach_count),
                         fence_breach_type=kind, fence_breach_time_ms=int(msg.breach_time))  # fmt: skip

    def _on_gps_raw(self, msg: Message, now: float) -> bool:
        entry = mavlink.enums["GPS_FIX_TYPE"].get(msg.fix_type)
        fix = entry.name.removeprefix("GPS_FIX_TYPE_") if entry is not None else f"fix {msg.fix_type}"
        sats = None if msg.satellites_visible == 255 else int(msg.satellites_visible)
        return self._set("gps", now, gps_fix=fix, satellites=sats)

    def _on_mission_current(self, msg: Message, now: float) -> bool:
        return self._set("mission", now, mission_seq=int(msg.seq))

    def _on_nav_output(self, msg: Message, now: float) -> bool:
        xte = self._finite(msg, "xtrack_error")
        return self._set("nav", now, cross_track_error_m=xte, wp_dist_m=float(msg.wp_dist))

    def _on_named_value(self, msg: Message, now: float) -> bool:
        name = printable(text_field(msg.name))
        if name not in self._named and len(self._named) >= MAX_NAMED_VALUES:
            del self._named[min(self._named, key=lambda n: self._named[n][2])]  # a flood of names: drop the oldest
        self._named[name] = (self._finite(msg, "value"), msg.get_srcComponent(), now)
        return True

    def _on_statustext(self, msg: Message, now: float) -> bool:
        severity = severity_name(msg.severity)
        line = self._joiner.feed(msg)
        if line is None:
            return False  # a chunk of a longer text: wait for the rest
        self._texts.append((severity, printable(line), msg.get_srcComponent(), now))
        return True

    # --- output ---------------------------------------------------------------------------------------------
    def snapshot(self) -> VehicleState:
        now = self._clock()
        with self._lock:
            fields: dict[str, Any] = {}
            for group, timed in self._groups.items():
                fields.update({k: v for k, v in timed.value.items() if k != "source"})
                fields[f"{group}_age_s"] = now - timed.at_s
            named = tuple(NamedValue(n, v, c, now - t) for n, (v, c, t) in sorted(self._named.items()))
            texts = tuple(StatusText(s, x, c, now - t) for s, x, c, t in self._texts)
            invalid = tuple(f"{what} {value}" for what, value in sorted(self._invalid.items()))
        link = self.conn.link(self.system_id)
        return VehicleState(
            system_id=self.system_id, time_s=now, link=link.state if link is not None else None,
            named_values=named, messages=texts, invalid=invalid, **fields,
        )  # fmt: skip

    def subscribe(self, callback: Callable[[VehicleState], None]) -> Callable[[], None]:
        """``callback(snapshot)`` on every change of telemetry or link state (CONNECTED / LOST / REGAINED), from the
        connection's threads (keep it quick). Thread-safe; returns the unsubscribe function."""
        with self._lock:
            self._callbacks = [*self._callbacks, callback]

        def unsubscribe() -> None:
            with self._lock:
                self._callbacks = [c for c in self._callbacks if c is not callback]

        return unsubscribe

    async def updates(self, min_interval_s: float = 0.2) -> AsyncIterator[VehicleState]:
        """Snapshots as they change (telemetry or link state), at most one per ``min_interval_s``; the first at once.

        For an asyncio app (a WebSocket per client): ``async for state in tracker.updates(): await ws.send_json(
        state.to_dict())``; closing the generator unsubscribes. The Vehicle's blocking calls (commands, missions,
        params) belong in ``await asyncio.to_thread(...)``; ``emergency_stop`` too -- it never waits for a transfer.
        """
        loop = asyncio.get_running_loop()
        changed = asyncio.Event()
        pending = threading.Event()  # coalesces many telemetry messages into one wake-up

        def on_change(_snap: VehicleState) -> None:
            if not pending.is_set():
                pending.set()
                try:
                    loop.call_soon_threadsafe(changed.set)
                except RuntimeError:  # the loop was closed under a stream never closed: stop feeding it
                    unsubscribe()

        unsubscribe = self.subscribe(on_change)
        try:
            yield self.snapshot()
            while True:
                await changed.wait()
                changed.clear()
                pending.clear()
                yield self.snapshot()
                await asyncio.sleep(min_interval_s)
        finally:
            unsubscribe()


_HANDLERS: dict[str, Callable[[StateTracker, Message, float], bool]] = {
    "HEARTBEAT": StateTracker._on_heartbeat,
    "GLOBAL_POSITION_INT": StateTracker._on_global_position,
    "VFR_HUD": StateTracker._on_vfr_hud,
    "ATTITUDE": StateTracker._on_attitude,
    "SYS_STATUS": StateTracker._on_sys_status,
    "GPS_RAW_INT": StateTracker._on_gps_raw,
    "MISSION_CURRENT": StateTracker._on_mission_current,
    "NAV_CONTROLLER_OUTPUT": StateTracker._on_nav_output,
    "NAMED_VALUE_FLOAT": StateTracker._on_named_value,
    "STATUSTEXT": StateTracker._on_statustext,
    "FENCE_STATUS": StateTracker._on_fence_status,
}
