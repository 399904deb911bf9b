"""Flight-mode names <-> numbers of ArduPilot Rover (boat) custom modes: the one table the ground station, the
companion and the simulated flight controller all use, so the shore side decodes exactly what a vehicle sends.

ArduPilot puts the mode in HEARTBEAT.custom_mode (with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED in base_mode) and sets it
with MAV_CMD_DO_SET_MODE (param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 = the number). The numbers are
Rover's ``Mode::Number`` (ArduPilot ``Rover/mode.h``).
"""

from __future__ import annotations

import enum

# MAVLink's fixed numbers, written out rather than read from pymavlink's dialect, whose import would cost every
# command line's --help 0.05-0.1 s (usv-gcs lists the modes); tests/usvcore/test_rover_modes.py checks them
MAV_TYPE_GROUND_ROVER = 10
MAV_TYPE_SURFACE_BOAT = 11
MAV_AUTOPILOT_ARDUPILOTMEGA = 3


class RoverMode(enum.IntEnum):
    """ArduPilot Rover custom modes (HEARTBEAT.custom_mode)."""

    MANUAL = 0
    ACRO = 1
    STEERING = 3
    HOLD = 4
    LOITER = 5
    FOLLOW = 6
    SIMPLE = 7
    DOCK = 8
    CIRCLE = 9
    AUTO = 10
    RTL = 11
    SMART_RTL = 12
    GUIDED = 15
    INITIALISING = 16


#: vehicle types whose custom modes are Rover's when the autopilot is ArduPilot
ROVER_TYPES = frozenset({MAV_TYPE_GROUND_ROVER, MAV_TYPE_SURFACE_BOAT})


def mode_from_name(name: str) -> RoverMode:
    """'hold', 'HOLD' or 'smart-rtl' -> RoverMode; ValueError listing the valid names otherwise."""
    key = name.strip().upper().replace("-", "_")
    try:
        return RoverMode[key]
    except KeyError:
        valid = ", ".join(m.name for m in RoverMode)
        raise ValueError(f"unknown mode {name!r}: Rover modes are {valid}") from None


def mode_name(custom_mode: int, vehicle_type: int | None = None, autopilot: int | None = None) -> str:
    """Name of a HEARTBEAT's mode: 'HOLD'; 'mode 42' for a number Rover does not define.

    ``vehicle_type``/``autopilot``, when given, must describe an ArduPilot rover or boat; other vehicles' numbers
    mean other things, so they are shown as numbers.
    """
    rover = (vehicle_type is None or vehicle_type in ROVER_TYPES) and (
        autopilot is None or autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA
    )
    if rover:
        try:
            return RoverMode(custom_mode).name
        except ValueError:
            pass
    return f"mode {custom_mode}"
