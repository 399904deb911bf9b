"""Flight modes of the simulated flight controller: ArduPilot Rover's custom mode numbers.

The numbers are Rover's ``custom_mode`` values (ArduPilot ``Rover/mode.h``), which ground stations decode from
HEARTBEAT when ``autopilot = MAV_AUTOPILOT_ARDUPILOTMEGA`` and ``type`` is a ground rover or surface boat. The one
table of them is ``usvcore.rover_modes.RoverMode`` (the shore side decodes exactly what the simulator sends);
``Mode`` is that enum, and this module adds what only the vehicle needs: which modes it flies, arms in and fails safe
from.
"""

from __future__ import annotations

import enum

from usvcore.rover_modes import RoverMode as Mode


def mode_from_number(number: int | float) -> Mode:
    """The mode with Rover number ``number``; ValueError naming it if Rover has no such mode."""
    try:
        return Mode(int(number))
    except (ValueError, OverflowError):
        raise ValueError(f"custom mode {number!r} is not a Rover mode") from None


#: modes the simulator actually flies; the rest of Rover's numbers are known (decoded, named) but refused
SUPPORTED_MODES = frozenset({Mode.MANUAL, Mode.HOLD, Mode.LOITER, Mode.AUTO, Mode.RTL, Mode.GUIDED})

#: modes in which the GCS failsafe acts: every mode but RTL and HOLD, which are already safe (Rover's
#: ``failsafe_trigger``; MANUAL included: a boat driven by RC override from a ground station stops when it goes silent)
FAILSAFE_MODES = frozenset({Mode.AUTO, Mode.GUIDED, Mode.LOITER, Mode.MANUAL})

#: modes Rover arms in (``Mode::allows_arming``: RTL and SmartRTL refuse, "Mode not armable")
ARMABLE_MODES = SUPPORTED_MODES - {Mode.RTL}


class FsGcsEnable(enum.IntEnum):
    """FS_GCS_ENABLE (Rover)."""

    DISABLED = 0
    ENABLED = 1
    ENABLED_CONTINUE_IN_AUTO = 2


class FsAction(enum.IntEnum):
    """FS_ACTION (Rover) and the mode each one ends in here (no SmartRTL: its fallbacks)."""

    NOTHING = 0
    RTL = 1
    HOLD = 2
    SMARTRTL_OR_RTL = 3
    SMARTRTL_OR_HOLD = 4

    @property
    def target(self) -> Mode | None:
        return _FS_TARGET[self]


_FS_TARGET = {FsAction.NOTHING: None, FsAction.RTL: Mode.RTL, FsAction.HOLD: Mode.HOLD,
              FsAction.SMARTRTL_OR_RTL: Mode.RTL, FsAction.SMARTRTL_OR_HOLD: Mode.HOLD}  # fmt: skip


class FenceAction(enum.IntEnum):
    """FENCE_ACTION (Rover's FailsafeAction values, ``Rover/fence.cpp``); what each does is described in
    ``sim.geofence``. Without SmartRTL each falls back as Rover's does: 3 (SmartRTL or RTL or Hold) to RTL, 4
    (SmartRTL or Hold) to HOLD, as FS_ACTION 3 and 4 do."""

    REPORT = 0
    RTL = 1
    HOLD = 2
    SMART_RTL_OR_RTL = 3
    SMART_RTL_OR_HOLD = 4
    TERMINATE = 5
    LOITER_OR_HOLD = 6

    @property
    def target(self) -> Mode | None:
        """The mode this action switches to (None: report only, or TERMINATE, which disarms)."""
        return _FENCE_TARGET[self]


_FENCE_TARGET = {FenceAction.REPORT: None, FenceAction.RTL: Mode.RTL, FenceAction.HOLD: Mode.HOLD,
           FenceAction.SMART_RTL_OR_RTL: Mode.RTL, FenceAction.SMART_RTL_OR_HOLD: Mode.HOLD,
           FenceAction.TERMINATE: None,
           FenceAction.LOITER_OR_HOLD: Mode.LOITER}  # fmt: skip

__all__ = ["Mode", "mode_from_number", "SUPPORTED_MODES", "FAILSAFE_MODES", "ARMABLE_MODES", "FsAction", "FsGcsEnable",
           "FenceAction"]
