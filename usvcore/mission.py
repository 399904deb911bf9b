"""Mission items as the MAVLink mission protocol carries them, shared by the simulator, the ground-control
library and the companion.

One ``MissionItem`` holds what both wire forms (MISSION_ITEM_INT and the deprecated MISSION_ITEM) carry. ``x``
and ``y`` are latitude and longitude in degrees for global frames, metres for local frames, and the raw
param5/param6 otherwise; ``z`` is altitude (a boat ignores it) or param7.

What each field of each command means is described once, here (``COMMAND_SPECS``: meaning, unit, the range a
vehicle can act on, whether NaN means the default and which): the mission file readers, the simulator's mission
server and sequencer, and the companion all use it. ``check_item`` is the vehicle's upload check (a refusal names the
field with the MAV_MISSION_RESULT ArduPilot uses for it, MAV_MISSION_INVALID_PARAM1..7); ``normalise_item`` is the
item as a vehicle acts on it (NaN that means "default" replaced by that default).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, replace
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


# --- what each parameter of a command means ---------------------------------------------------------------------
#: The item fields in wire order, and the MAV_MISSION_RESULT that names each one on a refusal.
FIELDS = ("param1", "param2", "param3", "param4", "x", "y", "z")
FIELD_RESULT = {
    "param1": mavlink.MAV_MISSION_INVALID_PARAM1,
    "param2": mavlink.MAV_MISSION_INVALID_PARAM2,
    "param3": mavlink.MAV_MISSION_INVALID_PARAM3,
    "param4": mavlink.MAV_MISSION_INVALID_PARAM4,
    "x": mavlink.MAV_MISSION_INVALID_PARAM5_X,
    "y": mavlink.MAV_MISSION_INVALID_PARAM6_Y,
    "z": mavlink.MAV_MISSION_INVALID_PARAM7,
}
#: Furthest a local-frame position may be from its origin (also the simulator's GUIDED bound): beyond is a mistake.
MAX_LOCAL_OFFSET_M = 100_000.0
#: Longest hold / delay accepted: 65,535 s (18 h), what a 16-bit field of seconds holds; longer is a mistake.
MAX_HOLD_S = 65_535.0


class NanMeaning(enum.Enum):
    """What NaN in a parameter means (the MAVLink spec gives NaN as "default / unchanged" for many)."""

    DEFAULT = "NaN means the default"
    REFUSED = "NaN is refused: the command needs a value"


@dataclass(frozen=True)
class ParamSpec:
    """One parameter of one mission command: meaning, unit, the range a vehicle can act on, NaN's meaning.

    A value outside ``minimum .. maximum`` (or not an integer when ``integer``), an infinity, or a NaN where
    ``nan`` is REFUSED, is refused on upload; a NaN where ``nan`` is DEFAULT stands for ``default``.
    """

    meaning: str
    unit: str = ""
    minimum: float = -math.inf
    maximum: float = math.inf
    integer: bool = False
    nan: NanMeaning = NanMeaning.DEFAULT
    default: float = 0.0

    def problem(self, value: float) -> str | None:
        """Why ``value`` is refused, in words; None if a vehicle can act on it."""
        if math.isnan(value):
            return None if self.nan is NanMeaning.DEFAULT else "is NaN, and this parameter needs a value"
        if math.isinf(value):
            return f"is {value!r}, not a finite number"
        if not self.minimum <= value <= self.maximum:
            unit = f" {self.unit}" if self.unit else ""
            return f"{value:g} is outside {self.minimum:g} .. {self.maximum:g}{unit}"
        if self.integer and value != int(value):
            return f"{value:g} is not a whole number"
        return None

    def effective(self, value: float) -> float:
        """``value`` as the vehicle acts on it: the default for NaN (call only on a value ``problem`` accepts)."""
        return self.default if math.isnan(value) else value


UNUSED = ParamSpec("not used by this command (ignored)")
LATITUDE = ParamSpec("latitude", "deg", -90.0, 90.0, nan=NanMeaning.REFUSED)
LONGITUDE = ParamSpec("longitude", "deg", -180.0, 180.0, nan=NanMeaning.REFUSED)
LOCAL_OFFSET = ParamSpec("position in the item's local frame", "m", -MAX_LOCAL_OFFSET_M, MAX_LOCAL_OFFSET_M,
                         nan=NanMeaning.REFUSED)  # fmt: skip
ALTITUDE = ParamSpec("altitude (a boat ignores it)", "m")
_HOLD = ParamSpec("hold time at the point", "s", 0.0, MAX_HOLD_S)
_YAW = ParamSpec("yaw at the point (a boat ignores it)", "deg")


@dataclass(frozen=True)
class CommandSpec:
    """What one mission command's fields mean. Fields not in ``params`` are unused (UNUSED); ``position``: x / y
    are a position (latitude / longitude in global frames, metres in local ones) and z an altitude."""

    summary: str
    params: dict[str, ParamSpec] = field(default_factory=dict)
    position: bool = False

    def spec(self, name: str, frame: int) -> ParamSpec:
        """The spec of field ``name`` for an item in ``frame``."""
        if name in self.params:
            return self.params[name]
        if self.position and name in ("x", "y"):
            if frame in GLOBAL_FRAMES:
                return LATITUDE if name == "x" else LONGITUDE
            if frame in LOCAL_FRAMES:
                return LOCAL_OFFSET
        if self.position and name == "z":
            return ALTITUDE
        return UNUSED


_M = mavlink
_FENCE_VERTEX = CommandSpec("fence polygon vertex", {"param1": ParamSpec("vertices in the polygon", "", 3, 65535,
                            integer=True, nan=NanMeaning.REFUSED)}, position=True)  # fmt: skip
_FENCE_CIRCLE = CommandSpec("fence circle", {"param1": ParamSpec("radius", "m", 0.0, MAX_LOCAL_OFFSET_M,
                            nan=NanMeaning.REFUSED)}, position=True)  # fmt: skip

#: One description per mission command the project acts on (ArduPilot Rover's set, the fence and rally lists);
#: the file readers, the simulator's mission server and sequencer, and the companion all read these.
COMMAND_SPECS: dict[int, CommandSpec] = {
    _M.MAV_CMD_NAV_WAYPOINT: CommandSpec("fly to the position", {
        "param1": _HOLD,
        "param2": ParamSpec("acceptance radius (0: WP_RADIUS)", "m", 0.0, MAX_LOCAL_OFFSET_M),
        "param3": ParamSpec("pass radius (a boat ignores it)", "m"),
        "param4": _YAW}, position=True),
    _M.MAV_CMD_NAV_SPLINE_WAYPOINT: CommandSpec("fly to the position on a spline", {"param1": _HOLD}, position=True),
    _M.MAV_CMD_NAV_LOITER_UNLIM: CommandSpec("hold at the position for ever", {
        "param3": ParamSpec("loiter radius (0: LOIT_RADIUS)", "m"), "param4": _YAW}, position=True),
    _M.MAV_CMD_NAV_LOITER_TIME: CommandSpec("hold at the position for a time", {
        "param1": ParamSpec("loiter time", "s", 0.0, MAX_HOLD_S, nan=NanMeaning.REFUSED),
        "param3": ParamSpec("loiter radius (0: LOIT_RADIUS)", "m"), "param4": _YAW}, position=True),
    _M.MAV_CMD_NAV_RETURN_TO_LAUNCH: CommandSpec("return to home and stop"),
    _M.MAV_CMD_DO_JUMP: CommandSpec("jump to an item a number of times", {
        "param1": ParamSpec("item to jump to", "seq", 0, 65535, integer=True, nan=NanMeaning.REFUSED),
        "param2": ParamSpec("repeat count (-1: for ever)", "times", -1, 32767, integer=True,
                            nan=NanMeaning.REFUSED)}),
    _M.MAV_CMD_DO_CHANGE_SPEED: CommandSpec("change the target speed", {
        "param1": ParamSpec("speed type (a boat has one speed)", "", 0, 3, integer=True),
        "param2": ParamSpec("speed (-1: no change, -2: default)", "m/s", -2.0, 100.0, default=-1.0),
        "param3": ParamSpec("throttle (-1: no change)", "%", -2.0, 100.0, default=-1.0)}),
    _M.MAV_CMD_DO_SET_HOME: CommandSpec("move home", {
        "param1": ParamSpec("1: here, 0: the item's position", "", 0, 1, integer=True, nan=NanMeaning.REFUSED)},
        position=True),
    _M.MAV_CMD_DO_SET_SERVO: CommandSpec("set a servo output", {
        "param1": ParamSpec("servo output", "", 0, 255, integer=True, nan=NanMeaning.REFUSED),
        "param2": ParamSpec("pulse width", "us", 0, 65535, integer=True, nan=NanMeaning.REFUSED)}),
    _M.MAV_CMD_DO_SET_RELAY: CommandSpec("set a relay", {
        "param1": ParamSpec("relay", "", 0, 255, integer=True, nan=NanMeaning.REFUSED),
        "param2": ParamSpec("0 off, 1 on, 2 toggle", "", 0, 2, integer=True, nan=NanMeaning.REFUSED)}),
    _M.MAV_CMD_DO_SET_REVERSE: CommandSpec("drive forward or in reverse", {
        "param1": ParamSpec("0 forward, 1 reverse", "", 0, 1, integer=True, nan=NanMeaning.REFUSED)}),
    _M.MAV_CMD_CONDITION_DELAY: CommandSpec("delay the following DO items", {
        "param1": ParamSpec("delay", "s", 0.0, MAX_HOLD_S, nan=NanMeaning.REFUSED)}),
    _M.MAV_CMD_CONDITION_DISTANCE: CommandSpec("delay the following DO items until this close to the point", {
        "param1": ParamSpec("distance", "m", 0.0, MAX_LOCAL_OFFSET_M, nan=NanMeaning.REFUSED)}),
    _M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: _FENCE_VERTEX,
    _M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: _FENCE_VERTEX,
    _M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: _FENCE_CIRCLE,
    _M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: _FENCE_CIRCLE,
    _M.MAV_CMD_NAV_FENCE_RETURN_POINT: CommandSpec("fence return point", position=True),
    _M.MAV_CMD_NAV_RALLY_POINT: CommandSpec("rally point", position=True),
}  # fmt: skip


def command_spec(command: int) -> CommandSpec:
    """The description of ``command``; for a MAVLink command the table lacks, a generic one: NAV commands
    (id < MAV_CMD_NAV_LAST) carry a position in x/y, every other field may be any finite number or NaN."""
    spec = COMMAND_SPECS.get(command)
    if spec is not None:
        return spec
    return CommandSpec(command_name(command), position=command < mavlink.MAV_CMD_NAV_LAST)


@dataclass(frozen=True)
class ItemCheck:
    """The outcome of checking one item: the MAV_MISSION_RESULT a vehicle answers, the field it names (None when
    accepted, "frame" / "command" / "param1".."param4" / "x" / "y" / "z") and the reason in words."""

    result: int
    field: str | None = None
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.result == mavlink.MAV_MISSION_ACCEPTED

    @property
    def result_name(self) -> str:
        entry = mavlink.enums["MAV_MISSION_RESULT"].get(self.result)
        return entry.name if entry is not None else str(self.result)


ACCEPTED = ItemCheck(mavlink.MAV_MISSION_ACCEPTED)


def check_item(item: MissionItem) -> ItemCheck:
    """Check ``item`` as a vehicle does on upload, against ``command_spec(item.command)``.

    Refused: an unknown frame (MAV_MISSION_UNSUPPORTED_FRAME), a command MAVLink does not define
    (MAV_MISSION_UNSUPPORTED), and the first field the vehicle cannot act on (MAV_MISSION_INVALID_PARAM1..4,
    INVALID_PARAM5_X, INVALID_PARAM6_Y, INVALID_PARAM7, as ArduPilot names them). The reason names the item, the
    field and what it means.
    """
    name = command_name(item.command)
    if item.frame not in KNOWN_FRAMES:
        return ItemCheck(mavlink.MAV_MISSION_UNSUPPORTED_FRAME, "frame", f"item {item.seq} {name}: unknown MAV_FRAME "
                         f"{item.frame}")  # fmt: skip
    if item.command not in mavlink.enums["MAV_CMD"]:
        return ItemCheck(mavlink.MAV_MISSION_UNSUPPORTED, "command",
                         f"item {item.seq}: unknown command id {item.command} (not a MAVLink MAV_CMD)")
    spec = command_spec(item.command)
    for field_name in FIELDS:
        param = spec.spec(field_name, item.frame)
        why = param.problem(getattr(item, field_name))
        if why is not None:
            text = f"item {item.seq} {name}: {field_name} ({param.meaning}) {why}"
            return ItemCheck(FIELD_RESULT[field_name], field_name, text)
    return ACCEPTED


def validate_item(item: MissionItem) -> int:
    """``check_item(item).result``: the MAV_MISSION_RESULT a vehicle answers (MAV_MISSION_ACCEPTED if fine)."""
    return check_item(item).result


def normalise_item(item: MissionItem) -> MissionItem:
    """``item`` as a vehicle acts on it: every NaN that means "default" replaced by that default.

    ValueError with ``check_item``'s reason if the item is refused (it must never be flown).
    """
    check = check_item(item)
    if not check.ok:
        raise ValueError(check.reason)
    spec = command_spec(item.command)
    values: dict[str, float] = {name: spec.spec(name, item.frame).effective(getattr(item, name)) for name in FIELDS}
    return replace(item, param1=values["param1"], param2=values["param2"], param3=values["param3"],
                   param4=values["param4"], x=values["x"], y=values["y"], z=values["z"])  # fmt: skip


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
