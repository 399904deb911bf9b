"""sim.ekf_status and the EKF_STATUS_REPORT of the simulated flight controller: flags and EKF3's normalised test
ratios (innovation / (gate * innovation sd)) from the receiver's grade, healthy (well below 1) on every grade and
across an RTK loss, no absolute position without a fix."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from sim import telemetry
from sim.config import SensorConfig
from sim.ekf_status import FLAGS_FIX, FLAGS_NO_FIX, POS_GATE, POSNE_NOISE_M, ekf_status_report, innovation_ratio
from sim.sensors import Sensors
from sim.vessel import ActuatorCommand, VesselState
from usvcore.geo import LocalFrame


def test_the_ratio_is_ekf3s():
    # |innovation| / (gate * sqrt(2 R)), R = max(accuracy, floor)^2: a 5-sigma innovation reads 1
    assert innovation_ratio(POS_GATE * math.sqrt(2.0) * 0.8, 0.8, POSNE_NOISE_M, POS_GATE) == pytest.approx(1.0)
    assert innovation_ratio(1.0, 0.02, POSNE_NOISE_M, POS_GATE) == pytest.approx(1.0 / (POS_GATE * math.sqrt(2) * 0.5))


def test_the_flags_with_and_without_a_fix():
    report = ekf_status_report(3, 1200, 70, 0.3, 0.05)
    assert report.flags == FLAGS_FIX and report.flags & M.EKF_POS_HORIZ_ABS
    assert report.pos_horiz_variance == pytest.approx(0.3 / (POS_GATE * math.sqrt(2.0) * 1.2))
    lost = ekf_status_report(1, 0, 0, 0.0, 0.0)
    assert lost.flags == FLAGS_NO_FIX and not lost.flags & M.EKF_POS_HORIZ_ABS


@pytest.mark.parametrize("preset, schedule", [("ideal", ""), ("rtk", ""), ("gnss", ""), ("phone", ""),
                                              ("rtk", "20:gnss, 40:rtk")])  # fmt: skip
def test_the_simulators_ratios_are_healthy_on_every_grade(preset, schedule):
    sensors = Sensors(SensorConfig(preset=preset, schedule=schedule), LocalFrame(45.0, 126.0),
                      np.random.default_rng(3))  # fmt: skip
    ratios = []
    for k in range(3000):  # 60 s
        m = sensors.measure(k * 0.02, VesselState(u_m_s=2.0), ActuatorCommand(), (0.1, 0.0))
        r = ekf_status_report(m.fix_type, m.h_acc_mm, m.vel_acc_mm_s, m.position_innovation_m,
                              m.velocity_innovation_m_s)  # fmt: skip
        assert r.flags == FLAGS_FIX
        ratios.append((r.pos_horiz_variance, r.velocity_variance))
    worst = np.max(ratios, axis=0)
    assert np.all(worst < 0.5), worst
    if preset != "ideal":
        assert np.all(worst > 0.0), worst  # a noisy receiver's fixes do not agree exactly


def test_the_builder_sends_the_snapshots_report_in_extra3():
    assert telemetry.GROUP_OF[M.MAVLINK_MSG_ID_EKF_STATUS_REPORT] == "EXTRA3"
    snap = telemetry.Snapshot(time_s=1.0, unix_time_s=0.0, lat_deg=45.0, lon_deg=126.0, alt_m=0.0, north_m=0.0,
                              east_m=0.0, heading_rad=0.0, yaw_rate_rad_s=0.0, ground_speed_m_s=0.0, course_rad=0.0,
                              rudder_norm=0.0, throttle=0.0, mode=telemetry.Mode.MANUAL, armed=False, failsafe=False,
                              mission_seq=0, mission_count=0, gps_fix_type=6, gps_h_acc_mm=28, gps_vel_acc_mm_s=28,
                              gps_position_innovation_m=0.1, gps_velocity_innovation_m_s=0.0)  # fmt: skip
    msg = telemetry.BUILDERS[M.MAVLINK_MSG_ID_EKF_STATUS_REPORT](snap)
    assert msg.flags == FLAGS_FIX
    assert msg.pos_horiz_variance == pytest.approx(0.1 / (POS_GATE * math.sqrt(2.0) * POSNE_NOISE_M))
