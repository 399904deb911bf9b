"""Geofence and rally-point geometry, shared by the simulator (which enforces the fence), the ground-control library
(which reads, writes and uploads it) and the shore app (which checks a mission against it). Pure functions, no I/O,
no numpy or shapely (a mission file is read without them).

A ``Fence`` is what MAV_MISSION_TYPE_FENCE carries: inclusion and exclusion polygons and circles. As ArduPilot's
AC_Fence reads them, a position breaches the fence when it is outside any inclusion shape (the allowed area is the
intersection of the inclusion shapes) or inside any exclusion shape. With a ``margin_m`` > 0 every shape is tightened
by that much: a position closer than the margin to the wrong side of a boundary breaches too (FENCE_MARGIN: the
distance a vehicle should keep from the fence).

The math works in North-East metres on one ``usvcore.geo.LocalFrame`` per fence (at its first point): exact to
millimetres at 5 km, which is what a boat's fence spans. Validation (``check_fence``, ``check_rally``) raises
``FenceError`` naming the field, e.g. ``polygons[0].polygon: 2 vertices, a polygon needs at least 3``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usvcore.geo import LocalFrame, check_lat_lon
from usvcore.mission import Handling, MissionItem, command_name, rover_handling

#: most vertices one polygon may have (ArduPilot stores a few hundred fence points at most)
MAX_POLYGON_VERTICES = 1000
#: largest circle radius accepted, m (a fence is local: a 100 km circle is a typing mistake)
MAX_CIRCLE_RADIUS_M = 100_000.0

LatLon = tuple[float, float]
_NE = tuple[float, float]


class FenceError(ValueError):
    """A fence or rally list that cannot be used. ``field`` names what is wrong (``polygons[1].polygon[3]``)."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


@dataclass(frozen=True)
class FencePolygon:
    """A polygon fence: ``vertices`` (lat, lon) degrees in order, not closed (the last joins the first)."""

    vertices: tuple[LatLon, ...]
    inclusion: bool = True

    @property
    def kind(self) -> str:
        return f"{'inclusion' if self.inclusion else 'exclusion'} polygon"


@dataclass(frozen=True)
class FenceCircle:
    """A circle fence: centre (lat, lon) degrees and radius in metres."""

    lat_deg: float
    lon_deg: float
    radius_m: float
    inclusion: bool = True

    @property
    def kind(self) -> str:
        return f"{'inclusion' if self.inclusion else 'exclusion'} circle"


@dataclass(frozen=True)
class RallyPoint:
    """A rally point: where RTL goes when it is the nearest (altitude kept for the file; a boat ignores it)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0


@dataclass(frozen=True)
class Fence:
    """Every fence shape of a vehicle (or of a plan file). Empty: no fence."""

    polygons: tuple[FencePolygon, ...] = ()
    circles: tuple[FenceCircle, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.polygons or self.circles)

    def names(self) -> list[str]:
        """A name per shape, in order (polygons first): ``inclusion polygon 1``, ``exclusion circle 1``."""
        return [_shape_name(self, i) for i in range(len(self.polygons) + len(self.circles))]


def _shape_name(fence: Fence, index: int) -> str:
    """1-based names per kind, as a crew would count them on the map."""
    shapes: list[FencePolygon | FenceCircle] = [*fence.polygons, *fence.circles]
    shape = shapes[index]
    number = sum(1 for s in shapes[: index + 1] if type(s) is type(shape) and s.inclusion == shape.inclusion)
    return f"{shape.kind} {number}"


# --- validation -------------------------------------------------------------------------------------------------
def _check_point(lat: object, lon: object, where: str) -> None:
    for name, value in (("latitude", lat), ("longitude", lon)):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise FenceError(where, f"{name} {value!r} is not a number")
    try:
        check_lat_lon(float(lat), float(lon))  # type: ignore[arg-type]  # checked just above
    except ValueError as exc:
        raise FenceError(where, str(exc)) from None


def check_polygon(polygon: FencePolygon, where: str = "polygon") -> None:
    """At least 3 vertices, each a valid lat/lon, not all on one line, edges that do not cross."""
    n = len(polygon.vertices)
    if n < 3:
        raise FenceError(where, f"{n} vertices, a polygon needs at least 3")
    if n > MAX_POLYGON_VERTICES:
        raise FenceError(where, f"{n} vertices, more than the {MAX_POLYGON_VERTICES} a fence polygon may have")
    for i, (lat, lon) in enumerate(polygon.vertices):
        _check_point(lat, lon, f"{where}[{i}]")
    frame = LocalFrame(*polygon.vertices[0])
    ne = [frame.to_ne(lat, lon) for lat, lon in polygon.vertices]
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue  # neighbours share a vertex
            if _segments_cross(ne[i], ne[(i + 1) % n], ne[j], ne[(j + 1) % n]):
                raise FenceError(where, f"edge {i}-{(i + 1) % n} crosses edge {j}-{(j + 1) % n}: it intersects itself")
    if abs(_signed_area(ne)) < 1.0:
        raise FenceError(where, "encloses no area (under 1 m²): its vertices are on one line or repeated")


def check_circle(circle: FenceCircle, where: str = "circle") -> None:
    """A valid centre and a radius > 0 (and at most MAX_CIRCLE_RADIUS_M)."""
    _check_point(circle.lat_deg, circle.lon_deg, f"{where}.center")
    r = circle.radius_m
    if isinstance(r, bool) or not isinstance(r, int | float) or not math.isfinite(r) or r <= 0:
        raise FenceError(f"{where}.radius", f"{r!r} is not a radius: it must be a number of metres > 0")
    if r > MAX_CIRCLE_RADIUS_M:
        raise FenceError(f"{where}.radius", f"{r:g} m is over the {MAX_CIRCLE_RADIUS_M:g} m a fence circle may have")


def check_fence(fence: Fence) -> None:
    """Raise FenceError naming the first bad shape (``polygons[i]`` / ``circles[i]``, as a .plan names them)."""
    for i, polygon in enumerate(fence.polygons):
        check_polygon(polygon, f"polygons[{i}].polygon")
    for i, circle in enumerate(fence.circles):
        check_circle(circle, f"circles[{i}].circle")


def check_rally(points: Sequence[RallyPoint]) -> None:
    """Raise FenceError naming the first rally point with a bad position or altitude."""
    for i, point in enumerate(points):
        _check_point(point.lat_deg, point.lon_deg, f"points[{i}]")
        if not (isinstance(point.alt_m, int | float) and math.isfinite(point.alt_m)):
            raise FenceError(f"points[{i}]", f"altitude {point.alt_m!r} is not a finite number")


# --- plane geometry (North-East metres) --------------------------------------------------------------------------
def _signed_area(pts: Sequence[_NE]) -> float:
    return 0.5 * sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(pts, [*pts[1:], pts[0]], strict=True))


def _orient(a: _NE, b: _NE, c: _NE) -> float:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _segments_cross(p1: _NE, p2: _NE, q1: _NE, q2: _NE) -> bool:
    """The closed segments share a point (touching counts)."""
    d1, d2 = _orient(q1, q2, p1), _orient(q1, q2, p2)
    d3, d4 = _orient(p1, p2, q1), _orient(p1, p2, q2)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 * d2 != 0 and d3 * d4 != 0:
        return True
    return (
        _point_segment_distance(p1, q1, q2) < 1e-9
        or _point_segment_distance(p2, q1, q2) < 1e-9
        or _point_segment_distance(q1, p1, p2) < 1e-9
        or _point_segment_distance(q2, p1, p2) < 1e-9
    )


def _point_segment_distance(p: _NE, a: _NE, b: _NE) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / length2))
    return math.hypot(p[0] - a[0] - t * dx, p[1] - a[1] - t * dy)


def _segment_segment_distance(p1: _NE, p2: _NE, q1: _NE, q2: _NE) -> float:
    if _segments_cross(p1, p2, q1, q2):
        return 0.0
    return min(_point_segment_distance(p1, q1, q2), _point_segment_distance(p2, q1, q2),
               _point_segment_distance(q1, p1, p2), _point_segment_distance(q2, p1, p2))  # fmt: skip


def _inside(p: _NE, ring: Sequence[_NE]) -> bool:
    """Even-odd rule (ray casting along +east)."""
    inside = False
    n = len(ring)
    for i in range(n):
        (y1, x1), (y2, x2) = ring[i], ring[(i + 1) % n]  # (north, east)
        if (y1 > p[0]) != (y2 > p[0]):
            x_cross = x1 + (p[0] - y1) * (x2 - x1) / (y2 - y1)
            if p[1] < x_cross:
                inside = not inside
    return inside


def _edges(ring: Sequence[_NE]) -> Iterable[tuple[_NE, _NE]]:
    return zip(ring, [*ring[1:], ring[0]], strict=True)


# --- breach tests -------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Breach:
    """A position on the wrong side of (or within the margin of) one fence shape. ``outside_m``: how far it is
    across the boundary itself (0 when only within the margin), what Rover's 100 m give-up rule measures."""

    shape: str
    outside_m: float

    def __str__(self) -> str:
        where = f"{self.outside_m:.1f} m outside" if self.outside_m > 0 else "within the margin"
        return f"{self.shape} ({where})"


@dataclass(frozen=True)
class _Shape:
    name: str
    inclusion: bool
    ring: tuple[_NE, ...] = ()  # polygon
    centre: _NE = (0.0, 0.0)  # circle
    radius_m: float = 0.0

    def signed_depth(self, p: _NE) -> float:
        """Distance from the boundary, > 0 on the allowed side (inside an inclusion, outside an exclusion)."""
        if self.ring:
            d = min(_point_segment_distance(p, a, b) for a, b in _edges(self.ring))
            inside = _inside(p, self.ring)
        else:
            r = math.hypot(p[0] - self.centre[0], p[1] - self.centre[1])
            d, inside = abs(self.radius_m - r), r < self.radius_m
        return d if inside == self.inclusion else -d

    def leg_clear(self, a: _NE, b: _NE, margin_m: float) -> bool:
        """Every point of the leg a-b is on the allowed side, at least ``margin_m`` from the boundary."""
        if self.signed_depth(a) < margin_m or self.signed_depth(b) < margin_m:
            return False
        if self.ring:  # both ends allowed: the leg stays so unless it comes near (or crosses) an edge
            return all(not _segments_cross(a, b, p, q) and _segment_segment_distance(a, b, p, q) >= margin_m
                       for p, q in _edges(self.ring))  # fmt: skip
        if self.inclusion:
            return True  # a disc is convex
        return _point_segment_distance(self.centre, a, b) >= self.radius_m + margin_m


@dataclass(frozen=True)
class FenceGeometry:
    """A checked fence, projected once for fast tests (the simulator tests it at 10 Hz)."""

    fence: Fence
    frame: LocalFrame | None = field(default=None, init=False)
    _shapes: tuple[_Shape, ...] = field(default=(), init=False, repr=False)

    def __post_init__(self) -> None:
        check_fence(self.fence)
        points = [p.vertices[0] for p in self.fence.polygons] + [(c.lat_deg, c.lon_deg) for c in self.fence.circles]
        if not points:
            return
        frame = LocalFrame(*points[0])
        names = self.fence.names()
        shapes = [_Shape(names[i], p.inclusion, ring=tuple(frame.to_ne(*v) for v in p.vertices))
                  for i, p in enumerate(self.fence.polygons)]  # fmt: skip
        offset = len(shapes)
        shapes += [_Shape(names[offset + i], c.inclusion, centre=frame.to_ne(c.lat_deg, c.lon_deg),
                          radius_m=float(c.radius_m)) for i, c in enumerate(self.fence.circles)]  # fmt: skip
        object.__setattr__(self, "frame", frame)
        object.__setattr__(self, "_shapes", tuple(shapes))

    def breach(self, lat_deg: float, lon_deg: float, margin_m: float = 0.0) -> Breach | None:
        """The first shape ``(lat, lon)`` breaches (closer than ``margin_m`` counts), None when inside the fence."""
        if self.frame is None:
            return None
        p = self.frame.to_ne(lat_deg, lon_deg)
        for shape in self._shapes:
            depth = shape.signed_depth(p)
            if depth < margin_m:
                return Breach(shape.name, max(0.0, -depth))
        return None

    def leg_breach(self, a: LatLon, b: LatLon, margin_m: float = 0.0) -> str | None:
        """The first shape the straight leg a -> b leaves (or comes within ``margin_m`` of), None if it stays in."""
        if self.frame is None:
            return None
        pa, pb = self.frame.to_ne(*a), self.frame.to_ne(*b)
        return next((s.name for s in self._shapes if not s.leg_clear(pa, pb, margin_m)), None)


def nearest_rally(points: Sequence[RallyPoint], lat_deg: float, lon_deg: float) -> RallyPoint | None:
    """The rally point nearest ``(lat, lon)`` (None when there is none): where Rover's RTL goes."""
    if not points:
        return None
    frame = LocalFrame(lat_deg, lon_deg)
    return min(points, key=lambda r: math.hypot(*frame.to_ne(r.lat_deg, r.lon_deg)))


# --- a mission against its fence ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class MissionFenceProblem:
    """The first mission item whose position or leg leaves the fence."""

    seq: int
    command: str
    shape: str
    leg_from: int | None  # seq of the item the leg starts at; None: the item's position itself

    def __str__(self) -> str:
        if self.leg_from is None:
            return f"item {self.seq} ({self.command}) is outside the fence: {self.shape}"
        return f"item {self.seq} ({self.command}): the leg from item {self.leg_from} leaves the fence ({self.shape})"


def _positioned(item: MissionItem) -> bool:
    return item.is_global and rover_handling(item.command) in (Handling.WAYPOINT, Handling.LOITER)


def check_mission(
    items: Sequence[MissionItem], geometry: FenceGeometry, margin_m: float = 0.0
) -> MissionFenceProblem | None:
    """The first item (in seq order) that leaves the fence: its position, or the straight leg to it from the
    previous positioned NAV item (item 0, home, included). None when the whole mission stays inside."""
    if geometry.frame is None:
        return None
    previous: MissionItem | None = None
    for item in items:
        home = item.seq == 0 and item.is_global and item.command == mavlink.MAV_CMD_NAV_WAYPOINT
        if not (home or _positioned(item)):
            continue
        breach = geometry.breach(item.x, item.y, margin_m)
        if breach is not None:
            return MissionFenceProblem(item.seq, command_name(item.command), str(breach), None)
        if previous is not None:
            shape = geometry.leg_breach((previous.x, previous.y), (item.x, item.y), margin_m)
            if shape is not None:
                return MissionFenceProblem(item.seq, command_name(item.command), shape, previous.seq)
        previous = item
    return None


__all__ = [
    "MAX_CIRCLE_RADIUS_M",
    "MAX_POLYGON_VERTICES",
    "Breach",
    "Fence",
    "FenceCircle",
    "FenceError",
    "FenceGeometry",
    "FencePolygon",
    "MissionFenceProblem",
    "RallyPoint",
    "check_circle",
    "check_fence",
    "check_mission",
    "check_polygon",
    "check_rally",
    "nearest_rally",
]
