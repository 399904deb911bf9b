"""The ``geoFence`` and ``rallyPoints`` sections of a QGroundControl .plan, read and written as QGroundControl does.

::

    "geoFence": {"version": 2,
                 "polygons": [{"inclusion": true, "polygon": [[lat, lon], ...], "version": 1}],
                 "circles": [{"circle": {"center": [lat, lon], "radius": 25.0}, "inclusion": false, "version": 1}]},
    "rallyPoints": {"version": 2, "points": [[lat, lon, alt], ...]}

A missing or empty section is no fence / no rally points. QGroundControl's ``breachReturn`` point (ArduPlane's) is
accepted and not kept, with a warning. Every refusal names the field and the line of its JSON object, as the mission
reader does (``mission.plan:12: geoFence.polygons[0].polygon: 2 vertices, a polygon needs at least 3``).
"""

from __future__ import annotations

from typing import Any, Protocol

from gcs.errors import MissionFileError
from usvcore.fence import (
    Fence,
    FenceCircle,
    FenceError,
    FencePolygon,
    RallyPoint,
    check_circle,
    check_polygon,
    check_rally,
)

FENCE_VERSION = 2
RALLY_VERSION = 2
SHAPE_VERSION = 1


class Reader(Protocol):
    """What this module needs of the .plan reader (``gcs.files.plan._Reader``)."""

    def fail(self, obj: Any, field: str | None, reason: str) -> MissionFileError: ...

    def warn(self, obj: Any, text: str) -> None: ...

    def get(self, obj: Any, key: str, path: str, kind: Any, *, required: bool = True) -> Any: ...

    def number(self, obj: Any, value: Any, field: str, *, nullable: bool) -> float: ...


def _position(reader: Reader, obj: Any, values: Any, field: str, size: tuple[int, ...]) -> list[float]:
    if not isinstance(values, list) or len(values) not in size:
        what = " or ".join(str(n) for n in size)
        raise reader.fail(obj, field, f"expected [lat, lon{', alt' if 3 in size else ''}] ({what} numbers)")
    return [reader.number(obj, v, f"{field}[{i}]", nullable=False) for i, v in enumerate(values)]


def _version(reader: Reader, section: Any, path: str, expected: int) -> None:
    version = reader.get(section, "version", f"{path}.", int)
    if version != expected:
        raise reader.fail(section, f"{path}.version", f"version {version} is not supported (need {expected})")


def _checked(reader: Reader, obj: Any, path: str, check: Any, value: Any) -> None:
    """Run a usvcore.fence check; its FenceError becomes a MissionFileError at ``path`` + its field."""
    try:
        check(value)
    except FenceError as exc:
        raise reader.fail(obj, f"{path}.{exc.field}", exc.reason) from None


def read_fence(reader: Reader, root: Any) -> Fence:
    """``root["geoFence"]`` as a Fence (no section, or empty lists: an empty Fence)."""
    section = reader.get(root, "geoFence", "", dict, required=False)
    if not section:
        return Fence()
    polygons_json = reader.get(section, "polygons", "geoFence.", list, required=False) or []
    circles_json = reader.get(section, "circles", "geoFence.", list, required=False) or []
    if not (polygons_json or circles_json):
        return Fence()
    _version(reader, section, "geoFence", FENCE_VERSION)
    if "breachReturn" in section:
        reader.warn(section, "geoFence.breachReturn is not kept: a Rover's fence action does not use it")
    polygons = []
    for i, obj in enumerate(polygons_json):
        path = f"geoFence.polygons[{i}]"
        if not isinstance(obj, dict):
            raise reader.fail(section, path, "not an object: a fence polygon is {inclusion, polygon, version}")
        inclusion = reader.get(obj, "inclusion", f"{path}.", bool)
        vertices = reader.get(obj, "polygon", f"{path}.", list)
        points = tuple(tuple(_position(reader, obj, v, f"{path}.polygon[{j}]", (2,))) for j, v in enumerate(vertices))
        polygon = FencePolygon(points, inclusion)  # type: ignore[arg-type]  # each point has 2 numbers
        _checked(reader, obj, "geoFence", lambda p, w=f"polygons[{i}].polygon": check_polygon(p, w), polygon)
        polygons.append(polygon)
    circles = []
    for i, obj in enumerate(circles_json):
        path = f"geoFence.circles[{i}]"
        if not isinstance(obj, dict):
            raise reader.fail(section, path, "not an object: a fence circle is {circle, inclusion, version}")
        inclusion = reader.get(obj, "inclusion", f"{path}.", bool)
        circle_json = reader.get(obj, "circle", f"{path}.", dict)
        lat, lon = _position(reader, obj, reader.get(circle_json, "center", f"{path}.circle.", list),
                             f"{path}.circle.center", (2,))  # fmt: skip
        radius = reader.number(obj, reader.get(circle_json, "radius", f"{path}.circle.", (int, float)),
                               f"{path}.circle.radius", nullable=False)  # fmt: skip
        circle = FenceCircle(lat, lon, radius, inclusion)
        _checked(reader, obj, "geoFence", lambda c, w=f"circles[{i}].circle": check_circle(c, w), circle)
        circles.append(circle)
    return Fence(tuple(polygons), tuple(circles))


def read_rally(reader: Reader, root: Any) -> tuple[RallyPoint, ...]:
    """``root["rallyPoints"]["points"]`` as rally points (none when the section is missing or empty)."""
    section = reader.get(root, "rallyPoints", "", dict, required=False)
    if not section:
        return ()
    points_json = reader.get(section, "points", "rallyPoints.", list, required=False) or []
    if not points_json:
        return ()
    _version(reader, section, "rallyPoints", RALLY_VERSION)
    points = []
    for i, values in enumerate(points_json):
        lat, lon, *alt = _position(reader, section, values, f"rallyPoints.points[{i}]", (2, 3))
        points.append(RallyPoint(lat, lon, alt[0] if alt else 0.0))
    _checked(reader, section, "rallyPoints", check_rally, points)
    return tuple(points)


def _number(value: float) -> float | int:
    value = float(value)
    return int(value) if value.is_integer() and abs(value) < 2**53 else value


def dump_fence(fence: Fence) -> dict[str, Any]:
    """The ``geoFence`` section for ``fence``."""
    return {
        "circles": [
            {"circle": {"center": [_number(c.lat_deg), _number(c.lon_deg)], "radius": _number(c.radius_m)},
             "inclusion": c.inclusion, "version": SHAPE_VERSION}
            for c in fence.circles
        ],
        "polygons": [
            {"inclusion": p.inclusion, "polygon": [[_number(lat), _number(lon)] for lat, lon in p.vertices],
             "version": SHAPE_VERSION}
            for p in fence.polygons
        ],
        "version": FENCE_VERSION,
    }  # fmt: skip


def dump_rally(points: tuple[RallyPoint, ...]) -> dict[str, Any]:
    """The ``rallyPoints`` section for ``points``."""
    return {
        "points": [[_number(p.lat_deg), _number(p.lon_deg), _number(p.alt_m)] for p in points],
        "version": RALLY_VERSION,
    }


__all__ = ["FENCE_VERSION", "RALLY_VERSION", "dump_fence", "dump_rally", "read_fence", "read_rally"]
