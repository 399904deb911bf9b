"""Telemetry stream rates that fit the link, and a governor that backs off when the radio's buffer fills.

Pure planning (``plan``, ``Backoff``) apart from the I/O (``StreamGovernor``):

- **Budget.** A SiK radio's serial port runs at 57,600 baud (10 bits a byte: 5,760 bytes/s), and its air channel is
  shared by both directions in time slots. Telemetry may take ``TELEMETRY_SHARE`` (half) of the serial rate; the
  rest is room for commands, mission items, parameters and the radio's own traffic. A link with no RADIO_STATUS
  (loopback, Ethernet, a companion's wire) has no budget: every stream at the rate asked for.
- **Cost.** Each group costs its messages' full MAVLink 2 frames (12 bytes of header and checksum, 13 more when
  signed) per Hz, for the messages ArduPilot Rover sends in that group (``GROUP_MESSAGES``): more than the
  simulator sends, so a real flight controller fits too.
- **What arrives.** A flight controller may send more than the plan costs (more messages per group, or a simulator
  run faster than real time, whose rates are in simulated seconds): the governor compares the bytes per second the
  link carried since the plan took effect (``LinkMonitor.rx_bytes_s(since=...)``: ``SETTLE_S`` after it was sent,
  measured over ``MEASURE_S``, so it adapts a few seconds after the first RADIO_STATUS rather than after a whole
  window) with the plan's cost, and plans against the budget divided by that excess. A new excess within
  ``EXCESS_HYSTERESIS`` of the one in force is not taken: the measurement's noise does not toggle the rates.
- **Plan.** Every group at ``wanted_hz x level`` (rounded: REQUEST_DATA_STREAM takes whole Hz), never below its
  floor (position 3 Hz, the rest 1 Hz), with the largest level in (0, 1] whose cost fits the budget.
- **Back-off** on RADIO_STATUS txbuf (the local radio's free transmit buffer, %), as ArduPilot does on its side
  (``GCS_MAVLINK::handle_radio_status``: slow down below 20 % free, speed up above 90 %) and MAVProxy for what it
  sends: the channel is one for both directions, so telemetry that takes the air leaves our commands waiting in
  the shore radio's buffer. Each reading below ``SLOW_BELOW`` free halves the level, below ``EASE_BELOW`` takes a
  fifth off (never below ``BACKOFF_MIN_LEVEL``); above ``RECOVER_ABOVE`` for ``RECOVER_AFTER_S`` it rises by
  ``RECOVER_FACTOR``, up to 1.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection
from gcs.errors import LinkError
from gcs.link_monitor import LinkMonitor

_log = logging.getLogger(__name__)
M = mavlink
SIK_SERIAL_BAUD = 57600
SERIAL_BITS_PER_BYTE = 10
TELEMETRY_SHARE = 0.5
FRAME_OVERHEAD_BYTES = 12  # MAVLink 2: 10 header + 2 checksum
SIGNATURE_BYTES = 13

#: MAV_DATA_STREAM -> the messages ArduPilot Rover sends in it (GCS_Mavlink.cpp's stream tables)
GROUP_MESSAGES: dict[int, tuple[type, ...]] = {
    M.MAV_DATA_STREAM_POSITION: (M.MAVLink_global_position_int_message, M.MAVLink_local_position_ned_message),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLink_attitude_message, M.MAVLink_ahrs2_message),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLink_vfr_hud_message,),
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (
        M.MAVLink_sys_status_message, M.MAVLink_power_status_message, M.MAVLink_meminfo_message,
        M.MAVLink_mission_current_message, M.MAVLink_gps_raw_int_message, M.MAVLink_nav_controller_output_message,
    ),
    M.MAV_DATA_STREAM_RC_CHANNELS: (M.MAVLink_servo_output_raw_message, M.MAVLink_rc_channels_message),
}  # fmt: skip
#: the lowest rate of each group, Hz: the page needs position at 2 Hz (3 asked for leaves room for a lossy link),
#: everything else at 1 Hz
FLOOR_HZ = {M.MAV_DATA_STREAM_POSITION: 3}
DEFAULT_FLOOR_HZ = 1

SLOW_BELOW, EASE_BELOW, RECOVER_ABOVE = 20, 50, 90  # txbuf, % free
RECOVER_AFTER_S = 3.0
#: a new plan is sent on this many ticks (1 s apart): REQUEST_DATA_STREAM has no answer, and a full radio buffer
#: (the very reason to slow down) drops what we send
PLAN_REPEATS = 5
RECOVER_FACTOR = 1.5
MAX_EXCESS = 50.0
#: what arrives is measured from this long after a plan was sent (the flight controller got it and changed its
#: streams: the radio's latency, a lost first copy resent a tick later)...
SETTLE_S = 2.0
#: ... over this long at least
MEASURE_S = 3.0
#: a measured excess this close (as a share) to the one in force is left alone
EXCESS_HYSTERESIS = 0.2
MIN_LEVEL = 0.05  # of a plan scaled to a budget (the floors hold the rates up anyway)
BACKOFF_MIN_LEVEL = 0.2  # of the back-off: every group at its floor already, and a quick way back up


def frame_bytes(message: type, signed: bool = False) -> int:
    """Bytes of one full MAVLink 2 frame of ``message`` (payload untrimmed: an upper bound)."""
    payload = int(message.unpacker.size)  # type: ignore[attr-defined]  # pymavlink's generated classes have it
    return payload + FRAME_OVERHEAD_BYTES + (SIGNATURE_BYTES if signed else 0)


def group_bytes(stream: int, signed: bool = False) -> int:
    """Bytes one Hz of ``stream`` costs."""
    return sum(frame_bytes(m, signed) for m in GROUP_MESSAGES[stream])


def budget_bytes_s(serial_baud: int = SIK_SERIAL_BAUD, share: float = TELEMETRY_SHARE) -> float:
    return serial_baud / SERIAL_BITS_PER_BYTE * share


@dataclass(frozen=True)
class StreamPlan:
    """Rates per MAV_DATA_STREAM (whole Hz), what they cost, and the level they were scaled to."""

    rates_hz: dict[int, int]
    bytes_s: float
    level: float
    fits: bool  # False: even every group at its floor costs more than the budget

    def to_dict(self) -> dict[str, object]:
        names = {v: k for k, v in vars(M).items() if k.startswith("MAV_DATA_STREAM_") and isinstance(v, int)}
        return {"rates_hz": {names.get(s, str(s)).removeprefix("MAV_DATA_STREAM_").lower(): hz
                             for s, hz in sorted(self.rates_hz.items())},
                "bytes_s": round(self.bytes_s), "level": round(self.level, 2), "fits": self.fits}  # fmt: skip


def plan(wanted_hz: dict[int, int], budget: float | None, level: float = 1.0, signed: bool = False) -> StreamPlan:
    """The rates for ``wanted_hz`` at most ``level`` (0..1] of them, scaled further down until they fit ``budget``
    bytes/s (None: no budget). Groups never go below their floor (nor above what is wanted)."""
    if not 0.0 < level <= 1.0:
        raise ValueError(f"level must be in (0, 1], got {level}")
    for stream, hz in wanted_hz.items():
        if stream not in GROUP_MESSAGES or hz < 0:
            raise ValueError(f"stream {stream} at {hz} Hz: expected one of {sorted(GROUP_MESSAGES)} at >= 0 Hz")

    def rates_at(x: float) -> dict[int, int]:
        return {s: min(hz, max(FLOOR_HZ.get(s, DEFAULT_FLOOR_HZ), round(hz * x))) for s, hz in wanted_hz.items()}

    def cost(rates: dict[int, int]) -> float:
        return float(sum(hz * group_bytes(s, signed) for s, hz in rates.items()))

    x = level
    for _ in range(100):  # bounded: 5 % less each turn, down to MIN_LEVEL
        rates = rates_at(x)
        if budget is None or cost(rates) <= budget or x <= MIN_LEVEL:
            break
        x = max(MIN_LEVEL, x * 0.95)
    rates = rates_at(x)
    return StreamPlan(rates, cost(rates), x, budget is None or cost(rates) <= budget)


class Backoff:
    """The level (0..1] the txbuf readings allow (see the module doc); ``update`` once per reading."""

    def __init__(self) -> None:
        self.level = 1.0
        self._good_since: float | None = None

    def update(self, txbuf: int, now: float) -> float:
        if txbuf < SLOW_BELOW:
            self.level, self._good_since = max(BACKOFF_MIN_LEVEL, self.level * 0.5), None
        elif txbuf < EASE_BELOW:
            self.level, self._good_since = max(BACKOFF_MIN_LEVEL, self.level * 0.8), None
        elif txbuf > RECOVER_ABOVE:
            if self._good_since is None:
                self._good_since = now
            elif now - self._good_since >= RECOVER_AFTER_S and self.level < 1.0:
                self.level, self._good_since = min(1.0, self.level * RECOVER_FACTOR), now
        else:
            self._good_since = None
        return self.level


class StreamGovernor:
    """Asks each flight controller on ``conn`` for the streams that fit the link, and again when they change.

    ``add(system_id)`` requests the current plan for a boat (on first sight and when its link is regained); each
    RADIO_STATUS updates the back-off; the monitor's tick re-plans and, when a rate changed, sends
    REQUEST_DATA_STREAM to every boat on that tick and the next ``PLAN_REPEATS - 1``. ``plan`` is the plan in force
    (for the page)."""

    def __init__(self, conn: Connection, monitor: LinkMonitor, wanted_hz: int, *,
                 serial_baud: int = SIK_SERIAL_BAUD, clock: Callable[[], float] = time.monotonic) -> None:  # fmt: skip
        if not 1 <= wanted_hz <= 50:
            raise ValueError(f"wanted_hz must be 1..50, got {wanted_hz}")
        self.conn = conn
        self.monitor = monitor
        self.wanted = {stream: wanted_hz for stream in GROUP_MESSAGES}
        self.serial_baud = serial_baud
        self._clock = clock
        self._backoff = Backoff()
        self._lock = threading.Lock()
        self._systems: set[int] = set()
        self.plan = plan(self.wanted, None)
        self.changes = 0  # plans sent after the first
        self._repeats_left = 0
        self.excess = 1.0  # what arrives / what the plan costs, measured (>= 1)
        self._plan_since = clock()
        monitor.on_radio_status(lambda reading: self._backoff.update(reading.txbuf, reading.at))
        monitor.on_tick(self.tick)

    def _current(self) -> StreamPlan:
        radio = self.monitor.radio
        if radio is None:  # not a radio link: no budget
            return plan(self.wanted, None, self._backoff.level, self.conn.signing)
        now = self._clock()
        with self._lock:
            systems = max(1, len(self._systems))
            in_force_s = now - self._plan_since
        if in_force_s >= SETTLE_S + MEASURE_S and self.plan.bytes_s > 0:
            with self._lock:
                since = self._plan_since + SETTLE_S
            measured = self.monitor.rx_bytes_s(since=since) / (self.plan.bytes_s * systems)
            excess = max(1.0, min(MAX_EXCESS, measured))
            if abs(excess - self.excess) > EXCESS_HYSTERESIS * self.excess:
                self.excess = excess
        budget = budget_bytes_s(self.serial_baud) / self.excess / systems  # a radio link: SiK-sized
        return plan(self.wanted, budget, self._backoff.level, self.conn.signing)

    def add(self, system_id: int) -> None:
        with self._lock:
            self._systems.add(system_id)
            current = self.plan
        self._send(system_id, current)

    def tick(self) -> None:
        new = self._current()
        with self._lock:
            if new.rates_hz != self.plan.rates_hz:
                self.changes += 1
                self._plan_since = self._clock()
                self._repeats_left = PLAN_REPEATS
                _log.info("stream rates for %s: %s", self.conn.url, new.to_dict())
            self.plan = new
            if self._repeats_left <= 0:
                return
            self._repeats_left -= 1
            systems = sorted(self._systems)
        for system_id in systems:
            self._send(system_id, new)

    def _send(self, system_id: int, current: StreamPlan) -> None:
        for stream, hz in current.rates_hz.items():
            try:
                self.conn.send(M.MAVLink_request_data_stream_message(system_id, 1, stream, hz, 1 if hz else 0))
            except LinkError:
                return  # closing


def position_hz(current: StreamPlan) -> int:
    return current.rates_hz.get(M.MAV_DATA_STREAM_POSITION, 0)


__all__ = ["GROUP_MESSAGES", "Backoff", "StreamGovernor", "StreamPlan", "budget_bytes_s", "frame_bytes",
           "group_bytes", "plan", "position_hz"]  # fmt: skip
