"""Fence and rally lists as the MAVLink mission protocol carries them (MAV_MISSION_TYPE_FENCE, _RALLY), both ways.

FENCE: every vertex of a polygon is one MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION / _EXCLUSION item whose param1 is
the polygon's vertex count (the vertices of one polygon follow each other); a circle is one
MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION / _EXCLUSION item, param1 the radius in metres. RALLY: one MAV_CMD_NAV_RALLY_POINT
per point. Positions in x / y (latitude / longitude), frame GLOBAL (fence) and GLOBAL_RELATIVE_ALT (rally), as
QGroundControl sends them to ArduPilot. ``fence_from_items`` refuses a list a vehicle could not use, naming the item.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usvcore.fence import Fence, FenceCircle, FenceError, FencePolygon, RallyPoint, check_fence, check_rally
from usvcore.mission import GLOBAL_FRAMES, MissionItem, command_name

M = mavlink
FENCE_TYPE = M.MAV_MISSION_TYPE_FENCE
RALLY_TYPE = M.MAV_MISSION_TYPE_RALLY
_VERTEX = {True: M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, False: M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
_CIRCLE = {True: M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, False: M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION}
_INCLUSION_OF = {cmd: inclusion for table in (_VERTEX, _CIRCLE) for inclusion, cmd in table.items()}


def fence_to_items(fence: Fence) -> list[MissionItem]:
    """The FENCE list for ``fence`` (checked first: FenceError names a bad shape), polygons then circles."""
    check_fence(fence)
    items: list[MissionItem] = []
    for polygon in fence.polygons:
        for lat, lon in polygon.vertices:
            items.append(MissionItem(seq=len(items), command=_VERTEX[polygon.inclusion], frame=M.MAV_FRAME_GLOBAL,
                                     param1=float(len(polygon.vertices)), x=lat, y=lon,
                                     mission_type=FENCE_TYPE))  # fmt: skip
    for circle in fence.circles:
        items.append(MissionItem(seq=len(items), command=_CIRCLE[circle.inclusion], frame=M.MAV_FRAME_GLOBAL,
                                 param1=float(circle.radius_m), x=circle.lat_deg, y=circle.lon_deg,
                                 mission_type=FENCE_TYPE))  # fmt: skip
    return items


def fence_from_items(items: Sequence[MissionItem]) -> Fence:
    """The fence a FENCE list describes. FenceError (field ``item N``) for an item that is not a fence command, a
    position not in a global frame, a polygon whose vertex count (param1) is not what follows, or bad geometry.
    A MAV_CMD_NAV_FENCE_RETURN_POINT is accepted and not kept (Rover has no use for it)."""
    polygons: list[FencePolygon] = []
    circles: list[FenceCircle] = []
    i = 0
    while i < len(items):
        item = items[i]
        where = f"item {i} ({command_name(item.command)})"
        if item.command == M.MAV_CMD_NAV_FENCE_RETURN_POINT:
            i += 1
            continue
        if item.command not in _INCLUSION_OF:
            raise FenceError(where, "not a fence command")
        if item.frame not in GLOBAL_FRAMES:
            raise FenceError(where, f"frame {item.frame} is not a global frame: a fence point needs lat/lon")
        inclusion = _INCLUSION_OF[item.command]
        if item.command in _CIRCLE.values():
            circle = FenceCircle(item.x, item.y, item.param1, inclusion)
            with _relabelled(where):
                check_fence(Fence(circles=(circle,)))
            circles.append(circle)
            i += 1
            continue
        count = item.param1
        if not (count == int(count) and 3 <= count <= len(items) - i):
            raise FenceError(f"{where}.param1", f"vertex count {count:g} does not fit: {len(items) - i} items follow "
                                                "and a polygon needs at least 3")  # fmt: skip
        n = int(count)
        for j in range(i, i + n):
            if (items[j].command, items[j].param1) != (item.command, count):
                raise FenceError(
                    f"item {j} ({command_name(items[j].command)})",
                    f"expected vertex {j - i + 1} of the {n}-vertex polygon starting at item {i}",
                )
        polygon = FencePolygon(tuple((items[j].x, items[j].y) for j in range(i, i + n)), inclusion)
        with _relabelled(f"items {i}..{i + n - 1}"):
            check_fence(Fence(polygons=(polygon,)))
        polygons.append(polygon)
        i += n
    return Fence(tuple(polygons), tuple(circles))


@contextmanager
def _relabelled(where: str) -> Iterator[None]:
    """A FenceError of the shape checked inside, named by the items it came from."""
    try:
        yield
    except FenceError as exc:
        raise FenceError(where, exc.reason) from None


def rally_to_items(points: Sequence[RallyPoint]) -> list[MissionItem]:
    """The RALLY list for ``points`` (checked first)."""
    check_rally(points)
    return [MissionItem(seq=i, command=M.MAV_CMD_NAV_RALLY_POINT, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT, x=p.lat_deg,
                        y=p.lon_deg, z=p.alt_m, mission_type=RALLY_TYPE) for i, p in enumerate(points)]  # fmt: skip


def rally_from_items(items: Sequence[MissionItem]) -> tuple[RallyPoint, ...]:
    """The rally points a RALLY list holds; FenceError naming an item that is not a positioned rally point."""
    points = []
    for i, item in enumerate(items):
        where = f"item {i} ({command_name(item.command)})"
        if item.command != M.MAV_CMD_NAV_RALLY_POINT:
            raise FenceError(where, "not a rally point")
        if item.frame not in GLOBAL_FRAMES:
            raise FenceError(where, f"frame {item.frame} is not a global frame: a rally point needs lat/lon")
        point = RallyPoint(item.x, item.y, item.z)
        with _relabelled(where):
            check_rally([point])
        points.append(point)
    return tuple(points)


__all__ = ["FENCE_TYPE", "RALLY_TYPE", "fence_from_items", "fence_to_items", "rally_from_items", "rally_to_items"]
