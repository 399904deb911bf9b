"""WGS84 <-> local North-East frame.

The frame is the plane tangent to the WGS84 ellipsoid at a reference point (local ENU without "up"): a point on
the ellipsoid goes to Earth-centred coordinates and is projected onto the plane's north and east axes; the way
back lifts the plane point along the reference's up direction onto the ellipsoid (a quadratic, solved in closed
form), so the round trip is exact to rounding. Against geodesic distance and azimuth from the reference (checked
with GeographicLib in tests/autopilot/test_geo.py) the azimuth is exact to 1e-5 degrees and the distance error is
0.5 mm at 5 km, 3 cm at 20 km and 4 m at 100 km, at any latitude to 85 degrees and across the antimeridian: the
projection shortens a distance d by about d^3 / (6 R^2). (The earlier flat-Earth scaling by cos(lat0) was off by
0.8 m at 5 km at 47 degrees.) Positions on the wire stay WGS84, the math works in North-East metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

WGS84_A = 6378137.0  # semi-major axis, m
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared


def check_lat_lon(lat_deg: float, lon_deg: float) -> None:
    """Raise ValueError naming the bad value unless lat/lon are finite and in range."""
    if not (math.isfinite(lat_deg) and -90.0 <= lat_deg <= 90.0):
        raise ValueError(f"latitude {lat_deg!r} is not a number in [-90, 90] degrees")
    if not (math.isfinite(lon_deg) and -180.0 <= lon_deg <= 180.0):
        raise ValueError(f"longitude {lon_deg!r} is not a number in [-180, 180] degrees")


_INV_A2 = 1.0 / WGS84_A**2  # the ellipsoid x^2/a^2 + y^2/a^2 + z^2/b^2 = 1
_INV_B2 = 1.0 / (WGS84_A**2 * (1.0 - WGS84_E2))


def _ecef(lat_deg: float, lon_deg: float) -> tuple[float, float, float]:
    """Earth-centred, Earth-fixed coordinates (m) of a point on the ellipsoid (height 0)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    s = math.sin(lat)
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * s * s)
    n_cos = n * math.cos(lat)
    return n_cos * math.cos(lon), n_cos * math.sin(lon), n * (1.0 - WGS84_E2) * s


#: the mean Earth radius (IUGG), m: turns the ECEF chord into an arc in ``distance_m``
MEAN_EARTH_RADIUS_M = 6371008.8


def distance_m(lat1_deg: float, lon1_deg: float, lat2_deg: float, lon2_deg: float) -> float:
    """Ground distance (m) between two WGS84 points at any range: the Earth-centred chord between them turned into
    an arc of the mean radius. Within 0.5 % of the geodesic everywhere (the ellipsoid's flattening), and at short
    range the chord itself; enough to tell a mission 6,000 km away from one 5 km away, not for navigation."""
    check_lat_lon(lat1_deg, lon1_deg)
    check_lat_lon(lat2_deg, lon2_deg)
    a, b = _ecef(lat1_deg, lon1_deg), _ecef(lat2_deg, lon2_deg)
    chord = math.dist(a, b)
    return 2.0 * MEAN_EARTH_RADIUS_M * math.asin(min(1.0, chord / (2.0 * MEAN_EARTH_RADIUS_M)))


@dataclass(frozen=True)
class LocalFrame:
    """North-East frame (metres), the plane tangent to the ellipsoid at ``(lat0_deg, lon0_deg)``."""

    lat0_deg: float
    lon0_deg: float
    _origin: tuple[float, float, float] = field(init=False, repr=False, compare=False)
    _axes: tuple[tuple[float, float, float], ...] = field(init=False, repr=False, compare=False)
    # to_wgs84's constants, flat (it runs at every simulated reading): the axes, the origin, 4 a of its quadratic
    _lift: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_lat_lon(self.lat0_deg, self.lon0_deg)
        if abs(self.lat0_deg) > 89.0:
            raise ValueError("a local North-East frame cannot be centred within 1 degree of a pole")
        lat, lon = math.radians(self.lat0_deg), math.radians(self.lon0_deg)
        sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
        north = (-sl * co, -sl * so, cl)
        east = (-so, co, 0.0)
        up = (cl * co, cl * so, sl)
        origin = _ecef(self.lat0_deg, self.lon0_deg)
        object.__setattr__(self, "_origin", origin)
        object.__setattr__(self, "_axes", (north, east, up))
        ux, uy, uz = up
        qa = (ux * ux + uy * uy) * _INV_A2 + uz * uz * _INV_B2
        object.__setattr__(self, "_lift", (*north, *east, *up, *origin, 4.0 * qa))

    def to_ne(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """WGS84 degrees -> (north, east) metres."""
        x, y, z = _ecef(lat_deg, lon_deg)
        ox, oy, oz = self._origin
        dx, dy, dz = x - ox, y - oy, z - oz
        (nx, ny, nz), (ex, ey, ez), _ = self._axes
        return dx * nx + dy * ny + dz * nz, dx * ex + dy * ey + dz * ez

    def to_wgs84(self, north_m: float, east_m: float) -> tuple[float, float]:
        """(north, east) metres -> WGS84 (lat, lon) degrees: the ellipsoid point below (or above) the plane point.

        Raises ValueError for a plane point so far out (thousands of km) that no ellipsoid point lies under it.
        """
        if not (math.isfinite(north_m) and math.isfinite(east_m)):
            raise ValueError(f"north/east must be finite metres, got ({north_m!r}, {east_m!r})")
        nx, ny, nz, ex, ey, ez, ux, uy, uz, ox, oy, oz, four_qa = self._lift
        qx, qy, qz = ox + north_m * nx + east_m * ex, oy + north_m * ny + east_m * ey, oz + north_m * nz + east_m * ez
        # |q + u up| on the ellipsoid: a u^2 + b u + c = 0 (a fixed by the frame), root nearest zero
        inv_a2, inv_b2 = _INV_A2, _INV_B2
        qb = 2.0 * ((qx * ux + qy * uy) * inv_a2 + qz * uz * inv_b2)
        qc = (qx * qx + qy * qy) * inv_a2 + qz * qz * inv_b2 - 1.0
        disc = qb * qb - four_qa * qc
        if disc < 0.0 or qb <= 0.0:
            raise ValueError(f"({north_m!r}, {east_m!r}) m is too far from the frame origin to map onto the Earth")
        u = -2.0 * qc / (qb + math.sqrt(disc))
        x, y, z = qx + u * ux, qy + u * uy, qz + u * uz
        lat = math.degrees(math.atan2(z, (1.0 - WGS84_E2) * math.hypot(x, y)))
        lon = math.degrees(math.atan2(y, x))
        return lat, lon
