"""What the flight controller's EKF says about its position fix (EKF_STATUS_REPORT), as a health signal for the
estimator's measurement noise (pure: fields in, ``SensorModel`` out).

ArduPilot's EKF3 fills EKF_STATUS_REPORT (``NavEKF3_core::send_status_report``) with its filter-status flags and,
despite the field names, not variances in m^2 but *normalised innovation test ratios* (``getVariances``:
``sqrt(posTestRatio)``, with ``posTestRatio = |innovation|^2 / (gate^2 * innovation variance)``, the gate
EK3_POS_I_GATE = 5 standard deviations by default): below 1 the GPS passes the EKF's consistency check, above 1 it
is rejected (docs/design/ardupilot.md#ekf-status-report). A ratio says how well the fix agrees with the EKF's own
prediction, not how many metres it is off, so it is not a noise: a receiver of any grade whose EKF is well tuned
reads about 0.2. What it can honestly mean is used here (:func:`degraded_sensors`):

- ``pos_horiz_variance`` > 1 (the EKF is rejecting the GPS position) or the EKF_POS_HORIZ_ABS flag cleared (no
  absolute horizontal position: the fix is lost, dead reckoning, or the filter is not initialised): the position
  the flight controller reports is worse than its receiver's report says. The position noise is inflated to the
  next worse grade (``GRADES_BY_POSITION``), the rest of the model kept;
- healthy again for ``HEALTHY_HOLD_S`` (a rejection flickers as single fixes pass and fail): back to the model
  the receiver's report gives, taken in over the follower's ramp like any better noise;
- no report, or one older than ``MAX_STATUS_AGE_S`` (a flight controller that does not send it): nothing known,
  the receiver's report alone counts.

Every field is checked where it enters (:func:`ekf_status`): finite, >= 0, the flags a uint16.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from usvcore.gnss_grades import DGPS, RTK_FLOAT
from usvcore.sensors import GNSS, PHONE, RTK, SensorModel

#: EKF_STATUS_FLAGS (MAVLink ardupilotmega.xml)
EKF_POS_HORIZ_ABS = 16
EKF_UNINITIALIZED = 1024
#: a test ratio above this: the EKF rejects the measurement (ArduPilot: ``posTestRatio < 1`` passes)
REJECTED_RATIO = 1.0
#: a ratio beyond this is no EKF's (a rejected 50 m glitch at a 0.5 m noise reads about 14): refused as garbage
MAX_RATIO = 1e4
#: a status older than this (the flight controller's time, s) no longer describes the EKF
MAX_STATUS_AGE_S = 5.0
#: healthy this long (FC s) before the position noise goes back to the receiver's
HEALTHY_HOLD_S = 5.0
#: the grades from the best position to the worst: a degraded fix takes the next worse one
GRADES_BY_POSITION = (RTK, RTK_FLOAT, DGPS, GNSS, PHONE)
#: beyond the worst grade a degraded fix's position noise is multiplied by this
WORST_GRADE_INFLATION = 2.0
_FIELDS = ("velocity_variance", "pos_horiz_variance", "pos_vert_variance", "compass_variance", "terrain_alt_variance")


class EkfStatusError(ValueError):
    """An EKF_STATUS_REPORT field no EKF reports (the message names the field)."""


@dataclass(frozen=True)
class EkfStatus:
    """One EKF_STATUS_REPORT: its flags and the horizontal test ratios, stamped with the flight controller's time
    at arrival (s; the message carries none), None when no sample has arrived yet."""

    flags: int
    velocity_ratio: float
    position_ratio: float
    time_s: float | None = None

    @property
    def problem(self) -> str | None:
        """Why the EKF's horizontal position is not to be trusted now, None when it is."""
        if self.flags & EKF_UNINITIALIZED:
            return "EKF not initialised"
        if not self.flags & EKF_POS_HORIZ_ABS:
            return "EKF has no absolute position"
        if self.position_ratio > REJECTED_RATIO:
            return f"EKF rejecting GPS position (test ratio {self.position_ratio:.2f})"
        return None


def ekf_status(flags: object, velocity_variance: object, pos_horiz_variance: object, pos_vert_variance: object = 0.0,
               compass_variance: object = 0.0, terrain_alt_variance: object = 0.0,
               time_s: float | None = None) -> EkfStatus:  # fmt: skip
    """The checked status of one EKF_STATUS_REPORT (its wire fields); EkfStatusError names a bad field."""
    if isinstance(flags, bool) or not isinstance(flags, int) or not 0 <= flags <= 0xFFFF:
        raise EkfStatusError(f"EKF_STATUS_REPORT.flags {flags!r} is not a uint16")
    values = (velocity_variance, pos_horiz_variance, pos_vert_variance, compass_variance, terrain_alt_variance)
    for name, value in zip(_FIELDS, values, strict=True):
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise EkfStatusError(f"EKF_STATUS_REPORT.{name} {value!r} is not a finite number")
        if not 0.0 <= value <= MAX_RATIO:
            raise EkfStatusError(f"EKF_STATUS_REPORT.{name} {value!r} is out of range [0, {MAX_RATIO:g}] "
                                 "(a normalised test ratio)")  # fmt: skip
    assert isinstance(velocity_variance, int | float) and isinstance(pos_horiz_variance, int | float)  # checked above
    return EkfStatus(flags, float(velocity_variance), float(pos_horiz_variance), time_s)


def worse_position(model: SensorModel) -> SensorModel:
    """``model`` with the position noise of the next worse grade (white, wander and its time; the rest kept)."""
    worse = next((g for g in GRADES_BY_POSITION if g.position_std_m > model.position_std_m), None)
    if worse is None:
        white = model.position_white_m * WORST_GRADE_INFLATION
        wander = model.position_wander_m * WORST_GRADE_INFLATION
        wander_time = model.position_wander_time_s
    else:
        white, wander, wander_time = worse.position_white_m, worse.position_wander_m, worse.position_wander_time_s
    return model.with_(name=f"{model.name}, EKF degraded", position_white_m=white, position_wander_m=wander,
                       position_wander_time_s=wander_time)  # fmt: skip


class EkfHealth:
    """The EKF's verdict on the position fix over time: degraded at the first bad status, healthy again after
    ``HEALTHY_HOLD_S`` of good ones (flight-controller time)."""

    def __init__(self) -> None:
        self.problem: str | None = None  # why the fix is degraded now, None when healthy
        self._healthy_since: float | None = None

    def update(self, status: EkfStatus | None, time_s: float) -> str | None:
        """The problem now (None: healthy or nothing known) given the latest status at FC time ``time_s``."""
        fresh = status is not None and (status.time_s is None or
                                        -MAX_STATUS_AGE_S <= time_s - status.time_s <= MAX_STATUS_AGE_S)  # fmt: skip
        problem = status.problem if fresh and status is not None else None
        if problem is not None:
            self.problem, self._healthy_since = problem, None
        elif self.problem is not None:
            if not fresh:  # no word from the EKF any more: nothing known, the receiver's report counts
                self.problem = self._healthy_since = None
            elif self._healthy_since is None or time_s < self._healthy_since:
                self._healthy_since = time_s
            elif time_s - self._healthy_since >= HEALTHY_HOLD_S:
                self.problem = self._healthy_since = None
        return self.problem


def degraded_sensors(model: SensorModel, problem: str | None) -> SensorModel:
    """``model`` as it is without a problem, with the next worse grade's position noise with one."""
    return model if problem is None else worse_position(model)
