"""Survey planning: a lawnmower pattern over a GeoJSON area, turns planned for the boat's turning radius.

Pure functions, no I/O: ``plan_survey(area, SurveySettings(...), exclusions=[...])`` takes GeoJSON objects (as
``json.load`` gives them) and returns a ``SurveyPlan`` or raises ``SurveyError`` naming the field at fault.

How the plan is made, all in a North-East metre frame around the area (``usvcore.geo.LocalFrame``):

* The free water is the area less its holes and the exclusion polygons (shapely). Lines at ``spacing_m`` run at
  ``angle_deg`` (compass bearing; default: the angle giving the fewest line pieces, so the fewest turns), centred
  across the area so no edge strip is wider than spacing/2, clipped to the free water: a concave area or an
  exclusion splits a line into pieces.
* The pieces are flown in a greedy boustrophedon order: from the end of one piece, the nearest unflown piece
  whose start the boat can turn onto (a reversal needs the lines 2 R apart; closer lines are skipped and flown
  on the way back).
* Each turn is a set of waypoints, and is checked as the companion's MPC flies it: a circular fillet of the
  turning radius R at every corner, leaving the leg R tan(|course change| / 2) before the corner
  (``autopilot.reference.fillet``, mirrored in ``corner_fillet``; a test holds them equal). A turn whose fillets
  would leave the free water, or need a tighter circle than R because a leg is too short, is moved back along
  the lines (the line ends shrink by steps), routed around the obstacle (shortest path through the free water)
  or, between lines closer than 2 R, flown round a third line 2 R from both; a turn that fits nowhere is
  refused, naming ``turn_radius_m`` and where.
* The reported lines are the straight parts between fillets: where the boat is on the line (its lead-in and
  lead-out are the turns' fillets, planned inside the area). Coverage is the free water within spacing/2 of
  the flown path.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from shapely import affinity
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.validation import explain_validity

from gcs.errors import SurveyError
from gcs.files.model import Home, MissionFormat, MissionPlan, home_item
from usvcore.geo import LocalFrame, check_lat_lon
from usvcore.mission import MissionItem

#: the default speed for the time estimate when none is given (QGroundControl's default cruise speed of a .plan)
DEFAULT_SPEED_M_S = 2.0
#: a survey of more lines than this is a mistake (spacing in metres typed as centimetres, say)
MAX_LINES = 5000
#: largest area side (m): the local plane is exact to millimetres at this range (usvcore.geo)
MAX_EXTENT_M = 50_000.0
_ARC_STEP_RAD = math.radians(10.0)  # arc sampling for containment checks and the preview path
_MAX_SHRINK_STEPS = 16  # how many times a turn is moved back along the lines before it is routed
_GRIDS_M = (0.0, 1e-3, 1e-2)  # overlays retried snapped to 1 mm, then 1 cm, where GEOS's exact one fails
_CANDIDATES = 8  # unflown pieces tried after a turn that fits nowhere
_HULL_EDGES = 24  # hull edge directions tried for the fewest-turns angle (the longest ones)




@dataclass(frozen=True)
class SurveySettings:
    """What the crew sets. ``angle_deg``: compass bearing of the lines (None: fewest turns). ``turn_radius_m``: the
    boat's turning circle (0: turns on the spot). ``clearance_m``: how far every part of the path keeps from the
    area's edges and the exclusions. ``speed_m_s``: survey speed (None: no speed item, time at
    ``DEFAULT_SPEED_M_S``). ``crosshatch``: a second pass at right angles to the first."""

    spacing_m: float
    angle_deg: float | None = None
    turn_radius_m: float = 0.0
    clearance_m: float = 0.0
    speed_m_s: float | None = None
    crosshatch: bool = False

    def check(self) -> None:
        """Raise SurveyError naming the first setting out of range."""
        _positive("spacing_m", self.spacing_m)
        if self.angle_deg is not None and not math.isfinite(self.angle_deg):
            raise SurveyError("angle_deg", f"{self.angle_deg!r} is not a finite number of degrees")
        _non_negative("turn_radius_m", self.turn_radius_m)
        _non_negative("clearance_m", self.clearance_m)
        if self.speed_m_s is not None:
            _positive("speed_m_s", self.speed_m_s)
            if self.speed_m_s > 100.0:
                raise SurveyError("speed_m_s", f"{self.speed_m_s:g} m/s is over 100 m/s (DO_CHANGE_SPEED's range)")


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
        raise SurveyError(name, f"{value!r} is not a finite number > 0")


def _non_negative(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
        raise SurveyError(name, f"{value!r} is not a finite number >= 0")


LatLon = tuple[float, float]


@dataclass(frozen=True)
class SurveyPlan:
    """A planned survey.

    ``items``: the mission as it goes to the vehicle: item 0 the planned home (the first waypoint), a
    DO_CHANGE_SPEED when a speed was set, then one NAV_WAYPOINT per corner. ``waypoints`` are those corners,
    ``lines`` the straight survey segments between turns (where the boat is on the line), ``path`` the flown path
    sampled (fillets included), all WGS84 (lat, lon). ``length_m`` and ``time_s`` are along the flown path,
    ``coverage`` the fraction of the free water within spacing/2 of it. ``warnings``: what the crew should know
    (a transit between separate parts of the area leaves it).
    """

    items: tuple[MissionItem, ...]
    waypoints: tuple[LatLon, ...]
    lines: tuple[tuple[LatLon, LatLon], ...]
    path: tuple[LatLon, ...]
    line_count: int
    length_m: float
    time_s: float
    speed_m_s: float
    coverage: float
    area_m2: float
    angle_deg: float
    warnings: tuple[str, ...] = ()

    @property
    def home(self) -> Home:
        return Home(self.items[0].x, self.items[0].y, self.items[0].z)

    def mission_plan(self, fmt: MissionFormat = MissionFormat.PLAN) -> MissionPlan:
        """The plan as a mission file holds it (``gcs.mission_files.save_mission`` writes it)."""
        return MissionPlan(items=self.items, home=self.home, format=fmt, warnings=self.warnings,
                           cruise_speed_m_s=self.speed_m_s)  # fmt: skip


# --- GeoJSON in --------------------------------------------------------------------------------------------------
def parse_area(obj: Any, name: str = "area") -> list[Polygon]:
    """The polygons (lon/lat degrees, shapely) of a GeoJSON Polygon, MultiPolygon, Feature or FeatureCollection.

    Raises SurveyError naming the field path (``area.features[1].geometry.coordinates[0][2]``) for anything that
    is not a closed ring of at least 4 finite lon/lat positions, and for a polygon that is not simple (a
    self-intersecting ring, a hole outside its shell), saying where.
    """
    polygons: list[Polygon] = []
    _collect(obj, name, polygons)
    if not polygons:
        raise SurveyError(name, "holds no polygon")
    return polygons


def _collect(obj: Any, path: str, out: list[Polygon]) -> None:
    if not isinstance(obj, Mapping):
        raise SurveyError(path, f"is {type(obj).__name__}, not a GeoJSON object")
    kind = obj.get("type")
    if kind == "FeatureCollection":
        features = obj.get("features")
        if not isinstance(features, list):
            raise SurveyError(f"{path}.features", "is missing or not a list")
        for i, feature in enumerate(features):
            _collect(feature, f"{path}.features[{i}]", out)
    elif kind == "Feature":
        if "geometry" not in obj or obj["geometry"] is None:
            raise SurveyError(f"{path}.geometry", "is missing: a Feature of the area needs a Polygon geometry")
        _collect(obj["geometry"], f"{path}.geometry", out)
    elif kind == "Polygon":
        out.append(_polygon(obj.get("coordinates"), f"{path}.coordinates"))
    elif kind == "MultiPolygon":
        coords = obj.get("coordinates")
        if not isinstance(coords, list) or not coords:
            raise SurveyError(f"{path}.coordinates", "is missing or not a non-empty list of polygons")
        for i, rings in enumerate(coords):
            out.append(_polygon(rings, f"{path}.coordinates[{i}]"))
    elif isinstance(kind, str):
        raise SurveyError(f"{path}.type", f"is {kind!r}; an area is a Polygon, MultiPolygon, Feature or "
                          "FeatureCollection")  # fmt: skip
    else:
        raise SurveyError(f"{path}.type", "is missing: not a GeoJSON object")


def _polygon(rings: Any, path: str) -> Polygon:
    if not isinstance(rings, list) or not rings:
        raise SurveyError(path, "is missing or not a non-empty list of rings")
    parsed = [_ring(ring, f"{path}[{i}]") for i, ring in enumerate(rings)]
    polygon = Polygon(parsed[0], parsed[1:])
    if not polygon.is_valid:
        raise SurveyError(path, f"is not a simple polygon: {_validity(polygon)}")
    if polygon.area <= 0.0:
        raise SurveyError(path, "encloses no area")
    return polygon


def _ring(ring: Any, path: str) -> list[tuple[float, float]]:
    if not isinstance(ring, list):
        raise SurveyError(path, "is not a list of [lon, lat] positions")
    points: list[tuple[float, float]] = []
    for i, position in enumerate(ring):
        where = f"{path}[{i}]"
        if not isinstance(position, list) or len(position) < 2:
            raise SurveyError(where, "is not a [lon, lat] position")
        lon, lat = position[0], position[1]
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in (lon, lat)):
            raise SurveyError(where, f"{position!r} is not numbers [lon, lat]")
        try:
            check_lat_lon(float(lat), float(lon))
        except ValueError as exc:
            raise SurveyError(where, f"{exc} (GeoJSON orders positions [lon, lat])") from None
        points.append((float(lon), float(lat)))
    if len(points) < 4:
        raise SurveyError(path, f"has {len(points)} positions; a ring needs at least 4 (3 corners and the first again)")
    if points[0] != points[-1]:
        raise SurveyError(path, "is not closed: its last position must repeat the first (GeoJSON rings are closed)")
    return points


def _validity(polygon: Polygon) -> str:
    """shapely's reason, with the place as lat, lon ('Self-intersection at lat 47.66001, lon -122.10302')."""
    text = explain_validity(polygon)
    reason, _, rest = text.partition("[")
    try:
        lon, lat = (float(v) for v in rest.rstrip("]").split()[:2])
    except ValueError:
        return text
    return f"{reason.strip().lower()} at lat {lat:.6f}, lon {lon:.6f}"


# --- planning ----------------------------------------------------------------------------------------------------
def plan_survey(area: Any, settings: SurveySettings, exclusions: Sequence[Any] = ()) -> SurveyPlan:
    """Plan a survey of ``area`` (GeoJSON) avoiding its holes and ``exclusions`` (GeoJSON each). See the module."""
    settings.check()
    area_polys = parse_area(area, "area")
    exclusion_polys = [p for i, ex in enumerate(exclusions) for p in parse_area(ex, f"exclusions[{i}]")]
    lon0, lat0 = _centre(area_polys)
    frame = LocalFrame(lat0, lon0)
    area_ne = shapely.union_all([_to_local(p, frame) for p in area_polys])
    if not area_ne.is_valid:  # two polygons that overlap are fine (union); this is what is left that is not
        raise SurveyError("area", f"is not a simple area: {explain_validity(area_ne)}")
    minx, miny, maxx, maxy = area_ne.bounds
    if max(maxx - minx, maxy - miny) > MAX_EXTENT_M:
        raise SurveyError("area", f"is {max(maxx - minx, maxy - miny) / 1000:.0f} km across; over the "
                          f"{MAX_EXTENT_M / 1000:.0f} km a survey plans in one local frame")  # fmt: skip
    free = area_ne
    if exclusion_polys:
        free = _overlay(shapely.difference, free, shapely.union_all([_to_local(p, frame) for p in exclusion_polys]))
    if free.is_empty or free.area < 1e-6 * area_ne.area:
        raise SurveyError("exclusions", "cover the whole area: no water is left to survey")
    safe = free.buffer(-settings.clearance_m, join_style="mitre") if settings.clearance_m > 0 else free
    if safe.is_empty:
        raise SurveyError("clearance_m", f"{settings.clearance_m:g} m from every edge leaves no water to survey")
    width = _narrowest_width(safe)
    if settings.spacing_m > width:
        raise SurveyError("spacing_m", f"{settings.spacing_m:g} m is larger than the area: it is {width:.1f} m "
                          "across at its narrowest")  # fmt: skip
    angle = settings.angle_deg % 180.0 if settings.angle_deg is not None else _fewest_turns_angle(safe, settings)
    angles = [angle, (angle + 90.0) % 180.0] if settings.crosshatch else [angle]
    waypoints_ne: list[tuple[float, float]] = []
    lines_ne: list[tuple[tuple[float, float], tuple[float, float]]] = []
    warnings: list[str] = []
    spans = []
    for pass_angle in angles:
        first = len(waypoints_ne)
        _plan_pass(safe, pass_angle, settings, frame, waypoints_ne, warnings)
        spans.append((pass_angle, first, len(waypoints_ne)))
    for pass_angle, first, end in spans:  # the straight survey lines of each pass, fillets taken off
        _survey_lines(waypoints_ne, pass_angle, settings, lines_ne, range(first, end - 1))
    flown, ok = flown_path(waypoints_ne, settings.turn_radius_m)
    if not warnings and not (ok and _Region(safe, 0.0).holds(flown)):  # each turn was checked; this is the joins
        raise SurveyError("turn_radius_m", f"{settings.turn_radius_m:g} m: the turn from one pass to the next does "
                          "not fit inside the area")  # fmt: skip
    length = LineString(flown).length if len(flown) > 1 else 0.0
    coverage = _coverage(free, flown, settings.spacing_m)
    speed = settings.speed_m_s if settings.speed_m_s is not None else DEFAULT_SPEED_M_S
    to_ll = frame.to_wgs84
    waypoints = tuple(to_ll(n, e) for e, n in waypoints_ne)
    items = _mission_items(waypoints, settings.speed_m_s)
    return SurveyPlan(
        items=items, waypoints=waypoints,
        lines=tuple((to_ll(a[1], a[0]), to_ll(b[1], b[0])) for a, b in lines_ne),
        path=tuple(to_ll(n, e) for e, n in flown), line_count=len(lines_ne), length_m=length,
        time_s=length / speed, speed_m_s=speed, coverage=coverage, area_m2=free.area, angle_deg=angle,
        warnings=tuple(warnings),
    )  # fmt: skip


def _centre(polygons: Sequence[Polygon]) -> tuple[float, float]:
    minx, miny, maxx, maxy = shapely.union_all(polygons).bounds
    if maxx - minx > 180.0:
        raise SurveyError("area", "spans more than 180 degrees of longitude (across the antimeridian?)")
    return 0.5 * (minx + maxx), 0.5 * (miny + maxy)


def _to_local(polygon: Polygon, frame: LocalFrame) -> Polygon:
    """lon/lat -> shapely (x = east, y = north) metres."""

    def ring(coords: Iterable[Any]) -> list[tuple[float, float]]:
        return [(e, n) for n, e in (frame.to_ne(lat, lon) for lon, lat in coords)]

    return Polygon(ring(polygon.exterior.coords), [ring(r.coords) for r in polygon.interiors])


def _narrowest_width(geometry: BaseGeometry) -> float:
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


def _to_uv(geometry: BaseGeometry, angle_deg: float) -> BaseGeometry:
    """shapely (east, north) -> (u along the lines, v across): a reflection, its own inverse."""
    t = math.radians(angle_deg)
    s, c = math.sin(t), math.cos(t)
    return affinity.affine_transform(geometry, [s, c, c, -s, 0.0, 0.0])


def _to_uv_point(en: tuple[float, float], angle_deg: float) -> tuple[float, float]:
    t = math.radians(angle_deg)
    s, c = math.sin(t), math.cos(t)
    return en[0] * s + en[1] * c, en[0] * c - en[1] * s


def _uv_to_en(u: float, v: float, angle_deg: float) -> tuple[float, float]:
    t = math.radians(angle_deg)
    s, c = math.sin(t), math.cos(t)
    return u * s + v * c, u * c - v * s


def _sweep_offsets(region: BaseGeometry, spacing: float) -> list[float]:
    """Across-offsets of the lines: spacing apart, centred so no edge strip is wider than spacing/2."""
    _, vmin, _, vmax = region.bounds
    width = vmax - vmin
    count = max(1, math.ceil(width / spacing - 1e-6))  # 100 m at 10 m: 10 lines, whatever the rounding
    if count > MAX_LINES:
        raise SurveyError("spacing_m", f"{spacing:g} m gives {count} lines; over {MAX_LINES} is taken for a mistake")
    first = vmin + 0.5 * (width - (count - 1) * spacing)
    return [first + i * spacing for i in range(count)]


def _pieces(region: BaseGeometry, spacing: float) -> list[tuple[int, float, float, float]]:
    """(line index, v, u_lo, u_hi) of every piece of every line inside ``region`` (uv frame)."""
    umin, _, umax, _ = region.bounds
    offsets = _sweep_offsets(region, spacing)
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


def _fewest_turns_angle(region: BaseGeometry, settings: SurveySettings) -> float:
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
            pieces = _pieces(_to_uv(region, angle), settings.spacing_m)
        except SurveyError:
            continue
        key = (len(pieces), len({p[0] for p in pieces}), angle)
        if best is None or key < best:
            best = key
    if best is None:
        raise SurveyError("spacing_m", f"{settings.spacing_m:g} m gives over {MAX_LINES} lines at every angle")
    return best[2]


# --- one pass of lines -------------------------------------------------------------------------------------------
@dataclass
class _Piece:
    index: int
    v: float
    lo: float
    hi: float
    done: bool = False

    def end(self, forward: bool) -> tuple[float, float]:
        return (self.hi if forward else self.lo, self.v)

    def start(self, forward: bool) -> tuple[float, float]:
        return (self.lo if forward else self.hi, self.v)


@dataclass
class _Region:
    """The safe water of one pass in the uv frame, with what containment checks and routing need."""

    polygon: BaseGeometry
    radius: float
    lanes: Sequence[float] = ()  # the pass's line offsets: where a turn too tight between two lines goes round
    check: BaseGeometry = field(init=False)
    _nodes: np.ndarray | None = field(default=None, init=False)
    _visible: np.ndarray | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        size = max(1.0, math.dist(self.polygon.bounds[:2], self.polygon.bounds[2:]))
        self.check = self.polygon.buffer(1e-7 * size + 1e-6)  # rounding: a path on the edge is inside
        shapely.prepare(self.check)

    def holds(self, coords: Sequence[tuple[float, float]]) -> bool:
        if len(coords) < 2:
            return len(coords) == 0 or bool(self.check.covers(Point(coords[0])))
        return bool(self.check.covers(LineString(coords)))

    def nodes(self) -> np.ndarray:
        """Routing corners: vertices of the water shrunk by the turning radius (a fillet round them stays in)."""
        if self._nodes is None:
            inner = self.polygon.buffer(-self.radius, quad_segs=2) if self.radius > 0 else self.polygon
            points = shapely.get_coordinates(shapely.boundary(inner)) if not inner.is_empty else np.zeros((0, 2))
            self._nodes = np.unique(np.round(points, 6), axis=0) if len(points) else np.zeros((0, 2))
            count = len(self._nodes)
            segments = [LineString([self._nodes[i], self._nodes[j]]) for i in range(count) for j in range(i + 1, count)]
            visible = np.zeros((count, count), dtype=bool)
            if segments:
                ok = shapely.covers(self.check, np.array(segments, dtype=object))
                iu = np.triu_indices(count, 1)
                visible[iu] = ok
                visible |= visible.T
            self._visible = visible
        return self._nodes

    def route(self, a: tuple[float, float], b: tuple[float, float]) -> list[tuple[float, float]] | None:
        """Shortest path a -> b through the water (its corners, a and b excluded), None if there is none."""
        if self.holds([a, b]):
            return []
        nodes = self.nodes()
        assert self._visible is not None
        count = len(nodes)
        if count == 0:
            return None
        ends = [a, b]
        reach = [shapely.covers(self.check, np.array([LineString([p, q]) for q in nodes], dtype=object)) for p in ends]
        # Dijkstra over: node i (0..count-1), a = count, b = count + 1
        dist = {count: 0.0}
        previous: dict[int, int] = {}
        heap = [(0.0, count)]
        points = np.vstack([nodes, np.array(ends)])
        done: set[int] = set()
        while heap:
            d, i = heapq.heappop(heap)
            if i in done:
                continue
            done.add(i)
            if i == count + 1:
                break
            if i == count:
                neighbours = np.nonzero(reach[0])[0]
            else:
                neighbours = np.nonzero(self._visible[i])[0]
                if reach[1][i]:
                    neighbours = np.append(neighbours, count + 1)
            for neighbour in neighbours.tolist():
                j = int(neighbour)
                nd = d + float(np.hypot(*(points[j] - points[i])))
                if nd < dist.get(j, math.inf):
                    dist[j] = nd
                    previous[j] = i
                    heapq.heappush(heap, (nd, j))
        if count + 1 not in previous:
            return None
        path: list[tuple[float, float]] = []
        i = previous[count + 1]
        while i != count:
            path.append((float(points[i][0]), float(points[i][1])))
            i = previous[i]
        return path[::-1]


def _plan_pass(
    safe: BaseGeometry, angle: float, settings: SurveySettings, frame: LocalFrame,
    waypoints: list[tuple[float, float]], warnings: list[str],
) -> None:  # fmt: skip
    """Append one pass of lines at ``angle`` (waypoints and survey lines in (east, north) metres)."""
    uv = _to_uv(safe, angle)
    parts = sorted(getattr(uv, "geoms", [uv]), key=lambda g: (g.bounds[1], g.bounds[0]))
    for part in parts:
        # a piece shorter than the turns at its ends (a corner's tip) is left to its neighbours' swaths
        shortest = max(2.0 * settings.turn_radius_m, 0.1 * settings.spacing_m)
        raw = _pieces(part, settings.spacing_m)
        pieces = [_Piece(*p) for p in raw if p[3] - p[2] >= shortest]
        if not pieces:
            if raw and settings.turn_radius_m > 0:
                longest = max(p[3] - p[2] for p in raw)
                raise SurveyError("turn_radius_m", f"{settings.turn_radius_m:g} m: the area cannot hold it: its "
                                  f"longest line is {longest:.1f} m, and turning needs {shortest:.1f} m")  # fmt: skip
            continue
        region = _Region(part, settings.turn_radius_m, sorted({p.v for p in pieces}))
        corners = _order(pieces, region, settings, lambda u, v: _where(frame, _uv_to_en(u, v, angle)))
        if waypoints:
            start_uv = corners[0]
            between = _Region(uv, settings.turn_radius_m).route(_to_uv_point(waypoints[-1], angle), start_uv)
            if between is None:
                warnings.append(f"the transit to the part of the area near {_where(frame, _uv_to_en(*start_uv, angle))}"
                                " leaves the area")  # fmt: skip
            else:
                waypoints.extend(_uv_to_en(u, v, angle) for u, v in between)
        waypoints.extend(_uv_to_en(u, v, angle) for u, v in corners)


def _survey_lines(
    waypoints: list[tuple[float, float]], angle: float, settings: SurveySettings,
    lines: list[tuple[tuple[float, float], tuple[float, float]]], legs: range,
) -> None:  # fmt: skip
    """The ``legs`` (index of their first waypoint) that run along the lines at ``angle``, each cut where the
    fillets leave it."""
    uv = [_to_uv_point(p, angle) for p in waypoints]
    trims = _wheel_over(waypoints, settings.turn_radius_m)
    for i in legs:
        (u0, v0), (u1, v1) = uv[i], uv[i + 1]
        if abs(v1 - v0) > 1e-6 or abs(u1 - u0) < 1e-6:
            continue
        length = abs(u1 - u0)
        d0, d1 = trims[i], trims[i + 1]
        if d0 + d1 >= length:
            continue
        a, b = waypoints[i], waypoints[i + 1]
        fa, fb = d0 / length, 1.0 - d1 / length
        seg = ((a[0] + (b[0] - a[0]) * fa, a[1] + (b[1] - a[1]) * fa), (a[0] + (b[0] - a[0]) * fb,
               a[1] + (b[1] - a[1]) * fb))  # fmt: skip
        if seg not in lines:
            lines.append(seg)


def _where(frame: LocalFrame, en: tuple[float, float]) -> str:
    lat, lon = frame.to_wgs84(en[1], en[0])
    return f"lat {lat:.6f}, lon {lon:.6f}"


def _order(pieces: list[_Piece], region: _Region, settings: SurveySettings, where: Any) -> list[tuple[float, float]]:
    """The corners (uv) flying every piece: greedy nearest next piece, each turn checked as flown."""
    radius = settings.turn_radius_m
    current = pieces[0]
    current.done = True
    forward = True
    corners: list[tuple[float, float]] = [current.start(forward)]
    while True:
        left = [p for p in pieces if not p.done]
        if not left:
            corners.append(current.end(forward))
            return corners
        end = current.end(forward)
        options = []
        for p in left:
            for q_forward in (True, False):
                start = p.start(q_forward)
                distance = math.dist(end, start)
                reversal = q_forward != forward
                if reversal and abs(p.v - current.v) < 2.0 * radius - 1e-9:
                    distance += 1e6  # a reversal closer than the turning circle: last resort
                options.append((distance, p.index, p.lo, q_forward, p))
        options.sort(key=lambda o: o[:4])
        for _, _, _, q_forward, nxt in options[:_CANDIDATES]:
            turn = _fit_turn(corners[-1], current, forward, nxt, q_forward, region, radius)
            if turn is not None:
                corners.extend(turn)
                current, forward = nxt, q_forward
                current.done = True
                break
        else:
            raise SurveyError("turn_radius_m", f"{radius:g} m: no turn of that radius fits inside the area after the "
                              f"line ending near {where(*end)}")  # fmt: skip


def _fit_turn(
    previous: tuple[float, float], current: _Piece, forward: bool, nxt: _Piece, q_forward: bool,
    region: _Region, radius: float,
) -> list[tuple[float, float]] | None:  # fmt: skip
    """The corners from the end of ``current`` to the start of ``nxt`` (inclusive), checked as the MPC flies them,
    moving the corners back along the lines step by step; None if none fits."""
    step = max(0.5, 0.25 * radius, 0.03 * min(current.hi - current.lo, nxt.hi - nxt.lo))
    s_dir, q_dir = (1.0 if forward else -1.0), (1.0 if q_forward else -1.0)
    end_u, start_u = current.end(forward)[0], nxt.start(q_forward)[0]
    far = nxt.end(q_forward)
    # lines closer than the turning circle: turn onto a third lane 2 R from both, fly it back, turn again
    lanes = [v for v in region.lanes if min(abs(v - current.v), abs(v - nxt.v)) >= 2.0 * radius - 1e-9]
    lanes = sorted(lanes, key=lambda v: abs(v - current.v) + abs(v - nxt.v))[:3]
    for k in range(_MAX_SHRINK_STEPS + 1):
        a = (end_u - s_dir * k * step, current.v)
        b = (start_u + q_dir * k * step, nxt.v)
        if s_dir * (a[0] - previous[0]) <= 1e-6 or q_dir * (far[0] - b[0]) <= 1e-6:
            break  # moved back past the line's other end
        middles: list[list[tuple[float, float]]] = []
        routed = region.route(a, b)
        if routed is not None:
            middles.append(routed)
        if radius > 0.0 and (forward == q_forward or abs(nxt.v - current.v) < 2.0 * radius):
            middles.extend([[(a[0], v), (b[0], v)] for v in lanes])
        for middle in middles:
            window = [previous, a, *middle, b, far]
            flown, ok = flown_path(window, radius)
            if ok and region.holds(flown):
                return [a, *middle, b]
    return None


# --- the path as the MPC flies it ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Fillet:
    """The circle a boat turns on at one corner: centre (x, y), radius, side (+1 / -1) and sweep (rad)."""

    center_x: float
    center_y: float
    radius_m: float
    turn: float
    sweep_rad: float


def corner_fillet(p0: tuple[float, float], p1: tuple[float, float], p2: tuple[float, float],
                  radius: float) -> Fillet | None:  # fmt: skip
    """The fillet at corner ``p1`` of legs p0-p1-p2 as the companion flies it (``autopilot.reference.fillet`` with
    ``autopilot.path.wheel_over_distance``, repeated here because the companion imports gcs, not the other way; a
    test holds the two equal): it leaves the leg d = R tan(|course change| / 2) before the corner, d capped at
    half the shorter leg (then the circle is tighter than R). None without a course change or a leg."""
    (x0, y0), (x1, y1), (x2, y2) = p0, p1, p2
    len_in, len_out = math.hypot(x1 - x0, y1 - y0), math.hypot(x2 - x1, y2 - y1)
    if radius <= 0.0 or len_in < 1e-6 or len_out < 1e-6:
        return None
    t_in, t_out = math.atan2(y1 - y0, x1 - x0), math.atan2(y2 - y1, x2 - x1)
    change = math.remainder(t_out - t_in, 2.0 * math.pi)
    if abs(change) < 1e-6 or abs(change) > math.pi - 1e-6:
        return None
    d = min(radius * math.tan(0.5 * abs(change)), 0.5 * min(len_in, len_out))
    if d <= 0.0:  # a radius so small the fillet vanishes (as autopilot.reference.fillet: no arc)
        return None
    turn = 1.0 if change > 0.0 else -1.0
    r = d / math.tan(0.5 * abs(change))
    cos_t, sin_t = (x1 - x0) / len_in, (y1 - y0) / len_in
    sx, sy = x1 - d * cos_t, y1 - d * sin_t
    return Fillet(sx - turn * r * sin_t, sy + turn * r * cos_t, r, turn, abs(change))


def _arcs(points: Sequence[tuple[float, float]], radius: float) -> list[Fillet | None]:
    """The fillet at every interior corner (None at the ends and where the course does not change)."""
    arcs: list[Fillet | None] = [None] * len(points)
    for i in range(1, len(points) - 1):
        arcs[i] = corner_fillet(points[i - 1], points[i], points[i + 1], radius)
    return arcs


def _wheel_over(points: Sequence[tuple[float, float]], radius: float) -> list[float]:
    """How far before (and after) each corner its fillet leaves (joins) the legs: 0 where there is none."""
    return [0.0 if arc is None else arc.radius_m * math.tan(0.5 * arc.sweep_rad) for arc in _arcs(points, radius)]


def flown_path(points: Sequence[tuple[float, float]], radius: float) -> tuple[list[tuple[float, float]], bool]:
    """The path a boat flying ``points`` with fillets of ``radius`` follows (sampled), and whether every fillet has
    the full radius (False: a leg is too short for the turn, so the boat would need a tighter circle)."""
    arcs = _arcs(points, radius)
    out: list[tuple[float, float]] = [points[0]] if points else []
    ok = True
    for i in range(1, len(points)):
        arc = arcs[i]
        if arc is None:
            out.append(points[i])
            continue
        if arc.radius_m < radius * (1.0 - 1e-6):
            ok = False
        steps = max(2, math.ceil(arc.sweep_rad / _ARC_STEP_RAD))
        cn, ce = arc.center_x, arc.center_y
        x1, y1 = points[i]
        d = arc.radius_m * math.tan(0.5 * arc.sweep_rad)
        x0, y0 = points[i - 1]
        leg = math.hypot(x1 - x0, y1 - y0)
        sx, sy = x1 - (x1 - x0) / leg * d, y1 - (y1 - y0) / leg * d
        beta0 = math.atan2(sy - ce, sx - cn)
        for k in range(steps + 1):
            beta = beta0 + arc.turn * arc.sweep_rad * k / steps
            out.append((cn + arc.radius_m * math.cos(beta), ce + arc.radius_m * math.sin(beta)))
    return out, ok


def _overlay(operation: Any, a: BaseGeometry, b: BaseGeometry) -> BaseGeometry:
    """``operation(a, b)`` (shapely.intersection / difference), snapped to a grid when the exact overlay fails (a
    swath edge running along an area edge can defeat GEOS's noding)."""
    for grid in _GRIDS_M:
        try:
            return operation(shapely.make_valid(a), shapely.make_valid(b), grid_size=grid or None)
        except shapely.errors.GEOSException:
            if grid == _GRIDS_M[-1]:
                raise
    raise AssertionError("unreachable")


def _coverage(free: BaseGeometry, flown: Sequence[tuple[float, float]], spacing: float) -> float:
    if len(flown) < 2:
        return 0.0
    swath = LineString(flown).buffer(0.5 * spacing, quad_segs=4)
    return float(_overlay(shapely.intersection, free, swath).area / free.area)


# --- mission items -----------------------------------------------------------------------------------------------
def _mission_items(waypoints: Sequence[LatLon], speed: float | None) -> tuple[MissionItem, ...]:
    if not waypoints:
        raise SurveyError("area", "no line fits inside the area")
    lat, lon = waypoints[0]
    items = [home_item(Home(lat, lon, 0.0))]
    if speed is not None:
        items.append(MissionItem(len(items), mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_FRAME_MISSION,
                                 param1=1, param2=speed, param3=-1))  # fmt: skip
    for lat, lon in waypoints:
        items.append(MissionItem(len(items), mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                 x=lat, y=lon))  # fmt: skip
    return tuple(items)


__all__ = ["DEFAULT_SPEED_M_S", "Fillet", "SurveyError", "SurveyPlan", "SurveySettings", "corner_fillet",
           "flown_path", "parse_area", "plan_survey"]  # fmt: skip
