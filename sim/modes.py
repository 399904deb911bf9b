"""Flight modes of the simulated flight controller: ArduPilot Rover's custom mode numbers as an Enum.

The numbers are Rover's ``custom_mode`` values (ArduPilot ``Rover/mode.h``), which ground stations decode from
HEARTBEAT when ``autopilot = MAV_AUTOPILOT_ARDUPILOTMEGA`` and ``type`` is a ground rover or surface boat.
"""

from __future__ import annotations

import enum


class Mode(enum.IntEnum):
    """Rover custom modes (``HEARTBEAT.custom_mode``)."""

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

    @classmethod
    def from_number(cls, number: int | float) -> Mode:
        """The mode with Rover number ``number``; ValueError naming it if Rover has no such mode."""
        try:
            return cls(int(number))
        except (ValueError, OverflowError):
            raise ValueError(f"custom mode {number!r} is not a Rover mode") from None


#: modes the simulator actually flies; the rest of Rover's numbers are known (decoded, named) but refused
SUPPORTED_MODES = frozenset({Mode.MANUAL, Mode.HOLD, Mode.LOITER, Mode.AUTO, Mode.RTL, Mode.GUIDED})

#: modes in which the GCS failsafe acts (those that move by themselves; RTL and HOLD are already safe)
FAILSAFE_MODES = frozenset({Mode.AUTO, Mode.GUIDED, Mode.LOITER})

#: modes Rover arms in (``Mode::allows_arming``: RTL and SmartRTL refuse, "Mode not armable")
ARMABLE_MODES = SUPPORTED_MODES - {Mode.RTL}
