"""usvcore.segment (eq. 1-3): the Serret-Frenet errors to one straight segment, the sign convention, wrapping and a
zero-length segment; the geometry the controller and the simulated flight controller both steer by."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from usvcore.segment import Segment, segment_errors

coord = st.floats(-1e4, 1e4, allow_nan=False)
angle = st.floats(-20.0, 20.0, allow_nan=False)


def _segment(draw_pts):
    n0, e0, n1, e1 = draw_pts
    return Segment.between(n0, e0, n1, e1)


long_segment = st.tuples(coord, coord, coord, coord).filter(lambda p: math.hypot(p[2] - p[0], p[3] - p[1]) > 1.0)


def test_sign_convention_right_of_track_is_positive():
    north_line = Segment.between(0.0, 0.0, 100.0, 0.0)  # heading north
    right = segment_errors(north_line, 10.0, 5.0, 0.0)  # 5 m east = starboard side
    assert right.cross_track_m == pytest.approx(5.0)
    assert right.along_track_m == pytest.approx(10.0)
    assert right.remaining_m == pytest.approx(90.0)
    assert segment_errors(north_line, 10.0, -5.0, 0.0).cross_track_m == pytest.approx(-5.0)
    # heading 10 deg to starboard of the path: psi_bar > 0, and by e' = U sin(psi_bar) e grows
    assert segment_errors(north_line, 0.0, 0.0, math.radians(10)).heading_error_rad == pytest.approx(math.radians(10))
    west_line = Segment.between(0.0, 0.0, 0.0, -100.0)  # heading west: right of it is north
    assert west_line.tangent_rad == pytest.approx(-math.pi / 2)
    assert segment_errors(west_line, 3.0, -10.0, 0.0).cross_track_m == pytest.approx(3.0)


def test_heading_error_wraps_across_pi():
    south_line = Segment.between(0.0, 0.0, -100.0, 0.0)  # tangent pi
    err = segment_errors(south_line, -1.0, 0.0, -math.pi + 0.1)  # just left of due south... by compass: 180.x deg
    assert err.heading_error_rad == pytest.approx(0.1)
    err = segment_errors(south_line, -1.0, 0.0, math.pi - 0.1)
    assert err.heading_error_rad == pytest.approx(-0.1)


@given(long_segment, coord, coord, angle, st.floats(0.01, 2.0))
def test_cross_track_rate_is_u_sin_heading_error(pts, n, e, psi, ds):
    """Eq. 3: moving ds along the heading changes e by ds sin(psi_bar) and s by ds cos(psi_bar)."""
    seg = _segment(pts)
    before = segment_errors(seg, n, e, psi)
    after = segment_errors(seg, n + ds * math.cos(psi), e + ds * math.sin(psi), psi)
    assert after.cross_track_m - before.cross_track_m == pytest.approx(
        ds * math.sin(before.heading_error_rad), abs=1e-6
    )
    assert after.along_track_m - before.along_track_m == pytest.approx(
        ds * math.cos(before.heading_error_rad), abs=1e-6
    )


@given(long_segment, coord, coord, angle)
def test_errors_decompose_the_offset_and_stay_in_range(pts, n, e, psi):
    seg = _segment(pts)
    err = segment_errors(seg, n, e, psi)
    assert -math.pi < err.heading_error_rad <= math.pi
    assert -math.pi < err.tangent_rad <= math.pi
    offset = math.hypot(n - seg.start_n, e - seg.start_e)
    assert math.hypot(err.cross_track_m, err.along_track_m) == pytest.approx(offset, rel=1e-9, abs=1e-6)
    assert err.along_track_m + err.remaining_m == pytest.approx(seg.length_m, abs=1e-6)
    to_end = math.hypot(err.cross_track_m, err.remaining_m)
    assert err.distance_to_end_m == pytest.approx(to_end, rel=1e-9, abs=1e-6)


@given(long_segment, coord, coord, angle, st.floats(-math.pi, math.pi), coord, coord)
def test_errors_are_invariant_under_rigid_motion(pts, n, e, psi, rot, tn, te):
    c, s = math.cos(rot), math.sin(rot)

    def move(pn, pe):  # a rotation by rot (compass sense) then a translation
        return pn * c - pe * s + tn, pn * s + pe * c + te

    seg = _segment(pts)
    moved = Segment.between(*move(seg.start_n, seg.start_e), *move(seg.end_n, seg.end_e))
    a = segment_errors(seg, n, e, psi)
    b = segment_errors(moved, *move(n, e), psi + rot)
    assert b.cross_track_m == pytest.approx(a.cross_track_m, abs=1e-6)
    assert b.along_track_m == pytest.approx(a.along_track_m, abs=1e-6)
    assert math.sin(b.heading_error_rad - a.heading_error_rad) == pytest.approx(0.0, abs=1e-9)


@given(long_segment, coord, coord, angle)
def test_reversing_a_segment_flips_the_cross_track_sign(pts, n, e, psi):
    seg = _segment(pts)
    back = Segment.between(seg.end_n, seg.end_e, seg.start_n, seg.start_e)
    assert segment_errors(back, n, e, psi).cross_track_m == pytest.approx(
        -segment_errors(seg, n, e, psi).cross_track_m, abs=1e-6
    )


@given(long_segment, coord, coord, angle, st.integers(-3, 3))
def test_heading_error_ignores_whole_turns(pts, n, e, psi, turns):
    seg = _segment(pts)
    a = segment_errors(seg, n, e, psi).heading_error_rad
    b = segment_errors(seg, n, e, psi + turns * 2 * math.pi).heading_error_rad
    assert -math.pi < b <= math.pi
    assert math.sin(a - b) == pytest.approx(0.0, abs=1e-9) and math.cos(a - b) == pytest.approx(1.0)


def test_zero_length_segment_points_at_its_end():
    seg = Segment.between(5.0, 5.0, 5.0, 5.0)
    assert seg.is_degenerate
    err = segment_errors(seg, 0.0, 5.0, 0.0)  # 5 m south of the point, heading north: on course
    assert err.cross_track_m == 0.0
    assert err.heading_error_rad == pytest.approx(0.0)
    assert err.distance_to_end_m == pytest.approx(5.0)
    on_point = segment_errors(seg, 5.0, 5.0, 1.0)
    assert on_point.distance_to_end_m == 0.0 and on_point.heading_error_rad == pytest.approx(0.0)
