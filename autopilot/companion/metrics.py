"""Path-following quality of a flown track against its path (pure): cross-track error on straight legs after
settling and at corners, the same way for every controller (the companion's MPC, the flight controller's AUTO
follower), from positions alone.

Each position is assigned to the leg it is nearest to (perpendicular distance, within the leg's extent). A sample
counts as *straight leg* when it is more than ``settle_m`` past the leg's start and more than ``corner_m`` before
its end, and as *corner* when it is within ``corner_m`` of a waypoint where the course changes by more than 20
degrees. The first and last legs' free ends count too (the approach from the boat's start is its own leg only if
it is part of the path).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from autopilot.path import WaypointPath
from usvcore.angles import wrap_pi
from usvcore.segment import Segment, segment_errors

CORNER_MIN_TURN_RAD = math.radians(20.0)


@dataclass(frozen=True)
class TrackErrors:
    """RMS and max |cross-track error| (m) on straight legs and at corners, with the sample counts; ``leg_rms_m``: the
    straight-leg RMS of each leg of the path (its non-degenerate segments in order; nan for a leg without a sample)."""

    straight_rms_m: float
    straight_max_m: float
    straight_samples: int
    corner_rms_m: float
    corner_max_m: float
    corner_samples: int
    leg_rms_m: tuple[float, ...] = ()


def _stats(values: list[float]) -> tuple[float, float]:
    if not values:
        return math.nan, math.nan
    return math.sqrt(sum(v * v for v in values) / len(values)), max(values)


def track_errors(path: WaypointPath, positions: Iterable[Sequence[float]], *, settle_m: float = 25.0,
                 corner_m: float = 10.0) -> TrackErrors:  # fmt: skip
    """Errors of ``positions`` ((north, east) pairs in the path's frame) against the legs of ``path``."""
    segments = [s for s in path.segments if not s.is_degenerate]
    if not segments:
        raise ValueError("the path has no leg to measure against")
    corners = []
    for a, b in zip(segments, segments[1:], strict=False):
        if abs(wrap_pi(b.tangent_rad - a.tangent_rad)) > CORNER_MIN_TURN_RAD:
            corners.append((a.end_n, a.end_e))
    straight: list[float] = []
    corner: list[float] = []
    per_leg: dict[int, list[float]] = {id(seg): [] for seg in segments}
    for position in positions:
        north, east = float(position[0]), float(position[1])
        best: tuple[float, Segment, float] | None = None
        for seg in segments:
            err = segment_errors(seg, north, east, 0.0)
            if -corner_m <= err.along_track_m <= seg.length_m + corner_m:
                distance = abs(err.cross_track_m)
                if best is None or distance < best[0]:
                    best = (distance, seg, err.along_track_m)
        if best is None:
            continue
        distance, seg, along = best
        if any(math.hypot(north - cn, east - ce) <= corner_m for cn, ce in corners):
            corner.append(distance)
        elif settle_m <= along <= seg.length_m - corner_m:
            straight.append(distance)
            per_leg[id(seg)].append(distance)
    s_rms, s_max = _stats(straight)
    c_rms, c_max = _stats(corner)
    legs = tuple(_stats(per_leg[id(seg)])[0] for seg in segments)
    return TrackErrors(s_rms, s_max, len(straight), c_rms, c_max, len(corner), legs)
