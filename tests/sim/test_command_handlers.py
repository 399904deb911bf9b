"""The flight controller's commands (sim.command_handlers): set home, change speed, RTL, capabilities, exactly one
COMMAND_ACK for any parameters, UNSUPPORTED for unknown commands; DO_FENCE_ENABLE and the fence's telemetry."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.mission_server import FENCE
from sim.modes import Mode
from tests.sim.fc_bench import Bench, M
from usvcore.fence import Fence, FenceCircle
from usvcore.fence_items import fence_to_items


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
    M.MAV_CMD_DO_FENCE_ENABLE,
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


def test_unsupported_command_is_answered_unsupported(bench):
    assert bench.command(M.MAV_CMD_DO_PARACHUTE, 1).result == M.MAV_RESULT_UNSUPPORTED
    assert bench.command(31999).result == M.MAV_RESULT_UNSUPPORTED  # not a MAVLink command at all


def test_fence_enable_and_the_fence_telemetry_as_rover(bench):
    """DO_FENCE_ENABLE: FAILED without a fence, 0/1 switch it (FENCE_ENABLE unchanged), 2 accepted, other values
    FAILED naming param1; FENCE_STATUS only while enabled, in EXT_STAT; SYS_STATUS's GEOFENCE bits."""
    fence_bit = M.MAV_SYS_STATUS_GEOFENCE
    bench.fc.schedules[0].set_group_hz("EXT_STAT", 10.0)
    assert bench.command(M.MAV_CMD_DO_FENCE_ENABLE, 1).result == M.MAV_RESULT_FAILED
    assert "no fence uploaded" in bench.texts()[-1]
    mark = len(bench.sent)
    assert bench.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_FENCE_STATUS).result == M.MAV_RESULT_ACCEPTED
    assert not bench.of_type("FENCE_STATUS", mark)  # disabled: accepted, nothing sent (as Rover)
    lat, lon = bench.fc.home_lat_deg, bench.fc.home_lon_deg
    bench.fc.mission_store.replace(FENCE, fence_to_items(Fence(circles=(FenceCircle(lat, lon, 50.0),))))
    mark = len(bench.sent)
    bench.run(0.5)
    assert not bench.of_type("FENCE_STATUS", mark)  # FENCE_ENABLE 0: not sent
    status = bench.of_type("SYS_STATUS", mark)[-1]
    assert status.onboard_control_sensors_present & fence_bit and not status.onboard_control_sensors_enabled & fence_bit

    assert bench.command(M.MAV_CMD_DO_FENCE_ENABLE, 1).result == M.MAV_RESULT_ACCEPTED
    mark = len(bench.sent)
    bench.run(0.5)
    fence_status = bench.of_type("FENCE_STATUS", mark)
    assert fence_status and fence_status[-1].breach_status == 0 and fence_status[-1].breach_type == M.FENCE_BREACH_NONE
    status = bench.of_type("SYS_STATUS", mark)[-1]
    assert status.onboard_control_sensors_enabled & fence_bit and status.onboard_control_sensors_health & fence_bit
    assert bench.params["FENCE_ENABLE"] == 0
    mark = len(bench.sent)
    assert bench.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_FENCE_STATUS).result == M.MAV_RESULT_ACCEPTED
    assert len(bench.of_type("FENCE_STATUS", mark)) == 1

    assert bench.command(M.MAV_CMD_DO_FENCE_ENABLE, 2).result == M.MAV_RESULT_ACCEPTED  # no floor on a boat
    assert bench.fc.fence_enabled
    assert bench.command(M.MAV_CMD_DO_FENCE_ENABLE, 7).result == M.MAV_RESULT_FAILED
    assert "param1 7" in bench.texts()[-1]
    assert bench.command(M.MAV_CMD_DO_FENCE_ENABLE, 0).result == M.MAV_RESULT_ACCEPTED
    mark = len(bench.sent)
    bench.run(0.5)
    assert not bench.of_type("FENCE_STATUS", mark) and not bench.fc.fence_enabled
