"""What a mission file holds once read, and the item checks both file formats share.

A ``MissionPlan`` is the list of mission items exactly as they go on the wire to an ArduPilot-style vehicle:
item 0 is home when the file has one (row 0 of a QGC WPL file; ``plannedHomePosition`` of a .plan, the way
QGroundControl uploads it to ArduPilot), the mission proper follows at seq 1, 2, ...
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usvcore.fence import Fence, RallyPoint
from usvcore.geo import check_lat_lon
from usvcore.mission import Handling, MissionItem, check_item, command_name, rover_handling


class MissionFormat(enum.Enum):
    WAYPOINTS = "QGC WPL 110"  # .waypoints / .txt: Mission Planner, MAVProxy, ArduPilot autotest
    PLAN = "QGC plan"  # .plan JSON: QGroundControl


class Home(NamedTuple):
    """Home position: WGS84 degrees, altitude in metres (AMSL in both formats; a boat ignores it)."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class MissionPlan:
    """A mission read from (or to be written to) a file.

    ``items`` have seq 0, 1, 2, ... in order; when ``home`` is set, ``items[0]`` is the home item at that position.
    ``warnings`` say what a boat will do differently from what the file asks (one string each, naming the item).
    ``cruise_speed_m_s`` / ``hover_speed_m_s`` are the .plan defaults (None when the file gives none).
    ``fence`` and ``rally`` are a .plan's ``geoFence`` and ``rallyPoints`` (a QGC WPL file has neither).
    """

    items: tuple[MissionItem, ...]
    home: Home | None = None
    format: MissionFormat = MissionFormat.WAYPOINTS
    warnings: tuple[str, ...] = ()
    cruise_speed_m_s: float | None = None
    hover_speed_m_s: float | None = None
    fence: Fence = field(default_factory=Fence)
    rally: tuple[RallyPoint, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "items", tuple(self.items))
        object.__setattr__(self, "warnings", tuple(self.warnings))
        object.__setattr__(self, "rally", tuple(self.rally))
        for index, item in enumerate(self.items):
            if item.seq != index:
                raise ValueError(f"items[{index}] has seq {item.seq}: items must be numbered 0, 1, 2, ... in order")
        if self.home is not None and (
            not self.items or (self.items[0].x, self.items[0].y) != (self.home.lat_deg, self.home.lon_deg)
        ):
            raise ValueError("with a home position, items[0] must be the home item at that position")

    @property
    def mission_items(self) -> tuple[MissionItem, ...]:
        """The items after home (all items when there is no home)."""
        return self.items[1:] if self.home is not None else self.items


def home_item(home: Home) -> MissionItem:
    """Item 0 as QGroundControl sends ``plannedHomePosition`` to ArduPilot: NAV_WAYPOINT, frame GLOBAL (AMSL)."""
    return MissionItem(
        seq=0,
        command=mavlink.MAV_CMD_NAV_WAYPOINT,
        frame=mavlink.MAV_FRAME_GLOBAL,
        x=home.lat_deg,
        y=home.lon_deg,
        z=home.alt_m,
    )


def home_of(first: MissionItem) -> Home | None:
    """Item 0 is home when it is a positioned NAV_WAYPOINT: what Mission Planner, MAVProxy and QGC write in row 0
    and what ArduPilot returns as item 0 on download."""
    if first.seq == 0 and first.command == mavlink.MAV_CMD_NAV_WAYPOINT and first.is_global:
        return Home(first.x, first.y, first.z)
    return None


class ItemField(enum.Enum):
    """The MAVLink fields of an item a file can get wrong (each format names them its own way)."""

    FRAME = "frame"
    COMMAND = "command"
    PARAM1 = "param1"
    PARAM2 = "param2"
    PARAM3 = "param3"
    PARAM4 = "param4"
    X = "x / latitude"
    Y = "y / longitude"
    Z = "z / altitude"


@dataclass(frozen=True)
class ItemProblem:
    field: ItemField
    reason: str


_FIELD_OF = {
    "frame": ItemField.FRAME,
    "command": ItemField.COMMAND,
    "param1": ItemField.PARAM1,
    "param2": ItemField.PARAM2,
    "param3": ItemField.PARAM3,
    "param4": ItemField.PARAM4,
    "x": ItemField.X,
    "y": ItemField.Y,
    "z": ItemField.Z,
}


def item_problem(item: MissionItem) -> ItemProblem | None:
    """Why a vehicle would refuse ``item`` on upload (``usvcore.mission.check_item``), in words; None if fine."""
    check = check_item(item)
    if check.ok:
        return None
    field = _FIELD_OF.get(check.field or "", ItemField.COMMAND)
    if field in (ItemField.X, ItemField.Y) and item.is_global:
        try:
            check_lat_lon(item.x, item.y)
        except ValueError as exc:
            return ItemProblem(field, f"{exc} on {command_name(item.command)}")
    reason = check.reason.split(": ", 1)[1] if ": " in check.reason else check.reason  # the file names the item
    return ItemProblem(field, reason)


def boat_warning(item: MissionItem) -> str | None:
    """How Rover (our vehicle) treats ``item`` when that is not what the file asked for; None if it flies as is."""
    handling = rover_handling(item.command)
    name = command_name(item.command)
    if handling in (Handling.SKIPPED, Handling.UNSUPPORTED):
        return f"item {item.seq} {name}: {handling.value}"
    if handling in (Handling.WAYPOINT, Handling.LOITER) and item.is_global and item.x == 0.0 and item.y == 0.0:
        return f"item {item.seq} {name}: position is 0, 0 (no position set?)"
    return None
