"""A mission as the shore app edits it, and its conversions to the vehicle's items and to mission files.

The document is what the map editor holds: an optional home and the waypoints, each with an optional speed for the
leg that ends at it, and the mission's own geofence (inclusion / exclusion polygons and circles) and rally points
(``to_fence``, ``to_rally``: the ``usvcore.fence`` shapes a .plan's ``geoFence`` and ``rallyPoints`` hold).
On the wire it becomes (``to_items``): item 0 home (the first waypoint when no home is set, as
ArduPilot replaces it anyway), then for each waypoint a MAV_CMD_DO_CHANGE_SPEED when its leg's speed differs from the
one before, then the MAV_CMD_NAV_WAYPOINT. Files are read and written by ``gcs.mission_files``; an imported item the
editor cannot keep (a DO_JUMP, a loiter...) is named in the import's warnings, never silently dropped.
Pure functions: no I/O.
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.files.model import Home, MissionFormat, MissionPlan
from gcs.mission_files import dump_mission, parse_mission
from usvcore.fence import (
    MAX_CIRCLE_RADIUS_M,
    MAX_POLYGON_VERTICES,
    Fence,
    FenceCircle,
    FencePolygon,
    RallyPoint,
    check_fence,
)
from usvcore.mission import MissionItem, command_name

#: the most waypoints a document can hold: its items (home, each waypoint and speed change, at most 2n + 1) fit
#: MISSION_COUNT's uint16. The settings' ``max_mission_waypoints`` (at most this) is what the routes allow.
MAX_WAYPOINTS = 32000
MAX_SPEED_M_S = 50.0
#: fence shapes and rally points a document may hold (ArduPilot keeps a few dozen at most)
MAX_FENCE_SHAPES = 100
MAX_RALLY_POINTS = 100


class Position(BaseModel):
    model_config = ConfigDict(extra="forbid")

    # strict: a JSON number only ("45.5" and true are refused, not converted)
    lat: float = Field(ge=-90.0, le=90.0, strict=True, description="latitude, WGS84 degrees")
    lon: float = Field(ge=-180.0, le=180.0, strict=True, description="longitude, WGS84 degrees")


class DocumentWaypoint(Position):
    speed_m_s: float | None = Field(
        None, gt=0.0, le=MAX_SPEED_M_S, strict=True,
        description="speed over ground on the leg ending here (None: unchanged)",
    )


class FencePolygonDoc(BaseModel):
    model_config = ConfigDict(extra="forbid")

    inclusion: bool = Field(True, strict=True, description="true: the boat stays inside; false: it stays out")
    polygon: list[Position] = Field(min_length=3, max_length=MAX_POLYGON_VERTICES, description="vertices, in order")


class FenceCircleDoc(BaseModel):
    model_config = ConfigDict(extra="forbid")

    inclusion: bool = Field(True, strict=True, description="true: the boat stays inside; false: it stays out")
    center: Position
    radius_m: float = Field(gt=0.0, le=MAX_CIRCLE_RADIUS_M, strict=True, description="radius, m")


class FenceDoc(BaseModel):
    model_config = ConfigDict(extra="forbid")

    polygons: list[FencePolygonDoc] = Field(default_factory=list, max_length=MAX_FENCE_SHAPES)
    circles: list[FenceCircleDoc] = Field(default_factory=list, max_length=MAX_FENCE_SHAPES)

    @model_validator(mode="after")
    def _usable(self) -> FenceDoc:
        check_fence(to_fence_shapes(self))  # FenceError (a ValueError) names the shape: a self-crossing polygon
        return self


class MissionDocument(BaseModel):
    """What a saved mission version holds."""

    model_config = ConfigDict(extra="forbid")

    home: Position | None = None
    waypoints: list[DocumentWaypoint] = Field(default_factory=list, max_length=MAX_WAYPOINTS)
    fence: FenceDoc = Field(default_factory=FenceDoc, description="the mission's own geofence")
    rally: list[Position] = Field(default_factory=list, max_length=MAX_RALLY_POINTS, description="rally points")

    @field_validator("waypoints")
    @classmethod
    def _finite(cls, value: list[DocumentWaypoint]) -> list[DocumentWaypoint]:
        for index, wp in enumerate(value):
            if not (math.isfinite(wp.lat) and math.isfinite(wp.lon)):
                raise ValueError(f"waypoints[{index}]: lat/lon must be finite numbers")
        return value


def to_fence_shapes(fence: FenceDoc) -> Fence:
    return Fence(
        polygons=tuple(FencePolygon(tuple((v.lat, v.lon) for v in p.polygon), p.inclusion) for p in fence.polygons),
        circles=tuple(FenceCircle(c.center.lat, c.center.lon, c.radius_m, c.inclusion) for c in fence.circles),
    )


def to_fence(doc: MissionDocument) -> Fence:
    """The document's geofence as ``usvcore.fence`` shapes (checked when the document was validated)."""
    return to_fence_shapes(doc.fence)


def to_rally(doc: MissionDocument) -> tuple[RallyPoint, ...]:
    return tuple(RallyPoint(p.lat, p.lon) for p in doc.rally)


def fence_doc(fence: Fence) -> FenceDoc:
    """``fence`` as the document holds it."""
    return FenceDoc(
        polygons=[FencePolygonDoc(inclusion=p.inclusion, polygon=[Position(lat=a, lon=b) for a, b in p.vertices])
                  for p in fence.polygons],
        circles=[FenceCircleDoc(inclusion=c.inclusion, center=Position(lat=c.lat_deg, lon=c.lon_deg),
                                radius_m=float(c.radius_m)) for c in fence.circles],
    )  # fmt: skip


def to_items(doc: MissionDocument) -> list[MissionItem]:
    """The items a vehicle is sent for ``doc`` (home first). ValueError if the document has no waypoint."""
    if not doc.waypoints:
        raise ValueError("waypoints: the mission has no waypoint; add at least one before uploading")
    home = doc.home or doc.waypoints[0]
    items = [MissionItem(0, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL, x=home.lat, y=home.lon)]
    speed: float | None = None
    for wp in doc.waypoints:
        if wp.speed_m_s is not None and wp.speed_m_s != speed:
            speed = wp.speed_m_s
            items.append(MissionItem(len(items), mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_FRAME_MISSION,
                                     param1=1.0, param2=speed, param3=-1.0))  # fmt: skip
        items.append(MissionItem(len(items), mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                 x=wp.lat, y=wp.lon))  # fmt: skip
    return items


def to_plan(doc: MissionDocument, fmt: MissionFormat) -> MissionPlan:
    items = to_items(doc)
    home = Home(items[0].x, items[0].y, 0.0)
    return MissionPlan(items=tuple(items), home=home, format=fmt, fence=to_fence(doc), rally=to_rally(doc))


def export_text(doc: MissionDocument, fmt: MissionFormat) -> str:
    """The document as a QGC WPL 110 or .plan file. ValueError (naming ``format``) for a QGC WPL file of a document
    with a fence or rally points: that format cannot hold them, and they would be lost without a word."""
    if fmt is MissionFormat.WAYPOINTS and (doc.fence.polygons or doc.fence.circles or doc.rally):
        raise ValueError("format: a QGC WPL (.waypoints) file cannot hold the mission's geofence and rally points; "
                         "export it as .plan")  # fmt: skip
    return dump_mission(to_plan(doc, fmt), fmt)


def from_items(items: list[MissionItem] | tuple[MissionItem, ...], has_home: bool) -> tuple[MissionDocument, list[str]]:
    """A document from mission items (an imported file, a download); warnings name each item not kept."""
    warnings: list[str] = []
    home: Position | None = None
    body = list(items)
    if has_home and body:
        first = body.pop(0)
        home = Position(lat=first.x, lon=first.y)
    waypoints: list[DocumentWaypoint] = []
    speed: float | None = None
    for item in body:
        if item.command == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            if math.isfinite(item.param2) and 0 < item.param2 <= MAX_SPEED_M_S:
                speed = item.param2
            else:
                warnings.append(f"item {item.seq} DO_CHANGE_SPEED: speed {item.param2!r} not kept (not 0..50 m/s)")
        elif item.command == mavlink.MAV_CMD_NAV_WAYPOINT and item.is_global:
            try:
                waypoints.append(DocumentWaypoint(lat=item.x, lon=item.y, speed_m_s=speed))
            except ValueError:
                warnings.append(f"item {item.seq} NAV_WAYPOINT: position {item.x!r}, {item.y!r} out of range, not kept")
                continue
            speed = None
        else:
            warnings.append(f"item {item.seq} {command_name(item.command)}: not kept (the editor keeps waypoints "
                            "and leg speeds only)")  # fmt: skip
    return MissionDocument(home=home, waypoints=waypoints), warnings


def import_text(text: str, source: str) -> tuple[MissionDocument, list[str]]:
    """Parse a mission file's text (format from its content; MissionFileError naming line and field if bad)."""
    plan = parse_mission(text, source)
    doc, warnings = from_items(plan.items, plan.home is not None)
    rally = [Position(lat=p.lat_deg, lon=p.lon_deg) for p in plan.rally]
    doc = doc.model_copy(update={"fence": fence_doc(plan.fence), "rally": rally})
    return doc, [*plan.warnings, *warnings]


__all__ = ["MAX_WAYPOINTS", "FenceDoc", "MissionDocument", "DocumentWaypoint", "Position", "export_text", "fence_doc",
           "from_items", "import_text", "to_fence", "to_items", "to_plan", "to_rally"]  # fmt: skip
