"""usvcore.fillet: the one fillet geometry the companion's reference and the survey planner turn on."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usvcore.fillet import corner_fillet, fillet_at, wheel_over_distance


def test_a_right_angle_turns_on_a_circle_of_the_radius_tangent_to_both_legs():
    arc = corner_fillet((0.0, 0.0), (100.0, 0.0), (100.0, 100.0), 10.0)
    assert arc is not None
    assert (arc.center_x, arc.center_y, arc.radius_m, arc.turn) == pytest.approx((90.0, 10.0, 10.0, 1.0))
    assert arc.sweep_rad == pytest.approx(math.pi / 2) and arc.wheel_over_m == pytest.approx(10.0)
    mirrored = corner_fillet((0.0, 0.0), (100.0, 0.0), (100.0, -100.0), 10.0)
    assert mirrored is not None and (mirrored.center_y, mirrored.turn) == pytest.approx((-10.0, -1.0))


def test_a_short_leg_caps_the_wheel_over_and_tightens_the_circle():
    arc = corner_fillet((0.0, 0.0), (100.0, 0.0), (100.0, 8.0), 10.0)
    assert arc is not None and arc.wheel_over_m == pytest.approx(4.0) and arc.radius_m == pytest.approx(4.0)
    assert wheel_over_distance(10.0, 0.0, math.pi, 100.0, 30.0) == pytest.approx(15.0)  # a reversal: the cap


@pytest.mark.parametrize(
    ("p2", "radius"),
    [((200.0, 0.0), 10.0), ((0.0, 0.0), 10.0), ((100.0, 0.0), 10.0), ((100.0, 50.0), 0.0)],
    ids=["straight on", "reversal", "no next leg", "no radius"],
)
def test_no_fillet_without_a_turn_to_fly(p2, radius):
    assert corner_fillet((0.0, 0.0), (100.0, 0.0), p2, radius) is None


@settings(max_examples=200, deadline=None)
@given(points=st.lists(st.tuples(st.floats(-100, 100), st.floats(-100, 100)), min_size=3, max_size=3),
       radius=st.floats(0.1, 50.0))  # fmt: skip
def test_the_circle_is_tangent_to_both_legs_at_the_wheel_over_points(points, radius):
    (x0, y0), (x1, y1), (x2, y2) = points
    arc = corner_fillet(*points, radius)
    if arc is None:
        return
    assert arc.radius_m <= radius * (1 + 1e-9)
    assert arc.start_tangent_rad == pytest.approx(math.atan2(y1 - y0, x1 - x0))
    for (ax, ay), (bx, by) in (((x0, y0), (x1, y1)), ((x1, y1), (x2, y2))):  # distance centre -> each leg's line
        length = math.hypot(bx - ax, by - ay)
        distance = abs((bx - ax) * (ay - arc.center_y) - (ax - arc.center_x) * (by - ay)) / length
        assert distance == pytest.approx(arc.radius_m, rel=1e-6, abs=1e-6)
    assert fillet_at(x1, y1, arc.start_tangent_rad, math.atan2(y2 - y1, x2 - x1), math.hypot(x1 - x0, y1 - y0),
                     math.hypot(x2 - x1, y2 - y1), radius) == arc  # fmt: skip
