"""Planning helpers that change nothing: ``POST /api/plans/survey`` plans a lawnmower survey (``gcs.survey``).

The body is the area (GeoJSON Polygon, MultiPolygon, Feature or FeatureCollection, [lon, lat] as GeoJSON orders
them), the exclusions and the settings, each checked here (strict numbers, bounded vertex counts); the answer is the
waypoints as a mission document (``web.missions.MissionDocument``: what the editor holds and ``POST /api/missions``
takes) with the figures and the flown path for the preview. A survey the planner refuses is a 422 naming the field
(``area.coordinates[0]``, ``spacing_m``, ``turn_radius_m``...). Nothing is stored: any signed-in user (a viewer too)
may plan; saving the result is the missions API's, with its own role.

Planning is CPU work (0.3 s for a 1 km² square, about 3 s for a 10,000-vertex outline): it runs in a thread of
its own (``web.threads``), never on the event loop, and at most ``MAX_PLANS_AT_ONCE`` run at a time (more is a 503
to retry: the two cores also run the boats' links).
"""

from __future__ import annotations

import threading
from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException
from pydantic import BaseModel, ConfigDict, Field, field_validator

from web.deps import Ctx, Viewer
from web.missions import MAX_SPEED_M_S, MissionDocument, from_items
from web.threads import in_own_thread

router = APIRouter(prefix="/api/plans", tags=["plans"])

#: the most positions (vertices) of the area, and of all the exclusions together: a lake outline of a few thousand
#: vertices fits; 10,000 positions are about 400 kB of JSON (web/limits.py lets the route take 2 MB)
MAX_AREA_VERTICES = 10_000
MAX_EXCLUSION_VERTICES = 10_000
MAX_EXCLUSIONS = 100
MAX_PARTS = 200  # polygons of a MultiPolygon, features of a collection, rings of a polygon
MAX_PLANS_AT_ONCE = 2
_planning = threading.BoundedSemaphore(MAX_PLANS_AT_ONCE)

Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
GeoPosition = Annotated[list[Number], Field(min_length=2, max_length=3, description="[lon, lat] or [lon, lat, alt]")]
Ring = Annotated[list[GeoPosition], Field(min_length=4, max_length=MAX_AREA_VERTICES)]
PolygonRings = Annotated[list[Ring], Field(min_length=1, max_length=MAX_PARTS)]


class _GeoJson(BaseModel):
    model_config = ConfigDict(extra="ignore")  # GeoJSON's foreign members (crs, name, bbox, id) are allowed


class GeoPolygon(_GeoJson):
    type: Literal["Polygon"]
    coordinates: PolygonRings


class GeoMultiPolygon(_GeoJson):
    type: Literal["MultiPolygon"]
    coordinates: Annotated[list[PolygonRings], Field(min_length=1, max_length=MAX_PARTS)]


Geometry = Annotated[GeoPolygon | GeoMultiPolygon, Field(discriminator="type")]


class GeoFeature(_GeoJson):
    type: Literal["Feature"]
    geometry: Geometry


class GeoFeatureCollection(_GeoJson):
    type: Literal["FeatureCollection"]
    features: Annotated[list[GeoFeature], Field(min_length=1, max_length=MAX_PARTS)]


Area = Annotated[GeoPolygon | GeoMultiPolygon | GeoFeature | GeoFeatureCollection, Field(discriminator="type")]


def vertex_count(geo: _GeoJson) -> int:
    """How many positions a parsed GeoJSON area holds."""
    if isinstance(geo, GeoFeatureCollection):
        return sum(vertex_count(f) for f in geo.features)
    if isinstance(geo, GeoFeature):
        return vertex_count(geo.geometry)
    if isinstance(geo, GeoMultiPolygon):
        return sum(len(ring) for rings in geo.coordinates for ring in rings)
    if isinstance(geo, GeoPolygon):
        return sum(len(ring) for ring in geo.coordinates)
    return 0


class SurveyIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    area: Area = Field(description="the area to survey; its holes are kept out of")
    exclusions: list[Area] = Field(default_factory=list, max_length=MAX_EXCLUSIONS,
                                   description="areas to keep out of (a pier, a moored buoy)")  # fmt: skip
    spacing_m: float = Field(gt=0.0, le=10_000.0, strict=True, allow_inf_nan=False,
                             description="distance between the lines (m)")  # fmt: skip
    angle_deg: float | None = Field(None, ge=-360.0, le=360.0, strict=True, allow_inf_nan=False,
                                    description="compass bearing of the lines (None: the fewest turns)")  # fmt: skip
    turn_radius_m: float = Field(0.0, ge=0.0, le=1_000.0, strict=True, allow_inf_nan=False,
                                 description="the boat's turning radius (m)")  # fmt: skip
    crosshatch: bool = Field(False, strict=True, description="a second pass at right angles to the first")
    speed_m_s: float | None = Field(None, gt=0.0, le=MAX_SPEED_M_S, strict=True, allow_inf_nan=False,
                                    description="survey speed (None: no speed change; time at 2 m/s)")  # fmt: skip
    clearance_m: float = Field(0.0, ge=0.0, le=1_000.0, strict=True, allow_inf_nan=False,
                               description="distance every part of the path keeps from edges and exclusions")

    @field_validator("area")
    @classmethod
    def _area_size(cls, value: _GeoJson) -> _GeoJson:
        count = vertex_count(value)
        if count > MAX_AREA_VERTICES:
            raise ValueError(f"{count} positions; the most an area may have is {MAX_AREA_VERTICES} (simplify it)")
        return value

    @field_validator("exclusions")
    @classmethod
    def _exclusions_size(cls, value: list[_GeoJson]) -> list[_GeoJson]:
        count = sum(vertex_count(v) for v in value)
        if count > MAX_EXCLUSION_VERTICES:
            raise ValueError(f"{count} positions in all; the most is {MAX_EXCLUSION_VERTICES} (simplify them)")
        return value


LatLonPair = tuple[float, float]


class SurveyPublic(BaseModel):
    document: MissionDocument = Field(description="the waypoints as the editor and POST /api/missions take them")
    waypoints: int
    line_count: int
    length_m: float = Field(description="along the flown path, turns included")
    time_s: float = Field(description="length_m at speed_m_s")
    speed_m_s: float
    coverage: float = Field(description="share of the free water within spacing/2 of the flown path (0-1)")
    area_m2: float = Field(description="the free water: the area less its holes and the exclusions")
    angle_deg: float = Field(description="compass bearing of the lines")
    lines: list[tuple[LatLonPair, LatLonPair]] = Field(description="the straight survey lines, [lat, lon] ends")
    path: list[LatLonPair] = Field(description="the flown path sampled, turns included, [lat, lon]")
    warnings: list[str]


def plan(body: SurveyIn, max_waypoints: int) -> SurveyPublic:
    """Plan ``body`` (blocking: CPU work). HTTPException 422 naming the field when it cannot be planned."""
    from shapely.errors import GEOSException

    from gcs.survey import SurveyError, SurveySettings, plan_survey

    settings = SurveySettings(spacing_m=body.spacing_m, angle_deg=body.angle_deg, turn_radius_m=body.turn_radius_m,
                              clearance_m=body.clearance_m, speed_m_s=body.speed_m_s,
                              crosshatch=body.crosshatch)  # fmt: skip
    area = body.area.model_dump(mode="json")
    exclusions = [e.model_dump(mode="json") for e in body.exclusions]
    try:
        result = plan_survey(area, settings, exclusions)
    except SurveyError as exc:
        raise HTTPException(422, str(exc)) from None
    except GEOSException as exc:  # degenerate geometry the planner's own checks let through
        raise HTTPException(422, f"area: the geometry cannot be planned ({exc})") from None
    document, dropped = from_items(result.items, has_home=True)
    # the planned home is the first waypoint, which is what the vehicle takes when the document has none
    document = MissionDocument(home=None, waypoints=document.waypoints)
    if len(document.waypoints) > max_waypoints:
        raise HTTPException(422, f"spacing_m: the survey needs {len(document.waypoints)} waypoints, over the limit "
                                 f"of {max_waypoints} (max_mission_waypoints); widen the spacing or split the "
                                 "area")  # fmt: skip
    return SurveyPublic(document=document, waypoints=len(document.waypoints), line_count=result.line_count,
                     length_m=result.length_m, time_s=result.time_s, speed_m_s=result.speed_m_s,
                     coverage=result.coverage, area_m2=result.area_m2, angle_deg=result.angle_deg,
                     lines=[(a, b) for a, b in result.lines], path=list(result.path),
                     warnings=[*result.warnings, *dropped])  # fmt: skip


@router.post("/survey", responses={422: {"description": "the field at fault"}, 503: {"description": "busy: retry"}})
async def plan_survey_route(body: SurveyIn, ctx: Ctx, _who: Viewer) -> SurveyPublic:
    """Plan a survey of the area (nothing is stored). Save it with ``POST /api/missions {"document": ...}``."""
    if not _planning.acquire(blocking=False):
        raise HTTPException(503, f"survey: {MAX_PLANS_AT_ONCE} plans are being made already; try again in a moment",
                            headers={"Retry-After": "2"})  # fmt: skip
    most = ctx.settings.max_mission_waypoints

    def run() -> SurveyPublic:
        try:
            return plan(body, most)
        finally:  # released when the planning ends, even if the client has gone
            _planning.release()

    return await in_own_thread(run, "survey plan")


__all__ = ["MAX_AREA_VERTICES", "SurveyIn", "SurveyPublic", "plan", "router"]
