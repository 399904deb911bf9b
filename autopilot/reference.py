"""The reference a path follower steers along: straight legs joined, at turn-anticipated corners, by circular fillets.

A waypoint path is a polyline, and eq. (2) holds with kappa = 0 on each leg. A boat cannot turn on a point: with
turn anticipation (``autopilot.path.wheel_over_distance``) it leaves the leg at the wheel-over point, a distance d
before the corner, and joins the next leg d after it. The reference through the turn is then the circle tangent to
both legs at those points (a fillet): radius R' = d / tan(|dchi| / 2) (R' = R unless d was capped at half a leg),
centre R' to the side of the turn, curvature kappa = +/- 1 / R' (+ = turning to starboard). On it the
Serret-Frenet errors of eq. (1) are

    e = turn (R' - rho),        psi_bar = psi - (beta + turn pi / 2),

with rho and beta the distance and bearing from the centre to the boat, turn = sign(dchi); e is positive right of
the reference, as on a leg. Leg, fillet and next leg meet tangentially, so e and psi_bar are continuous where the
reference passes from one piece to the next, and the MPC's prediction uses kappa through the turn (eq. 1's kappa
term, ``autopilot.mpc``) instead of discovering it when the tangent has already turned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from usvcore.angles import wrap_pi
from usvcore.fillet import fillet_at
from usvcore.frozen_init import dict_init
from usvcore.segment import PathError, Segment, segment_errors


@dict_init  # built every control step
@dataclass(frozen=True)
class ReferenceError:
    """The boat relative to one piece of the reference.

    Attributes
    ----------
    cross_track_m
        e (+ = right of the reference, eq. 1-3)
    heading_error_rad
        psi_bar (eq. 1-3)
    tangent_rad
        the reference's direction at the boat's foot point
    curvature_1_m
        kappa there (0 on a leg)
    progress_m
        distance along the piece from its start to the foot point (may be < 0 before it)
    remaining_m
        distance along the piece from the foot point to its end (may be < 0 past it)
    """

    cross_track_m: float
    heading_error_rad: float
    tangent_rad: float
    curvature_1_m: float
    progress_m: float
    remaining_m: float


@dataclass(frozen=True)
class Line:
    """A straight leg of the reference."""

    segment: Segment

    @property
    def curvature_1_m(self) -> float:
        return 0.0

    def errors(self, north_m: float, east_m: float, heading_rad: float) -> ReferenceError:
        return self.errors_from(segment_errors(self.segment, north_m, east_m, heading_rad))

    @staticmethod
    def errors_from(err: PathError) -> ReferenceError:
        """The errors to a leg from its segment's errors (the path tracker's, already computed for this position)."""
        return ReferenceError(err.cross_track_m, err.heading_error_rad, err.tangent_rad, 0.0, err.along_track_m,
                              err.remaining_m)  # fmt: skip

    def pose(self, north_m: float, east_m: float, cross_track_m: float) -> tuple[float, float]:
        """The point at ``cross_track_m`` from the leg, abeam of (north_m, east_m)."""
        seg = self.segment
        along = (north_m - seg.start_n) * seg.cos_t + (east_m - seg.start_e) * seg.sin_t
        return (seg.start_n + along * seg.cos_t - cross_track_m * seg.sin_t,
                seg.start_e + along * seg.sin_t + cross_track_m * seg.cos_t)  # fmt: skip


@dataclass(frozen=True)
class Arc:
    """A circular fillet from ``start_tangent_rad`` turning ``sweep_rad`` (> 0) to the side ``turn`` (+1 starboard,
    -1 port) around (center_n, center_e) at ``radius_m``."""

    center_n: float
    center_e: float
    radius_m: float
    turn: float
    start_tangent_rad: float
    sweep_rad: float

    @property
    def curvature_1_m(self) -> float:
        return self.turn / self.radius_m

    @property
    def length_m(self) -> float:
        return self.radius_m * self.sweep_rad

    def errors(self, north_m: float, east_m: float, heading_rad: float) -> ReferenceError:
        dn, de = north_m - self.center_n, east_m - self.center_e
        rho = math.hypot(dn, de)
        beta = math.atan2(de, dn) if rho > 0.0 else self.start_tangent_rad - self.turn * 0.5 * math.pi
        tangent = wrap_pi(beta + self.turn * 0.5 * math.pi)
        angle = self.turn * wrap_pi(tangent - self.start_tangent_rad)  # turned so far, in (-pi, pi]
        if angle < -0.5 * (2.0 * math.pi - self.sweep_rad):  # more than half the unswept circle behind: ahead
            angle += 2.0 * math.pi
        progress = self.radius_m * angle
        return ReferenceError(self.turn * (self.radius_m - rho), wrap_pi(heading_rad - tangent), tangent,
                              self.curvature_1_m, progress, self.length_m - progress)  # fmt: skip

    def pose(self, north_m: float, east_m: float, cross_track_m: float) -> tuple[float, float]:
        """The point at ``cross_track_m`` from the arc, on the ray from its centre through (north_m, east_m)."""
        dn, de = north_m - self.center_n, east_m - self.center_e
        rho = math.hypot(dn, de)
        if rho == 0.0:
            return north_m, east_m
        radius = self.radius_m - self.turn * cross_track_m
        return self.center_n + dn / rho * radius, self.center_e + de / rho * radius


Piece = Line | Arc


def fillet(active: Segment, following: Segment, turn_radius_m: float) -> Arc | None:
    """The circle tangent to ``active`` at its wheel-over point and to ``following`` as far after the corner (None
    without a course change, without anticipation or with a degenerate leg): ``usvcore.fillet``, the geometry the
    survey planner plans its turns with."""
    if active.is_degenerate or following.is_degenerate:
        return None
    arc = fillet_at(active.end_n, active.end_e, active.tangent_rad, following.tangent_rad, active.length_m,
                    following.length_m, turn_radius_m)  # fmt: skip
    if arc is None:
        return None
    return Arc(arc.center_x, arc.center_y, arc.radius_m, arc.turn, active.tangent_rad, arc.sweep_rad)


def curvature_ahead(
    distance_to_arc_m: float, arc: Arc | None, arc_remaining_m: float, speed_m_s: float, step_s: float, steps: int
) -> list[float]:
    """kappa over each of ``steps`` prediction steps of ``step_s`` at ``speed_m_s``: zero until the arc begins
    ``distance_to_arc_m`` ahead, the arc's curvature for its ``arc_remaining_m``, zero after it."""
    if arc is None or arc_remaining_m <= 0.0:
        return [0.0] * steps
    kappa = arc.curvature_1_m
    start = max(distance_to_arc_m, 0.0)
    end = distance_to_arc_m + arc_remaining_m
    out = []
    for i in range(steps):
        s = speed_m_s * step_s * (i + 0.5)  # the middle of step i
        out.append(kappa if start <= s < end else 0.0)
    return out
