"""Fence geometry: breach with a margin, legs that leave, nearest rally point, validation naming the field, and the
FENCE / RALLY item lists both ways."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usvcore.fence import (
    Fence,
    FenceCircle,
    FenceError,
    FenceGeometry,
    FencePolygon,
    RallyPoint,
    check_mission,
    check_rally,
    nearest_rally,
)
from usvcore.fence_items import fence_from_items, fence_to_items, rally_from_items, rally_to_items
from usvcore.geo import LocalFrame
from usvcore.mission import MissionItem

ORIGIN = LocalFrame(47.39, 8.54)


def at(north: float, east: float) -> tuple[float, float]:
    return ORIGIN.to_wgs84(north, east)


SQUARE = FencePolygon(tuple(at(n, e) for n, e in ((-100, -100), (-100, 100), (100, 100), (100, -100))))
# a U: the notch (north of -50 between east -20 and 20) is outside
U_SHAPE = FencePolygon(tuple(at(n, e) for n, e in (
    (-100, -100), (-100, 100), (100, 100), (100, 20), (-50, 20), (-50, -20), (100, -20), (100, -100))))  # fmt: skip


def wp(seq: int, north: float, east: float, command: int = mavlink.MAV_CMD_NAV_WAYPOINT) -> MissionItem:
    lat, lon = at(north, east)
    return MissionItem(seq=seq, command=command, x=lat, y=lon)


def test_inclusion_polygon_breach_and_margin():
    geometry = FenceGeometry(Fence(polygons=(SQUARE,)))
    assert geometry.breach(*at(0, 0)) is None
    assert geometry.breach(*at(95, 0)) is None
    inside_margin = geometry.breach(*at(95, 0), margin_m=10.0)
    assert inside_margin is not None and inside_margin.outside_m == 0.0
    assert "inclusion polygon 1" in str(inside_margin) and "within the margin" in str(inside_margin)
    outside = geometry.breach(*at(130, 0))
    assert outside is not None and outside.outside_m == pytest.approx(30.0, abs=0.01)


def test_exclusion_circle_and_inclusion_circle():
    centre = at(0, 0)
    fence = Fence(polygons=(SQUARE,), circles=(FenceCircle(*centre, 20.0, inclusion=False),))
    geometry = FenceGeometry(fence)
    breach = geometry.breach(*at(10, 0))
    assert breach is not None and breach.shape == "exclusion circle 1"
    assert breach.outside_m == pytest.approx(10.0, abs=0.01)
    assert geometry.breach(*at(25, 0)) is None
    assert geometry.breach(*at(25, 0), margin_m=6.0) is not None
    ring = FenceGeometry(Fence(circles=(FenceCircle(*centre, 50.0),)))
    assert ring.breach(*at(0, 49)) is None
    outside = ring.breach(*at(0, 60))
    assert outside is not None and outside.shape == "inclusion circle 1"


def test_a_leg_that_cuts_a_corner_leaves_though_both_ends_are_inside():
    geometry = FenceGeometry(Fence(polygons=(U_SHAPE,)))
    a, b = at(50, -60), at(50, 60)  # both arms of the U, the straight line crosses the notch
    assert geometry.breach(*a) is None and geometry.breach(*b) is None
    assert geometry.leg_breach(a, b) == "inclusion polygon 1"
    assert geometry.leg_breach(at(-80, -60), at(-80, 60)) is None  # along the bottom of the U
    assert geometry.leg_breach(at(-80, -60), at(-80, 60), margin_m=25.0) is not None  # the notch is 30 m away


def test_a_leg_through_an_exclusion_circle_leaves():
    geometry = FenceGeometry(Fence(circles=(FenceCircle(*at(0, 0), 10.0, inclusion=False),)))
    assert geometry.leg_breach(at(-50, 0), at(50, 0)) == "exclusion circle 1"
    assert geometry.leg_breach(at(-50, 15), at(50, 15)) is None
    assert geometry.leg_breach(at(-50, 15), at(50, 15), margin_m=6.0) == "exclusion circle 1"


def test_mission_check_names_the_first_item_leaving_its_fence():
    geometry = FenceGeometry(Fence(polygons=(U_SHAPE,)))
    mission = [wp(0, -80, 0), wp(1, -80, -60), wp(2, 50, -60), wp(3, 50, 60), wp(4, 300, 0)]
    problem = check_mission(mission, geometry)
    assert problem is not None and problem.seq == 3 and problem.leg_from == 2
    assert str(problem) == "item 3 (NAV_WAYPOINT): the leg from item 2 leaves the fence (inclusion polygon 1)"
    outside = check_mission([wp(0, -80, 0), wp(1, 300, 0)], FenceGeometry(Fence(polygons=(SQUARE,))))
    assert outside is not None and outside.seq == 1 and outside.leg_from is None and "outside the fence" in str(outside)
    speed = MissionItem(seq=1, command=mavlink.MAV_CMD_DO_CHANGE_SPEED, param2=2.0)  # no position: skipped
    assert check_mission([wp(0, -80, 0), speed, wp(2, -80, 60)], geometry) is None
    assert check_mission(mission, FenceGeometry(Fence())) is None


def test_nearest_rally_point():
    points = [RallyPoint(*at(500, 0)), RallyPoint(*at(0, 100)), RallyPoint(*at(-300, -300))]
    assert nearest_rally(points, *at(10, 80)) == points[1]
    assert nearest_rally(points, *at(400, 0)) == points[0]
    assert nearest_rally([], *at(0, 0)) is None


@pytest.mark.parametrize(
    ("fence", "field", "words"),
    [
        (Fence(polygons=(FencePolygon((at(0, 0), at(0, 10))),)), "polygons[0].polygon", "2 vertices"),
        (Fence(polygons=(FencePolygon((at(0, 0), (91.0, 8.5), at(10, 10))),)), "polygons[0].polygon[1]", "latitude"),
        (Fence(polygons=(FencePolygon((at(0, 0), at(0, 10), (47.39, math.nan))),)), "polygons[0].polygon[2]",
         "longitude"),
        (Fence(polygons=(FencePolygon((at(0, 0), at(0, 10), at(10, 0), at(10, 10))),)), "polygons[0].polygon",
         "intersects itself"),
        (Fence(polygons=(FencePolygon((at(0, 0), at(0, 10), at(0, 20))),)), "polygons[0].polygon", "no area"),
        (Fence(circles=(FenceCircle(47.39, 8.54, 0.0),)), "circles[0].circle.radius", "> 0"),
        (Fence(circles=(FenceCircle(47.39, 8.54, -5.0),)), "circles[0].circle.radius", "> 0"),
        (Fence(circles=(FenceCircle(47.39, 200.0, 5.0),)), "circles[0].circle.center", "longitude"),
    ],
)  # fmt: skip
def test_bad_fences_are_refused_naming_the_field(fence, field, words):
    with pytest.raises(FenceError) as caught:
        FenceGeometry(fence)
    assert caught.value.field == field and words in str(caught.value)


def test_bad_rally_point_is_refused():
    with pytest.raises(FenceError, match=r"points\[1\]: latitude"):
        check_rally([RallyPoint(47.0, 8.0), RallyPoint(-95.0, 8.0)])


def test_fence_and_rally_items_round_trip():
    fence = Fence(polygons=(SQUARE, FencePolygon(U_SHAPE.vertices, inclusion=False)),
                  circles=(FenceCircle(*at(0, 0), 12.5, inclusion=False),))  # fmt: skip
    items = fence_to_items(fence)
    assert len(items) == 4 + 8 + 1
    assert {i.mission_type for i in items} == {mavlink.MAV_MISSION_TYPE_FENCE}
    assert items[0].command == mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION and items[0].param1 == 4
    assert items[4].command == mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION and items[4].param1 == 8
    assert items[12].command == mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION and items[12].param1 == 12.5
    assert fence_from_items(items) == fence
    rally = (RallyPoint(*at(10, 10), 3.0), RallyPoint(*at(-20, 5)))
    rally_items = rally_to_items(rally)
    assert [i.command for i in rally_items] == [mavlink.MAV_CMD_NAV_RALLY_POINT] * 2
    assert rally_from_items(rally_items) == rally


def test_fence_items_with_a_wrong_vertex_count_are_refused_naming_the_item():
    items = fence_to_items(Fence(polygons=(SQUARE,)))
    with pytest.raises(FenceError, match=r"item 0 \(NAV_FENCE_POLYGON_VERTEX_INCLUSION\)\.param1: vertex count 5"):
        fence_from_items([items[0].__class__(**{**items[0].__dict__, "param1": 5.0}), *items[1:]])
    short = [MissionItem(**{**item.__dict__, "param1": 3.0}) for item in items[:2]] + items[2:]
    with pytest.raises(FenceError, match=r"item 2 .*expected vertex 3 of the 3-vertex polygon"):
        fence_from_items(short)
    rally = MissionItem(seq=0, command=mavlink.MAV_CMD_NAV_RALLY_POINT, x=47.0, y=8.0)
    with pytest.raises(FenceError, match=r"item 0 \(NAV_RALLY_POINT\): not a fence command"):
        fence_from_items([rally])
    with pytest.raises(FenceError, match=r"item 0 .*not a rally point"):
        rally_from_items(items[:1])
