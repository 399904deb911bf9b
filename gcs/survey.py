"""Survey planning: a lawnmower pattern over a GeoJSON area, turns planned for the boat's turning radius.

Pure functions, no I/O: ``plan_survey(area, SurveySettings(...), exclusions=[...])`` takes GeoJSON objects (as
``json.load`` gives them) and returns a ``SurveyPlan`` or raises ``SurveyError`` naming the field at fault.

How the plan is made, all in a North-East metre frame around the area (``usvcore.geo.LocalFrame``), one module
for each step:

* ``gcs.survey_geojson``: the area and exclusions from GeoJSON, each fault named by its field path.
* ``gcs.survey_lines``: the free water is the area less its holes and the exclusion polygons (shapely). Lines at
  ``spacing_m`` run at ``angle_deg`` (compass bearing; default: the angle giving the fewest line pieces, so the
  fewest turns), centred across the area so no edge strip is wider than spacing/2, clipped to the free water: a
  concave area or an exclusion splits a line into pieces. Coverage is the free water within spacing/2 of the
  flown path.
* ``gcs.survey_turns``: the pieces are flown in a greedy boustrophedon order: from the end of one piece, the
  nearest unflown piece whose start the boat can turn onto (a reversal onto a line closer than 2 R is a last
  resort: such lines are skipped and flown on the way back); where no turn out of a piece fits (a narrow arm's
  tip), the order backtracks. Each turn is a set of waypoints, checked as the companion's MPC flies it: a circular
  fillet of the turning radius R at every corner, leaving the leg R tan(|course change| / 2) before the corner
  (``usvcore.fillet``, the geometry ``autopilot.reference.fillet`` flies). A turn whose fillets would leave the
  free water, or need a tighter circle than R because a leg is too short, is moved back along the lines (the line
  ends shrink by steps), routed around the obstacle (shortest path through the free water), flown round a third
  line 2 R from both, or, for a reversal onto a lane closer than 2 R, flown as a bulb turn (out, round and back
  on circles of R); a turn that fits nowhere is refused, naming ``turn_radius_m`` and where.
* Here: the passes (a crosshatch is a second one at right angles), the reported lines, the mission items. The
  reported lines are the straight parts between fillets: where the boat is on the line (its lead-in and lead-out
  are the turns' fillets, planned inside the area).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import shapely
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from shapely.geometry import LineString
from shapely.geometry.base import BaseGeometry
from shapely.validation import explain_validity

from gcs.errors import SurveyError
from gcs.files.model import Home, MissionFormat, MissionPlan, home_item
from gcs.survey_geojson import parse_area
from gcs.survey_lines import (
    centre,
    coverage,
    fewest_turns_angle,
    line_pieces,
    narrowest_width,
    overlay,
    to_local,
    to_uv,
    to_uv_point,
    uv_to_en,
)
from gcs.survey_turns import Piece, Region, flown_path, order_pieces, wheel_over
from usvcore.geo import LocalFrame
from usvcore.mission import MissionItem

#: the default speed for the time estimate when none is given (QGroundControl's default cruise speed of a .plan)
DEFAULT_SPEED_M_S = 2.0
#: largest area side (m): the local plane is exact to millimetres at this range (usvcore.geo)
MAX_EXTENT_M = 50_000.0
_ARC_STEP_RAD = math.radians(10.0)  # arc sampling for containment checks and the preview path
_MAX_SHRINK_STEPS = 16  # how many times a turn is moved back along the lines before it is routed
_GRIDS_M = (0.0, 1e-3, 1e-2)  # overlays retried snapped to 1 mm, then 1 cm, where GEOS's exact one fails
_CANDIDATES = 8  # unflown pieces tried after a turn that fits nowhere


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


# --- planning ----------------------------------------------------------------------------------------------------
def plan_survey(area: Any, settings: SurveySettings, exclusions: Sequence[Any] = ()) -> SurveyPlan:
    """Plan a survey of ``area`` (GeoJSON) avoiding its holes and ``exclusions`` (GeoJSON each). See the module."""
    settings.check()
    area_polys = parse_area(area, "area")
    exclusion_polys = [p for i, ex in enumerate(exclusions) for p in parse_area(ex, f"exclusions[{i}]")]
    lon0, lat0 = centre(area_polys)
    frame = LocalFrame(lat0, lon0)
    area_ne = shapely.union_all([to_local(p, frame) for p in area_polys])
    if not area_ne.is_valid:  # two polygons that overlap are fine (union); this is what is left that is not
        raise SurveyError("area", f"is not a simple area: {explain_validity(area_ne)}")
    minx, miny, maxx, maxy = area_ne.bounds
    if max(maxx - minx, maxy - miny) > MAX_EXTENT_M:
        raise SurveyError("area", f"is {max(maxx - minx, maxy - miny) / 1000:.0f} km across; over the "
                          f"{MAX_EXTENT_M / 1000:.0f} km a survey plans in one local frame")  # fmt: skip
    free = area_ne
    if exclusion_polys:
        free = overlay(shapely.difference, free, shapely.union_all([to_local(p, frame) for p in exclusion_polys]))
    if free.is_empty or free.area < 1e-6 * area_ne.area:
        raise SurveyError("exclusions", "cover the whole area: no water is left to survey")
    safe = free.buffer(-settings.clearance_m, join_style="mitre") if settings.clearance_m > 0 else free
    if safe.is_empty:
        raise SurveyError("clearance_m", f"{settings.clearance_m:g} m from every edge leaves no water to survey")
    width = narrowest_width(safe)
    if settings.spacing_m > width:
        raise SurveyError("spacing_m", f"{settings.spacing_m:g} m is larger than the area: it is {width:.1f} m "
                          "across at its narrowest")  # fmt: skip
    if settings.angle_deg is not None:
        angle = settings.angle_deg % 180.0
    else:
        angle = fewest_turns_angle(safe, settings.spacing_m)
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
    if not warnings and not (ok and Region(safe, 0.0).holds(flown)):  # each turn was checked; this is the joins
        raise SurveyError("turn_radius_m", f"{settings.turn_radius_m:g} m: the turn from one pass to the next does "
                          "not fit inside the area")  # fmt: skip
    length = LineString(flown).length if len(flown) > 1 else 0.0
    covered = coverage(free, flown, settings.spacing_m)
    speed = settings.speed_m_s if settings.speed_m_s is not None else DEFAULT_SPEED_M_S
    to_ll = frame.to_wgs84
    waypoints = tuple(to_ll(n, e) for e, n in waypoints_ne)
    items = _mission_items(waypoints, settings.speed_m_s)
    return SurveyPlan(
        items=items, waypoints=waypoints,
        lines=tuple((to_ll(a[1], a[0]), to_ll(b[1], b[0])) for a, b in lines_ne),
        path=tuple(to_ll(n, e) for e, n in flown), line_count=len(lines_ne), length_m=length,
        time_s=length / speed, speed_m_s=speed, coverage=covered, area_m2=free.area, angle_deg=angle,
        warnings=tuple(warnings),
    )  # fmt: skip


def _plan_pass(
    safe: BaseGeometry, angle: float, settings: SurveySettings, frame: LocalFrame,
    waypoints: list[tuple[float, float]], warnings: list[str],
) -> None:  # fmt: skip
    """Append one pass of lines at ``angle`` (waypoints and survey lines in (east, north) metres)."""
    uv = to_uv(safe, angle)
    parts = sorted(getattr(uv, "geoms", [uv]), key=lambda g: (g.bounds[1], g.bounds[0]))
    for part in parts:
        # a piece shorter than the turns at its ends (a corner's tip) is left to its neighbours' swaths
        shortest = max(2.0 * settings.turn_radius_m, 0.1 * settings.spacing_m)
        raw = line_pieces(part, settings.spacing_m)
        pieces = [Piece(*p) for p in raw if p[3] - p[2] >= shortest]
        if not pieces:
            if raw and settings.turn_radius_m > 0:
                longest = max(p[3] - p[2] for p in raw)
                raise SurveyError("turn_radius_m", f"{settings.turn_radius_m:g} m: the area cannot hold it: its "
                                  f"longest line is {longest:.1f} m, and turning needs {shortest:.1f} m")  # fmt: skip
            continue
        region = Region(part, settings.turn_radius_m, sorted({p.v for p in pieces}))
        corners = order_pieces(
            pieces, region, settings.turn_radius_m, lambda u, v: _where(frame, uv_to_en(u, v, angle)),
            min_tip=max(shortest, settings.spacing_m),  # a tip a turn was moved back from, worth a turn of its own
        )
        if waypoints:
            start_uv = corners[0]
            between = Region(uv, settings.turn_radius_m).route(to_uv_point(waypoints[-1], angle), start_uv)
            if between is None:
                warnings.append(f"the transit to the part of the area near {_where(frame, uv_to_en(*start_uv, angle))}"
                                " leaves the area")  # fmt: skip
            else:
                waypoints.extend(uv_to_en(u, v, angle) for u, v in between)
        waypoints.extend(uv_to_en(u, v, angle) for u, v in corners)


def _survey_lines(
    waypoints: list[tuple[float, float]], angle: float, settings: SurveySettings,
    lines: list[tuple[tuple[float, float], tuple[float, float]]], legs: range,
) -> None:  # fmt: skip
    """The ``legs`` (index of their first waypoint) that run along the lines at ``angle``, each cut where the
    fillets leave it."""
    uv = [to_uv_point(p, angle) for p in waypoints]
    trims = wheel_over(waypoints, settings.turn_radius_m)
    for i in legs:
        (u0, v0), (u1, v1) = uv[i], uv[i + 1]
        if abs(v1 - v0) > 1e-6 or abs(u1 - u0) < 1e-6:
            continue
        length = abs(u1 - u0)
        d0, d1 = trims[i], trims[i + 1]
        if d0 + d1 >= length - 1e-6 * max(1.0, length):  # a leg that is all turn (inside a bulb turn)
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


__all__ = ["DEFAULT_SPEED_M_S", "SurveyError", "SurveyPlan", "SurveySettings", "plan_survey"]
