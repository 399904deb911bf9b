"""``POST /api/plans/survey`` over the real app: a concave area with a hole plans, its waypoints inside the area and
out of the hole, the answer is a mission document the missions API takes; bad input is a 422 naming the field; a
viewer may plan (nothing is stored)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import pytest
from fastapi.testclient import TestClient
from shapely.geometry import LineString, Point, Polygon

from tests.web.conftest import add_user, log_in
from usvcore.geo import LocalFrame
from web.api.plans import MAX_AREA_VERTICES

FRAME = LocalFrame(45.7745, 126.678)
U_SHAPE = [(0, 0), (300, 0), (300, 300), (200, 300), (200, 100), (100, 100), (100, 300), (0, 300)]
HOLE = [(30, 20), (70, 20), (70, 60), (30, 60)]  # in the U's base
TOL_M = 0.05  # the planner's local frame and this one differ by millimetres


def ring(points: Sequence[tuple[float, float]]) -> list[list[float]]:
    """(east, north) metres around FRAME -> a closed GeoJSON ring of [lon, lat]."""
    out = [[lon, lat] for lat, lon in (FRAME.to_wgs84(n, e) for e, n in points)]
    return out + [out[0]]


def polygon(shell: Sequence[tuple[float, float]], *holes: Sequence[tuple[float, float]]) -> dict:
    return {"type": "Polygon", "coordinates": [ring(shell), *(ring(h) for h in holes)]}


def local(lat: float, lon: float) -> tuple[float, float]:
    n, e = FRAME.to_ne(lat, lon)
    return e, n


def body(**overrides) -> dict:
    return {"area": polygon(U_SHAPE, HOLE), "spacing_m": 10.0, "turn_radius_m": 5.0, "speed_m_s": 1.5, **overrides}


def test_a_concave_area_with_a_hole_plans_inside_it_and_saves_as_a_mission(client: TestClient, admin):
    r = client.post("/api/plans/survey", json=body(), headers=admin)
    assert r.status_code == 200, r.text
    plan = r.json()
    shell, hole = Polygon(U_SHAPE), Polygon(HOLE)
    wps = plan["document"]["waypoints"]
    assert plan["waypoints"] == len(wps) >= 10 and plan["line_count"] >= 10
    for wp in wps:
        p = Point(local(wp["lat"], wp["lon"]))
        assert shell.buffer(TOL_M).covers(p), wp
        assert not hole.buffer(-TOL_M).contains(p), wp
    flown = LineString([local(lat, lon) for lat, lon in plan["path"]])
    assert shell.buffer(TOL_M).covers(flown) and not flown.intersects(hole.buffer(-TOL_M))
    assert plan["coverage"] >= 0.95
    free = shell.area - hole.area
    assert plan["area_m2"] == pytest.approx(free, rel=1e-3)
    assert plan["length_m"] >= free / 10.0 and plan["time_s"] == pytest.approx(plan["length_m"] / 1.5)
    # the leg speed is on the first waypoint only (the editor's "unchanged" on the rest); home: the first waypoint
    assert wps[0]["speed_m_s"] == 1.5 and all(w["speed_m_s"] is None for w in wps[1:])
    assert plan["document"]["home"] is None
    saved = client.post("/api/missions", json={"name": "survey", "document": plan["document"]}, headers=admin)
    assert saved.status_code == 201, saved.text
    assert saved.json()["document"] == plan["document"]


def test_exclusions_and_crosshatch_and_a_feature_collection(client: TestClient, admin):
    square = [(0, 0), (200, 0), (200, 200), (0, 200)]
    pier = [(80, 80), (120, 80), (120, 120), (80, 120)]
    area = {"type": "FeatureCollection", "name": "lake", "features": [
        {"type": "Feature", "properties": {"name": "bay"}, "geometry": polygon(square)}]}  # fmt: skip
    one = client.post("/api/plans/survey", json=body(area=area, exclusions=[polygon(pier)], angle_deg=0.0),
                      headers=admin)  # fmt: skip
    assert one.status_code == 200, one.text
    flown = LineString([local(lat, lon) for lat, lon in one.json()["path"]])
    assert not flown.intersects(Polygon(pier).buffer(-TOL_M))
    assert one.json()["angle_deg"] == pytest.approx(0.0)
    both = client.post("/api/plans/survey", json=body(area=area, exclusions=[polygon(pier)], angle_deg=0.0,
                                                      crosshatch=True), headers=admin)  # fmt: skip
    assert both.status_code == 200, both.text
    assert both.json()["line_count"] > one.json()["line_count"]


def detail(r) -> str:
    d = r.json()["detail"]
    return d if isinstance(d, str) else "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in d)


BOWTIE = [(0, 0), (200, 200), (200, 0), (0, 200)]


@pytest.mark.parametrize(("overrides", "field"), [
    ({"spacing_m": 0}, "body.spacing_m"),
    ({"spacing_m": "20"}, "body.spacing_m"),  # strict: a number, not a string
    ({"spacing_m": 5000.0}, "spacing_m: 5000 m is larger than the area"),
    ({"turn_radius_m": -1}, "body.turn_radius_m"),
    ({"speed_m_s": 80.0}, "body.speed_m_s"),
    ({"area": polygon(BOWTIE)}, "area.coordinates: is not a simple polygon: self-intersection at lat"),
    ({"area": {"type": "Point", "coordinates": [126.678, 45.7745]}}, "body.area"),
    ({"area": {"type": "Polygon", "coordinates": [[[126.678, 45.7745], [126.679, 45.7745], [126.678, 45.7745]]]}},
     "body.area.Polygon.coordinates.0"),  # 3 positions: not a ring
    ({"area": {"type": "Polygon", "coordinates": [[[45.7745, 126.678], [45.7755, 126.678], [45.7755, 126.679],
                                                   [45.7745, 126.678]]]}}, "area.coordinates[0][0]"),  # lat, lon
    ({"exclusions": [polygon(U_SHAPE)]}, "exclusions: cover the whole area"),
    ({"turn_radius_m": 400.0}, "turn_radius_m"),
    ({"colour": "red"}, "body.colour"),
])  # fmt: skip
def test_bad_input_is_refused_naming_the_field(client: TestClient, admin, overrides, field):
    r = client.post("/api/plans/survey", json=body(**overrides), headers=admin)
    assert r.status_code == 422, r.text
    assert field in detail(r), detail(r)


def circle(x: float, n: int) -> list[tuple[float, float]]:
    return [(x + 100 * math.cos(2 * math.pi * i / n), 150 + 100 * math.sin(2 * math.pi * i / n)) for i in range(n)]


def test_too_many_vertices_is_refused_naming_the_field(client: TestClient, admin):
    n = MAX_AREA_VERTICES + 50  # one ring over the limit: named by pydantic, down to the ring
    r = client.post("/api/plans/survey", json=body(area=polygon(circle(150, n))), headers=admin)
    assert r.status_code == 422, r.text[:500]
    assert "body.area.Polygon.coordinates.0: List should have at most 10000 items" in detail(r)
    # two rings that fit, too many together (each MAX/2 + 1000, closed)
    half = MAX_AREA_VERTICES // 2 + 1000
    area = {"type": "MultiPolygon", "coordinates": [polygon(circle(150, half))["coordinates"],
                                                    polygon(circle(450, half))["coordinates"]]}  # fmt: skip
    r = client.post("/api/plans/survey", json=body(area=area), headers=admin)
    assert r.status_code == 422, r.text[:500]
    assert f"body.area: Value error, {2 * half + 2} positions; the most an area may have is {MAX_AREA_VERTICES}" \
        in detail(r)
    r = client.post("/api/plans/survey", json=body(exclusions=[polygon(circle(150, half))] * 2), headers=admin)
    assert r.status_code == 422 and "body.exclusions: Value error" in detail(r), detail(r)


def test_a_viewer_may_plan_but_not_anonymously_or_without_csrf(client: TestClient, admin):
    add_user(client, admin, "watcher", "viewer")
    client.post("/api/auth/logout", headers=admin)
    assert client.post("/api/plans/survey", json=body()).status_code == 401
    viewer = log_in(client, "watcher")
    assert client.post("/api/plans/survey", json=body()).status_code == 403  # the cookie alone: no CSRF token
    r = client.post("/api/plans/survey", json=body(), headers=viewer)
    assert r.status_code == 200, r.text
    assert client.get("/api/missions").json() == []  # planning stored nothing
