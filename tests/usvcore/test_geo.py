"""WGS84 <-> North-East: property tests against GeographicLib's geodesics (an independent reference)."""

import math

import pytest
from geographiclib.geodesic import Geodesic
from hypothesis import given, settings
from hypothesis import strategies as st

from usvcore.geo import LocalFrame

GEOD = Geodesic.WGS84

latitude = st.floats(-85.0, 85.0)
longitude = st.floats(-180.0, 180.0)
azimuth = st.floats(-180.0, 180.0)


@settings(max_examples=200)
@given(latitude, longitude, azimuth, st.floats(0.0, 20000.0))
def test_distance_and_azimuth_match_the_geodesic(lat0, lon0, az, distance):
    """A point at geodesic distance d and azimuth az from the origin lands at range d, bearing az (3 cm at 20 km)."""
    target = GEOD.Direct(lat0, lon0, az, distance)
    north, east = LocalFrame(lat0, lon0).to_ne(target["lat2"], target["lon2"])
    assert math.hypot(north, east) == pytest.approx(
        distance, abs=1e-3 + distance**3 / (5 * 6.3e6**2)
    )  # d^3/(6 R^2) shortening
    if distance > 1.0:
        bearing_error = math.remainder(math.atan2(east, north) - math.radians(az), 2 * math.pi)
        assert abs(bearing_error) < 1e-6


@settings(max_examples=200)
@given(latitude, longitude, st.floats(-0.2, 0.2), st.floats(-0.2, 0.2))
def test_round_trip_from_wgs84(lat0, lon0, dlat, dlon):
    frame = LocalFrame(lat0, lon0)
    lat = lat0 + dlat
    lon = (lon0 + dlon + 180.0) % 360.0 - 180.0  # may cross the antimeridian
    back_lat, back_lon = frame.to_wgs84(*frame.to_ne(lat, lon))
    assert back_lat == pytest.approx(lat, abs=1e-10)
    assert math.remainder(back_lon - lon, 360.0) == pytest.approx(0.0, abs=1e-9)


@given(latitude, longitude, st.floats(1.0, 5000.0))
def test_axes_point_north_and_east(lat0, lon0, distance):
    frame = LocalFrame(lat0, lon0)
    north_point = GEOD.Direct(lat0, lon0, 0.0, distance)
    n, e = frame.to_ne(north_point["lat2"], north_point["lon2"])
    assert n > 0 and abs(e) < 1e-6 * distance
    east_point = GEOD.Direct(lat0, lon0, 90.0, distance)
    n, e = frame.to_ne(east_point["lat2"], east_point["lon2"])
    assert e > 0 and abs(n) < 1e-6 * distance


def test_antimeridian_neighbours_are_close():
    frame = LocalFrame(-17.7, 179.999)  # Fiji
    north, east = frame.to_ne(-17.7, -179.999)
    assert north == pytest.approx(east**2 * math.tan(math.radians(-17.7)) / (2 * 6.38e6), abs=1e-4)  # parallel bends
    assert east == pytest.approx(GEOD.Inverse(-17.7, 179.999, -17.7, -179.999)["s12"], abs=1e-3)
    lat, lon = frame.to_wgs84(0.0, east)
    assert lat == pytest.approx(-17.7) and lon == pytest.approx(-179.999)


def test_frames_compare_by_origin_only():
    assert LocalFrame(47.0, 8.0) == LocalFrame(47.0, 8.0)
    assert LocalFrame(47.0, 8.0) != LocalFrame(47.0, 8.1)
    assert repr(LocalFrame(47.0, 8.0)) == "LocalFrame(lat0_deg=47.0, lon0_deg=8.0)"


@pytest.mark.parametrize(
    "north,east,message",
    [(math.nan, 0.0, "north/east must be finite"), (0.0, math.inf, "north/east must be finite"),
     (2e7, 0.0, "too far from the frame origin")],
)  # fmt: skip
def test_to_wgs84_rejects_impossible_points(north, east, message):
    with pytest.raises(ValueError, match=message):
        LocalFrame(10.0, 20.0).to_wgs84(north, east)


def test_near_pole_frame_is_refused():
    with pytest.raises(ValueError, match="within 1 degree of a pole"):
        LocalFrame(89.5, 0.0)
