"""RC_CHANNELS_OVERRIDE and MANUAL_CONTROL through the flight controller (sim.manual_input): who may steer, when,
and the RC_OVERRIDE_TIME timeout."""

from __future__ import annotations

import math

import pytest

from sim.modes import Mode
from tests.sim.fc_bench import CUSTOM, Bench, M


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
