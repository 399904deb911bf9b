"""The estimator's measurement noise from what the flight controller says about its GNSS fix (pure: fields in,
``SensorModel`` out).

ArduPilot reports each receiver in GPS_RAW_INT (the first) and GPS2_RAW (the second): ``fix_type``
(``GPS_FIX_TYPE``: 3 3-D, 4 DGPS, 5 RTK float, 6 RTK fixed; 0-2 no usable fix), and in the MAVLink 2 extensions
``h_acc`` (mm), ``vel_acc`` (mm/s) and ``hdg_acc`` (degE5) from the receiver's own accuracy estimate, 0 = unknown.
We read ``h_acc`` and ``vel_acc`` as horizontal RMS errors (both axes together, u-blox's hAcc / sAcc), so the
per-axis standard deviation is ``acc / sqrt(2)``; ``hdg_acc`` is the GNSS (moving-baseline) heading's accuracy,
reported only when the receiver gives a heading.

The model (:func:`reported_sensors`):

- the fix type picks a grade (``usvcore.gnss_grades.GRADES``: the ``rtk`` preset for RTK fixed, ``rtk-float``,
  ``dgps``, ``gnss`` for 3-D), which gives the position and velocity noise, its white / wander split and the update
  rate;
- a known ``h_acc`` / ``vel_acc`` rescales them (the white and wander parts keep the grade's proportions);
- heading and gyro come from the configured preset (the compass and the IMU do not change with the fix), and a
  known ``hdg_acc`` replaces the heading noise;
- no fix, no report or one older than ``MAX_REPORT_AGE_S``: the configured preset as it is (the fallback).

With two receivers the better one counts (higher fix type, then the smaller ``h_acc``), as ArduPilot's
``GPS_AUTO_SWITCH`` = 1 makes the better one primary. Every field is checked where it enters
(:func:`gnss_report`): a value no receiver reports is refused with the field named; without a 3-D fix the
accuracies are not used (a receiver without a fix may report kilometres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from usvcore.gnss_grades import FIX_3D, GRADES, MAX_FIX_TYPE
from usvcore.sensors import GNSS, SensorModel

#: a report older than this (flight-controller time, s) no longer describes the fix
MAX_REPORT_AGE_S = 5.0
#: accuracies beyond these are no receiver's estimate of a usable fix: the report is refused
MAX_H_ACC_M = 1000.0
MAX_VEL_ACC_M_S = 50.0
MAX_HDG_ACC_RAD = math.pi
#: uint32 all ones: some receivers' "unknown" for an accuracy (read as unknown, like 0)
UINT32_UNKNOWN = 0xFFFFFFFF


class GnssReportError(ValueError):
    """A GPS_RAW_INT / GPS2_RAW field no receiver reports (the message names the field)."""


@dataclass(frozen=True)
class GnssReport:
    """One receiver's report: flight-controller time (s), fix type, accuracies in SI units (None = unknown)."""

    time_s: float
    fix_type: int
    h_acc_m: float | None = None
    vel_acc_m_s: float | None = None
    hdg_acc_rad: float | None = None
    source: str = "GPS_RAW_INT"

    @property
    def usable(self) -> bool:
        """A 3-D fix or better."""
        return self.fix_type >= FIX_3D


def _integer(source: str, name: str, value: object, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise GnssReportError(f"{source}.{name} {value!r} is not an integer")
    if value != int(value) or not 0 <= value <= high:
        raise GnssReportError(f"{source}.{name} {value!r} is out of range [0, {high}]")
    return int(value)


def _accuracy(source: str, name: str, value: object, scale: float, limit: float, unit: str) -> float | None:
    raw = _integer(source, name, value, UINT32_UNKNOWN)
    if raw in (0, UINT32_UNKNOWN):
        return None
    accuracy = raw * scale
    if accuracy > limit:
        raise GnssReportError(f"{source}.{name} {raw} is {accuracy:g} {unit}: no usable fix reports more than "
                              f"{limit:g} {unit}")  # fmt: skip
    return accuracy


def gnss_report(time_usec: object, fix_type: object, h_acc_mm: object = 0, vel_acc_mm_s: object = 0,
                hdg_acc_deg_e5: object = 0, *, source: str = "GPS_RAW_INT") -> GnssReport:  # fmt: skip
    """The checked report of one GPS_RAW_INT / GPS2_RAW (its wire fields); GnssReportError names a bad field."""
    usec = _integer(source, "time_usec", time_usec, 2**64 - 1)
    fix = _integer(source, "fix_type", fix_type, MAX_FIX_TYPE)
    if fix < FIX_3D:  # without a fix a receiver's accuracies may be anything (u-blox: kilometres): not used
        for name, value in (("h_acc", h_acc_mm), ("vel_acc", vel_acc_mm_s), ("hdg_acc", hdg_acc_deg_e5)):
            _integer(source, name, value, UINT32_UNKNOWN)
        return GnssReport(usec / 1e6, fix, source=source)
    h_acc = _accuracy(source, "h_acc", h_acc_mm, 1e-3, MAX_H_ACC_M, "m")
    vel_acc = _accuracy(source, "vel_acc", vel_acc_mm_s, 1e-3, MAX_VEL_ACC_M_S, "m/s")
    hdg_acc = _accuracy(source, "hdg_acc", hdg_acc_deg_e5, math.radians(1e-5), MAX_HDG_ACC_RAD, "rad")
    return GnssReport(usec / 1e6, fix, h_acc, vel_acc, hdg_acc, source)


def better(a: GnssReport | None, b: GnssReport | None) -> GnssReport | None:
    """The better of two receivers' reports (higher fix type, then the smaller h_acc; an unknown h_acc last)."""
    if a is None or b is None:
        return a if b is None else b
    if a.fix_type != b.fix_type:
        return a if a.fix_type > b.fix_type else b
    a_acc = a.h_acc_m if a.h_acc_m is not None else math.inf
    b_acc = b.h_acc_m if b.h_acc_m is not None else math.inf
    return b if b_acc < a_acc else a


def reported_sensors(report: GnssReport | None, fallback: SensorModel, time_s: float | None = None) -> SensorModel:
    """The measurement noise a report implies (see the module docstring); ``fallback`` without a usable, fresh one.

    ``time_s`` is the sample's flight-controller time: a report older than ``MAX_REPORT_AGE_S`` is ignored (the
    flight controller's clock, so that a reboot, whose clock starts again, does not keep an old report alive)."""
    if report is None or not report.usable:
        return fallback
    if time_s is not None and not -MAX_REPORT_AGE_S <= time_s - report.time_s <= MAX_REPORT_AGE_S:
        return fallback
    grade = GRADES.get(report.fix_type, GNSS)
    white, wander, velocity = grade.position_white_m, grade.position_wander_m, grade.velocity_std_m_s
    if report.h_acc_m is not None:
        scale = report.h_acc_m / math.sqrt(2.0) / grade.position_std_m
        white, wander = white * scale, wander * scale
    if report.vel_acc_m_s is not None:
        velocity = report.vel_acc_m_s / math.sqrt(2.0)
    heading = report.hdg_acc_rad if report.hdg_acc_rad is not None else fallback.heading_std_rad
    model = fallback.with_(name=f"{grade.name} (reported)", position_white_m=white, position_wander_m=wander,
                           position_wander_time_s=grade.position_wander_time_s, velocity_std_m_s=velocity,
                           heading_std_rad=heading, gnss_rate_hz=grade.gnss_rate_hz)  # fmt: skip
    return model
