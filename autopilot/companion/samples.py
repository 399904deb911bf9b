"""ATTITUDE + GLOBAL_POSITION_INT -> one navigation sample (pure): the receive thread's merging and reboot watch.

The flight controller sends position and attitude as two messages stamped with its ``time_boot_ms``. A sample is
made when both have come and their stamps are within ``MAX_FIELD_SKEW_S``.

Which stamps are new, late or a new boot (:func:`judge_stamp`): a datagram that the link reordered arrives within a
fraction of a second of the newer one that overtook it, and is at most that much older; it is dropped. A stamp that
goes back by more than ``REBOOT_BACKSTEP_S``, or goes back at all after the telemetry was silent for longer than
``REORDER_WINDOW_S``, means the flight controller booted again: what was gathered is dropped and the new stamps are
taken from there. Judging by the size of the step back alone misses a quick reboot whose new clock lands just below
the old one (the old boot had run a few seconds, so had the new one): its messages were all dropped as late until
the new clock passed the old, and the companion neither said that the flight controller rebooted nor asked for its
streams again.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

#: a stamp this much older than the newest one used is a new boot, however soon it arrives
REBOOT_BACKSTEP_S = 1.0
#: seconds within which an older stamp may be a reordered datagram; after a longer silence it is a new boot
REORDER_WINDOW_S = 1.0
#: samples of ATTITUDE and GLOBAL_POSITION_INT further apart than this (FC time) are not merged into one
MAX_FIELD_SKEW_S = 0.5


class StampVerdict(enum.Enum):
    NEW = "new"  # newer than the newest used (or the first): use it
    LATE = "late"  # a reordered datagram, older than what was already used: drop it
    REBOOT = "reboot"  # the flight controller's clock started again: use it, and treat the FC as rebooted


def judge_stamp(stamp_ms: int, last_ms: int | None, silent_s: float) -> StampVerdict:
    """``last_ms``: the newest stamp used so far (None: none yet); ``silent_s``: seconds since it was received."""
    if last_ms is None or stamp_ms >= last_ms:
        return StampVerdict.NEW
    if stamp_ms < last_ms - REBOOT_BACKSTEP_S * 1000 or silent_s > REORDER_WINDOW_S:
        return StampVerdict.REBOOT
    return StampVerdict.LATE


@dataclass(frozen=True)
class Sample:
    """One merged sample: FC time, position, velocity over ground, heading and yaw rate, and when it was received
    (``rx_perf_s``, ``time.perf_counter``: the control step's latency is measured from it)."""

    time_ms: int
    lat_deg: float
    lon_deg: float
    vn: float
    ve: float
    heading_rad: float | None
    yaw_rate_rad_s: float | None
    rx_perf_s: float


@dataclass(frozen=True)
class Merged:
    """What one message gave: ``rebooted`` (the stamp went back), ``used`` (False: late, dropped), the sample made."""

    rebooted: bool = False
    used: bool = True
    sample: Sample | None = None


class SampleMerger:
    """Gathers the two messages of an instant into a :class:`Sample` (not thread-safe: the caller locks)."""

    def __init__(self) -> None:
        self.last_ms: int | None = None  # the newest stamp used
        self._last_rx_s = 0.0  # when it was received (the callers' rx_perf_s clock)
        self._pos: tuple[float, float, float, float] | None = None
        self._pos_ms: int | None = None
        self._att: tuple[float, float] | None = None
        self._att_ms: int | None = None

    def _clear(self) -> None:
        self._pos = self._pos_ms = self._att = self._att_ms = None

    def add(self, stamp_ms: int, rx_perf_s: float, *, position: tuple[float, float, float, float] | None = None,
            attitude: tuple[float, float] | None = None) -> Merged:  # fmt: skip
        """File checked fields (``position``: lat, lon, vn, ve; or ``attitude``: heading, yaw rate) stamped
        ``stamp_ms`` (FC time), received at ``rx_perf_s`` (a monotonic clock in seconds)."""
        verdict = judge_stamp(stamp_ms, self.last_ms, rx_perf_s - self._last_rx_s)
        if verdict is StampVerdict.LATE:
            return Merged(used=False)  # a reordered message: older than what was already used
        rebooted = verdict is StampVerdict.REBOOT
        if rebooted:
            self._clear()
        self.last_ms, self._last_rx_s = stamp_ms, rx_perf_s  # newer, or the first after a reboot
        if position is not None:
            self._pos, self._pos_ms = position, stamp_ms
        if attitude is not None:
            self._att, self._att_ms = attitude, stamp_ms
        if self._pos is None or self._att is None or self._pos_ms is None or self._att_ms is None:
            return Merged(rebooted)
        if abs(self._pos_ms - self._att_ms) > MAX_FIELD_SKEW_S * 1000:
            return Merged(rebooted)  # wait for the other message of this instant
        (lat, lon, vn, ve), (heading, rate) = self._pos, self._att
        sample = Sample(max(self._pos_ms, self._att_ms), lat, lon, vn, ve, heading, rate, rx_perf_s)
        self._clear()
        return Merged(rebooted, True, sample)
