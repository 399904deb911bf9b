"""WGS84 <-> local North-East frame.

A local tangent plane around a reference point, using the WGS84 ellipsoid's meridional (M) and prime-vertical (N)
radii of curvature at the reference latitude. Over the few kilometres a small boat's mission spans the error is
centimetres; positions on the wire stay WGS84, the math works in North-East metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

WGS84_A = 6378137.0  # semi-major axis, m
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared


def check_lat_lon(lat_deg: float, lon_deg: float) -> None:
    """Raise ValueError naming the bad value unless lat/lon are finite and in range."""
    if not (math.isfinite(lat_deg) and -90.0 <= lat_deg <= 90.0):
        raise ValueError(f"latitude {lat_deg!r} is not a number in [-90, 90] degrees")
    if not (math.isfinite(lon_deg) and -180.0 <= lon_deg <= 180.0):
        raise ValueError(f"longitude {lon_deg!r} is not a number in [-180, 180] degrees")


@dataclass(frozen=True)
class LocalFrame:
    """North-East frame (metres) with its origin at ``(lat0_deg, lon0_deg)``."""

    lat0_deg: float
    lon0_deg: float

    def __post_init__(self) -> None:
        check_lat_lon(self.lat0_deg, self.lon0_deg)
        if abs(self.lat0_deg) > 89.0:
            raise ValueError("a local North-East frame cannot be centred within 1 degree of a pole")

    @property
    def _radii(self) -> tuple[float, float]:
        s = math.sin(math.radians(self.lat0_deg))
        w = 1.0 - WGS84_E2 * s * s
        meridional = WGS84_A * (1.0 - WGS84_E2) / w**1.5
        prime_vertical = WGS84_A / math.sqrt(w)
        return meridional, prime_vertical

    def to_ne(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """WGS84 degrees -> (north, east) metres."""
        m, n = self._radii
        dlon = (lon_deg - self.lon0_deg + 180.0) % 360.0 - 180.0  # across the antimeridian
        north = math.radians(lat_deg - self.lat0_deg) * m
        east = math.radians(dlon) * n * math.cos(math.radians(self.lat0_deg))
        return north, east

    def to_wgs84(self, north_m: float, east_m: float) -> tuple[float, float]:
        """(north, east) metres -> WGS84 (lat, lon) degrees."""
        m, n = self._radii
        lat = self.lat0_deg + math.degrees(north_m / m)
        lon = self.lon0_deg + math.degrees(east_m / (n * math.cos(math.radians(self.lat0_deg))))
        lon = (lon + 180.0) % 360.0 - 180.0
        return lat, lon
