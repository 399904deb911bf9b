"""The fillet a boat turns on at a corner of its path: one implementation for the follower and the planner.

A boat cannot turn on a point: with turn anticipation it leaves the leg at the wheel-over point, a distance
d = R tan(|course change| / 2) before the corner, and joins the next leg d after it, on the circle tangent to both
legs there. d is capped at half the shorter leg (tan grows without bound towards a reversal, and the turn must not
begin before the leg's middle): then the circle is tighter than R, R' = d / tan(|course change| / 2).

The companion's reference (``autopilot.reference.fillet``) and the survey planner (``gcs.survey``) both turn on this
circle, so a planned turn is the turn flown. Pure planar geometry in any right-handed or left-handed (x, y) frame:
angles are ``atan2(dy, dx)``, ``turn`` +1 turns from x towards y (starboard in the companion's North-East frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: legs shorter than this have no direction to turn from or onto (usvcore.segment.MIN_SEGMENT_LENGTH_M)
MIN_LEG_M = 1e-6
#: course changes within this of 0 or of a full reversal give no fillet (no circle is tangent to both legs)
MIN_CHANGE_RAD = 1e-6


@dataclass(frozen=True)
class Fillet:
    """The circle turned on at one corner: centre (x, y), radius, side ``turn`` (+1 / -1), ``start_tangent_rad``
    (the in-leg's direction) and ``sweep_rad`` (> 0, the course change)."""

    center_x: float
    center_y: float
    radius_m: float
    turn: float
    start_tangent_rad: float
    sweep_rad: float

    @property
    def wheel_over_m(self) -> float:
        """How far before (and after) the corner the circle leaves (joins) the legs."""
        return self.radius_m * math.tan(0.5 * self.sweep_rad)


def wheel_over_distance(radius_m: float, tangent_in_rad: float, tangent_out_rad: float, length_in_m: float,
                        length_out_m: float) -> float:  # fmt: skip
    """d = R tan(|course change| / 2) capped at half the shorter leg; 0 for R <= 0 or a leg shorter than
    ``MIN_LEG_M`` (no tangent to turn onto)."""
    if radius_m <= 0.0 or length_in_m < MIN_LEG_M or length_out_m < MIN_LEG_M:
        return 0.0
    change = abs(math.remainder(tangent_out_rad - tangent_in_rad, 2.0 * math.pi))
    cap = 0.5 * min(length_in_m, length_out_m)
    # at a reversal (change = pi) tan overflows to a huge number: the cap applies
    return min(radius_m * math.tan(0.5 * min(change, math.pi - 1e-9)), cap)


def fillet_at(corner_x: float, corner_y: float, tangent_in_rad: float, tangent_out_rad: float, length_in_m: float,
              length_out_m: float, radius_m: float) -> Fillet | None:  # fmt: skip
    """The fillet at ``corner`` between a leg of direction ``tangent_in_rad`` and length ``length_in_m`` and the
    next one; None without a course change (or at a reversal), without a radius or with a degenerate leg."""
    d = wheel_over_distance(radius_m, tangent_in_rad, tangent_out_rad, length_in_m, length_out_m)
    change = math.remainder(tangent_out_rad - tangent_in_rad, 2.0 * math.pi)
    if d <= 0.0 or abs(change) < MIN_CHANGE_RAD or abs(change) > math.pi - MIN_CHANGE_RAD:
        return None
    turn = 1.0 if change > 0.0 else -1.0
    radius = d / math.tan(0.5 * abs(change))
    cos_t, sin_t = math.cos(tangent_in_rad), math.sin(tangent_in_rad)
    start_x, start_y = corner_x - d * cos_t, corner_y - d * sin_t
    # the centre lies R' to the side of the turn: (-sin, cos) of the in-leg's direction for turn = +1
    return Fillet(start_x - turn * radius * sin_t, start_y + turn * radius * cos_t, radius, turn, tangent_in_rad,
                  abs(change))  # fmt: skip


def corner_fillet(p0: tuple[float, float], p1: tuple[float, float], p2: tuple[float, float],
                  radius_m: float) -> Fillet | None:  # fmt: skip
    """The fillet at corner ``p1`` of the legs p0-p1-p2 (see ``fillet_at``)."""
    (x0, y0), (x1, y1), (x2, y2) = p0, p1, p2
    return fillet_at(x1, y1, math.atan2(y1 - y0, x1 - x0), math.atan2(y2 - y1, x2 - x1), math.hypot(x1 - x0, y1 - y0),
                     math.hypot(x2 - x1, y2 - y1), radius_m)  # fmt: skip
