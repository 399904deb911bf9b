"""Curved paths as polylines with a bounded chord error, so the straight-segment geometry of eq. (2) applies.

The paper (section II) follows curved paths by "segmenting them into lots of piecewise straight lines", which
makes the curvature kappa zero per segment and turns eq. (1) into eq. (2). The price is the chord error: the
largest distance between the true curve and its polyline. Every function here bounds it by
``max_chord_error_m``:

- a circular arc of radius R split into pieces of angle theta has chord error (sagitta) R (1 - cos(theta/2)),
  so theta = 2 acos(1 - tol/R) pieces are enough (:func:`arc_pieces`, :func:`sample_arc`, :func:`sample_circle`);
- any smooth parametric curve is split adaptively until the curve's distance from each chord is within the
  bound at probe points inside every piece (:func:`sample_curve`);
- :func:`fillet_corners` rounds a waypoint polyline's corners with tangent arcs of a turning radius, and
  :func:`fillet_path` does it to a :class:`~autopilot.path.WaypointPath`, keeping which mission item each corner
  came from.

All points are (north_m, east_m) tuples; arcs turn clockwise (to starboard) for a positive sweep, as compass
angles do. The results go straight into :meth:`autopilot.path.WaypointPath.from_ne`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from autopilot.path import DEFAULT_MERGE_DISTANCE_M, Waypoint, WaypointPath

Point = tuple[float, float]


def _check_tolerance(max_chord_error_m: float) -> None:
    if not (math.isfinite(max_chord_error_m) and max_chord_error_m > 0.0):
        raise ValueError(f"max_chord_error_m must be a positive distance, got {max_chord_error_m!r}")


def arc_pieces(radius_m: float, sweep_rad: float, max_chord_error_m: float) -> int:
    """Fewest straight pieces for an arc of ``radius_m`` and ``sweep_rad`` with chord error <= the bound."""
    _check_tolerance(max_chord_error_m)
    if not (math.isfinite(radius_m) and radius_m > 0.0):
        raise ValueError(f"radius_m must be a positive distance, got {radius_m!r}")
    if not math.isfinite(sweep_rad):
        raise ValueError(f"sweep_rad must be finite, got {sweep_rad!r}")
    if max_chord_error_m >= radius_m:
        return max(1, math.ceil(abs(sweep_rad) / math.pi))  # any chord up to a half circle is within R
    max_piece = 2.0 * math.acos(1.0 - max_chord_error_m / radius_m)
    return max(1, math.ceil(abs(sweep_rad) / max_piece - 1e-12))


def point_on_circle(center: Point, radius_m: float, bearing_rad: float) -> Point:
    """The point at compass ``bearing_rad`` from ``center`` at ``radius_m``."""
    return center[0] + radius_m * math.cos(bearing_rad), center[1] + radius_m * math.sin(bearing_rad)


def sample_arc(
    center: Point, radius_m: float, start_bearing_rad: float, sweep_rad: float, max_chord_error_m: float = 0.1
) -> list[Point]:
    """Points of the arc around ``center`` from compass bearing ``start_bearing_rad`` through ``sweep_rad``
    (positive = clockwise), both ends included, evenly spaced, chord error <= ``max_chord_error_m``."""
    pieces = arc_pieces(radius_m, sweep_rad, max_chord_error_m)
    return [point_on_circle(center, radius_m, start_bearing_rad + sweep_rad * k / pieces) for k in range(pieces + 1)]


def sample_circle(
    center: Point, radius_m: float, start_bearing_rad: float = 0.0, *, clockwise: bool = True,
    max_chord_error_m: float = 0.1,
) -> list[Point]:  # fmt: skip
    """A closed loop around ``center`` (a loiter circle), first point repeated at the end."""
    sweep = 2.0 * math.pi if clockwise else -2.0 * math.pi
    points = sample_arc(center, radius_m, start_bearing_rad, sweep, max_chord_error_m)
    points[-1] = points[0]  # exactly closed
    return points


def _distance_to_chord(p: Point, a: Point, b: Point) -> float:
    dn, de = b[0] - a[0], b[1] - a[1]
    length2 = dn * dn + de * de
    if length2 == 0.0:
        return math.hypot(p[0] - a[0], p[1] - a[1])
    s = max(0.0, min(1.0, ((p[0] - a[0]) * dn + (p[1] - a[1]) * de) / length2))
    return math.hypot(p[0] - a[0] - s * dn, p[1] - a[1] - s * de)


def sample_curve(
    curve: Callable[[float], Point], t0: float, t1: float, max_chord_error_m: float = 0.1, *, min_pieces: int = 4,
    max_depth: int = 24,
) -> list[Point]:  # fmt: skip
    """Adaptive polyline of the parametric ``curve(t) -> (north_m, east_m)`` for t from ``t0`` to ``t1``.

    The interval is first cut into ``min_pieces`` (so that a curve returning to its start is not missed), then
    each piece is halved until the curve at its quarter, half and three-quarter points lies within
    ``max_chord_error_m`` of the chord. For smooth curves this bounds the chord error; the probes cannot see
    wiggles finer than a quarter piece. Halving stops at ``max_depth`` (ValueError: the curve is not smooth at
    that tolerance).
    """
    _check_tolerance(max_chord_error_m)
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
        raise ValueError(f"need finite t0 < t1, got t0={t0!r}, t1={t1!r}")
    if min_pieces < 1:
        raise ValueError(f"min_pieces must be at least 1, got {min_pieces!r}")

    def at(t: float) -> Point:
        n, e = curve(t)
        if not (math.isfinite(n) and math.isfinite(e)):
            raise ValueError(f"curve({t!r}) = ({n!r}, {e!r}) is not a finite point")
        return float(n), float(e)

    edges = [t0 + (t1 - t0) * k / min_pieces for k in range(min_pieces + 1)]
    edge_points = [at(t) for t in edges]
    points = [edge_points[0]]
    # explicit stack instead of recursion, popped left to right: (ta, pa, tb, pb, depth)
    stack = [(edges[k], edge_points[k], edges[k + 1], edge_points[k + 1], 0) for k in reversed(range(min_pieces))]
    while stack:
        ta, pa, tb, pb, depth = stack.pop()
        probes = [at(ta + (tb - ta) * f) for f in (0.25, 0.5, 0.75)]
        if max(_distance_to_chord(p, pa, pb) for p in probes) <= max_chord_error_m:
            points.append(pb)
            continue
        if depth >= max_depth:
            raise ValueError(
                f"curve not within {max_chord_error_m} m of a chord after {max_depth} halvings near t={ta!r}"
            )
        mid = 0.5 * (ta + tb)
        stack.append((mid, probes[1], tb, pb, depth + 1))
        stack.append((ta, pa, mid, probes[1], depth + 1))
    return points


def _check_radius(radius_m: float) -> None:
    if not (math.isfinite(radius_m) and radius_m > 0.0):
        raise ValueError(f"radius_m must be a positive distance, got {radius_m!r}")


def corner_arc(a: Point, p: Point, b: Point, radius_m: float, max_chord_error_m: float) -> list[Point]:
    """The points replacing corner ``p`` of the legs a -> p -> b: a tangent arc of ``radius_m`` (reduced so that
    it uses at most half of either leg), or ``[p]`` where the legs run straight on, reverse, or have no length."""
    len1 = math.hypot(p[0] - a[0], p[1] - a[1])
    len2 = math.hypot(b[0] - p[0], b[1] - p[1])
    if len1 == 0.0 or len2 == 0.0:
        return [p]
    u1 = ((p[0] - a[0]) / len1, (p[1] - a[1]) / len1)
    u2 = ((b[0] - p[0]) / len2, (b[1] - p[1]) / len2)
    cross = u1[0] * u2[1] - u1[1] * u2[0]  # > 0: a turn to starboard (clockwise)
    phi = math.atan2(abs(cross), u1[0] * u2[0] + u1[1] * u2[1])
    if phi < 1e-9 or phi > math.pi - 1e-6:
        return [p]
    tan_half = math.tan(phi / 2.0)
    radius = min(radius_m, 0.5 * min(len1, len2) / tan_half)
    d = radius * tan_half
    t1 = (p[0] - u1[0] * d, p[1] - u1[1] * d)
    side = 1.0 if cross > 0.0 else -1.0
    center = (t1[0] - side * u1[1] * radius, t1[1] + side * u1[0] * radius)  # right normal is (-u_e, u_n)
    start = math.atan2(t1[1] - center[1], t1[0] - center[0])
    return sample_arc(center, radius, start, side * phi, max_chord_error_m)


def fillet_corners(points: Sequence[Point], radius_m: float, max_chord_error_m: float = 0.1) -> list[Point]:
    """Round each interior corner of a polyline with a tangent arc of ``radius_m`` (a boat's turning circle).

    At a corner turning by phi the arc starts and ends ``radius_m * tan(phi/2)`` from the corner; where that would
    use more than half of an adjacent leg the radius is reduced to fit. Straight-through points are kept, full
    reversals stay sharp. Repeated points should be merged first (WaypointPath does).
    """
    _check_tolerance(max_chord_error_m)
    _check_radius(radius_m)
    pts = [(float(n), float(e)) for n, e in points]
    if len(pts) < 3:
        return pts
    out = [pts[0]]
    for a, p, b in zip(pts, pts[1:], pts[2:], strict=False):
        out.extend(corner_arc(a, p, b, radius_m, max_chord_error_m))
    out.append(pts[-1])
    return out


def fillet_path(path: WaypointPath, radius_m: float, max_chord_error_m: float = 0.1) -> WaypointPath:
    """``path`` with its corners rounded (see :func:`fillet_corners`), keeping the mission bookkeeping.

    Each arc's last point carries the corner waypoint's ``sources``, so the tracker reports the corner's mission
    item as reached when the turn is done; the other arc points have empty ``sources`` (intermediate vertices,
    whose :class:`~autopilot.path.WaypointReached` events callers ignore).
    """
    _check_tolerance(max_chord_error_m)
    _check_radius(radius_m)
    w = path.waypoints
    if len(w) < 3:
        return path
    out = [w[0]]

    def add(n: float, e: float, sources: tuple[int, ...]) -> None:
        last = out[-1]  # arcs shrunk to half a leg meet there: one vertex, not a zero-length leg
        if math.hypot(n - last.north_m, e - last.east_m) <= DEFAULT_MERGE_DISTANCE_M:
            out[-1] = Waypoint(last.north_m, last.east_m, last.sources + sources)
        else:
            out.append(Waypoint(n, e, sources))

    for a, p, b in zip(w, w[1:], w[2:], strict=False):
        arc = corner_arc((a.north_m, a.east_m), (p.north_m, p.east_m), (b.north_m, b.east_m), radius_m,
                         max_chord_error_m)  # fmt: skip
        for n, e in arc[:-1]:
            add(n, e, ())
        add(*arc[-1], p.sources)
    add(w[-1].north_m, w[-1].east_m, w[-1].sources)
    notes = (*path.notes, f"corners rounded with radius {radius_m:g} m (chord error <= {max_chord_error_m:g} m)")
    return WaypointPath(tuple(out), notes, path.frame)
