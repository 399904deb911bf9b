"""Waypoint paths and segment switching, degenerate input (the errors to one segment: tests/usvcore/test_segment.py)."""

import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.path import (
    PathTracker,
    SwitchReason,
    WaypointPath,
    WaypointReached,
    wheel_over_distance,
)
from usvcore.geo import LocalFrame
from usvcore.mission import MissionItem
from usvcore.segment import Segment, segment_errors

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "missions"

# --- building paths --------------------------------------------------------------------------------------------


def test_repeated_waypoints_are_merged_with_a_note():
    path = WaypointPath.from_ne([(0, 0), (10, 0), (10, 0.001), (10, 10), (10, 10)])
    assert [(w.north_m, w.east_m) for w in path.waypoints] == [(0, 0), (10, 0), (10, 10)]
    assert path.waypoints[1].sources == (1, 2)
    assert path.waypoints[2].sources == (3, 4)
    assert path.notes == ("waypoint 2 repeats waypoint 1: merged", "waypoint 4 repeats waypoint 3: merged")
    assert all(not s.is_degenerate for s in path.segments)
    assert path.length_m == pytest.approx(20.0)


@pytest.mark.parametrize(
    "points,message",
    [
        ([], "at least one waypoint"),
        ([(0, 0), (float("nan"), 1)], "waypoint 1: coordinates must be finite"),
        ([(0, 0), (1, 2, 3)], r"waypoint 1: expected \(north_m, east_m\)"),
        ([(0, 0), (1, float("inf"))], "waypoint 1"),
    ],
)
def test_from_ne_rejects_bad_input(points, message):
    with pytest.raises(ValueError, match=message):
        WaypointPath.from_ne(points)


@pytest.mark.parametrize(
    "points,message",
    [
        ([(47.0, 8.0), (95.0, 8.0)], "waypoint 1: latitude 95.0"),
        ([(47.0, float("nan"))], "waypoint 0: longitude nan"),
        ([], "at least one waypoint"),
    ],
)
def test_from_wgs84_rejects_bad_input(points, message):
    with pytest.raises(ValueError, match=message):
        WaypointPath.from_wgs84(points)


def test_from_wgs84_uses_the_frame():
    frame = LocalFrame(47.0, 8.0)
    north, east = frame.to_wgs84(100.0, -50.0)
    path = WaypointPath.from_wgs84([(47.0, 8.0), (north, east)], frame)
    assert path.frame == frame
    assert path.waypoints[1].north_m == pytest.approx(100.0, abs=1e-6)
    assert path.waypoints[1].east_m == pytest.approx(-50.0, abs=1e-6)


def _load_wpl(path: Path) -> list[MissionItem]:
    """Minimal QGC WPL 110 reader for the fixture (the full parser lives in gcs/)."""
    items = []
    for line in path.read_text().splitlines()[1:]:
        f = line.split("\t")
        items.append(MissionItem(seq=int(f[0]), current=int(f[1]), frame=int(f[2]), command=int(f[3]),
                                 param1=float(f[4]), param2=float(f[5]), param3=float(f[6]), param4=float(f[7]),
                                 x=float(f[8]), y=float(f[9]), z=float(f[10]), autocontinue=int(f[11])))  # fmt: skip
    return items


def test_from_mission_real_file_uses_home_as_origin_and_skips_it():
    items = _load_wpl(FIXTURES / "missionplanner-square.waypoints")
    path = WaypointPath.from_mission(items)
    assert path.frame == LocalFrame(items[0].x, items[0].y)
    assert [w.sources for w in path.waypoints] == [(1,), (2,), (3,), (4,), (5,)]
    first = path.waypoints[0]
    assert first.north_m == pytest.approx(93.3, abs=0.5)  # 0.000839 deg of latitude north of home
    assert first.east_m == pytest.approx(-8.0, abs=0.5)
    assert 200.0 < path.length_m < 1000.0


def test_from_mission_picks_position_items_and_notes_skips():
    wp = mavlink.MAV_CMD_NAV_WAYPOINT
    items = [
        MissionItem(seq=0, command=wp, x=47.0, y=8.0),
        MissionItem(seq=1, command=mavlink.MAV_CMD_NAV_TAKEOFF, x=47.001, y=8.0),
        MissionItem(seq=2, command=wp, x=47.001, y=8.0),
        MissionItem(seq=3, command=mavlink.MAV_CMD_DO_CHANGE_SPEED, frame=2, param2=3.0),
        MissionItem(seq=4, command=wp, x=0.0, y=0.0),
        MissionItem(seq=5, command=wp, frame=mavlink.MAV_FRAME_LOCAL_NED, x=10.0, y=20.0),
        MissionItem(seq=6, command=mavlink.MAV_CMD_NAV_LOITER_UNLIM, frame=mavlink.MAV_FRAME_LOCAL_ENU, x=30.0, y=40.0),
        MissionItem(seq=7, command=wp, frame=mavlink.MAV_FRAME_BODY_FRD, x=1.0, y=1.0),
    ]
    path = WaypointPath.from_mission(items)
    assert [w.sources for w in path.waypoints] == [(2,), (5,), (6,)]
    assert path.waypoints[0].north_m == pytest.approx(111.2, abs=0.5)
    assert (path.waypoints[1].north_m, path.waypoints[1].east_m) == (10.0, 20.0)
    assert (path.waypoints[2].north_m, path.waypoints[2].east_m) == (40.0, 30.0)
    assert any("item 4" in n and "(0, 0)" in n for n in path.notes)
    assert any("item 7" in n and "frame" in n for n in path.notes)
    assert [path.index_for_seq(seq) for seq in (1, 2, 3, 4, 5, 6)] == [0, 0, 1, 1, 1, 2]
    with pytest.raises(ValueError, match="no waypoint at or after mission item 7 .the last is item 6."):
        path.index_for_seq(7)
    with_home = WaypointPath.from_mission(items, include_home=True)
    assert with_home.waypoints[0].sources == (0,)


@pytest.mark.parametrize(
    "items,message",
    [
        ([MissionItem(seq=0, command=16, x=47, y=8), MissionItem(seq=1, command=178, frame=2)], "no WAYPOINT"),
        ([], "no WAYPOINT"),
        ([MissionItem(seq=1, command=16, x=47, y=float("nan"))], "mission item 1 .NAV_WAYPOINT.: position"),
        ([MissionItem(seq=1, command=16, x=47, y=8), MissionItem(seq=2, command=16, x=100, y=8)], "item 2: latitude"),
    ],
)
def test_from_mission_rejects_unusable_missions(items, message):
    with pytest.raises(ValueError, match=message):
        WaypointPath.from_mission(items)


# --- segment switching -----------------------------------------------------------------------------------------


def _sail(tracker: PathTracker, n: float, e: float, psi: float, *, speed=1.5, dt=0.2, max_steps=20000):
    """Pure-pursuit boat (turn-rate limited) following the tracker; returns the events and max |e|."""
    events: list[WaypointReached] = []
    max_e = 0.0
    for _ in range(max_steps):
        step = tracker.update(n, e, psi)
        events.extend(step.events)
        if step.finished:
            return events, max_e, (n, e)
        max_e = max(max_e, abs(step.error.cross_track_m))
        lookahead = 5.0
        aim = step.error.tangent_rad - math.atan2(step.error.cross_track_m, lookahead)
        turn = max(-0.5 * dt, min(0.5 * dt, (aim - psi + math.pi) % (2 * math.pi) - math.pi))
        psi = psi + turn
        n, e = n + speed * dt * math.cos(psi), e + speed * dt * math.sin(psi)
    raise AssertionError("the boat did not finish the path")


def test_tracker_visits_every_waypoint_in_order():
    path = WaypointPath.from_ne([(0, 0), (50, 0), (50, 50), (0, 50), (0, 0)], sources=[10, 11, 12, 13, 14])
    tracker = PathTracker(path, acceptance_radius_m=2.0, start_index=1)
    assert tracker.target_index == 1
    events, max_e, end = _sail(tracker, 0.0, 0.0, 0.0)
    assert [ev.index for ev in events] == [1, 2, 3, 4]
    assert [ev.sources for ev in events] == [(11,), (12,), (13,), (14,)]
    assert tracker.finished and math.hypot(*end) <= 3.0
    assert max_e < 6.0  # the corners cut by pure pursuit, nothing worse


waypoint_lists = st.lists(st.tuples(st.floats(-150, 150), st.floats(-150, 150)), min_size=1, max_size=7)


@settings(max_examples=25, deadline=None)
@given(waypoint_lists, st.floats(0.5, 5.0), st.floats(-math.pi, math.pi))
def test_any_path_is_completed_waypoint_by_waypoint(points, radius, heading):
    """Whatever the polyline (sharp reversals, short legs, repeats), a boat sailing it reaches every waypoint once,
    in order, and ends near the last one: the passing-the-end rule cannot be starved."""
    path = WaypointPath.from_ne(points, merge_distance_m=1.0)
    tracker = PathTracker(path, acceptance_radius_m=radius)
    events, _, end = _sail(tracker, 0.0, 0.0, heading, speed=2.0, dt=0.25, max_steps=20000)
    assert [ev.index for ev in events] == list(range(len(path)))
    last = path.waypoints[-1]
    assert math.hypot(end[0] - last.north_m, end[1] - last.east_m) <= radius + 2.0 * 0.25 + 1e-9 or (
        events[-1].reason is SwitchReason.PASSED_END
    )


def test_passing_the_end_switches_without_entering_the_radius():
    path = WaypointPath.from_ne([(0, 0), (10, 0), (10, 10)])
    tracker = PathTracker(path, acceptance_radius_m=1.0, start_index=1)
    assert tracker.update(5.0, 4.0, 0.0).events == ()
    step = tracker.update(10.5, 4.0, 0.0)  # 4 m off the end, but past its perpendicular
    assert [(ev.index, ev.reason) for ev in step.events] == [(1, SwitchReason.PASSED_END)]
    assert step.target_index == 2
    assert step.error.tangent_rad == pytest.approx(math.pi / 2)
    assert step.error.cross_track_m == pytest.approx(-0.5)  # north of an eastbound leg is its left side


def test_several_waypoints_reached_in_one_step():
    path = WaypointPath.from_ne([(0, 0), (1, 0), (2, 0), (3, 0), (50, 0)])
    tracker = PathTracker(path, acceptance_radius_m=0.5, start_index=1)
    step = tracker.update(3.2, 0.0, 0.0)
    assert [ev.index for ev in step.events] == [1, 2, 3]
    assert step.target_index == 4 and not step.finished


def test_single_waypoint_is_go_to_point_then_station_keeping():
    path = WaypointPath.from_ne([(30.0, 40.0)])
    tracker = PathTracker(path, acceptance_radius_m=1.0)
    assert tracker.active_segment is None  # the leg starts wherever the boat is at the first update
    first = tracker.update(0.0, 0.0, 0.0)
    assert (tracker.active_segment.start_n, tracker.active_segment.start_e) == (0.0, 0.0)
    assert first.error.distance_to_end_m == pytest.approx(50.0)
    assert first.error.cross_track_m == pytest.approx(0.0)
    assert first.error.tangent_rad == pytest.approx(math.atan2(40.0, 30.0))
    events, _, end = _sail(tracker, 0.0, 0.0, 0.0)
    assert [ev.index for ev in events] == [0] and tracker.finished
    hold = tracker.update(31.0, 40.0, 0.0)  # drifted 1 m past the point: errors to the last leg continue
    assert hold.finished and hold.events == ()
    assert hold.error.remaining_m == pytest.approx(-0.6)


def test_starting_on_the_single_waypoint_finishes_at_once():
    tracker = PathTracker(WaypointPath.from_ne([(1.0, 1.0)]), acceptance_radius_m=0.0)
    step = tracker.update(1.0, 1.0, 0.3)
    assert step.finished and [ev.reason for ev in step.events] == [SwitchReason.ACCEPTANCE_RADIUS]


def test_set_target_from_a_position_and_bounds():
    path = WaypointPath.from_ne([(0, 0), (100, 0), (100, 100)])
    tracker = PathTracker(path, start_index=1)
    tracker.set_target(2, north_m=0.0, east_m=0.0)  # MISSION_SET_CURRENT: straight from here to waypoint 2
    err = tracker.errors(0.0, 0.0, 0.0)
    assert err.tangent_rad == pytest.approx(math.pi / 4)
    with pytest.raises(ValueError, match="waypoint index 3 is outside the path's 0..2"):
        tracker.set_target(3)
    with pytest.raises(ValueError, match="vessel state must be finite: north nan m"):
        tracker.update(math.nan, 0.0, 0.0)
    with pytest.raises(ValueError, match="heading inf rad"):
        tracker.update(0.0, 0.0, math.inf)
    with pytest.raises(ValueError, match="acceptance_radius_m"):
        PathTracker(path, acceptance_radius_m=-1.0)


@pytest.mark.parametrize("name", sorted(p.name for p in FIXTURES.iterdir() if p.suffix != ".md"))
def test_real_mission_files_are_followed_to_the_end(name):
    """Every shared mission file (other ground stations wrote them) becomes a path a boat can sail to the end."""
    from gcs.mission_files import load_mission  # the real parser; this is an integration test of both

    plan = load_mission(FIXTURES / name)
    path = WaypointPath.from_mission(plan.items)
    seqs = [s for w in path.waypoints for s in w.sources]
    assert seqs == sorted(seqs) and 0 not in seqs
    tracker = PathTracker(path, acceptance_radius_m=3.0)
    events, _, end = _sail(tracker, 0.0, 0.0, 0.0, speed=5.0, dt=0.5, max_steps=20000)
    assert [ev.index for ev in events] == list(range(len(path)))
    last = path.waypoints[-1]
    assert math.hypot(end[0] - last.north_m, end[1] - last.east_m) <= 3.0


# --- turn anticipation (wheel-over point) ----------------------------------------------------------------------


def _reference_events(path: WaypointPath, radius: float, positions) -> list[tuple[int, int, SwitchReason]]:
    """The switching rule as it was before turn anticipation (radius, or past the end's perpendicular), written
    out independently as an oracle: (sample number, waypoint index, reason) for a tracker started at index 1."""
    target, events = 1, []
    for k, (n, e) in enumerate(positions):
        while target < len(path):
            segment = path.segments[target - 1]
            err = segment_errors(segment, n, e, 0.0)
            if err.distance_to_end_m <= radius or segment.is_degenerate:
                reason = SwitchReason.ACCEPTANCE_RADIUS
            elif err.remaining_m <= 0.0:
                reason = SwitchReason.PASSED_END
            else:
                break
            events.append((k, target, reason))
            target += 1
    return events


def _tracker_events(tracker: PathTracker, positions) -> list[tuple[int, int, SwitchReason]]:
    return [(k, ev.index, ev.reason) for k, (n, e) in enumerate(positions) for ev in tracker.update(n, e, 0.0).events]


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-100, 100), st.floats(-100, 100)), min_size=2, max_size=6),
    st.floats(0.0, 5.0),
    st.lists(st.tuples(st.floats(-120, 120), st.floats(-120, 120)), min_size=1, max_size=40),
)
def test_zero_turn_radius_switches_exactly_as_without_anticipation(points, radius, positions):
    path = WaypointPath.from_ne(points)
    if len(path) < 2:
        return  # all points merged: no leg to start on
    expected = _reference_events(path, radius, positions)
    assert _tracker_events(PathTracker(path, radius, start_index=1, turn_radius_m=0.0), positions) == expected
    assert _tracker_events(PathTracker(path, radius, start_index=1), positions) == expected  # the default


def _switch_remaining(tracker: PathTracker, heading_rad: float = 0.0, step_m: float = 0.01) -> tuple[float, object]:
    """Move north along the x-axis leg in small steps; return the distance to go on it at the first switch."""
    for k in range(20000):
        north = k * step_m
        step = tracker.update(north, 0.0, heading_rad)
        if step.events:
            return tracker.path.segments[0].length_m - north, step
    raise AssertionError("no switch")


@pytest.mark.parametrize("turn_deg", [90.0, 30.0, -30.0, -90.0])
def test_switch_happens_at_the_wheel_over_distance(turn_deg):
    chi = math.radians(turn_deg)
    corner = (100.0, 0.0)
    path = WaypointPath.from_ne([(0.0, 0.0), corner, (100.0 + 100.0 * math.cos(chi), 100.0 * math.sin(chi))])
    tracker = PathTracker(path, acceptance_radius_m=0.5, start_index=1, turn_radius_m=10.0)
    remaining, step = _switch_remaining(tracker)
    expected = 10.0 * math.tan(abs(chi) / 2.0)  # 10 m for 90 deg, 2.68 m for 30 deg
    assert remaining == pytest.approx(expected, abs=0.011)
    assert [(ev.index, ev.reason) for ev in step.events] == [(1, SwitchReason.WHEEL_OVER)]
    assert step.target_index == 2 and not step.finished
    assert step.error.tangent_rad == pytest.approx(chi)  # the errors are to the next leg already
    # the same corner without anticipation switches only at the acceptance radius
    plain = PathTracker(path, acceptance_radius_m=0.5, start_index=1)
    remaining, step = _switch_remaining(plain)
    assert remaining == pytest.approx(0.5, abs=0.011) and step.events[0].reason is SwitchReason.ACCEPTANCE_RADIUS


def test_wheel_over_distance_is_capped_at_half_the_shorter_leg():
    def seg(n0, e0, n1, e1):
        return Segment.between(n0, e0, n1, e1)

    north = seg(0.0, 0.0, 100.0, 0.0)
    assert wheel_over_distance(10.0, north, seg(100.0, 0.0, 100.0, 100.0)) == pytest.approx(10.0)
    assert wheel_over_distance(10.0, north, seg(100.0, 0.0, 100.0, 8.0)) == pytest.approx(4.0)  # short next leg
    assert wheel_over_distance(10.0, seg(94.0, 0.0, 100.0, 0.0), seg(100.0, 0.0, 100.0, 50.0)) == pytest.approx(3.0)
    assert wheel_over_distance(10.0, north, seg(100.0, 0.0, 0.0, 0.0)) == pytest.approx(50.0)  # reversal: the cap
    assert wheel_over_distance(10.0, north, seg(100.0, 0.0, 200.0, 0.0)) == pytest.approx(0.0)  # straight on
    assert wheel_over_distance(10.0, north, seg(100.0, 0.0, 100.0, 0.0)) == 0.0  # no next tangent
    assert wheel_over_distance(0.0, north, seg(100.0, 0.0, 100.0, 100.0)) == 0.0
    # the tracker applies the cap too: a 90 deg corner onto an 8 m leg turns 4 m early, not 10 m
    path = WaypointPath.from_ne([(0.0, 0.0), (100.0, 0.0), (100.0, 8.0), (0.0, 8.0)])
    remaining, step = _switch_remaining(PathTracker(path, acceptance_radius_m=0.5, start_index=1, turn_radius_m=10.0))
    assert remaining == pytest.approx(4.0, abs=0.011) and step.events[0].reason is SwitchReason.WHEEL_OVER


def test_no_wheel_over_at_the_last_waypoint():
    path = WaypointPath.from_ne([(-100.0, 0.0), (0.0, 0.0), (100.0, 0.0)])  # straight, then the end
    tracker = PathTracker(path, acceptance_radius_m=1.0, start_index=2, turn_radius_m=50.0)
    remaining, step = _switch_remaining(tracker)
    assert remaining == pytest.approx(1.0, abs=0.011)
    assert [(ev.index, ev.reason) for ev in step.events] == [(2, SwitchReason.ACCEPTANCE_RADIUS)] and step.finished
    # a 90 deg path: the corner is anticipated, the final waypoint is not
    square = WaypointPath.from_ne([(0.0, 0.0), (50.0, 0.0), (50.0, 50.0)])
    tracker = PathTracker(square, acceptance_radius_m=0.5, start_index=1, turn_radius_m=10.0)
    legs = [(0.01 * k, 0.0) for k in range(4501)] + [(50.0, 0.01 * k) for k in range(5001)]  # up leg 1, along leg 2
    events = []
    for n, e in legs:
        events += [(ev.index, ev.reason, round(n, 1), round(e, 1)) for ev in tracker.update(n, e, 0.0).events]
    assert events == [(1, SwitchReason.WHEEL_OVER, 40.0, 0.0), (2, SwitchReason.ACCEPTANCE_RADIUS, 50.0, 49.5)]
    assert tracker.finished


@pytest.mark.parametrize("value", [-1.0, -1e-9, math.nan, math.inf, -math.inf])
def test_bad_turn_radius_is_refused(value):
    path = WaypointPath.from_ne([(0.0, 0.0), (10.0, 0.0), (10.0, 10.0)])
    with pytest.raises(ValueError, match=r"turn_radius_m must be a finite distance >= 0 .* got " + str(value)):
        PathTracker(path, turn_radius_m=value)
