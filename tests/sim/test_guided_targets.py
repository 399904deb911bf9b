"""GUIDED targets through the flight controller (sim.guided_targets): attitude targets and their 3 s timeout,
position targets in the frames Rover accepts, refusals, and any numbers leaving the boat finite."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.modes import Mode
from tests.sim.fc_bench import ANY_FLOAT, Bench, M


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



@settings(max_examples=100, deadline=None)
@given(
    yaw_rate=ANY_FLOAT, thrust=ANY_FLOAT, x=ANY_FLOAT, y=ANY_FLOAT,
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
