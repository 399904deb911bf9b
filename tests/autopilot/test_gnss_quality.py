"""autopilot.gnss_quality: the estimator's measurement noise from GPS_RAW_INT / GPS2_RAW as ArduPilot reports them,
checked where the fields enter; the simulator's report of a grade read back as that grade."""

import math

import pytest

from autopilot.gnss_quality import (
    MAX_REPORT_AGE_S,
    GnssReport,
    GnssReportError,
    better,
    gnss_report,
    reported_sensors,
)
from usvcore.gnss_grades import DGPS, RTK_FLOAT, sensor_accuracies
from usvcore.sensors import GNSS, PHONE, RTK


def test_fields_in_wire_units_become_si_and_zero_is_unknown():
    r = gnss_report(12_500_000, 6, 28, 20, 30000)
    assert (r.time_s, r.fix_type) == (12.5, 6)
    assert r.h_acc_m == pytest.approx(0.028) and r.vel_acc_m_s == pytest.approx(0.02)
    assert r.hdg_acc_rad == pytest.approx(math.radians(0.3))
    unknown = gnss_report(1, 3, 0, 0xFFFFFFFF, 0, source="GPS2_RAW")
    assert (unknown.h_acc_m, unknown.vel_acc_m_s, unknown.hdg_acc_rad, unknown.source) == (None, None, None, "GPS2_RAW")


def test_without_a_fix_the_accuracies_are_not_used_nor_refused():
    # a u-blox receiver without a fix reports an hAcc of kilometres: that is no fault
    report = gnss_report(1, 1, 4_000_000, 100_000, 0)
    assert (report.h_acc_m, report.vel_acc_m_s, report.usable) == (None, None, False)
    with pytest.raises(GnssReportError, match="h_acc -1"):
        gnss_report(1, 1, -1)


@pytest.mark.parametrize(
    ("fields", "message"),
    [((1, 9), "fix_type 9 is out of range"), ((1, math.nan), "fix_type nan is not an integer"),
     ((1, 3, -5), "h_acc -5 is out of range"), ((1, 3, 2_000_000), "h_acc 2000000 is 2000 m"),
     ((1, 3, 100, 60_000), "vel_acc 60000 is 60 m/s"), ((1, 3, 100, 100, 20_000_000), "hdg_acc"),
     ((-1, 3), "time_usec -1"), ((1, 3.5), "fix_type 3.5"), ((1, True), "not an integer")],
)  # fmt: skip
def test_values_no_receiver_reports_are_refused_naming_the_field(fields, message):
    with pytest.raises(GnssReportError, match="GPS_RAW_INT") as info:
        gnss_report(*fields)
    assert message in str(info.value)


@pytest.mark.parametrize(("fix", "grade"), [(6, RTK), (5, RTK_FLOAT), (4, DGPS), (3, GNSS)])
def test_the_fix_type_picks_the_grade_and_the_heading_stays_the_presets(fix, grade):
    model = reported_sensors(GnssReport(10.0, fix), PHONE, 10.0)
    assert model.position_std_m == pytest.approx(grade.position_std_m)
    assert model.velocity_std_m_s == grade.velocity_std_m_s and model.gnss_rate_hz == grade.gnss_rate_hz
    assert model.heading_std_rad == PHONE.heading_std_rad and model.gyro_std_rad_s == PHONE.gyro_std_rad_s


def test_accuracies_rescale_the_grade_and_a_gnss_heading_replaces_the_compass():
    model = reported_sensors(GnssReport(0.0, 3, h_acc_m=0.5, vel_acc_m_s=0.1, hdg_acc_rad=0.01), GNSS)
    assert model.position_std_m == pytest.approx(0.5 / math.sqrt(2.0))
    assert model.position_white_m / model.position_wander_m == pytest.approx(GNSS.position_white_m /
                                                                             GNSS.position_wander_m)  # fmt: skip
    assert model.velocity_std_m_s == pytest.approx(0.1 / math.sqrt(2.0)) and model.heading_std_rad == 0.01


@pytest.mark.parametrize("report", [None, GnssReport(10.0, 2), GnssReport(10.0, 0, h_acc_m=0.01),
                                    GnssReport(10.0 - MAX_REPORT_AGE_S - 0.1, 6)])  # fmt: skip
def test_no_usable_or_fresh_report_falls_back_to_the_preset(report):
    assert reported_sensors(report, GNSS, 10.0) is GNSS


def test_the_better_receiver_counts():
    rtk, gnss = GnssReport(1.0, 6, 0.03), GnssReport(1.0, 3, 0.8, source="GPS2_RAW")
    assert better(rtk, gnss) is rtk and better(gnss, rtk) is rtk and better(None, gnss) is gnss
    small, unknown = GnssReport(1.0, 3, 0.5), GnssReport(1.0, 3)
    assert better(unknown, small) is small and better(small, unknown) is small


@pytest.mark.parametrize("preset", [RTK, GNSS, PHONE])
def test_what_the_simulator_reports_reads_back_as_its_grade(preset):
    fix, h_acc, vel_acc, hdg_acc = sensor_accuracies(preset)
    model = reported_sensors(gnss_report(0, fix, h_acc, vel_acc, hdg_acc), GNSS)
    assert model.position_std_m == pytest.approx(preset.position_std_m, rel=0.02)
    assert model.velocity_std_m_s == pytest.approx(preset.velocity_std_m_s, rel=0.02)
    assert model.heading_std_rad == pytest.approx(preset.heading_std_rad if fix == 6 else GNSS.heading_std_rad,
                                                  rel=0.01)  # fmt: skip
