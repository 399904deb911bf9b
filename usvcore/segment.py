"""Serret-Frenet errors of a vessel to one straight path segment: the geometry the controller and the simulated
flight controller both steer by (one source, so a sign or wrap error cannot hide in one of them).

The paper (eq. 1) measures the vessel's position in a Serret-Frenet frame {SF} whose origin is the closest
point of the path, with the tangent T at angle psi_SF. For the piecewise-straight paths used here the curvature
is zero per segment, so (eq. 2-3)

    e'       = U sin(psi_bar)          psi_bar = psi - psi_SF  (heading error, wrapped to (-pi, pi])
    psi_bar' = r

Sign convention, derived from e' = U sin(psi_bar). Headings are compass angles in the North-East plane
(clockwise from north), so psi_bar > 0 means the bow points to the right (starboard) of the path direction and
the boat moves to the right of the track, where e must grow. Hence **e > 0 means the vessel is right of the
track** (looking along the path), e < 0 left of it:

    e = -(n - n0) sin(psi_SF) + (east - e0) cos(psi_SF)     s = (n - n0) cos(psi_SF) + (east - e0) sin(psi_SF)

with s the along-track distance from the segment start. Check: d/dt of e with (n', east') = U (cos psi, sin psi)
is U (sin psi cos psi_SF - cos psi sin psi_SF) = U sin(psi - psi_SF).

:func:`segment_errors` is pure geometry on plain floats (no numpy: it runs every step); a zero-length segment is
allowed and steers to its end point. Paths of several segments and the switching between them are the
controller's (``autopilot.path``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from usvcore.angles import wrap_pi
from usvcore.frozen_init import dict_init

#: segments shorter than this have no usable tangent (metres)
MIN_SEGMENT_LENGTH_M = 1e-6


@dataclass(frozen=True)
class Segment:
    """A straight leg from ``(start_n, start_e)`` to ``(end_n, end_e)`` in North-East metres.

    ``tangent_rad`` is psi_SF, the path direction as a compass angle; ``length_m`` its length. A zero-length
    segment (length below :data:`MIN_SEGMENT_LENGTH_M`) is allowed: :func:`segment_errors` then steers to the
    end point (tangent = bearing to it) instead of dividing by zero.
    """

    start_n: float
    start_e: float
    end_n: float
    end_e: float
    length_m: float
    tangent_rad: float
    cos_t: float
    sin_t: float

    @classmethod
    def between(cls, start_n: float, start_e: float, end_n: float, end_e: float) -> Segment:
        dn, de = end_n - start_n, end_e - start_e
        length = math.hypot(dn, de)
        tangent = wrap_pi(math.atan2(de, dn)) if length >= MIN_SEGMENT_LENGTH_M else 0.0
        return cls(start_n, start_e, end_n, end_e, length, tangent, math.cos(tangent), math.sin(tangent))

    @property
    def is_degenerate(self) -> bool:
        return self.length_m < MIN_SEGMENT_LENGTH_M


@dict_init  # built every control step
@dataclass(frozen=True)
class PathError:
    """Where the vessel is relative to one segment (eq. 1-3). Angles in (-pi, pi], distances in metres.

    Attributes
    ----------
    cross_track_m
        e, signed; positive right of the track (see the module docstring)
    heading_error_rad
        psi_bar = psi - psi_SF, wrapped
    along_track_m
        s, distance from the segment start along its tangent (negative before the start)
    remaining_m
        length - s, along-track distance still to go (negative once past the end's perpendicular)
    distance_to_end_m
        straight-line distance to the segment's end waypoint
    tangent_rad
        psi_SF, the path direction (compass angle)
    bearing_to_end_rad
        compass bearing from the vessel to the end waypoint
    """

    cross_track_m: float
    heading_error_rad: float
    along_track_m: float
    remaining_m: float
    distance_to_end_m: float
    tangent_rad: float
    bearing_to_end_rad: float


def segment_errors(segment: Segment, north_m: float, east_m: float, heading_rad: float) -> PathError:
    """Serret-Frenet errors (eq. 1-3, kappa = 0) of a vessel at ``(north_m, east_m)`` heading ``heading_rad``.

    For a degenerate (zero-length) segment the tangent is taken as the bearing to its end point (or the
    vessel's heading when it is on the point), so the cross-track error is 0 and the heading error points at it.
    """
    to_end_n, to_end_e = segment.end_n - north_m, segment.end_e - east_m
    distance_to_end = math.hypot(to_end_n, to_end_e)
    bearing_to_end = wrap_pi(math.atan2(to_end_e, to_end_n)) if distance_to_end > 0.0 else wrap_pi(heading_rad)
    if segment.length_m < MIN_SEGMENT_LENGTH_M:
        return PathError(
            cross_track_m=0.0,
            heading_error_rad=wrap_pi(heading_rad - bearing_to_end),
            along_track_m=-distance_to_end,
            remaining_m=distance_to_end,
            distance_to_end_m=distance_to_end,
            tangent_rad=bearing_to_end,
            bearing_to_end_rad=bearing_to_end,
        )
    dn, de = north_m - segment.start_n, east_m - segment.start_e
    along = dn * segment.cos_t + de * segment.sin_t
    return PathError(
        cross_track_m=-dn * segment.sin_t + de * segment.cos_t,
        heading_error_rad=wrap_pi(heading_rad - segment.tangent_rad),
        along_track_m=along,
        remaining_m=segment.length_m - along,
        distance_to_end_m=distance_to_end,
        tangent_rad=segment.tangent_rad,
        bearing_to_end_rad=bearing_to_end,
    )
