"""The survey planner (gcs.survey) and ``usv-gcs plan survey``: every leg and turn inside the area and outside its
holes, coverage, the turns flown at the turning radius, and bad input refused naming the field."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from shapely.geometry import LineString, Polygon

from gcs.mission_files import load_mission
from gcs.survey import SurveyError, SurveySettings, plan_survey
from gcs.survey_turns import bulb, flown_path
from tests.harness import REPO_ROOT
from usvcore.fillet import corner_fillet
from usvcore.geo import LocalFrame

FRAME = LocalFrame(47.66, -122.10)


def ring(points: list[tuple[float, float]]) -> list[list[float]]:
    """(east, north) metres around FRAME -> a closed GeoJSON ring of [lon, lat]."""
    out = [[lon, lat] for lat, lon in (FRAME.to_wgs84(n, e) for e, n in points)]
    return out + [out[0]]


def polygon(shell: list[tuple[float, float]], *holes: list[tuple[float, float]]) -> dict:
    return {"type": "Polygon", "coordinates": [ring(shell), *(ring(h) for h in holes)]}


def local(path: tuple[tuple[float, float], ...]) -> list[tuple[float, float]]:
    return [(e, n) for n, e in (FRAME.to_ne(lat, lon) for lat, lon in path)]


def square(x: float, y: float, size: float) -> list[tuple[float, float]]:
    return [(x, y), (x + size, y), (x + size, y + size), (x, y + size)]


U_SHAPE = [(0, 0), (300, 0), (300, 300), (200, 300), (200, 100), (100, 100), (100, 300), (0, 300)]
TOL_M = 0.05  # two local frames (the planner's and the test's) differ by millimetres here


def check_inside(path: list[tuple[float, float]], shell: Polygon, holes: list[Polygon]) -> None:
    line = LineString(path)
    assert shell.buffer(TOL_M).covers(line), "the flown path leaves the area"
    for hole in holes:
        assert not line.intersects(hole.buffer(-TOL_M)), "the flown path enters a hole"


# --- properties over random concave areas with holes -----------------------------------------------------------
@st.composite
def areas(draw: st.DrawFn) -> tuple[list[tuple[float, float]], list[list[tuple[float, float]]]]:
    """A star-shaped (so simple, usually concave) polygon of 5-12 corners, 150-400 m, with 0-2 square holes."""
    count = draw(st.integers(5, 12))
    jitter = draw(st.lists(st.floats(0.0, 0.7), min_size=count, max_size=count))
    cuts = [(i + j) / count for i, j in enumerate(jitter)]  # corners at least 0.3 of a sector apart
    radii = draw(st.lists(st.floats(150.0, 400.0), min_size=count, max_size=count))
    shell = [(r * math.sin(2 * math.pi * c), r * math.cos(2 * math.pi * c)) for r, c in zip(radii, cuts, strict=True)]
    shape = Polygon(shell)
    holes: list[list[tuple[float, float]]] = []
    for _ in range(draw(st.integers(0, 2))):
        x, y, size = draw(st.floats(-120, 120)), draw(st.floats(-120, 120)), draw(st.floats(10, 40))
        hole = Polygon(square(x, y, size))
        if shape.buffer(-30).contains(hole) and all(hole.distance(Polygon(h)) > 30 for h in holes):
            holes.append(square(x, y, size))
    return shell, holes


#: found by hypothesis 6.100 (make test-lowest): a star whose arms are narrower than two turning radii (R =
#: spacing): the line tips shorter than 2R were lost and coverage fell to 94.6 %
STAR_WITH_NARROW_ARMS = (
    [(0.0, 150.0), (310.08123862133135, 251.09883602888516), (346.41016151377545, 200.0), (276.3550764427566, 0.0),
     (129.9038105676658, -75.0), (200.0, -346.4101615137755), (0.0, -164.37631608804918),
     (-200.0, -346.41016151377545), (-130.76983832772353, -75.4999959188148), (-373.4321705988808, 143.34717981811983),
     (-319.2557917865312, 184.32241732830093), (-75.0, 129.90381056766574)],
    [[(0.0, 0.0), (39.0, 0.0), (39.0, 39.0), (0.0, 39.0)],
     [(-99.43792805161878, 0.0), (-82.43792805161878, 0.0), (-82.43792805161878, 17.0), (-99.43792805161878, 17.0)]],
)  # fmt: skip


#: found by hypothesis (random draws): GEOS buffered this R = 0 path into an invalid swath, and make_valid of it
#: dropped a part: the planner reported 98.1 % covered where 99.3 % was
INVALID_SWATH = (
    [(38.63739333415945, 155.3922802019702), (213.28870745374326, 132.13978450590835),
     (344.5847805844967, -158.96891581064986), (52.67265928546839, -293.5693484873827),
     (-92.15735118957608, -158.31433996035372), (-315.8731479383431, -65.4078783939277),
     (-67.68055767858138, 201.46936335135456)],
    [[(-76.24964810872237, 66.60623802443101), (-65.13516023476416, 66.60623802443101),
      (-65.13516023476416, 77.72072589838922), (-76.24964810872237, 77.72072589838922)],
     [(-2.00001, 0.0), (21.017711375459456, 0.0), (21.017711375459456, 23.017721375459455),
      (-2.00001, 23.017721375459455)]],
)  # fmt: skip
#: found by hypothesis (random draws): at a fixed 62.5 degrees and R = spacing, 94.95 % is covered (not yet fixed)
SHORT_OF_95 = (
    [(0.0, 150.0), (145.5054854238753, 85.89686617652468), (136.5172022882644, -100.8988100606397),
     (72.04958763523148, -164.95107432688366), (-75.94411995236818, -157.6995900249487),
     (-297.75813988657575, -17.24707334001219), (-163.7553225450161, 187.43304802242247)],
    [[(13.919965955496707, -35.85795468050176), (26.12538162948169, -35.85795468050176),
      (26.12538162948169, -23.65253900651678), (13.919965955496707, -23.65253900651678)],
     [(-101.23543461972903, 3.6538568278806154), (-91.23543461972903, 3.6538568278806154),
      (-91.23543461972903, 13.653856827880615), (-101.23543461972903, 13.653856827880615)]],
)  # fmt: skip


# derandomized: CI runs the same 40 areas every time (a new counterexample is found by running it with
# derandomize=False, as make test-lowest's older hypothesis did, and kept below as a regression case)
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(area=areas(), spacing=st.floats(8.0, 25.0), radius_share=st.sampled_from([0.0, 0.25, 0.5, 1.0]),
       angle=st.one_of(st.none(), st.floats(0.0, 179.0)))  # fmt: skip
def test_every_leg_and_turn_inside_and_the_area_covered(area, spacing, radius_share, angle):
    check_survey_properties(area, spacing, radius_share, angle)


def test_a_star_with_arms_narrower_than_two_turning_radii_is_still_covered():
    # lines closer than 2 R reverse on bulb turns; the greedy order's dead end in an arm's tip is backtracked
    check_survey_properties(STAR_WITH_NARROW_ARMS, 18.202697445361398, 1.0, None)


def test_a_path_geos_buffers_into_an_invalid_swath_is_still_measured_right():
    check_survey_properties(INVALID_SWATH, 23.968257948023894, 0.0, None)


def test_a_seven_cornered_area_at_a_fixed_angle_and_r_equal_to_the_spacing_is_covered():
    """Two 360 m lines by a small hole turned onto each other 150 m short of the area's acute west corner (no turn
    fitted nearer): 94.95 % covered while those tips were lost, 97.5 % now that a tip a turn was moved back from is
    a piece of its own, flown from where a turn into it fits."""
    check_survey_properties(SHORT_OF_95, 11.646764624436003, 1.0, 62.54316908805724)
    plan = plan_survey(polygon(SHORT_OF_95[0], *SHORT_OF_95[1]),
                       SurveySettings(11.646764624436003, 62.54316908805724, turn_radius_m=11.646764624436003))
    assert plan.coverage >= 0.97


def test_a_u_shaped_area_with_a_hole_at_lines_wider_than_the_turn_but_closer_than_its_circle():
    """20 m lines at R = 5 m in a U with a pier: the lines by the inner edge are 10 m from it, so the way round
    the U's inner corner starts with a reversal onto a lane 5 m over (once refused: no turn fitted); a bulb turn
    flies it."""
    pier = square(240, 150, 20)
    plan = plan_survey(polygon(U_SHAPE, pier), SurveySettings(20.0, turn_radius_m=5.0))
    check_inside(local(plan.path), Polygon(U_SHAPE), [Polygon(pier)])
    assert plan.coverage >= 0.97
    flown, full_radius = flown_path(local(plan.waypoints), 5.0)
    assert full_radius
    assert LineString(flown).length == pytest.approx(plan.length_m, rel=1e-3)
    assert len(plan.waypoints) <= 51  # its bulb turns of 8 corners each (63 waypoints with 14)
    check_survey_properties((U_SHAPE, [pier]), 20.0, 0.25, None)


def check_survey_properties(area, spacing, radius_share, angle) -> None:
    """Every leg and turn inside the area and out of its holes, 95 % covered within spacing/2, fillets of the full
    radius, the figures consistent; or, for a turning radius the area cannot hold, a refusal naming it."""
    shell_pts, hole_pts = area
    radius = radius_share * spacing
    try:
        plan = plan_survey(polygon(shell_pts, *hole_pts), SurveySettings(spacing, angle, turn_radius_m=radius))
    except SurveyError as exc:
        # only a turning circle may not fit a random area; without one every connected area plans
        assert radius > 0 and exc.field == "turn_radius_m", exc
        return
    shell, holes = Polygon(shell_pts), [Polygon(h) for h in hole_pts]
    free = shell
    for hole in holes:
        free = free.difference(hole)
    path = local(plan.path)
    check_inside(path, shell, holes)
    covered = shapely.intersection(LineString(path).buffer(spacing / 2), free, grid_size=1e-2).area / free.area
    assert covered >= 0.95, covered
    assert plan.coverage == pytest.approx(covered, abs=0.01)
    # the path is the waypoints flown with fillets of the turning radius, each of the full radius
    flown, full_radius = flown_path(local(plan.waypoints), radius)
    assert full_radius
    assert LineString(flown).length == pytest.approx(plan.length_m, rel=1e-3)
    assert plan.line_count == len(plan.lines) >= 1
    assert plan.time_s == pytest.approx(plan.length_m / plan.speed_m_s)


@pytest.mark.parametrize("w_share", [0.83, 1.0, 1.5, 1.99])
def test_a_coarse_bulb_turn_is_eight_corners_flown_at_the_full_radius(w_share):
    """phi 45 degrees in 45-degree pieces: 8 waypoints where the fine bulb has 10 (lanes 1.46 R apart or more) or
    14; the same fillets of the full radius; none for lanes closer than 0.83 R."""
    radius, w = 5.0, w_share * 5.0
    coarse, fine = bulb(0.0, 0.0, 1.0, w, radius, coarse=True), bulb(0.0, 0.0, 1.0, w, radius)
    assert coarse is not None and fine is not None
    assert len(coarse) == 8 and len(fine) == (10 if w_share >= 1.47 else 14)
    for corners in (coarse, fine):
        flown, full_radius = flown_path([(-50.0, 0.0), *corners, (-50.0, w)], radius)
        assert full_radius
        # back on the new lane, heading back: the last arc ends level with the first corner's start
        assert flown[-1] == (-50.0, w) and abs(flown[-2][1] - w) < 1e-6
    assert bulb(0.0, 0.0, 1.0, 0.8 * radius, radius, coarse=True) is None


def test_a_concave_area_with_a_hole_and_an_exclusion_plans_at_a_turning_radius():
    pier = square(240, 150, 20)
    buoy = square(40, 40, 15)
    plan = plan_survey(polygon(U_SHAPE, pier), SurveySettings(10.0, turn_radius_m=8.0, speed_m_s=1.5),
                       exclusions=[polygon(buoy)])  # fmt: skip
    check_inside(local(plan.path), Polygon(U_SHAPE), [Polygon(pier), Polygon(buoy)])
    assert plan.coverage >= 0.97
    assert plan.warnings == ()
    assert plan.angle_deg == pytest.approx(0.0, abs=0.01)  # north-south: 30 lines instead of 50 pieces
    assert plan.items[1].command == mavlink.MAV_CMD_DO_CHANGE_SPEED and plan.items[1].param2 == 1.5
    assert plan.time_s == pytest.approx(plan.length_m / 1.5)
    # on every survey line the boat is straight: the turns' fillets end before the line begins
    turns_per_leg = len(plan.waypoints) - 1
    assert plan.line_count <= turns_per_leg


def test_closer_lines_than_the_turning_circle_are_flown_skipping_lines():
    plan = plan_survey(polygon(square(0, 0, 200)), SurveySettings(10.0, 90.0, turn_radius_m=20.0))
    path = local(plan.path)
    check_inside(path, Polygon(square(0, 0, 200)), [])
    assert plan.coverage >= 0.95
    flown, full = flown_path(local(plan.waypoints), 20.0)
    assert full
    # consecutive lines are at least 2 R apart: no reversal between neighbours 10 m apart
    norths = [round(FRAME.to_ne(a[0], a[1])[0]) for a, _ in plan.lines]
    assert all(abs(b - a) >= 40 - 1 for a, b in zip(norths, norths[1:], strict=False)), norths


def test_crosshatch_adds_a_pass_at_right_angles():
    single = plan_survey(polygon(square(0, 0, 100)), SurveySettings(10.0, 30.0))
    double = plan_survey(polygon(square(0, 0, 100)), SurveySettings(10.0, 30.0, crosshatch=True))
    assert double.line_count >= 2 * single.line_count - 2
    check_inside(local(double.path), Polygon(square(0, 0, 100)), [])


def test_feature_collection_and_multipolygon_parts():
    far_square = square(1000, 0, 100)
    collection = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": polygon(square(0, 0, 100))},
        {"type": "Feature", "properties": {}, "geometry": {"type": "MultiPolygon",
                                                           "coordinates": [polygon(far_square)["coordinates"]]}},
    ]}  # fmt: skip
    plan = plan_survey(collection, SurveySettings(10.0, 0.0))
    assert plan.coverage >= 0.97
    assert any("leaves the area" in w for w in plan.warnings)  # the transit between the two parts


# --- bad input ---------------------------------------------------------------------------------------------------
BOWTIE = polygon([(0, 0), (100, 100), (100, 0), (0, 100)])


@pytest.mark.parametrize(
    ("area", "kwargs", "exclusions", "field", "words"),
    [
        (BOWTIE, {}, [], "area.coordinates", "self-intersection at lat"),
        (polygon(square(0, 0, 100)), {}, [polygon(square(-10, -10, 120))], "exclusions", "cover the whole area"),
        (polygon(square(0, 0, 100)), {"spacing_m": 0.0}, [], "spacing_m", "not a finite number > 0"),
        (polygon(square(0, 0, 100)), {"spacing_m": math.nan}, [], "spacing_m", "not a finite number > 0"),
        (polygon(square(0, 0, 100)), {"spacing_m": -5.0}, [], "spacing_m", "not a finite number > 0"),
        (polygon(square(0, 0, 100)), {"spacing_m": 150.0}, [], "spacing_m", "larger than the area"),
        (polygon(square(0, 0, 100)), {"turn_radius_m": 80.0}, [], "turn_radius_m", "the area cannot hold it"),
        (polygon(square(0, 0, 100)), {"turn_radius_m": 40.0}, [], "turn_radius_m", "no turn of that radius fits"),
        (polygon(square(0, 0, 100)), {"turn_radius_m": math.inf}, [], "turn_radius_m", "finite number >= 0"),
        (polygon(square(0, 0, 100)), {"angle_deg": math.nan}, [], "angle_deg", "not a finite number"),
        ({"type": "Point", "coordinates": [0, 0]}, {}, [], "area.type", "'Point'"),
        ({"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [0, 0]]]}, {}, [], "area.coordinates[0]",
         "needs at least 4"),
        ({"type": "Polygon", "coordinates": [[[0, 0], [0.001, 0], [0.001, 0.001], [0, 0.002]]]}, {}, [],
         "area.coordinates[0]", "not closed"),
        ({"type": "Polygon", "coordinates": [[[0, 0], [0.001, 0], [0.001, 95], [0, 0]]]}, {}, [],
         "area.coordinates[0][2]", "latitude 95"),
        ({"type": "Polygon", "coordinates": [[[0, 0], ["x", 0], [0.001, 0.001], [0, 0]]]}, {}, [],
         "area.coordinates[0][1]", "not numbers"),
        ({"type": "Feature", "geometry": None}, {}, [], "area.geometry", "missing"),
        ({"type": "FeatureCollection", "features": []}, {}, [], "area", "holds no polygon"),
        (polygon(square(0, 0, 100)), {}, [{"type": "Polygon"}], "exclusions[0].coordinates", "missing"),
    ],
)  # fmt: skip
def test_bad_input_is_refused_naming_the_field(area, kwargs, exclusions, field, words):
    options = {"spacing_m": 10.0, **kwargs}
    with pytest.raises(SurveyError) as caught:
        plan_survey(area, SurveySettings(**options), exclusions)
    assert caught.value.field == field, str(caught.value)
    assert words in str(caught.value)
    assert str(caught.value).startswith(f"{field}: ")


# --- the command line --------------------------------------------------------------------------------------------
def plan_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {"PYTHONPATH": str(REPO_ROOT), "PATH": "/usr/bin:/bin"}
    return subprocess.run([sys.executable, "-m", "gcs", "plan", "survey", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=120, env=env)  # fmt: skip


def test_cli_writes_a_plan_the_project_reads_back(tmp_path):
    (tmp_path / "area.geojson").write_text(json.dumps({"type": "Feature", "properties": {},
                                                       "geometry": polygon(U_SHAPE)}))  # fmt: skip
    (tmp_path / "pier.geojson").write_text(json.dumps(polygon(square(240, 150, 20))))
    result = plan_cli("area.geojson", "--spacing", "10", "--turn-radius", "5", "--exclude", "pier.geojson",
                      "--speed", "1.5", "--out", "survey.plan", cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    expected = plan_survey(json.loads((tmp_path / "area.geojson").read_text()),
                           SurveySettings(10.0, turn_radius_m=5.0, speed_m_s=1.5),
                           [json.loads((tmp_path / "pier.geojson").read_text())])  # fmt: skip
    assert f"{expected.line_count} lines" in result.stdout
    assert f"{expected.length_m / 1000:.2f} km" in result.stdout
    assert f"{expected.time_s / 60:.1f} min at 1.5 m/s" in result.stdout
    mission = load_mission(tmp_path / "survey.plan")
    assert len(mission.items) == len(expected.items)
    for got, want in zip(mission.items, expected.items, strict=True):
        assert (got.command, got.x, got.y) == (want.command, pytest.approx(want.x, abs=1e-7),
                                               pytest.approx(want.y, abs=1e-7))  # fmt: skip
    assert mission.cruise_speed_m_s == 1.5
    # the same plan as QGC WPL 110
    assert plan_cli("area.geojson", "--spacing", "10", "--out", "survey.waypoints", cwd=tmp_path).returncode == 0
    assert len(load_mission(tmp_path / "survey.waypoints").items) >= 3


@pytest.mark.parametrize(
    ("files", "args", "words"),
    [
        ({"a.geojson": json.dumps(BOWTIE)}, ["a.geojson", "--spacing", "10"], "a.geojson: area.coordinates: "
         "is not a simple polygon: self-intersection"),
        ({"a.geojson": json.dumps(polygon(square(0, 0, 100)))}, ["a.geojson", "--spacing", "nan"],
         "--spacing (spacing_m): nan"),
        ({"a.geojson": json.dumps(polygon(square(0, 0, 100)))}, ["a.geojson", "--spacing", "0"],
         "--spacing (spacing_m): 0.0 is not"),
        ({"a.geojson": json.dumps(polygon(square(0, 0, 100)))}, ["a.geojson", "--spacing", "500"],
         "--spacing (spacing_m): 500 m is larger than the area"),
        ({"a.geojson": json.dumps(polygon(square(0, 0, 100)))}, ["a.geojson", "--spacing", "10", "--turn-radius",
                                                                  "90"], "--turn-radius (turn_radius_m): 90 m"),
        ({"a.geojson": json.dumps(polygon(square(0, 0, 100))), "x.geojson": json.dumps(polygon(square(-5, -5, 110)))},
         ["a.geojson", "--spacing", "10", "--exclude", "x.geojson"], "exclusions: cover the whole area"),
        ({"a.geojson": '{"type": "Polygon",\n "coordinates": [[[0, 0],]]}'}, ["a.geojson", "--spacing", "10"],
         "a.geojson:2: not JSON"),
        ({"a.geojson": '{"type": "Polygon", "coordinates": [[[NaN, 0]]]}'}, ["a.geojson", "--spacing", "10"],
         "NaN is not a JSON number"),
        ({}, ["missing.geojson", "--spacing", "10"], "missing.geojson: file not found"),
        ({"a.geojson": json.dumps(polygon(square(0, 0, 100)))}, ["a.geojson", "--spacing", "10", "--out", "x.kml"],
         "--out: x.kml: name a .plan or .waypoints file"),
    ],
)  # fmt: skip
def test_cli_bad_input_exits_2_and_writes_nothing(tmp_path, files, args, words):
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    if "--out" not in args:
        args = [*args, "--out", "out.plan"]
    result = plan_cli(*args, cwd=tmp_path)
    assert result.returncode == 2, result.stdout
    assert words in result.stderr, result.stderr
    assert result.stderr.startswith("plan survey: ") and result.stderr.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(files)  # nothing written, no temporary left


@settings(max_examples=200, deadline=None)
@given(points=st.lists(st.tuples(st.floats(-100, 100), st.floats(-100, 100)), min_size=3, max_size=3),
       radius=st.floats(0.0, 50.0))  # fmt: skip
def test_the_planner_turns_on_the_companions_own_fillets(points, radius):
    """One geometry (usvcore.fillet) behind both: the planner's corners and the follower's segments give one
    circle (the follower's Segment tangents and lengths against the planner's points)."""
    from autopilot.reference import fillet
    from usvcore.segment import Segment

    p0, p1, p2 = points
    ours = corner_fillet(p0, p1, p2, radius)
    theirs = fillet(Segment.between(*p0, *p1), Segment.between(*p1, *p2), radius)
    if theirs is None or ours is None:
        assert theirs is None and ours is None or radius == 0.0
        return
    assert (ours.center_x, ours.center_y, ours.radius_m, ours.turn, ours.sweep_rad) == pytest.approx(
        (theirs.center_n, theirs.center_e, theirs.radius_m, theirs.turn, theirs.sweep_rad), rel=1e-6, abs=1e-6)
