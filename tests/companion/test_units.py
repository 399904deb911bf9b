"""The companion's pure parts: config, mission -> path, the engage guard, the back-ends' messages, telemetry checks,
track metrics, logs and the plot (no processes)."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from autopilot.companion.backends import Backend, SteeringOutput, pwm, throttle_for, thrust_for, yaw_rate_target
from autopilot.companion.config import CompanionConfig, load_config, to_toml
from autopilot.companion.engage import FcView, engage_refusal
from autopilot.companion.link import TelemetryError, attitude_fields, ekf_fields, gnss_fields, position_fields
from autopilot.companion.log import EngagementLog, StepRecord, read_log
from autopilot.companion.metrics import track_errors
from autopilot.companion.mission_plan import RoutePlanError, StationHold, plan_mission
from autopilot.config import HEU3
from autopilot.path import WaypointPath
from gcs import load_mission
from tests.companion.harness import MISSION_FILES, MISSIONS
from usvcore.geo import LocalFrame
from usvcore.mission import MissionItem
from usvcore.typed_config import ConfigError

HOME = (45.0, 10.0)
FRAME = LocalFrame(*HOME)


def wp(seq: int, north: float, east: float) -> MissionItem:
    lat, lon = FRAME.to_wgs84(north, east)
    return MissionItem(seq, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, x=lat, y=lon)


def home() -> MissionItem:
    return MissionItem(0, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, x=HOME[0], y=HOME[1])


def item(seq: int, command: int, **fields) -> MissionItem:
    return MissionItem(seq, command, M.MAV_FRAME_MISSION, **fields)


# --- config -----------------------------------------------------------------------------------------------------
def test_config_defaults_fly_heu3_with_the_recommended_controller():
    config = load_config()
    assert config.backend == "steering"
    assert config.model() == HEU3
    assert config.controller_config().name == "recommended"
    assert config.timeouts.telemetry_stale_s == 0.5


def test_config_file_and_overrides(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('backend = "yaw-rate"\n[yaw_rate]\nK = 0.9\nT_s = 0.7\n[controller]\npreset = "paper"\n')
    config = load_config(path, ["controller.use_observer=false", "controller.np=5", "cruise_speed_m_s=2"])
    assert config.model().K == 0.9 and config.model().T == 0.7 and config.model().U == 2.0
    ctrl = config.controller_config()
    assert (ctrl.np_, ctrl.nc, ctrl.use_observer) == (5, 1, False)
    assert ctrl.rudder_limit_rad == pytest.approx(math.radians(20.0))  # the yaw-rate command limit


def test_config_round_trips_through_toml(tmp_path):
    config = load_config(overrides=["backend=yaw-rate", "guidance.turn_radius_m=7.5", "controller.nc=4"])
    path = tmp_path / "c.toml"
    path.write_text(to_toml(config))
    assert load_config(path) == config


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["backend=rudder"], "backend = 'rudder' is not one of 'steering', 'yaw-rate'"),
        (["steering.K_1_s=nan"], "steering.K_1_s = nan is out of range"),
        (["timeouts.telemetry_stale_s=-1"], "timeouts.telemetry_stale_s = -1.0 is out of range"),
        (["controller.npp=3"], "unknown key 'controller.npp' (did you mean 'np'?)"),
        (["controller.nc=3.5"], "controller.nc = 3.5 must be an integer"),
        (["controller.use_observer=1"], "controller.use_observer = 1 must be true or false"),
        (["steering.throttle_channel=1"], "steering.steering_channel and steering.throttle_channel are both 1"),
        (["controller.np=2", "controller.nc=5"], "controller: control horizon nc must be an integer"),
        (["steering=3"], "steering must be a table"),
        (["nonsense"], "must look like 'section.key=value'"),
    ],
)
def test_config_errors_name_the_key(overrides, message):
    with pytest.raises(ConfigError) as info:
        load_config(overrides=overrides).controller_config()
    assert message in str(info.value)


def test_config_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[steering\n")
    with pytest.raises(ConfigError, match="is not valid TOML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="cannot read config file"):
        load_config(tmp_path / "missing.toml")
    bad.write_text("[guidance]\nacceptance_radius_m = -2\n")
    with pytest.raises(ConfigError, match=r"bad.toml: guidance.acceptance_radius_m = -2.0 is out of range"):
        load_config(bad)


# --- mission -> path ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", MISSION_FILES)
def test_every_shared_mission_plans(name):
    plan = plan_mission(load_mission(MISSIONS / name).items, 1)
    assert len(plan.path) >= 4
    assert len(plan.speeds_m_s) == len(plan.path)


def test_change_speed_applies_to_the_waypoints_after_it():
    items = [home(), wp(1, 10, 0), item(2, M.MAV_CMD_DO_CHANGE_SPEED, param1=1, param2=2.5), wp(3, 20, 0),
             item(4, M.MAV_CMD_DO_CHANGE_SPEED, param2=-1), wp(5, 30, 0),
             item(6, M.MAV_CMD_DO_CHANGE_SPEED, param2=99.0), wp(7, 40, 0)]  # fmt: skip
    plan = plan_mission(items, 1)
    assert plan.speeds_m_s == (None, 2.5, 2.5, 2.5)
    assert any("speed 99.0 m/s is not in (0, 20]: ignored" in n for n in plan.notes)


def test_do_jump_is_unrolled_and_a_jump_for_ever_is_cut():
    items = [home(), wp(1, 10, 0), wp(2, 10, 10), item(3, M.MAV_CMD_DO_JUMP, param1=1, param2=2), wp(4, 0, 10)]
    plan = plan_mission(items, 1)
    assert [w.sources[-1] for w in plan.path.waypoints] == [1, 2, 1, 2, 1, 2, 4]
    forever = items[:3] + [item(3, M.MAV_CMD_DO_JUMP, param1=1, param2=-1)]
    plan = plan_mission(forever, 1, max_waypoints=9)
    assert len(plan.path) == 9
    assert any("cut there" in n for n in plan.notes)
    bad = items[:3] + [item(3, M.MAV_CMD_DO_JUMP, param1=42, param2=1), wp(4, 0, 10)]
    assert any("jump target 42" in n for n in plan_mission(bad, 1).notes)


def test_items_a_boat_cannot_fly_are_skipped_with_a_note():
    items = [home(), MissionItem(1, M.MAV_CMD_NAV_TAKEOFF, M.MAV_FRAME_GLOBAL_RELATIVE_ALT), wp(2, 10, 0),
             MissionItem(3, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, x=0.0, y=0.0),
             MissionItem(4, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_LOCAL_NED, x=5.0, y=5.0),
             MissionItem(5, 31999, M.MAV_FRAME_MISSION),  # not a MAVLink command
             MissionItem(6, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, x=91.0, y=0.0),
             item(7, M.MAV_CMD_CONDITION_DELAY, param1=5), wp(8, 10, 10),
             MissionItem(9, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_FRAME_MISSION), wp(10, 50, 50)]  # fmt: skip
    plan = plan_mission(items, 1)
    assert [w.sources for w in plan.path.waypoints] == [(2,), (8,), (9,)]
    assert plan.path.waypoints[-1].north_m == pytest.approx(0.0, abs=1e-6), "RTL ends at home"
    notes = "\n".join(plan.notes)
    for text in ("item 1 (NAV_TAKEOFF): a boat cannot fly it", "item 3 (NAV_WAYPOINT): position 0, 0",
                 "item 4 (NAV_WAYPOINT): frame 1 has no fixed position", "item 5 (command 31999): refused",
                 "item 6 (NAV_WAYPOINT): refused (MAV_MISSION_INVALID_PARAM5_X)",
                 "item 7 (CONDITION_DELAY): not run by the companion"):  # fmt: skip
        assert text in notes


def test_loiter_items_are_station_holds_and_nothing_after_loiter_unlim_is_flown():
    def loiter(seq: int, command: int, north: float, param1: float = 0.0, param4: float = 0.0) -> MissionItem:
        lat, lon = FRAME.to_wgs84(north, 0.0)
        return MissionItem(seq, command, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, x=lat, y=lon, param1=param1, param4=param4)

    loiter_time = loiter(2, M.MAV_CMD_NAV_LOITER_TIME, 20, param1=30.0)
    fixed = loiter(3, M.MAV_CMD_NAV_LOITER_TIME, 30, param1=5.0, param4=270.0)
    unlim = loiter(4, M.MAV_CMD_NAV_LOITER_UNLIM, 40, param4=math.nan)
    plan = plan_mission([home(), wp(1, 10, 0), loiter_time, fixed, unlim, wp(5, 50, 0)], 1)
    assert [w.sources[-1] for w in plan.path.waypoints] == [1, 2, 3, 4], "LOITER_UNLIM ends the path"
    assert plan.holds == (None, StationHold(2, 30.0, None), StationHold(3, 5.0, math.radians(270.0)),
                          StationHold(4, math.inf, None))  # fmt: skip
    assert plan.hold_at(3).unlimited and plan.hold_at(9) is None
    assert not any("waypoint" in n for n in plan.notes), plan.notes
    # param4 0 is "unset" (most planners write it): into the current; due north is 360
    north = loiter(2, M.MAV_CMD_NAV_LOITER_TIME, 20, param1=1.0, param4=360.0)
    zero = loiter(2, M.MAV_CMD_NAV_LOITER_TIME, 20, param1=1.0, param4=0.0)
    assert plan_mission([home(), wp(1, 10, 0), north], 1).holds[1].heading_rad == pytest.approx(2 * math.pi)
    assert plan_mission([home(), wp(1, 10, 0), zero], 1).holds[1].heading_rad is None


def test_plan_starts_at_the_current_item_and_refuses_what_cannot_be_flown():
    items = [home(), wp(1, 10, 0), wp(2, 20, 0), wp(3, 30, 0)]
    assert plan_mission(items, 3).path.waypoints[0].sources == (3,)
    assert plan_mission(items, 0).start_seq == 1, "home as the current item starts at item 1, as ArduPilot"
    with pytest.raises(RoutePlanError, match="no mission"):
        plan_mission([home()], 1)
    with pytest.raises(RoutePlanError, match="no waypoint with a position from item 1"):
        plan_mission([home(), item(1, M.MAV_CMD_DO_CHANGE_SPEED, param2=2.0)], 1)
    with pytest.raises(RoutePlanError, match="has seq 5"):
        plan_mission([home(), wp(5, 1, 1)], 1)


def test_a_mission_with_nothing_to_follow_says_what_was_skipped_and_why():
    far = [home(), wp(1, 150_000, 0), wp(2, 150_000, 100), wp(3, 150_100, 100), wp(4, 150_100, 0)]
    with pytest.raises(RoutePlanError) as info:
        plan_mission(far, 1)
    text = str(info.value)
    assert "nothing to follow (item 1 (NAV_WAYPOINT): 150 km from home: skipped;" in text
    assert "item 3 (NAV_WAYPOINT)" in text and "; and 1 more)" in text


# --- the engage guard ---------------------------------------------------------------------------------------------
READY = FcView(heartbeat_fresh=True, armed=True, mode="MANUAL", position_age_s=0.1, mission_items=4,
               shore_heartbeat_age_s=0.5)  # fmt: skip


@pytest.mark.parametrize(
    ("changes", "result", "reason"),
    [
        ({"heartbeat_fresh": False}, M.MAV_RESULT_TEMPORARILY_REJECTED, "no heartbeat from the flight controller"),
        ({"armed": False}, M.MAV_RESULT_DENIED, "vehicle not armed"),
        ({"mode": "HOLD"}, M.MAV_RESULT_DENIED, "mode HOLD, needs MANUAL"),
        ({"position_age_s": 2.0}, M.MAV_RESULT_TEMPORARILY_REJECTED, "no fresh position"),
        ({"position_age_s": None}, M.MAV_RESULT_TEMPORARILY_REJECTED, "no fresh position"),
        ({"shore_heartbeat_age_s": None}, M.MAV_RESULT_TEMPORARILY_REJECTED, "no shore heartbeat"),
        ({"mission_items": 1}, M.MAV_RESULT_DENIED, "no mission"),
    ],
)
def test_engage_refusals(changes, result, reason):
    from dataclasses import replace

    refusal = engage_refusal(Backend.STEERING, replace(READY, **changes), position_max_age_s=0.5, shore_max_age_s=3.0)
    assert refusal is not None and refusal.result == result and reason in refusal.text
    assert refusal.text.startswith("companion: not engaged: ")


def test_engage_guard_passes_a_ready_vehicle_and_knows_each_backends_mode():
    from dataclasses import replace

    assert engage_refusal(Backend.STEERING, READY, position_max_age_s=0.5, shore_max_age_s=3.0) is None
    guided = replace(READY, mode="GUIDED", shore_heartbeat_age_s=None)
    assert engage_refusal(Backend.YAW_RATE, guided, position_max_age_s=0.5) is None
    refusal = engage_refusal(Backend.YAW_RATE, READY, position_max_age_s=0.5)
    assert refusal is not None and refusal.reason == "mode MANUAL, needs GUIDED"


# --- back-ends and telemetry checks ------------------------------------------------------------------------------
def test_steering_override_maps_full_rudder_to_full_stick_and_releases():
    out = SteeringOutput(1, 3, math.radians(35.0))
    msg = out.override(1, math.radians(-35.0), 0.5)
    assert (msg.chan1_raw, msg.chan3_raw, msg.chan2_raw, msg.target_system) == (1100, 1700, 0xFFFF, 1)
    assert out.override(1, math.radians(17.5), 0.0).chan1_raw == 1700
    assert out.override(1, 10.0, 2.0).chan1_raw == 1900, "clamped"
    release = out.release(1)
    assert (release.chan1_raw, release.chan3_raw, release.chan4_raw) == (0, 0, 0xFFFF)
    with pytest.raises(ValueError, match="finite"):
        pwm(math.nan)


def test_yaw_rate_target_is_read_as_ardupilot_rover_reads_it():
    msg = yaw_rate_target(1, 1234, 0.2, thrust_for(1.0, 2.0))
    assert msg.type_mask & M.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE == 0
    assert msg.type_mask & M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE == 0
    assert (msg.body_yaw_rate, msg.thrust, msg.target_component) == (pytest.approx(0.2), 0.5, 1)
    assert thrust_for(10.0, 1.0) == 1.0
    with pytest.raises(ValueError):
        yaw_rate_target(1, 0, math.inf, 0.5)
    assert throttle_for(1.55, 1.55, 1.55, 0.6, 0.3) == pytest.approx(0.6)
    assert throttle_for(3.0, 0.0, 1.0, 0.6, 0.3) == 1.0


def test_backend_contract_numbers():
    assert (Backend.STEERING.custom_mode, Backend.YAW_RATE.custom_mode) == (1, 2)
    assert (Backend.STEERING.fc_mode, Backend.YAW_RATE.fc_mode) == ("MANUAL", "GUIDED")


@pytest.mark.parametrize(
    ("msg", "message"),
    [
        (M.MAVLink_attitude_message(0, 0, 0, math.nan, 0, 0, 0), "ATTITUDE.yaw nan"),
        (M.MAVLink_attitude_message(0, 0, 0, 20.0, 0, 0, 0), "ATTITUDE.yaw 20.0"),
        (M.MAVLink_attitude_message(0, 0, 0, 0.0, 0, 0, math.inf), "ATTITUDE.yawspeed inf"),
        (M.MAVLink_global_position_int_message(0, 950_000_000, 0, 0, 0, 0, 0, 0, 0), "GLOBAL_POSITION_INT.lat"),
        (M.MAVLink_global_position_int_message(0, 0, -1_900_000_000, 0, 0, 0, 0, 0, 0), "GLOBAL_POSITION_INT.lon"),
        (M.MAVLink_global_position_int_message(0, 0, 0, 0, 0, 0, 0, 0, 0), "no position fix"),
        (M.MAVLink_global_position_int_message(0, 1, 1, 0, 0, 32000, 32000, 0, 0), "faster than"),
    ],
)
def test_telemetry_fields_are_checked_where_they_enter(msg, message):
    check = attitude_fields if msg.get_type() == "ATTITUDE" else position_fields
    with pytest.raises(TelemetryError) as info:
        check(msg)
    assert message in str(info.value)


def test_good_telemetry_converts_to_si():
    heading, rate = attitude_fields(M.MAVLink_attitude_message(0, 0, 0, 4.0, 0, 0, -0.1))
    assert heading == pytest.approx(4.0 - 2 * math.pi) and rate == pytest.approx(-0.1)
    lat, lon, vn, ve = position_fields(M.MAVLink_global_position_int_message(0, 450000000, 100000000, 0, 0, 150, -20,
                                                                             0, 0))  # fmt: skip
    assert (lat, lon, vn, ve) == (45.0, 10.0, 1.5, -0.2)


def test_both_receivers_reports_are_read_and_checked():
    gps1 = gnss_fields(M.MAVLink_gps_raw_int_message(2_000_000, 6, 1, 1, 0, 80, 120, 0, 0, 14, 0, 28, 0, 20, 30000))
    assert (gps1.source, gps1.time_s, gps1.fix_type) == ("GPS_RAW_INT", 2.0, 6) and gps1.h_acc_m == pytest.approx(0.028)
    gps2 = gnss_fields(M.MAVLink_gps2_raw_message(3_000_000, 3, 1, 1, 0, 80, 120, 0, 0, 14, 0, 0, 0, 0, 1200, 0, 70))
    assert (gps2.source, gps2.fix_type, gps2.hdg_acc_rad) == ("GPS2_RAW", 3, None)
    assert gps2.h_acc_m == pytest.approx(1.2) and gps2.vel_acc_m_s == pytest.approx(0.07)
    with pytest.raises(TelemetryError, match=r"GPS2_RAW.h_acc 5000000 is 5000 m"):
        gnss_fields(M.MAVLink_gps2_raw_message(0, 4, 1, 1, 0, 80, 120, 0, 0, 14, 0, 0, 0, 0, 5_000_000, 0, 0))


def test_the_ekf_status_is_read_as_test_ratios_and_checked():
    flags = M.EKF_ATTITUDE | M.EKF_VELOCITY_HORIZ | M.EKF_POS_HORIZ_REL | M.EKF_POS_HORIZ_ABS
    status = ekf_fields(M.MAVLink_ekf_status_report_message(flags, 0.1, 1.4, 0.2, 0.3, 0.0, 0.0), 7.5)
    assert (status.flags, status.velocity_ratio, status.time_s) == (flags, pytest.approx(0.1), 7.5)
    assert "rejecting GPS position" in (status.problem or "")
    with pytest.raises(TelemetryError, match=r"EKF_STATUS_REPORT.velocity_variance -1"):
        ekf_fields(M.MAVLink_ekf_status_report_message(flags, -1.0, 0.1, 0.0, 0.0, 0.0, 0.0), None)


# --- metrics, logs, plot -------------------------------------------------------------------------------------------
def test_track_errors_split_straight_legs_and_corners():
    path = WaypointPath.from_ne([(0, 0), (100, 0), (100, 100)])
    straight = [(n, 1.0) for n in range(30, 90)]  # 1 m right of the first leg, after settling
    corner = [(100 - 2.0, 2.0)]  # near the corner
    errors = track_errors(path, straight + corner, settle_m=25.0, corner_m=10.0)
    assert errors.straight_rms_m == pytest.approx(1.0) and errors.straight_samples == 60
    assert errors.corner_samples == 1 and errors.corner_max_m == pytest.approx(2.0)
    # per leg: the first leg's straight samples, none on the second
    assert errors.leg_rms_m[0] == pytest.approx(1.0) and math.isnan(errors.leg_rms_m[1])


def _record(k: int) -> StepRecord:
    return StepRecord(1_766_500_000.0 + k, 100.0 + k, 1.0 * k, 0.0, 0.0, 0.0, 1.5, 0, 1, 0.0, 0.0, 0.0, 0.0, 0.0,
                      "optimal", False, 0.4)  # fmt: skip


def test_engagement_log_rows_reach_the_file_before_it_closes_and_a_failed_write_is_said(tmp_path):
    """The log's own thread writes the rows (the control thread never waits on the disk): they are in the file
    while the engagement goes on, and a write the disk refused is raised to the next step's ``write``."""
    log = EngagementLog(tmp_path, {"backend": "steering", "path": [[0, 0, [1]]]})
    for k in range(5):
        log.write(_record(k))
    deadline = time.monotonic() + 30
    while len(log.path.read_text().splitlines()) < 6 and time.monotonic() < deadline:  # header + 5 rows
        time.sleep(0.01)
    assert len(log.path.read_text().splitlines()) == 6
    log._file.close()  # the disk goes away under the log's thread
    log.write(_record(5))
    with pytest.raises(ValueError, match="closed file"):  # io raises ValueError on a closed file: an OSError's peer
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            log.write(_record(6))
            time.sleep(0.01)


def test_engagement_log_round_trip_and_plot(tmp_path):
    log = EngagementLog(tmp_path, {"backend": "steering", "path": [[0, 0, [1]], [50, 0, [2]]]})
    wall0, fc0 = 1_766_500_000.0, 250_000.0  # a wall clock (s since 1970) and a long-running FC's boot clock
    for k in range(30):
        log.write(StepRecord(wall0 + k * 0.01, fc0 + k * 0.08, k * 1.0, 0.5, 0.0, 0.1, 1.5, 1, 2, 0.5, 1.0, 0.01,
                             0.02, 3.0, "optimal", False, 0.4))  # fmt: skip
    log.close()
    columns, meta = read_log(log.path)
    assert len(columns["north_m"]) == 30 and columns["status"][0] == "optimal" and meta["backend"] == "steering"
    # the times keep their microseconds (six significant digits would make every row the same second)
    assert columns["wall_time_s"][1] == pytest.approx(wall0 + 0.01, abs=1e-6)
    assert columns["fc_time_s"][1] == pytest.approx(fc0 + 0.08, abs=1e-6)
    from autopilot.companion.plot import plot_log

    out = plot_log(log.path, tmp_path / "plot.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="line 1: not a companion log"):
        read_log(bad)


def test_a_trip_after_a_reboot_is_on_the_wall_clock_and_in_the_first_frame(tmp_path):
    from autopilot.companion.plot import load_trip

    frames = ([45.7745, 126.678], [45.7754, 126.678])  # the second 100 m north of the first
    for k, (fc0, frame) in enumerate(((5000.0, frames[0]), (20.0, frames[1]))):  # the FC's clock restarted
        log = EngagementLog(tmp_path / f"{k}", {"backend": "steering", "frame": frame, "path": [[0, 0, [1]]]})
        for i in range(5):
            log.write(StepRecord(1_766_500_000.0 + 60.0 * k + i, fc0 + i, 1.0 * i, 0.0, 0.0, 0.0, 1.5, 0, 1, 0.0,
                                 0.0, 0.0, 0.0, 0.0, "optimal", False, 0.4))  # fmt: skip
        log.close()
    trip = load_trip([tmp_path / "1", tmp_path / "0"])
    assert trip.clock == "wall_time_s" and trip.gaps == [(4.0, 60.0)]
    second = trip.engagements[1]
    north, east = LocalFrame(*frames[0]).to_ne(*frames[1])
    assert second.north_m[0] == pytest.approx(north, abs=0.01) and second.east_m[0] == pytest.approx(east, abs=0.01)
    assert second.path == [pytest.approx((north, east), abs=0.01)] and north == pytest.approx(100.0, abs=0.5)


def test_cli_plot_and_config_errors(tmp_path, capsys):
    from autopilot.__main__ import main

    assert main(["run", "--fc", "udpout:127.0.0.1:9", "--set", "backend=sail"]) == 2
    assert "backend = 'sail' is not one of" in capsys.readouterr().err
    assert main(["plot", str(tmp_path / "missing.csv"), "--out", str(tmp_path / "x.png")]) == 2
    assert "cannot read log" in capsys.readouterr().err


def test_companion_config_defaults_are_one_object():
    assert CompanionConfig() == load_config()
