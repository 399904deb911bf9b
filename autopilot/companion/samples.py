"""ATTITUDE + GLOBAL_POSITION_INT -> one navigation sample (pure): the receive thread's merging and reboot watch.

The flight controller sends position and attitude as two messages stamped with its ``time_boot_ms``. A sample is
made when both have come and their stamps are within ``MAX_FIELD_SKEW_S``; a message older than the newest one used
(reordered by the link) is dropped; a stamp that goes back by more than ``REBOOT_BACKSTEP_S`` means the flight
controller rebooted (what was gathered is dropped and the new stamps are taken from there).
"""

from __future__ import annotations

from dataclasses import dataclass

#: a flight controller whose time_boot_ms goes back by more than this has rebooted
REBOOT_BACKSTEP_S = 1.0
#: samples of ATTITUDE and GLOBAL_POSITION_INT further apart than this (FC time) are not merged into one
MAX_FIELD_SKEW_S = 0.5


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
        self._pos: tuple[float, float, float, float] | None = None
        self._pos_ms: int | None = None
        self._att: tuple[float, float] | None = None
        self._att_ms: int | None = None

    def _clear(self) -> None:
        self._pos = self._pos_ms = self._att = self._att_ms = None

    def add(self, stamp_ms: int, rx_perf_s: float, *, position: tuple[float, float, float, float] | None = None,
            attitude: tuple[float, float] | None = None) -> Merged:  # fmt: skip
        """File checked fields (``position``: lat, lon, vn, ve; or ``attitude``: heading, yaw rate) stamped
        ``stamp_ms`` (FC time)."""
        last = self.last_ms
        rebooted = last is not None and stamp_ms < last - REBOOT_BACKSTEP_S * 1000
        if rebooted:
            self._clear()
        elif last is not None and stamp_ms < last:
            return Merged(used=False)  # late (reordered) message: older than what was already used
        self.last_ms = stamp_ms  # newer, or the first after a reboot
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
