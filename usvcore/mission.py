"""Mission items as the MAVLink mission protocol carries them, shared by the simulator, the ground-control
library and the companion.

One ``MissionItem`` holds what both wire forms (MISSION_ITEM_INT and the deprecated MISSION_ITEM) carry. ``x``
and ``y`` are latitude and longitude in degrees for global frames, metres for local frames, and the raw
param5/param6 otherwise; ``z`` is altitude (a boat ignores it) or param7.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

GLOBAL_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_INT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
LOCAL_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_LOCAL_NED,
        mavlink.MAV_FRAME_LOCAL_ENU,
        mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
        mavlink.MAV_FRAME_BODY_NED,
        mavlink.MAV_FRAME_BODY_OFFSET_NED,
        mavlink.MAV_FRAME_BODY_FRD,
        mavlink.MAV_FRAME_LOCAL_FRD,
        mavlink.MAV_FRAME_LOCAL_FLU,
    }
)
KNOWN_FRAMES = GLOBAL_FRAMES | LOCAL_FRAMES | {mavlink.MAV_FRAME_MISSION}

#: *_INT frames and their plain twins (ArduPilot returns the plain one on download)
PLAIN_FRAME = {
    mavlink.MAV_FRAME_GLOBAL_INT: mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}


@dataclass(frozen=True)
class MissionItem:
    """One mission item (MAVLink MISSION_ITEM_INT fields, coordinates as floats)."""

    seq: int
    command: int
    frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION

    @property
    def is_global(self) -> bool:
        return self.frame in GLOBAL_FRAMES

    def with_seq(self, seq: int) -> MissionItem:
        return replace(self, seq=seq)

    # --- wire forms -------------------------------------------------------------------------------------
    def int_xy(self) -> tuple[int, int]:
        """x, y as MISSION_ITEM_INT carries them: degrees * 1e7 (global), metres * 1e4 (local), else raw."""
        if self.is_global:
            scale = 1e7
        elif self.frame in LOCAL_FRAMES:
            scale = 1e4
        else:
            scale = 1.0
        for name, value in (("x", self.x), ("y", self.y)):
            if not math.isfinite(value):
                raise ValueError(f"mission item {self.seq}: {name} is {value!r}, which MISSION_ITEM_INT cannot carry")
        return int(round(self.x * scale)), int(round(self.y * scale))

    def to_int_message(self, target_system: int, target_component: int) -> mavlink.MAVLink_mission_item_int_message:
        x, y = self.int_xy()
        return mavlink.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, x, y, self.z,
            self.mission_type,
        )  # fmt: skip

    def to_float_message(self, target_system: int, target_component: int) -> mavlink.MAVLink_mission_item_message:
        return mavlink.MAVLink_mission_item_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, self.x, self.y, self.z,
            self.mission_type,
        )  # fmt: skip

    @classmethod
    def from_message(cls, msg: Any) -> MissionItem:
        """Build from a received MISSION_ITEM_INT or MISSION_ITEM message."""
        x, y = float(msg.x), float(msg.y)
        if msg.get_type() == "MISSION_ITEM_INT":
            if msg.frame in GLOBAL_FRAMES:
                x, y = x / 1e7, y / 1e7
            elif msg.frame in LOCAL_FRAMES:
                x, y = x / 1e4, y / 1e4
        return cls(
            seq=msg.seq, command=msg.command, frame=msg.frame, current=msg.current,
            autocontinue=msg.autocontinue, param1=msg.param1, param2=msg.param2, param3=msg.param3,
            param4=msg.param4, x=x, y=y, z=msg.z, mission_type=getattr(msg, "mission_type", 0),
        )  # fmt: skip


def validate_item(item: MissionItem) -> int:
    """Check an item as a vehicle would on upload; return a MAV_MISSION_RESULT (MAV_MISSION_ACCEPTED if fine)."""
    if item.frame not in KNOWN_FRAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if item.command not in mavlink.enums["MAV_CMD"]:
        return mavlink.MAV_MISSION_UNSUPPORTED
    for index, value in enumerate((item.param1, item.param2, item.param3, item.param4)):
        if math.isinf(value):  # NaN is allowed: the spec uses it for "unchanged / default"
            return mavlink.MAV_MISSION_INVALID_PARAM1 + index
    if item.is_global and _has_position(item):
        if not (math.isfinite(item.x) and -90.0 <= item.x <= 90.0):
            return mavlink.MAV_MISSION_INVALID_PARAM5_X
        if not (math.isfinite(item.y) and -180.0 <= item.y <= 180.0):
            return mavlink.MAV_MISSION_INVALID_PARAM6_Y
    if not math.isfinite(item.z) and not math.isnan(item.z):
        return mavlink.MAV_MISSION_INVALID_PARAM7
    return mavlink.MAV_MISSION_ACCEPTED


def _has_position(item: MissionItem) -> bool:
    """NAV commands (id < 100) carry a position in x/y; DO/CONDITION commands do not."""
    return item.command < mavlink.MAV_CMD_NAV_LAST


class Handling(enum.Enum):
    """What ArduPilot Rover (and so our simulator and companion) does with a mission command."""

    WAYPOINT = "fly to the item's position"
    LOITER = "hold at the item's position (LOITER_UNLIM, LOITER_TIME)"
    RTL = "return to launch and stop"
    DO = "run at once, then go on (speed, home, jump, servo, relay)"
    CONDITION = "delay the following DO items"
    SKIPPED = "not meaningful for a boat: skipped with a warning"
    UNSUPPORTED = "not a Rover command: skipped with a warning"


ROVER_HANDLING: dict[int, Handling] = {
    mavlink.MAV_CMD_NAV_WAYPOINT: Handling.WAYPOINT,
    mavlink.MAV_CMD_NAV_SPLINE_WAYPOINT: Handling.WAYPOINT,
    mavlink.MAV_CMD_NAV_LOITER_UNLIM: Handling.LOITER,
    mavlink.MAV_CMD_NAV_LOITER_TIME: Handling.LOITER,
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: Handling.RTL,
    mavlink.MAV_CMD_DO_JUMP: Handling.DO,
    mavlink.MAV_CMD_DO_CHANGE_SPEED: Handling.DO,
    mavlink.MAV_CMD_DO_SET_HOME: Handling.DO,
    mavlink.MAV_CMD_DO_SET_SERVO: Handling.DO,
    mavlink.MAV_CMD_DO_SET_RELAY: Handling.DO,
    mavlink.MAV_CMD_DO_SET_REVERSE: Handling.DO,
    mavlink.MAV_CMD_CONDITION_DELAY: Handling.CONDITION,
    mavlink.MAV_CMD_CONDITION_DISTANCE: Handling.CONDITION,
    # Aircraft commands a boat cannot fly: Rover steps past them.
    mavlink.MAV_CMD_NAV_TAKEOFF: Handling.SKIPPED,
    mavlink.MAV_CMD_NAV_LAND: Handling.SKIPPED,
    mavlink.MAV_CMD_NAV_VTOL_TAKEOFF: Handling.SKIPPED,
    mavlink.MAV_CMD_NAV_VTOL_LAND: Handling.SKIPPED,
}


def rover_handling(command: int) -> Handling:
    """How a Rover-style vehicle treats ``command`` in a mission (UNSUPPORTED if it has no handler)."""
    return ROVER_HANDLING.get(command, Handling.UNSUPPORTED)


def command_name(command: int) -> str:
    """'NAV_WAYPOINT' for 16; 'command 12345' for an id MAVLink does not define."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else f"command {command}"
