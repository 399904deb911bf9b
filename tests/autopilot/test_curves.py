"""Curved paths segmented into straight pieces (eq. 1 -> 2) with a bounded chord error."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.curves import (
    arc_pieces,
    fillet_corners,
    fillet_path,
    point_on_circle,
    sample_arc,
    sample_circle,
    sample_curve,
)
from autopilot.path import PathTracker, WaypointPath
from usvcore.segment import segment_errors


def _distance_to_polyline(p, points):
    a, b = np.asarray(points[:-1], dtype=float), np.asarray(points[1:], dtype=float)
    d = b - a
    length2 = np.einsum("ij,ij->i", d, d)
    s = np.clip(np.einsum("ij,ij->i", np.asarray(p) - a, d) / np.where(length2 == 0, 1.0, length2), 0.0, 1.0)
    return float(np.min(np.hypot(*(np.asarray(p) - a - s[:, None] * d).T)))


radius = st.floats(0.5, 2000.0)
tolerance = st.floats(0.001, 5.0)
sweep = st.floats(-4 * math.pi, 4 * math.pi).filter(lambda s: abs(s) > 1e-3)


@settings(max_examples=60, deadline=None)
@given(radius, st.floats(-math.pi, math.pi), sweep, tolerance, st.floats(-1e3, 1e3), st.floats(-1e3, 1e3))
def test_arc_chord_error_is_bounded(r, start, sw, tol, cn, ce):
    points = sample_arc((cn, ce), r, start, sw, tol)
    assert len(points) == arc_pieces(r, sw, tol) + 1
    assert points[0] == pytest.approx(point_on_circle((cn, ce), r, start), abs=1e-9 * (r + 1e3))
    assert points[-1] == pytest.approx(point_on_circle((cn, ce), r, start + sw), abs=1e-9 * (r + 1e3))
    for k in range(41):  # the true arc stays within the tolerance of the polyline
        p = point_on_circle((cn, ce), r, start + sw * k / 40)
        assert _distance_to_polyline(p, points) <= tol + 1e-6 * r


@given(radius, sweep, tolerance)
def test_arc_pieces_is_the_fewest(r, sw, tol):
    """One piece fewer would break the bound (unless a single piece or the half-circle rule applies)."""
    n = arc_pieces(r, sw, tol)
    if n > 1 and tol < r:
        sagitta = r * (1 - math.cos(abs(sw) / (n - 1) / 2))
        assert sagitta > tol * (1 - 1e-9)


def test_circle_is_closed_and_clockwise():
    loop = sample_circle((0.0, 0.0), 20.0, max_chord_error_m=0.05)
    assert loop[0] == loop[-1]
    path = WaypointPath.from_ne(loop)
    tangents = [s.tangent_rad for s in path.segments]
    turns = [math.remainder(b - a, 2 * math.pi) for a, b in zip(tangents, tangents[1:], strict=False)]
    assert all(t > 0 for t in turns)  # clockwise: every leg turns to starboard
    assert path.length_m == pytest.approx(2 * math.pi * 20.0, rel=1e-3)


@settings(max_examples=30, deadline=None)
@given(st.floats(5.0, 300.0), st.floats(1.0, 100.0), st.floats(0.01, 5.0))
def test_adaptive_curve_bounds_the_chord_error_of_an_ellipse(a, b, tol):
    def ellipse(t):
        return a * math.cos(t), b * math.sin(t)

    points = sample_curve(ellipse, 0.0, 2 * math.pi, tol)
    assert points[0] == pytest.approx(ellipse(0.0)) and points[-1] == pytest.approx(ellipse(2 * math.pi))
    for k in range(400):
        assert _distance_to_polyline(ellipse(2 * math.pi * k / 400), points) <= tol * 1.001


def test_adaptive_curve_uses_few_points_on_a_straight_line_and_refuses_bad_curves():
    assert len(sample_curve(lambda t: (t, 2 * t), 0.0, 100.0, 0.01)) == 5  # min_pieces + 1
    with pytest.raises(ValueError, match=r"curve\(0.5\) = \(nan, 0.0\) is not a finite point"):
        sample_curve(lambda t: (math.nan if t == 0.5 else t, 0.0), 0.0, 1.0, 0.1, min_pieces=2)
    with pytest.raises(ValueError, match="after 3 halvings"):
        sample_curve(lambda t: (t, math.sin(1e4 * t)), 0.0, 1.0, 1e-3, max_depth=3)
    with pytest.raises(ValueError, match="max_chord_error_m must be a positive distance"):
        sample_arc((0, 0), 1.0, 0.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="radius_m must be a positive distance"):
        sample_arc((0, 0), -1.0, 0.0, 1.0, 0.1)


def test_fillet_rounds_a_right_angle_with_tangent_arcs():
    points = fillet_corners([(0.0, 0.0), (100.0, 0.0), (100.0, 100.0)], radius_m=10.0, max_chord_error_m=0.01)
    assert points[0] == (0.0, 0.0) and points[-1] == (100.0, 100.0)
    assert points[1] == pytest.approx((90.0, 0.0))  # tangent point 10 m before the corner (tan 45 deg = 1)
    assert points[-2] == pytest.approx((100.0, 10.0))
    for p in points[1:-1]:  # every arc point is 10 m from the centre (90, 10)
        assert math.hypot(p[0] - 90.0, p[1] - 10.0) == pytest.approx(10.0)
    path = WaypointPath.from_ne(points)
    tangents = [s.tangent_rad for s in path.segments]
    assert tangents[0] == pytest.approx(0.0) and tangents[-1] == pytest.approx(math.pi / 2)
    jumps = [abs(math.remainder(b - a, 2 * math.pi)) for a, b in zip(tangents, tangents[1:], strict=False)]
    assert max(jumps) < math.radians(10)  # no sharp corner left


def test_fillet_shrinks_to_fit_short_legs_and_keeps_straight_and_reversing_points():
    tight = fillet_corners([(0.0, 0.0), (4.0, 0.0), (4.0, -4.0)], radius_m=50.0)
    assert tight[1] == pytest.approx((2.0, 0.0))  # half of the 4 m leg
    assert fillet_corners([(0, 0), (5, 0), (10, 0)], 3.0) == [(0, 0), (5, 0), (10, 0)]
    assert fillet_corners([(0, 0), (5, 0), (0, 0)], 3.0) == [(0, 0), (5, 0), (0, 0)]


def test_tracking_a_segmented_arc_keeps_the_true_radius():
    """A tracker on the polyline of a 30 m arc: the cross-track error to the polyline equals the distance to the
    true arc within the chord error."""
    tol = 0.05
    points = sample_arc((0.0, 30.0), 30.0, -math.pi / 2, math.pi, tol)  # (0, 0) clockwise via (30, 30) to (0, 60)
    path = WaypointPath.from_ne(points)
    tracker = PathTracker(path, acceptance_radius_m=0.0, start_index=1)
    for k in range(1, 200):
        bearing = -math.pi / 2 + math.pi * k / 200  # walk along the true arc, 1 m outside it
        n, e = point_on_circle((0.0, 30.0), 31.0, bearing)
        step = tracker.update(n, e, bearing + math.pi / 2)
        assert step.error.cross_track_m == pytest.approx(-1.0, abs=tol + 1e-6)  # outside a right turn = left
        assert abs(step.error.heading_error_rad) < math.pi / len(points) + 1e-9
    assert segment_errors(path.segments[0], 0.0, 0.0, 0.0).along_track_m == pytest.approx(0.0)


def test_filleted_mission_path_keeps_its_items_and_cuts_the_corner_error():
    """A square mission with rounded corners: every mission item is still reported reached, in order, and a boat
    that can turn on a 10 m circle keeps much closer to the path than on the sharp corners."""
    square = WaypointPath.from_ne([(0, 0), (60, 0), (60, 60), (0, 60), (0, 0)], sources=[1, 2, 3, 4, 5])
    rounded = fillet_path(square, radius_m=10.0, max_chord_error_m=0.05)
    assert rounded.notes[-1] == "corners rounded with radius 10 m (chord error <= 0.05 m)"
    assert [w.sources for w in rounded.waypoints if w.sources] == [(1,), (2,), (3,), (4,), (5,)]
    assert rounded.length_m == pytest.approx(4 * 60 - 3 * (20 - 10 * math.pi / 2), rel=1e-3)

    def sail(path):
        tracker = PathTracker(path, acceptance_radius_m=0.5, start_index=1)
        n, e, psi, dt, worst, reached = 0.0, 0.0, 0.0, 0.1, 0.0, []
        for _ in range(5000):
            step = tracker.update(n, e, psi)
            reached += [s for ev in step.events for s in ev.sources]
            if step.finished:
                return worst, reached
            worst = max(worst, abs(step.error.cross_track_m))
            aim = step.error.tangent_rad - math.atan2(step.error.cross_track_m, 3.0)
            psi += max(-0.15 * dt, min(0.15 * dt, math.remainder(aim - psi, 2 * math.pi)))  # 10 m circle at 1.5
            n, e = n + 1.5 * dt * math.cos(psi), e + 1.5 * dt * math.sin(psi)
        raise AssertionError("did not finish")

    sharp_error, sharp_items = sail(square)
    round_error, round_items = sail(rounded)
    assert sharp_items == round_items == [2, 3, 4, 5]
    assert round_error < 1.0 and sharp_error > 4 * round_error, (round_error, sharp_error)


def test_fillet_path_merges_arcs_that_meet():
    tight = WaypointPath.from_ne([(0, 0), (10, 0), (10, 10), (0, 10)], sources=[7, 8, 9, 10])
    rounded = fillet_path(tight, radius_m=100.0)  # both arcs shrink to meet at the middle of the 10 m leg
    assert all(not s.is_degenerate for s in rounded.segments)
    assert [w.sources for w in rounded.waypoints if w.sources] == [(7,), (8,), (9,), (10,)]
    assert (
        fillet_path(WaypointPath.from_ne([(0, 0), (5, 5)]), 3.0).waypoints
        == WaypointPath.from_ne([(0, 0), (5, 5)]).waypoints
    )
