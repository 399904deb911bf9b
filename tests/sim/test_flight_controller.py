"""The flight controller's modes, arming, AUTO, telemetry and failsafes, in-process on the bench of
tests/sim/fc_bench.py (commands, parameters, GUIDED targets and manual input have test files of their own)."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.command_handlers import FORCE_ARM_MAGIC
from sim.ekf_status import FLAGS_FIX, POS_GATE, POSNE_NOISE_M, innovation_ratio
from sim.modes import Mode
from sim.telemetry import WALL_BURST
from tests.sim.fc_bench import ANY_FLOAT, CUSTOM, GCS, Bench, M, param_set
from usvcore.mission import MissionItem


# --- arming and modes -------------------------------------------------------------------------------------------
def test_arm_disarm_ack_goes_to_the_sender(bench):
    ack = bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, src=(7, 42), link=1)
    assert (ack.result, ack.target_system, ack.target_component) == (M.MAV_RESULT_ACCEPTED, 7, 42)
    assert bench.fc.armed
    assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED  # already armed
    assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_ACCEPTED
    assert not bench.fc.armed
    assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_ACCEPTED  # idempotent (e-stop)
    assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 3).result == M.MAV_RESULT_DENIED


def test_prearm_check_refuses_with_a_reason_and_force_overrides(bench):
    assert bench.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, Mode.MANUAL).result == M.MAV_RESULT_ACCEPTED
    bench.deliver(M.MAVLink_rc_channels_override_message(1, 1, 1500, 0, 1800, 0, 0, 0, 0, 0))
    mark = len(bench.sent)
    ack = bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_FAILED and not bench.fc.armed
    assert "PreArm: Throttle not neutral" in bench.texts(mark)
    ack = bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, FORCE_ARM_MAGIC)
    assert ack.result == M.MAV_RESULT_ACCEPTED and bench.fc.armed


def test_prearm_refuses_in_rtl_and_during_a_mission_upload(bench):
    assert bench.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == M.MAV_RESULT_ACCEPTED
    mark = len(bench.sent)
    assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_FAILED and not bench.fc.armed
    assert "PreArm: Mode not armable" in bench.texts(mark)
    bench.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, Mode.HOLD)
    bench.deliver(M.MAVLink_mission_count_message(1, 1, 3, M.MAV_MISSION_TYPE_MISSION))  # upload starts
    mark = len(bench.sent)
    assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_FAILED and not bench.fc.armed
    assert "PreArm: Mission upload in progress" in bench.texts(mark)
    bench.deliver(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_OPERATION_CANCELLED))  # the GCS gives up
    assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED


def test_prearm_checks_skipped_with_arming_check_0(tmp_path):
    bench = Bench(tmp_path, ARMING_CHECK=0)
    bench.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, Mode.MANUAL)
    bench.deliver(M.MAVLink_rc_channels_override_message(1, 1, 1500, 0, 1800, 0, 0, 0, 0, 0))
    assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize("mode", [Mode.MANUAL, Mode.HOLD, Mode.LOITER, Mode.AUTO, Mode.RTL, Mode.GUIDED])
def test_supported_modes_are_entered_and_reported_in_the_heartbeat(bench, mode):
    _mission(bench, [(10.0, 0.0)])
    mark = len(bench.sent)
    assert bench.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, mode).result == M.MAV_RESULT_ACCEPTED
    bench.run(1.0)
    heartbeats = bench.of_type("HEARTBEAT", mark)
    assert heartbeats and heartbeats[-1].custom_mode == mode and heartbeats[-1].base_mode & CUSTOM


@pytest.mark.parametrize(("custom_mode", "text"), [(Mode.ACRO, "ACRO failed: not supported"), (2, "not a Rover mode")])
def test_unsupported_or_unknown_mode_fails_with_a_reason(bench, custom_mode, text):
    mark = len(bench.sent)
    assert bench.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, custom_mode).result == M.MAV_RESULT_FAILED
    assert any(text in t for t in bench.texts(mark)) and bench.fc.mode is Mode.HOLD


def test_auto_without_a_mission_is_refused_as_rover_does(bench):
    mark = len(bench.sent)
    assert bench.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, Mode.AUTO).result == M.MAV_RESULT_FAILED
    assert "No Mission. Can't set AUTO." in bench.texts(mark) and bench.fc.mode is Mode.HOLD


def test_legacy_set_mode_is_acked_with_its_message_id(bench):
    bench.deliver(M.MAVLink_set_mode_message(1, CUSTOM, Mode.GUIDED))
    ack = bench.of_type("COMMAND_ACK")[-1]
    assert (ack.command, ack.result) == (M.MAVLINK_MSG_ID_SET_MODE, M.MAV_RESULT_ACCEPTED)
    assert bench.fc.mode is Mode.GUIDED


def test_disarmed_means_rudder_centred_and_no_thrust(bench):
    bench.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, Mode.MANUAL)
    bench.deliver(M.MAVLink_rc_channels_override_message(1, 1, 1900, 0, 1900, 0, 0, 0, 0, 0))
    bench.run(1.0)
    state = bench.fc.world.state
    assert state.rudder_rad == 0.0 and state.prop == 0.0
    servo = bench.of_type("SERVO_OUTPUT_RAW")[-1]
    assert (servo.servo1_raw, servo.servo3_raw) == (1500, 1500)


# --- AUTO --------------------------------------------------------------------------------------------------------
def _mission(bench, points_ne) -> list[MissionItem]:
    frame = bench.fc.world.frame
    items = [bench.fc.home_item()]
    for seq, (n, e) in enumerate(points_ne, start=1):
        lat, lon = frame.to_wgs84(n, e)
        items.append(MissionItem(seq=seq, command=M.MAV_CMD_NAV_WAYPOINT, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                 x=lat, y=lon))  # fmt: skip
    bench.fc.mission_store.replace(M.MAV_MISSION_TYPE_MISSION, items)
    return items


def test_auto_flies_the_mission_reports_reached_items_and_current(bench):
    _mission(bench, [(15.0, 0.0), (15.0, 15.0)])
    mark = len(bench.sent)
    bench.arm(Mode.AUTO)
    bench.run(45.0)
    reached = [m.seq for m in bench.of_type("MISSION_ITEM_REACHED", mark)]
    assert reached[:2] == [1, 2]
    assert 2 in [m.seq for m in bench.of_type("MISSION_CURRENT", mark)]
    assert any("complete" in t.lower() for t in bench.texts(mark))
    nav = bench.of_type("NAV_CONTROLLER_OUTPUT", mark)
    assert nav and max(abs(n.xtrack_error) for n in nav) < 10.0


def _requested(bench, msg_id: int) -> mavlink.MAVLink_message:
    """The message as MAV_CMD_REQUEST_MESSAGE returns it now (built from the same snapshot as the streams)."""
    assert bench.command(M.MAV_CMD_REQUEST_MESSAGE, msg_id).result == M.MAV_RESULT_ACCEPTED
    return next(m for _link, m in reversed(bench.sent) if m.get_msgId() == msg_id)


def test_telemetry_fields_carry_the_boats_state_in_wire_units(tmp_path):
    bench = Bench(tmp_path, RC_OVERRIDE_TIME=-1)
    bench.arm(Mode.MANUAL)
    bench.deliver(M.MAVLink_rc_channels_override_message(1, 1, 1700, 0, 1800, 0, 0, 0, 0, 0))
    bench.run(6.0)  # turning to starboard under way: every field non-trivial
    m, fc = bench.fc.measurement, bench.fc
    vn, ve = m.ground_speed_m_s * math.cos(m.course_rad), m.ground_speed_m_s * math.sin(m.course_rad)
    assert m.ground_speed_m_s > 0.5 and m.yaw_rate_rad_s > 0.05 and abs(vn) > 0.1 and abs(ve) > 0.1
    time_ms = round(fc.time_s * 1000)
    gpi = _requested(bench, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    assert (gpi.lat, gpi.lon, gpi.time_boot_ms) == (round(m.lat_deg * 1e7), round(m.lon_deg * 1e7), time_ms)
    heading_cdeg = round(math.degrees(m.heading_rad) % 360 * 100)
    assert (gpi.vx, gpi.vy, gpi.hdg) == (round(vn * 100), round(ve * 100), heading_cdeg)
    gps = _requested(bench, M.MAVLINK_MSG_ID_GPS_RAW_INT)
    assert (gps.lat, gps.lon, gps.fix_type) == (gpi.lat, gpi.lon, M.GPS_FIX_TYPE_3D_FIX)
    assert (gps.vel, gps.cog) == (round(m.ground_speed_m_s * 100), round(math.degrees(m.course_rad) % 360 * 100))
    ekf = _requested(bench, M.MAVLINK_MSG_ID_EKF_STATUS_REPORT)  # EKF3's flags and test ratio from the receiver
    ratio = innovation_ratio(m.position_innovation_m, m.h_acc_mm / 1000.0, POSNE_NOISE_M, POS_GATE)
    assert ekf.flags == FLAGS_FIX and 0.0 < ratio < 1.0 and ekf.pos_horiz_variance == pytest.approx(ratio, rel=1e-5)
    local = _requested(bench, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
    assert (local.x, local.y, local.vx, local.vy) == pytest.approx((m.north_m, m.east_m, vn, ve), abs=1e-4)
    att = _requested(bench, M.MAVLINK_MSG_ID_ATTITUDE)
    assert att.time_boot_ms == time_ms
    assert (att.yaw, att.yawspeed) == pytest.approx((m.heading_rad, m.yaw_rate_rad_s), abs=1e-6)
    hud = _requested(bench, M.MAVLINK_MSG_ID_VFR_HUD)
    assert (hud.groundspeed, hud.heading, hud.throttle) == (
        pytest.approx(m.ground_speed_m_s, abs=1e-4),
        int(math.degrees(m.heading_rad) % 360),
        75,
    )
    servo = _requested(bench, M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW)
    assert (servo.servo1_raw, servo.servo3_raw) == (1700, 1800)
    hb = _requested(bench, M.MAVLINK_MSG_ID_HEARTBEAT)
    assert (hb.type, hb.autopilot, hb.custom_mode) == (M.MAV_TYPE_SURFACE_BOAT, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0)
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == M.MAV_STATE_ACTIVE


def test_nav_controller_output_and_mission_current_follow_the_navigator(bench):
    _mission(bench, [(40.0, 0.0), (40.0, 40.0)])
    bench.arm(Mode.AUTO)
    bench.run(1.0)  # the first leg starts where the boat is
    bench.fc.world.state = replace(bench.fc.world.state, east_m=6.0)  # pushed 6 m off it
    bench.run(0.1)
    nav_out = bench.fc._nav
    assert abs(nav_out.xtrack_error_m) > 3.0
    nav = _requested(bench, M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT)
    assert nav.xtrack_error == pytest.approx(nav_out.mavlink_xtrack_error_m, abs=1e-4)
    assert nav.xtrack_error < -3.0, "east of a northbound leg is right of it: negative, as ArduPilot reports it"
    assert (nav.wp_dist, nav.nav_bearing, nav.target_bearing) == (
        round(nav_out.wp_dist_m), round(math.degrees(nav_out.nav_bearing_rad)),
        round(math.degrees(nav_out.target_bearing_rad)),
    )  # fmt: skip
    current = _requested(bench, M.MAVLINK_MSG_ID_MISSION_CURRENT)
    assert (current.seq, current.total) == (1, 3)


def test_do_set_home_mission_item_moves_home(bench):
    items = _mission(bench, [(10.0, 0.0)])
    lat, lon = bench.fc.world.frame.to_wgs84(50.0, 50.0)
    items.append(MissionItem(seq=2, command=M.MAV_CMD_DO_SET_HOME, frame=M.MAV_FRAME_GLOBAL, x=lat, y=lon))
    bench.fc.mission_store.replace(M.MAV_MISSION_TYPE_MISSION, items)
    bench.arm(Mode.AUTO)
    bench.run(20.0)
    assert (bench.fc.home_lat_deg, bench.fc.home_lon_deg) == pytest.approx((lat, lon))
    assert bench.of_type("HOME_POSITION")[-1].latitude == int(round(lat * 1e7))


def test_mission_start_and_set_current_check_the_item(bench):
    assert bench.command(M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_FAILED  # no mission
    _mission(bench, [(10.0, 0.0), (10.0, 10.0)])
    assert bench.command(M.MAV_CMD_MISSION_START, 5, 0).result == M.MAV_RESULT_DENIED
    assert bench.command(M.MAV_CMD_MISSION_START, 2, 0).result == M.MAV_RESULT_ACCEPTED
    assert bench.fc.mode is Mode.AUTO and bench.fc.mission_store.current_seq == 2
    assert bench.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 9).result == M.MAV_RESULT_DENIED
    assert bench.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 1).result == M.MAV_RESULT_ACCEPTED
    assert bench.fc.mission_store.current_seq == 1


_U16 = st.integers(0, 65535)
_I16 = st.integers(-32768, 32767)


@settings(max_examples=100, deadline=None)
@given(
    param_name=st.text(alphabet="ABCDEFGHIJKLMNOPQRSTUVWXYZ_0123456789", max_size=16), param_value=ANY_FLOAT,
    rc=st.lists(_U16, min_size=8, max_size=8), manual=st.lists(_I16, min_size=4, max_size=4),
    stream_id=st.integers(0, 255), stream_rate=_U16, mode=st.integers(0, 255),
)  # fmt: skip
def test_other_messages_with_any_values_never_raise(param_name, param_value, rc, manual, stream_id, stream_rate, mode):
    bench = Bench(None)
    bench.arm(Mode.MANUAL)
    bench.deliver(M.MAVLink_param_set_message(1, 1, param_name.encode(), param_value, M.MAV_PARAM_TYPE_REAL32))
    bench.deliver(M.MAVLink_rc_channels_override_message(1, 1, *rc))
    bench.deliver(M.MAVLink_manual_control_message(1, *manual, 0))
    bench.deliver(M.MAVLink_request_data_stream_message(1, 1, stream_id, stream_rate, 1))
    bench.deliver(M.MAVLink_set_mode_message(1, CUSTOM, mode))
    bench.run(0.2)
    assert math.isfinite(bench.fc.world.state.rudder_rad) and abs(bench.fc.world.state.rudder_rad) <= math.radians(35)


# --- telemetry rates ---------------------------------------------------------------------------------------------
def _count(bench, msg_type: str, link: int, seconds: float) -> int:
    mark = len(bench.sent)
    bench.run(seconds)
    return sum(1 for lk, m in bench.sent[mark:] if lk == link and m.get_type() == msg_type)


def test_default_rates_and_heartbeat_1_hz(bench):
    assert _count(bench, "HEARTBEAT", 0, 10.0) in (10, 11)
    for msg_type, hz in [("GLOBAL_POSITION_INT", 4), ("ATTITUDE", 4), ("SYS_STATUS", 2), ("SYSTEM_TIME", 1)]:
        assert abs(_count(bench, msg_type, 0, 5.0) - 5 * hz) <= 1, msg_type


def test_set_message_interval_and_request_data_stream_are_per_link(bench):
    ack = bench.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 40_000, link=1)  # 25 Hz
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert abs(_count(bench, "ATTITUDE", 1, 2.0) - 50) <= 2
    assert abs(_count(bench, "ATTITUDE", 0, 2.0) - 8) <= 1
    bench.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1, link=1)
    assert _count(bench, "ATTITUDE", 1, 1.0) == 0
    bench.deliver(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_POSITION, 10, 1), link=0)
    assert abs(_count(bench, "GLOBAL_POSITION_INT", 0, 2.0) - 20) <= 1
    bench.deliver(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_ALL, 0, 0), link=0)
    assert _count(bench, "GLOBAL_POSITION_INT", 0, 1.0) == 0 and _count(bench, "HEARTBEAT", 0, 2.0) >= 1
    assert bench.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 12345, 1000).result == M.MAV_RESULT_UNSUPPORTED


def test_group_streams_are_capped_in_wall_time_at_high_speedup(tmp_path):
    bench = Bench(tmp_path, speedup=100.0)
    bench.deliver(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_EXTRA1, 50, 1))  # ATTITUDE 50 Hz
    # 50 Hz simulated at 100x would be 5 kHz in wall time; the group cap is 50 Hz wall = one per 2 simulated seconds,
    # plus the WALL_BURST sends a stream may have saved up
    assert 5 <= _count(bench, "ATTITUDE", 0, 10.0) <= 6 + WALL_BURST
    assert 50 <= _count(bench, "ATTITUDE", 0, 100.0) <= 51, "over a longer run: the cap itself"


def test_a_requested_interval_keeps_its_simulated_rate_at_high_speedup(tmp_path):
    """The companion's case: fresh ATTITUDE and GLOBAL_POSITION_INT every 0.08 s of simulated time at 20x."""
    bench = Bench(tmp_path, speedup=20.0)
    for msg_id in (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT):
        assert bench.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 80_000, link=1).result == M.MAV_RESULT_ACCEPTED
    assert abs(_count(bench, "ATTITUDE", 1, 4.0) - 50) <= 1  # 12.5 Hz simulated = 250 Hz wall, under the cap
    assert abs(_count(bench, "GLOBAL_POSITION_INT", 1, 4.0) - 50) <= 1
    # the link that did not ask: its 4 Hz group (80 Hz wall) capped at 50 Hz wall, plus a saved-up burst
    assert _count(bench, "GLOBAL_POSITION_INT", 0, 4.0) <= 10 + WALL_BURST
    stamps = [m.time_boot_ms for link, m in bench.sent[-400:] if link == 1 and m.get_type() == "ATTITUDE"]
    assert {b - a for a, b in itertools.pairwise(stamps)} == {80}  # every 0.08 s simulated, none skipped
    fast = Bench(tmp_path, speedup=100.0)
    fast.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 10_000)  # 100 Hz simulated
    # 10 kHz in wall time at 100x; requested streams are capped at 1000 Hz wall = 10 Hz simulated, plus a burst
    assert 80 <= _count(fast, "ATTITUDE", 0, 10.0) <= 101 + WALL_BURST


def test_truth_stream_is_off_by_default_and_reports_the_true_disturbance(tmp_path):
    quiet = Bench(tmp_path)
    quiet.run(2.0)
    assert not quiet.of_type("NAMED_VALUE_FLOAT")
    bench = Bench(tmp_path, truth_hz=2.0, config=("environment.current_speed_m_s=0.3", "environment.wind_speed_m_s=5"))
    bench.run(5.0)
    values = bench.of_type("NAMED_VALUE_FLOAT")
    names = ["SIM_D", "SIM_CUR_N", "SIM_CUR_E", "SIM_N", "SIM_E"]
    assert [v.name for v in values[:5]] == names and abs(len(values) - 50) <= 5
    latest = {v.name: v.value for v in values}
    assert latest["SIM_CUR_N"] == pytest.approx(bench.fc.world.environment.current_ne()[0], abs=1e-3)
    assert math.hypot(latest["SIM_CUR_N"], latest["SIM_CUR_E"]) == pytest.approx(0.3, abs=1e-3)
    assert latest["SIM_D"] == pytest.approx(bench.fc.world.yaw_disturbance_rad_s2(), abs=0.05)
    state = bench.fc.world.state  # the true position, whatever the sensors' noise
    assert (latest["SIM_N"], latest["SIM_E"]) == (pytest.approx(state.north_m, abs=0.2),
                                                  pytest.approx(state.east_m, abs=0.2))  # fmt: skip


def test_timestamps_are_simulated_time(bench):
    bench.run(3.0)
    att = bench.of_type("ATTITUDE")[-1]
    st = bench.of_type("SYSTEM_TIME")[-1]
    assert 2700 <= att.time_boot_ms <= 3000
    assert st.time_unix_usec == pytest.approx((1.7e9 + st.time_boot_ms / 1000) * 1e6, abs=20_000)


def test_stream_rate_parameter_changes_its_link(bench):
    param_set(bench, "SR1_POSITION", 10)
    assert abs(_count(bench, "GLOBAL_POSITION_INT", 1, 2.0) - 20) <= 1
    assert abs(_count(bench, "GLOBAL_POSITION_INT", 0, 2.0) - 8) <= 1


# --- failsafes ---------------------------------------------------------------------------------------------------
def _heartbeat(bench, src=GCS) -> None:
    bench.deliver(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3), src)


@pytest.mark.parametrize(("action", "expected"), [(1, Mode.RTL), (2, Mode.HOLD)])
def test_gcs_failsafe_after_fs_timeout(tmp_path, action, expected):
    bench = Bench(tmp_path, FS_GCS_ENABLE=1, FS_TIMEOUT=5, FS_ACTION=action)
    _heartbeat(bench)
    bench.arm(Mode.GUIDED)
    bench.wall.now += 4.9
    bench.fc.tick()
    assert bench.fc.mode is Mode.GUIDED
    mark = len(bench.sent)
    bench.wall.now += 0.2
    bench.fc.tick()
    assert bench.fc.mode is expected and bench.fc.failsafe_active
    assert any("Failsafe" in t for t in bench.texts(mark))
    assert bench.of_type("HEARTBEAT", mark)[-1].system_status == M.MAV_STATE_CRITICAL
    _heartbeat(bench)
    assert not bench.fc.failsafe_active


def test_gcs_failsafe_enable_2_continues_the_mission_in_auto(tmp_path):
    bench = Bench(tmp_path, FS_GCS_ENABLE=2, FS_TIMEOUT=2, FS_ACTION=1)
    _mission(bench, [(30.0, 0.0)])
    _heartbeat(bench)
    bench.arm(Mode.AUTO)
    bench.wall.now += 2.5
    mark = len(bench.sent)
    bench.fc.tick()
    assert bench.fc.mode is Mode.AUTO and bench.fc.failsafe_active
    assert any("continuing" in t for t in bench.texts(mark))


def test_gcs_failsafe_needs_a_heartbeat_first_and_ignores_other_systems(tmp_path):
    bench = Bench(tmp_path, FS_GCS_ENABLE=1, FS_TIMEOUT=2)
    bench.arm(Mode.GUIDED)
    bench.wall.now += 60
    bench.fc.tick()
    assert bench.fc.mode is Mode.GUIDED, "no GCS heartbeat ever seen: no failsafe"
    _heartbeat(bench)
    bench.wall.now += 1.5
    _heartbeat(bench, src=(1, M.MAV_COMP_ID_ONBOARD_COMPUTER))  # the companion does not count as the GCS
    bench.wall.now += 1.0
    bench.fc.tick()
    assert bench.fc.mode is Mode.HOLD


def test_gcs_failsafe_reset_by_rc_override_from_the_gcs_id(tmp_path):
    """RC override from SYSID_MYGCS keeps the GCS failsafe from firing: docs/design/ardupilot.md#the-shore-link-trap."""
    bench = Bench(tmp_path, FS_GCS_ENABLE=1, FS_TIMEOUT=2)
    _heartbeat(bench)
    bench.arm(Mode.GUIDED)
    for _ in range(5):
        bench.wall.now += 1.0
        bench.deliver(M.MAVLink_rc_channels_override_message(1, 1, 1500, 0, 1500, 0, 0, 0, 0, 0))
        bench.fc.tick()
    assert bench.fc.mode is Mode.GUIDED


def test_gcs_failsafe_acts_in_manual_and_clears_rc_overrides(tmp_path):
    """Rover's failsafe_trigger acts in every mode but RTL and HOLD, and clears the RC overrides."""
    bench = Bench(tmp_path, FS_GCS_ENABLE=1, FS_TIMEOUT=2, FS_ACTION=2)
    _heartbeat(bench)
    bench.arm(Mode.MANUAL)
    bench.deliver(M.MAVLink_rc_channels_override_message(1, 1, 1900, 0, 1700, 0, 0, 0, 0, 0))
    bench.run(0.5)
    assert bench.fc.rc.throttle > 0.3
    bench.wall.now += 2.5  # neither heartbeat nor override from the GCS id since
    bench.fc.tick()
    assert bench.fc.mode is Mode.HOLD and bench.fc.failsafe_active
    assert (bench.fc.rc.steering, bench.fc.rc.throttle) == (0.0, 0.0)


def test_gcs_failsafe_disabled_or_disarmed_does_nothing(tmp_path):
    bench = Bench(tmp_path, FS_GCS_ENABLE=0)
    _heartbeat(bench)
    bench.arm(Mode.GUIDED)
    bench.wall.now += 60
    bench.fc.tick()
    assert bench.fc.mode is Mode.GUIDED
    bench = Bench(tmp_path, FS_GCS_ENABLE=1)
    _heartbeat(bench)
    bench.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, Mode.GUIDED)
    bench.wall.now += 60
    bench.fc.tick()
    assert bench.fc.mode is Mode.GUIDED and not bench.fc.failsafe_active


def test_timesync_requests_are_answered_on_their_link_with_their_ts1(bench):
    mark = len(bench.sent)
    bench.deliver(M.MAVLink_timesync_message(0, 123456789), link=1)
    bench.deliver(M.MAVLink_timesync_message(5, 987), link=0)  # an answer (tc1 set) is not answered
    answers = [(link, m) for link, m in bench.sent[mark:] if m.get_type() == "TIMESYNC"]
    assert len(answers) == 1
    link, msg = answers[0]
    assert link == 1 and msg.ts1 == 123456789 and msg.tc1 > 0
