"""Foundations shared by every package: angles, WGS84 <-> North-East, mission items, Nomoto ZOH."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.config import HEU3
from autopilot.nomoto import NomotoModel
from usvcore.angles import wrap_pi
from usvcore.geo import LocalFrame
from usvcore.mission import MissionItem, validate_item


@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_wrap_pi_range_and_equivalence(a):
    w = wrap_pi(a)
    assert -math.pi < w <= math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)


def test_wrap_pi_array_matches_scalar():
    a = np.array([-math.pi, math.pi, 3 * math.pi, -3 * math.pi, 0.1, 7.0])
    assert np.allclose(wrap_pi(a), [wrap_pi(float(v)) for v in a])
    assert wrap_pi(-math.pi) == math.pi


@given(
    st.floats(-80, 80),
    st.floats(-180, 180),
    st.floats(-5000, 5000),
    st.floats(-5000, 5000),
)
def test_local_frame_round_trip(lat0, lon0, n, e):
    frame = LocalFrame(lat0, lon0)
    lat, lon = frame.to_wgs84(n, e)
    n2, e2 = frame.to_ne(lat, lon)
    assert abs(n2 - n) < 1e-6 and abs(e2 - e) < 1e-6


def test_local_frame_metre_scale():
    frame = LocalFrame(0.0, 0.0)
    north, _ = frame.to_ne(1.0, 0.0)
    assert north == pytest.approx(110574.0, rel=1e-4)  # one degree of latitude at the equator


@pytest.mark.parametrize("lat,lon", [(91, 0), (0, 181), (float("nan"), 0), (0, float("inf"))])
def test_local_frame_rejects_bad_reference(lat, lon):
    with pytest.raises(ValueError, match="latitude|longitude"):
        LocalFrame(lat, lon)


def test_mission_item_int_round_trip():
    item = MissionItem(seq=3, command=mavlink.MAV_CMD_NAV_WAYPOINT, x=47.3977421, y=8.5455938, z=20.0)
    back = MissionItem.from_message(item.to_int_message(1, 1))
    assert back == item
    assert MissionItem.from_message(item.to_float_message(1, 1)).x == pytest.approx(item.x)


@pytest.mark.parametrize(
    "item,result",
    [
        (MissionItem(seq=1, command=16, frame=99), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
        (MissionItem(seq=1, command=16, x=95.0), mavlink.MAV_MISSION_INVALID_PARAM5_X),
        (MissionItem(seq=1, command=16, y=float("nan")), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
        (MissionItem(seq=1, command=60001), mavlink.MAV_MISSION_UNSUPPORTED),
        (MissionItem(seq=1, command=178, frame=2, param2=5.0), mavlink.MAV_MISSION_ACCEPTED),
    ],
)
def test_validate_item(item, result):
    assert validate_item(item) == result


def test_zoh_matches_fine_euler_integration():
    model = NomotoModel(K=HEU3.K, T=HEU3.T, U=HEU3.U)
    disc = model.discretize(0.5)
    a, b, g = model.continuous()
    x = np.array([0.1, -0.3, 2.0])
    fine = x.copy()
    steps = 50000
    for _ in range(steps):
        fine = fine + (a @ fine + b[:, 0] * 0.2 + g[:, 0] * 0.05) * (0.5 / steps)
    assert np.allclose(disc.step(x, 0.2, 0.05), fine, atol=1e-5)


@pytest.mark.parametrize(
    "kwargs", [{"K": 1, "T": 0, "U": 1}, {"K": 1, "T": 1, "U": -1}, {"K": math.nan, "T": 1, "U": 1}]
)
def test_nomoto_rejects_bad_parameters(kwargs):
    with pytest.raises(ValueError):
        NomotoModel(**kwargs)


def test_int_form_refuses_non_finite_coordinates_by_name():
    item = MissionItem(seq=4, command=mavlink.MAV_CMD_DO_CHANGE_SPEED, frame=mavlink.MAV_FRAME_MISSION, x=float("nan"))
    with pytest.raises(ValueError, match="mission item 4: x is nan"):
        item.to_int_message(1, 1)
    assert item.to_float_message(1, 1).x != item.to_float_message(1, 1).x  # the float form carries NaN
