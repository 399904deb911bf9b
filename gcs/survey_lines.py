"""The survey's sweep lines: the local metre frame of the area, the (u along the lines, v across) frame of a pass,
the lines at a spacing clipped to the free water, the angle that gives the fewest turns, and the coverage of a path.

Pure geometry on shapely objects in (east, north) metres (``usvcore.geo.LocalFrame``)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import LineString, Polygon
from shapely.geometry.base import BaseGeometry

from gcs.errors import SurveyError
from usvcore.geo import LocalFrame

#: a survey of more lines than this is a mistake (spacing in metres typed as centimetres, say)
MAX_LINES = 5000
_GRIDS_M = (0.0, 1e-3, 1e-2)  # overlays retried snapped to 1 mm, then 1 cm, where GEOS's exact one fails
_HULL_EDGES = 24  # hull edge directions tried for the fewest-turns angle (the longest ones)


def centre(polygons: Sequence[Polygon]) -> tuple[float, float]:
    minx, miny, maxx, maxy = shapely.union_all(polygons).bounds
    if maxx - minx > 180.0:
        raise SurveyError("area", "spans more than 180 degrees of longitude (across the antimeridian?)")
    return 0.5 * (minx + maxx), 0.5 * (miny + maxy)


def to_local(polygon: Polygon, frame: LocalFrame) -> Polygon:
    """lon/lat -> shapely (x = east, y = north) metres."""

    def ring(coords: Iterable[Any]) -> list[tuple[float, float]]:
        return [(e, n) for n, e in (frame.to_ne(lat, lon) for lon, lat in coords)]

    return Polygon(ring(polygon.exterior.coords), [ring(r.coords) for r in polygon.interiors])


def narrowest_width(geometry: BaseGeometry) -> float:
    """The width of the widest part at its narrowest direction (the minimum rotated rectangle's short side)."""
    parts = getattr(geometry, "geoms", [geometry])
    best = 0.0
    for part in parts:
        rect = part.minimum_rotated_rectangle
        coords = list(rect.exterior.coords) if isinstance(rect, Polygon) else []
        if len(coords) >= 4:
            sides = [math.dist(coords[0], coords[1]), math.dist(coords[1], coords[2])]
            best = max(best, min(sides))
    return best


def to_uv(geometry: BaseGeometry, angle_deg: float) -> BaseGeometry:
    """shapely (east, north) -> (u along the lines, v across): a reflection, its own inverse."""
    t = math.radians(angle_deg)
    s, c = math.sin(t), math.cos(t)
    return affinity.affine_transform(geometry, [s, c, c, -s, 0.0, 0.0])


def to_uv_point(en: tuple[float, float], angle_deg: float) -> tuple[float, float]:
    t = math.radians(angle_deg)
    s, c = math.sin(t), math.cos(t)
    return en[0] * s + en[1] * c, en[0] * c - en[1] * s


def uv_to_en(u: float, v: float, angle_deg: float) -> tuple[float, float]:
    t = math.radians(angle_deg)
    s, c = math.sin(t), math.cos(t)
    return u * s + v * c, u * c - v * s


def sweep_offsets(region: BaseGeometry, spacing: float) -> list[float]:
    """Across-offsets of the lines: spacing apart, centred so no edge strip is wider than spacing/2."""
    _, vmin, _, vmax = region.bounds
    width = vmax - vmin
    count = max(1, math.ceil(width / spacing - 1e-6))  # 100 m at 10 m: 10 lines, whatever the rounding
    if count > MAX_LINES:
        raise SurveyError("spacing_m", f"{spacing:g} m gives {count} lines; over {MAX_LINES} is taken for a mistake")
    first = vmin + 0.5 * (width - (count - 1) * spacing)
    return [first + i * spacing for i in range(count)]


def line_pieces(region: BaseGeometry, spacing: float) -> list[tuple[int, float, float, float]]:
    """(line index, v, u_lo, u_hi) of every piece of every line inside ``region`` (uv frame)."""
    umin, _, umax, _ = region.bounds
    offsets = sweep_offsets(region, spacing)
    vs = np.array(offsets)
    ends = np.stack([np.stack([np.full_like(vs, umin - 1.0), vs], axis=1),
                     np.stack([np.full_like(vs, umax + 1.0), vs], axis=1)], axis=1)  # fmt: skip
    clipped = shapely.intersection(shapely.linestrings(ends), region)
    out: list[tuple[int, float, float, float]] = []
    for index, (v, geometry) in enumerate(zip(offsets, clipped, strict=True)):
        for part in getattr(geometry, "geoms", [geometry]):
            if isinstance(part, LineString) and part.length > 1e-6:
                xs = [p[0] for p in part.coords]
                out.append((index, v, min(xs), max(xs)))
    return sorted(out, key=lambda p: (p[0], p[2]))


def fewest_turns_angle(region: BaseGeometry, spacing: float) -> float:
    """The line bearing (degrees, [0, 180)) giving the fewest line pieces; the fewest lines break ties. Tried: every
    10 degrees, the minimum rotated rectangle's sides (the narrowest width) and the ``_HULL_EDGES`` longest edges of
    the convex hull (each try clips every line against the area: a lake outline's thousands of hull edges would make
    it quadratic)."""
    hull = list(region.convex_hull.exterior.coords)
    rect = region.minimum_rotated_rectangle
    edges = list(zip(hull, hull[1:], strict=False))
    edges.sort(key=lambda e: -math.dist(e[0], e[1]))
    edges = edges[:_HULL_EDGES]
    if isinstance(rect, Polygon):
        corners = list(rect.exterior.coords)
        edges += list(zip(corners, corners[1:], strict=False))
    candidates = {float(a) for a in range(0, 180, 10)}
    for (x0, y0), (x1, y1) in edges:
        if math.hypot(x1 - x0, y1 - y0) > 1e-6:
            candidates.add(round(math.degrees(math.atan2(x1 - x0, y1 - y0)) % 180.0, 6))
    best: tuple[int, int, float] | None = None
    for angle in sorted(candidates):
        try:
            pieces = line_pieces(to_uv(region, angle), spacing)
        except SurveyError:
            continue
        key = (len(pieces), len({p[0] for p in pieces}), angle)
        if best is None or key < best:
            best = key
    if best is None:
        raise SurveyError("spacing_m", f"{spacing:g} m gives over {MAX_LINES} lines at every angle")
    return best[2]


def overlay(operation: Any, a: BaseGeometry, b: BaseGeometry) -> BaseGeometry:
    """``operation(a, b)`` (shapely.intersection / difference), snapped to a grid when the exact overlay fails (a
    swath edge running along an area edge can defeat GEOS's noding)."""
    for grid in _GRIDS_M:
        try:
            return operation(shapely.make_valid(a), shapely.make_valid(b), grid_size=grid or None)
        except shapely.errors.GEOSException:
            if grid == _GRIDS_M[-1]:
                raise
    raise AssertionError("unreachable")


def coverage(free: BaseGeometry, flown: Sequence[tuple[float, float]], spacing: float) -> float:
    if len(flown) < 2:
        return 0.0
    """The share of ``free`` within spacing/2 of the path ``flown``."""
    swath = LineString(flown).buffer(0.5 * spacing, quad_segs=4)
    if not swath.is_valid:  # GEOS can buffer a long self-crossing path into an invalid polygon (make_valid then
        # drops parts of it): the union of the legs' buffers is the same swath, built from valid pieces
        legs = shapely.linestrings(np.stack([np.asarray(flown[:-1]), np.asarray(flown[1:])], axis=1))
        swath = shapely.union_all(shapely.buffer(legs, 0.5 * spacing, quad_segs=4))
    return float(overlay(shapely.intersection, free, swath).area / free.area)
