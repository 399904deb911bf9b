"""The flight controller's message handling, in-process: real World and Navigator, a fake wall clock, no sockets.

Messages go through a real MAVLink codec (so they carry the sender's system/component ids as on the wire);
what the flight controller sends is recorded per link.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.config import load_config
from sim.flight_controller import FORCE_ARM_MAGIC, PARAM_LIST_BURST, FlightController
from sim.modes import Mode
from sim.navigator import Navigator
from sim.params import ParamStore
from sim.telemetry import WALL_BURST
from sim.world import World
from usvcore.mission import MissionItem

M = mavlink
CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
GCS = (255, M.MAV_COMP_ID_MISSIONPLANNER)
DT = 0.02


class FakeWall:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


class Bench:
    """A flight controller on two links with a recording ``send`` and a fake wall clock."""

    def __init__(
        self, tmp_path, speedup: float = 1.0, truth_hz: float = 0.0, config: tuple[str, ...] = (), **params: float
    ) -> None:
        self.wall = FakeWall()
        self.speedup = speedup
        self.sent: list[tuple[int | None, mavlink.MAVLink_message]] = []
        self.params = ParamStore(tmp_path / "params.json" if tmp_path is not None else None)
        for name, value in params.items():
            self.params.set(name, value)
        world = World(load_config(overrides=config))
        self.fc = FlightController(
            world, Navigator(world.frame), self.params, send=lambda link, msg: self.sent.append((link, msg)),
            link_count=2, wall=self.wall, boot_unix_s=1.7e9, truth_hz=truth_hz,
        )  # fmt: skip
        self._codecs: dict[tuple[int, int], mavlink.MAVLink] = {}
        self._parser = mavlink.MAVLink(None)

    def deliver(self, msg: mavlink.MAVLink_message, src: tuple[int, int] = GCS, link: int = 0) -> None:
        """Encode ``msg`` as ``src`` would, decode it as the vehicle does, hand it to the flight controller."""
        codec = self._codecs.setdefault(src, mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1]))
        decoded = self._parser.parse_buffer(msg.pack(codec))
        assert decoded and len(decoded) == 1
        self.fc.handle(link, decoded[0])

    def command(self, command: int, *params: float, src=GCS, link: int = 0) -> mavlink.MAVLink_message:
        p = list(params) + [0.0] * (7 - len(params))
        mark = len(self.sent)
        self.deliver(M.MAVLink_command_long_message(1, 1, command, 0, *p), src, link)
        acks = [(lk, m) for lk, m in self.sent[mark:] if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1, f"expected one COMMAND_ACK, got {acks}"
        assert acks[0][0] == link, "the ACK goes back on the link the command came in on"
        return acks[0][1]

    def of_type(self, msg_type: str, since: int = 0) -> list[mavlink.MAVLink_message]:
        return [m for _link, m in self.sent[since:] if m.get_type() == msg_type]

    def texts(self, since: int = 0) -> list[str]:
        """STATUSTEXTs, long ones joined from their MAVLink 2 chunks (same ``id``)."""
        texts: list[str] = []
        last_id = 0
        for m in self.of_type("STATUSTEXT", since):
            if m.id and m.id == last_id and m.chunk_seq > 0:
                texts[-1] += m.text
            else:
                texts.append(m.text)
            last_id = m.id
        return texts

    def run(self, seconds: float) -> None:
        """Step the simulation; the fake wall clock advances ``1 / speedup`` as fast."""
        for _ in range(int(round(seconds / DT))):
            self.wall.now += DT / self.speedup
            self.fc.step(DT)
            self.fc.send_telemetry()
            self.fc.tick()

    def arm(self, mode: Mode) -> None:
        assert self.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, mode).result == M.MAV_RESULT_ACCEPTED
        assert self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED


@pytest.fixture
def bench(tmp_path) -> Bench:
    return Bench(tmp_path)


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


# --- manual control ----------------------------------------------------------------------------------------------
def test_rc_override_only_from_sysid_mygcs_and_only_in_manual(bench):
    bench.arm(Mode.MANUAL)
    bench.deliver(M.MAVLink_rc_channels_override_message(1, 1, 1900, 0, 1700, 0, 0, 0, 0, 0), src=(42, 1))
    bench.run(1.0)
    assert bench.fc.world.state.rudder_rad == 0.0, "override from system 42 must be ignored (SYSID_MYGCS = 255)"
    bench.deliver(M.MAVLink_rc_channels_override_message(1, 1, 1900, 0, 1700, 0, 0, 0, 0, 0))
    bench.run(2.0)
    state = bench.fc.world.state
    assert state.rudder_rad == pytest.approx(math.radians(35.0), abs=1e-6) and state.prop > 0.3
    servo = bench.of_type("SERVO_OUTPUT_RAW")[-1]
    assert servo.servo1_raw == 1900 and servo.servo3_raw == 1700


def test_rc_override_and_manual_control_steer_nothing_outside_manual(tmp_path):
    bench = Bench(tmp_path, RC_OVERRIDE_TIME=-1)
    bench.arm(Mode.HOLD)
    bench.deliver(M.MAVLink_rc_channels_override_message(1, 1, 1900, 0, 1900, 0, 0, 0, 0, 0))
    bench.deliver(M.MAVLink_manual_control_message(1, 0, 1000, 1000, 0, 0))
    bench.run(1.0)
    assert (bench.fc.world.state.rudder_rad, bench.fc.world.state.prop) == (0.0, 0.0)
    assert bench.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, Mode.MANUAL).result == M.MAV_RESULT_ACCEPTED
    bench.run(1.0)
    assert bench.fc.world.state.rudder_rad > 0.1, "the same input steers once in MANUAL"


def test_manual_control_only_from_sysid_mygcs(bench):
    bench.arm(Mode.MANUAL)
    bench.deliver(M.MAVLink_manual_control_message(1, 0, 1000, 1000, 0, 0), src=(42, 1))
    bench.run(1.0)
    assert (bench.fc.world.state.rudder_rad, bench.fc.world.state.prop) == (0.0, 0.0)


def test_manual_control_y_steers_z_throttles(bench):
    bench.arm(Mode.MANUAL)
    bench.deliver(M.MAVLink_manual_control_message(1, 0, -500, 1000, 0, 0))
    bench.run(2.0)
    assert bench.fc.world.state.rudder_rad == pytest.approx(-math.radians(17.5), abs=1e-6)
    assert bench.fc.world.state.prop > 0.5


def test_stale_rc_override_goes_neutral_after_rc_override_time(bench):
    bench.arm(Mode.MANUAL)
    bench.deliver(M.MAVLink_rc_channels_override_message(1, 1, 1900, 0, 1700, 0, 0, 0, 0, 0))
    bench.run(0.5)  # 0.5 s of wall time too
    assert bench.fc.rc.throttle > 0
    bench.wall.now += 2.4
    bench.fc.tick()
    assert bench.fc.rc.throttle > 0, "still inside RC_OVERRIDE_TIME (3 s)"
    mark = len(bench.sent)
    bench.wall.now += 0.2
    bench.fc.tick()
    assert bench.fc.rc.throttle == 0 and bench.fc.rc.steering == 0
    assert any("RC override timed out" in t for t in bench.texts(mark))


# --- GUIDED ------------------------------------------------------------------------------------------------------
def _attitude_target(yaw_rate: float, thrust: float) -> mavlink.MAVLink_message:
    mask = M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE | M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    mask |= M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
    return M.MAVLink_set_attitude_target_message(0, 1, 1, mask, [1, 0, 0, 0], 0, 0, yaw_rate, thrust)


def test_guided_attitude_target_turns_and_times_out_after_three_wall_seconds(bench):
    bench.arm(Mode.GUIDED)
    for _ in range(6):  # a companion re-sending its target every 0.5 s
        bench.deliver(_attitude_target(0.2, 0.6))
        bench.run(0.5)
    assert bench.fc.world.state.r_rad_s > 0.05 and bench.fc.world.state.prop > 0.3
    mark = len(bench.sent)
    bench.run(2.5)  # ArduPilot's GUIDED target timeout is 3 s: still steering
    assert not any("target not received" in t for t in bench.texts(mark))
    assert bench.fc.world.state.prop > 0.3
    bench.run(1.0)  # now more than 3 s without a new target
    assert any("target not received last 3secs, stopping" in t for t in bench.texts(mark))
    bench.run(3.0)
    assert bench.fc.world.state.prop < 0.05


def test_guided_attitude_thrust_is_a_fraction_of_the_default_speed(bench):
    """ArduPilot Rover: target speed = thrust * WP_SPEED (CRUISE_SPEED when 0), held by the speed controller."""
    bench.arm(Mode.GUIDED)
    cruise = bench.fc.params["CRUISE_SPEED"]
    for _ in range(60):
        bench.deliver(_attitude_target(0.0, 0.5))
        bench.run(0.5)
    assert bench.fc.measurement.ground_speed_m_s == pytest.approx(0.5 * cruise, rel=0.1)


def test_guided_position_target_drives_to_the_point(bench):
    bench.arm(Mode.GUIDED)
    lat, lon = bench.fc.world.frame.to_wgs84(20.0, 0.0)
    mask = 0b0000_1111_1111_1000  # position only
    bench.deliver(M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, M.MAV_FRAME_GLOBAL_INT, mask, int(lat * 1e7), int(lon * 1e7), 0, 0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
    closest = math.inf
    for _ in range(25):
        bench.run(1.0)
        closest = min(closest, math.hypot(bench.fc.measurement.north_m - 20.0, bench.fc.measurement.east_m))
    assert closest < 3.0


@pytest.mark.parametrize("frame", [M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT])
def test_guided_global_target_in_the_frames_rover_accepts(bench, frame):
    """Regression (issue 8): frames 0, 3 and 10, which ArduPilot Rover accepts, were refused."""
    bench.arm(Mode.GUIDED)
    lat, lon = bench.fc.world.frame.to_wgs84(0.0, 15.0)
    mark = len(bench.sent)
    bench.deliver(M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, frame, 0b0000_1111_1111_1000, int(lat * 1e7), int(lon * 1e7), 0, 0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
    assert not any("refused" in t for t in bench.texts(mark))
    closest = math.inf
    for _ in range(25):
        bench.run(1.0)
        closest = min(closest, math.hypot(bench.fc.measurement.north_m, bench.fc.measurement.east_m - 15.0))
    assert closest < 3.0


@pytest.mark.parametrize("frame", [M.MAV_FRAME_BODY_OFFSET_NED, M.MAV_FRAME_LOCAL_NED])
def test_guided_local_position_target(bench, frame):
    bench.arm(Mode.GUIDED)  # the boat starts at the origin heading north: body y = east = local y here
    mask = 0b0000_1111_1111_1000
    bench.deliver(M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, 0.0, 15.0, 0, 0, 0, 0, 0, 0, 0,
                                                                  0, 0))  # fmt: skip
    closest = math.inf
    for _ in range(25):
        bench.run(1.0)
        closest = min(closest, math.hypot(bench.fc.measurement.north_m, bench.fc.measurement.east_m - 15.0))
    assert closest < 3.0


def test_guided_target_in_a_wrong_frame_is_refused(bench):
    bench.arm(Mode.GUIDED)
    mark = len(bench.sent)
    bench.deliver(M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_GLOBAL, 0b111111111000,
                                                                  10, 10, 0, 0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
    assert any("not a local frame" in t for t in bench.texts(mark))


def test_guided_targets_ignored_outside_guided(bench):
    bench.arm(Mode.HOLD)
    bench.deliver(_attitude_target(0.3, 0.8))
    bench.run(2.0)
    assert bench.fc.world.state.prop == 0.0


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


# --- other commands ----------------------------------------------------------------------------------------------
def test_set_home_current_position_and_explicit_with_bad_coordinates_refused(bench):
    assert bench.command(M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 45.0, 126.0).result == M.MAV_RESULT_ACCEPTED
    assert (bench.fc.home_lat_deg, bench.fc.home_lon_deg) == (45.0, 126.0)
    home = [(link, m) for link, m in bench.sent if m.get_type() == "HOME_POSITION"]
    assert home[-1][0] is None and home[-1][1].latitude == 450000000, "the new home goes to every link"
    assert bench.command(M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 95.0, 126.0).result == M.MAV_RESULT_DENIED
    assert bench.command(M.MAV_CMD_DO_SET_HOME, 1).result == M.MAV_RESULT_ACCEPTED
    assert bench.fc.home_lat_deg == pytest.approx(45.7745, abs=1e-4)
    # COMMAND_INT carries the position as 1e7 integers
    mark = len(bench.sent)
    bench.deliver(M.MAVLink_command_int_message(1, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, 0,
                                                int(45.5e7), int(126.5e7), 0))  # fmt: skip
    assert bench.of_type("COMMAND_ACK", mark)[0].result == M.MAV_RESULT_ACCEPTED
    assert bench.fc.home_lat_deg == pytest.approx(45.5)
    bench.deliver(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_HOME_POSITION,
                                                 0, 0, 0, 0, 0, 0))  # fmt: skip
    assert bench.of_type("HOME_POSITION")[-1].latitude == int(45.5e7)


def test_change_speed_and_rtl(bench):
    assert bench.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 2.5, -1).result == M.MAV_RESULT_ACCEPTED
    assert bench.fc.navigator.target_speed_m_s == 2.5
    assert bench.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 99.0, -1).result == M.MAV_RESULT_DENIED
    assert bench.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == M.MAV_RESULT_ACCEPTED
    assert bench.fc.mode is Mode.RTL


def test_autopilot_version_capabilities(bench):
    mark = len(bench.sent)
    assert bench.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1).result == M.MAV_RESULT_ACCEPTED
    caps = bench.of_type("AUTOPILOT_VERSION", mark)[0].capabilities
    for name in ("MISSION_INT", "MAVLINK2", "PARAM_FLOAT", "SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_GLOBAL_INT",
                 "COMMAND_INT"):  # fmt: skip
        assert caps & getattr(M, f"MAV_PROTOCOL_CAPABILITY_{name}"), name
    ack = bench.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == M.MAV_RESULT_ACCEPTED and len(bench.of_type("AUTOPILOT_VERSION", mark)) == 2
    assert bench.command(M.MAV_CMD_REQUEST_MESSAGE, 12345).result == M.MAV_RESULT_UNSUPPORTED


_HANDLED = (
    M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_MISSION_START, M.MAV_CMD_DO_CHANGE_SPEED,
    M.MAV_CMD_DO_SET_HOME, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_DO_SET_MISSION_CURRENT, M.MAV_CMD_REQUEST_MESSAGE,
    M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
)  # fmt: skip
_RESULTS = {M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_FAILED, M.MAV_RESULT_UNSUPPORTED}


@settings(max_examples=150, deadline=None)
@given(
    command=st.sampled_from(_HANDLED),
    params=st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=7, max_size=7),
)
def test_any_parameters_get_exactly_one_ack_and_never_raise(command, params):
    bench = Bench(None)  # parameters in memory only
    ack = bench.command(command, *params)
    assert ack.command == command and ack.result in _RESULTS
    bench.run(0.1)  # and the boat still steps


_ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=32)


@settings(max_examples=100, deadline=None)
@given(
    yaw_rate=_ANY_FLOAT, thrust=_ANY_FLOAT, x=_ANY_FLOAT, y=_ANY_FLOAT,
    frame=st.sampled_from([M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_OFFSET_NED, M.MAV_FRAME_MISSION]),
)  # fmt: skip
def test_guided_targets_with_any_numbers_keep_the_boat_finite(yaw_rate, thrust, x, y, frame):
    bench = Bench(None)
    bench.arm(Mode.GUIDED)
    bench.deliver(_attitude_target(yaw_rate, thrust))
    bench.run(0.2)
    bench.deliver(M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, 0b111111111000, x, y, 0, 0, 0, 0,
                                                                  0, 0, 0, 0, 0))  # fmt: skip
    bench.run(0.2)
    state = bench.fc.world.state
    assert all(math.isfinite(v) for v in (state.north_m, state.east_m, state.heading_rad, state.rudder_rad))


_U16 = st.integers(0, 65535)
_I16 = st.integers(-32768, 32767)


@settings(max_examples=100, deadline=None)
@given(
    param_name=st.text(alphabet="ABCDEFGHIJKLMNOPQRSTUVWXYZ_0123456789", max_size=16), param_value=_ANY_FLOAT,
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


def test_unsupported_command_is_answered_unsupported(bench):
    assert bench.command(M.MAV_CMD_DO_FENCE_ENABLE, 1).result == M.MAV_RESULT_UNSUPPORTED
    assert bench.command(31999).result == M.MAV_RESULT_UNSUPPORTED  # not a MAVLink command at all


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


# --- parameters --------------------------------------------------------------------------------------------------
def _param_set(bench, name: str, value: float) -> None:
    bench.deliver(M.MAVLink_param_set_message(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))


def test_param_list_is_streamed_in_paced_bursts_then_read_and_set(bench):
    bench.deliver(M.MAVLink_param_request_list_message(1, 1), link=1)
    assert len(bench.of_type("PARAM_VALUE")) == PARAM_LIST_BURST, "the first burst at once, not the whole table"
    bench.run(0.2)  # 0.2 s of wall too
    values = [m for link, m in bench.sent if m.get_type() == "PARAM_VALUE" and link == 1]
    assert [v.param_index for v in values] == list(range(len(bench.params))), "each once, in order, to the asker"
    assert all(v.param_count == len(bench.params) for v in values) and len(bench.of_type("PARAM_VALUE")) == len(values)
    bench.deliver(M.MAVLink_param_request_list_message(1, 1), link=1)
    bench.run(0.06)
    bench.deliver(M.MAVLink_param_request_list_message(1, 1), link=1)  # a GCS that asks again starts over
    mark = len(bench.sent)
    bench.run(0.2)
    assert [v.param_index for v in bench.of_type("PARAM_VALUE", mark)] == list(range(PARAM_LIST_BURST, len(values)))
    mark = len(bench.sent)
    bench.deliver(M.MAVLink_param_request_read_message(1, 1, b"WP_RADIUS", -1))
    (value,) = bench.of_type("PARAM_VALUE", mark)
    assert (value.param_id, value.param_value) == ("WP_RADIUS", 2.0)
    mark = len(bench.sent)
    _param_set(bench, "WP_RADIUS", 3.5)
    (echo,) = bench.of_type("PARAM_VALUE", mark)
    assert echo.param_value == 3.5 and bench.sent[-1][0] is None, "accepted values are broadcast to every link"
    assert bench.fc.nav_params().wp_radius_m == 3.5
    assert ParamStore(bench.params.path)["WP_RADIUS"] == 3.5, "persisted"


def test_param_set_out_of_range_or_unknown_is_refused_with_a_reason(bench):
    mark = len(bench.sent)
    _param_set(bench, "WP_RADIUS", 1000.0)
    (echo,) = bench.of_type("PARAM_VALUE", mark)
    assert echo.param_value == 2.0, "the unchanged value comes back"
    assert any("WP_RADIUS" in t and "range" in t for t in bench.texts(mark))
    mark = len(bench.sent)
    _param_set(bench, "NO_SUCH_PARAM", 1.0)
    assert not bench.of_type("PARAM_VALUE", mark)
    assert any("unknown parameter 'NO_SUCH_PARAM'" in t for t in bench.texts(mark))


def test_stream_rate_parameter_changes_its_link(bench):
    _param_set(bench, "SR1_POSITION", 10)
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
