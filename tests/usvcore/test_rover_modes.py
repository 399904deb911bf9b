"""The MAVLink numbers ``usvcore.rover_modes`` writes out (to spare the command lines pymavlink's dialect) are the
dialect's own."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usvcore import rover_modes
from usvcore.rover_modes import mode_name


def test_the_written_out_numbers_are_mavlinks():
    for name in ("MAV_TYPE_GROUND_ROVER", "MAV_TYPE_SURFACE_BOAT", "MAV_AUTOPILOT_ARDUPILOTMEGA"):
        assert getattr(rover_modes, name) == getattr(mavlink, name), name


def test_a_boat_of_ardupilot_is_named_by_rovers_table_and_others_by_number():
    assert mode_name(4, mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA) == "HOLD"
    assert mode_name(4, mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA) == "mode 4"
    assert mode_name(4, mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_PX4) == "mode 4"
