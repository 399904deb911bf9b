"""The sanity checks before an upload (``web.mission_checks``), pure: each figure measured and named with its limit."""

from __future__ import annotations

import re

import pytest

from usvcore.geo import LocalFrame, distance_m
from web.mission_checks import Limits, fence_problem, length_text, measure, problems
from web.missions import MissionDocument, to_fence, to_items

HOME = (45.7745, 126.678)
FRAME = LocalFrame(*HOME)
LIMITS = Limits(max_distance_from_vehicle_m=5000.0, max_leg_m=10_000.0, max_total_length_m=100_000.0,
                min_speed_m_s=0.2, max_speed_m_s=10.0)  # fmt: skip


def items(*north_east_speed: tuple[float, float, float | None]) -> list:
    wps = []
    for north, east, speed in north_east_speed:
        lat, lon = FRAME.to_wgs84(north, east)
        wps.append({"lat": lat, "lon": lon, "speed_m_s": speed})
    return to_items(MissionDocument.model_validate({"home": None, "waypoints": wps}))


def test_a_mission_near_the_boat_passes_with_its_figures():
    figures = measure(items((100, 0, 2.0), (100, 300, None), (500, 300, 3.0)), HOME)
    assert figures.waypoints == 3
    assert figures.distance_from_vehicle_m == pytest.approx(100.0, abs=0.01)
    assert figures.longest_leg_m == pytest.approx(400.0, abs=0.01) and figures.longest_leg_to == 3
    assert figures.total_length_m == pytest.approx(700.0, abs=0.01)
    assert figures.speeds_m_s == ((1, 2.0), (3, 3.0))
    assert problems(figures, LIMITS) == []


def test_each_limit_is_named_with_its_value():
    far = measure(items((6_000, 0, None), (6_000, 100, None)), HOME)
    (problem,) = problems(far, LIMITS)
    assert problem == ("distance from the boat: waypoint 1 is 6,000 m from the boat (limit 5,000 m, "
                       "max_distance_from_vehicle_m)")  # fmt: skip
    long_leg = problems(measure(items((0, 100, None), (190_000, 100, None)), HOME), LIMITS)
    assert "longest leg: the leg to waypoint 2 is 190.0 km (limit 10.0 km, max_leg_m)" in long_leg
    assert "total length: 190.0 km (limit 100.0 km, max_total_length_m)" in long_leg
    zigzag = [(100 + 9_000 * (i % 2), 100, None) for i in range(13)]
    assert problems(measure(items(*zigzag), HOME), LIMITS) == [
        "total length: 108.0 km (limit 100.0 km, max_total_length_m)"]  # fmt: skip
    fast = problems(measure(items((100, 0, None), (200, 0, 12.5)), HOME), LIMITS)
    assert fast == ["speed: 12.5 m/s on the leg to waypoint 2 is outside 0.2..10 m/s (min_speed_m_s, max_speed_m_s)"]
    slow = problems(measure(items((100, 0, 0.1)), HOME), LIMITS)
    assert slow and "0.1 m/s on the leg to waypoint 1" in slow[0]


def test_six_thousand_km_is_measured_as_such_and_no_position_skips_only_that_check():
    lat, lon = 0.0, 95.0  # about 6,000 km from the home in Harbin
    doc = MissionDocument.model_validate({"home": None, "waypoints": [{"lat": lat, "lon": lon}]})
    figures = measure(to_items(doc), HOME)
    assert figures.distance_from_vehicle_m == pytest.approx(distance_m(*HOME, lat, lon))
    assert 5_500_000 < figures.distance_from_vehicle_m < 6_500_000
    assert "km from the boat" in problems(figures, LIMITS)[0]
    assert measure(to_items(doc), None).distance_from_vehicle_m is None
    assert length_text(850.4) == "850 m" and length_text(6_012_345.0) == "6,012.3 km"


def test_distance_agrees_with_the_local_frame_nearby_and_is_symmetric():
    lat, lon = FRAME.to_wgs84(3000.0, 4000.0)
    assert distance_m(*HOME, lat, lon) == pytest.approx(5000.0, abs=0.05)
    assert distance_m(*HOME, lat, lon) == pytest.approx(distance_m(lat, lon, *HOME))
    assert distance_m(0.0, 0.0, 0.0, 180.0) == pytest.approx(20_015_087, rel=0.005)  # half the equator
    with pytest.raises(ValueError, match="latitude"):
        distance_m(91.0, 0.0, 0.0, 0.0)


# --- the mission against its own fence ----------------------------------------------------------------------------
def _fenced(fence: dict, *north_east: tuple[float, float]) -> MissionDocument:
    wps = [dict(zip(("lat", "lon"), FRAME.to_wgs84(n, e), strict=True)) for n, e in north_east]
    return MissionDocument.model_validate({"home": None, "waypoints": wps, "fence": fence})


def _square(half_m: float, inclusion: bool = True) -> dict:
    corners = [FRAME.to_wgs84(n, e) for n, e in ((-half_m, -half_m), (-half_m, half_m), (half_m, half_m),
                                                  (half_m, -half_m))]  # fmt: skip
    return {"inclusion": inclusion, "polygon": [{"lat": a, "lon": b} for a, b in corners]}


def test_a_mission_leaving_its_own_fence_is_refused_naming_the_waypoint():
    circle = {"inclusion": False, "center": dict(zip(("lat", "lon"), FRAME.to_wgs84(0, 50), strict=True)),
              "radius_m": 10.0}  # fmt: skip
    fence = {"polygons": [_square(200.0)], "circles": [circle]}
    inside = _fenced(fence, (100, 0), (100, 100), (-100, 100))
    assert fence_problem(to_items(inside), to_fence(inside), 2.0) is None
    # waypoints 1 and 2 are inside, but the leg between them runs through the exclusion circle
    through = _fenced(fence, (0, 0), (0, 100), (100, 100))
    assert fence_problem(to_items(through), to_fence(through), 2.0) == (
        "fence: the leg to waypoint 2 (item 2) leaves the mission's fence or comes within 2 m of it "
        "(fence_margin_m): exclusion circle 1")
    out = _fenced(fence, (100, 0), (300, 0))
    assert fence_problem(to_items(out), to_fence(out), 0.0) == (
        "fence: waypoint 2 (item 2) is outside the mission's fence: inclusion polygon 1 (100.0 m outside)")
    no_fence = _fenced({}, (100, 0), (5000, 0))
    assert fence_problem(to_items(no_fence), to_fence(no_fence), 2.0) is None


@pytest.mark.parametrize(
    ("fence", "words"),
    [
        ({"polygons": [{"polygon": [{"lat": 45.0, "lon": 126.0}, {"lat": 45.001, "lon": 126.0}]}]}, "at least 3"),
        ({"circles": [{"center": {"lat": 45.0, "lon": 126.0}, "radius_m": 0}]}, "radius_m"),
        ({"polygons": [{"polygon": [{"lat": 45.0, "lon": 126.0}, {"lat": 45.001, "lon": 126.001},
                                    {"lat": 45.0, "lon": 126.001}, {"lat": 45.001, "lon": 126.0}]}]},
         "polygons[0].polygon: edge 0-1 crosses edge 2-3"),
    ],
)  # fmt: skip
def test_a_bad_fence_in_a_document_is_refused_naming_the_field(fence, words):
    with pytest.raises(ValueError, match=re.escape(words)):
        MissionDocument.model_validate({"home": None, "waypoints": [], "fence": fence})
