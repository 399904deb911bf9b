"""autopilot.ekf_health: EKF_STATUS_REPORT's flags and normalised test ratios as a health signal for the position
noise (checked where they enter; degraded at once, healthy again after a hold; stale or absent: nothing known)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from autopilot.ekf_health import (
    EKF_POS_HORIZ_ABS,
    EKF_UNINITIALIZED,
    HEALTHY_HOLD_S,
    MAX_STATUS_AGE_S,
    EkfHealth,
    EkfStatus,
    EkfStatusError,
    degraded_sensors,
    ekf_status,
    worse_position,
)
from usvcore.gnss_grades import DGPS, RTK_FLOAT
from usvcore.sensors import GNSS, PHONE, RTK

HEALTHY = M.EKF_ATTITUDE | M.EKF_VELOCITY_HORIZ | M.EKF_POS_HORIZ_REL | M.EKF_POS_HORIZ_ABS


def test_the_flags_are_mavlinks():
    assert (EKF_POS_HORIZ_ABS, EKF_UNINITIALIZED) == (M.EKF_POS_HORIZ_ABS, M.EKF_UNINITIALIZED)


def test_a_status_is_checked_field_by_field():
    status = ekf_status(HEALTHY, 0.1, 0.2, 0.3, 0.05, 0.0, 12.0)
    assert status == EkfStatus(HEALTHY, 0.1, 0.2, 12.0) and status.problem is None
    bad = [
        ((HEALTHY, math.nan, 0.2), "velocity_variance"),
        ((HEALTHY, 0.1, -0.1), "pos_horiz_variance"),
        ((HEALTHY, 0.1, math.inf), "pos_horiz_variance"),
        ((HEALTHY, 0.1, 0.2, 1e9), "pos_vert_variance"),
        ((HEALTHY, 0.1, 0.2, 0.0, "x"), "compass_variance"),
        ((70000, 0.1, 0.2), "flags"),
        ((True, 0.1, 0.2), "flags"),
    ]
    for args, field in bad:
        with pytest.raises(EkfStatusError, match=f"EKF_STATUS_REPORT.{field}"):
            ekf_status(*args)


def test_what_makes_the_position_untrustworthy():
    assert EkfStatus(HEALTHY, 0.5, 0.99).problem is None
    assert "rejecting GPS position (test ratio 1.50)" in (EkfStatus(HEALTHY, 0.1, 1.5).problem or "")
    assert "no absolute position" in (EkfStatus(HEALTHY & ~M.EKF_POS_HORIZ_ABS, 0.1, 0.1).problem or "")
    assert "not initialised" in (EkfStatus(HEALTHY | M.EKF_UNINITIALIZED, 0.1, 0.1).problem or "")
    assert EkfStatus(HEALTHY, 3.0, 0.2).problem is None  # the velocity's ratio does not judge the position


def test_a_degraded_fix_takes_the_next_worse_grades_position_noise_and_keeps_the_rest():
    assert [worse_position(g).position_std_m for g in (RTK, RTK_FLOAT, DGPS, GNSS)] == \
        [RTK_FLOAT.position_std_m, DGPS.position_std_m, GNSS.position_std_m, PHONE.position_std_m]  # fmt: skip
    worst = worse_position(PHONE)
    assert worst.position_std_m == pytest.approx(2.0 * PHONE.position_std_m)
    model = worse_position(RTK)
    assert (model.velocity_std_m_s, model.heading_std_rad, model.gyro_std_rad_s, model.gnss_rate_hz) == \
        (RTK.velocity_std_m_s, RTK.heading_std_rad, RTK.gyro_std_rad_s, RTK.gnss_rate_hz)  # fmt: skip
    assert model.name == "rtk, EKF degraded"
    assert degraded_sensors(GNSS, None) is GNSS
    assert degraded_sensors(GNSS, "EKF has no absolute position").position_std_m == PHONE.position_std_m


def test_degraded_at_once_healthy_again_after_the_hold():
    health = EkfHealth()
    assert health.update(None, 0.0) is None  # nothing known
    assert health.update(EkfStatus(HEALTHY, 0.1, 0.2, 1.0), 1.0) is None
    assert "rejecting" in (health.update(EkfStatus(HEALTHY, 0.1, 1.2, 2.0), 2.0) or "")
    good = EkfStatus(HEALTHY, 0.1, 0.2, 3.0)
    assert health.update(good, 3.0) is not None  # one good status is not enough
    assert health.update(EkfStatus(HEALTHY, 0.1, 0.2, 5.0), 5.0) is not None
    assert "rejecting" in (health.update(EkfStatus(HEALTHY, 0.1, 2.0, 6.0), 6.0) or "")  # flickers: the hold restarts
    assert health.update(EkfStatus(HEALTHY, 0.1, 0.2, 7.0), 7.0) is not None
    assert health.update(EkfStatus(HEALTHY, 0.1, 0.2, 7.0 + HEALTHY_HOLD_S - 0.1), 7.0 + HEALTHY_HOLD_S - 0.1)
    assert health.update(EkfStatus(HEALTHY, 0.1, 0.2, 7.0 + HEALTHY_HOLD_S), 7.0 + HEALTHY_HOLD_S) is None


def test_a_stale_status_counts_for_nothing():
    health = EkfHealth()
    bad = EkfStatus(HEALTHY & ~M.EKF_POS_HORIZ_ABS, 0.0, 0.0, 10.0)
    assert health.update(bad, 10.0) is not None
    assert health.update(bad, 10.0 + MAX_STATUS_AGE_S + 0.1) is None  # the EKF fell silent: the receiver counts
    assert EkfHealth().update(bad, 10.0 + MAX_STATUS_AGE_S + 0.1) is None
    assert EkfHealth().update(bad, 10.0 - MAX_STATUS_AGE_S - 0.1) is None  # a reboot's clock started again
    assert EkfHealth().update(EkfStatus(bad.flags, 0.0, 0.0, None), 99.0) is not None  # before any sample: taken
