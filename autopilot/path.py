"""Waypoint paths and segment switching, built on the Serret-Frenet errors to one straight segment
(:mod:`usvcore.segment`: eq. 1-3, the sign convention e > 0 right of the track, shared with the simulator).

Layers:

- :func:`usvcore.segment.segment_errors` is the pure geometry of one segment;
- :class:`WaypointPath` is a validated list of North-East waypoints (from metres, WGS84 or mission items),
  with repeated waypoints merged and a note saying so;
- :class:`PathTracker` is the small state machine that owns the active target waypoint and switches to the next
  one by acceptance radius, by passing the perpendicular at the segment's end or (optionally) at the wheel-over
  point before a course change (:func:`wheel_over_distance`), reporting each switch as a
  :class:`WaypointReached` event (callers send MISSION_ITEM_REACHED / MISSION_SET_CURRENT from it).

Curved paths are polylines from :mod:`autopilot.curves` (arcs, parametric curves, rounded corners) with a bounded
chord error, so kappa = 0 holds per segment as eq. (2) assumes.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usvcore import fillet
from usvcore.frozen_init import dict_init
from usvcore.geo import LocalFrame, check_lat_lon
from usvcore.mission import GLOBAL_FRAMES, Handling, MissionItem, command_name, rover_handling
from usvcore.segment import PathError, Segment, segment_errors

#: consecutive waypoints closer than this are treated as one (metres)
DEFAULT_MERGE_DISTANCE_M = 0.01


@dataclass(frozen=True)
class Waypoint:
    """A path vertex in North-East metres. ``sources`` are the indices (or mission ``seq`` numbers) it came from:
    more than one when repeated waypoints were merged into it."""

    north_m: float
    east_m: float
    sources: tuple[int, ...]


@dataclass(frozen=True)
class WaypointPath:
    """An ordered, validated list of waypoints in a local North-East frame.

    Build it with :meth:`from_ne`, :meth:`from_wgs84` or :meth:`from_mission`; the constructors merge repeated
    consecutive waypoints (recording a note in ``notes``) and refuse an empty path or non-finite coordinates with
    a ValueError naming the waypoint. ``frame`` is the WGS84 reference when the path came from lat/lon.
    """

    waypoints: tuple[Waypoint, ...]
    notes: tuple[str, ...] = ()
    frame: LocalFrame | None = None

    def __post_init__(self) -> None:
        if not self.waypoints:
            raise ValueError("a path needs at least one waypoint, got none")

    def __len__(self) -> int:
        return len(self.waypoints)

    @cached_property
    def segments(self) -> tuple[Segment, ...]:
        """The legs between consecutive waypoints (empty for a single waypoint)."""
        w = self.waypoints
        return tuple(Segment.between(a.north_m, a.east_m, b.north_m, b.east_m) for a, b in zip(w, w[1:], strict=False))

    @cached_property
    def length_m(self) -> float:
        return sum(s.length_m for s in self.segments)

    def index_for_seq(self, seq: int) -> int:
        """Index of the waypoint a vehicle steers to when mission item ``seq`` is current (MISSION_CURRENT /
        MISSION_SET_CURRENT): the waypoint built from ``seq``, or the first one after it (for a DO item)."""
        for index, waypoint in enumerate(self.waypoints):
            if waypoint.sources[-1] >= seq:
                return index
        raise ValueError(
            f"no waypoint at or after mission item {seq} (the last is item {self.waypoints[-1].sources[-1]})"
        )

    @classmethod
    def from_ne(
        cls,
        points: Iterable[Sequence[float]],
        *,
        sources: Sequence[int] | None = None,
        merge_distance_m: float = DEFAULT_MERGE_DISTANCE_M,
        frame: LocalFrame | None = None,
        notes: Sequence[str] = (),
    ) -> WaypointPath:
        """Path through ``points`` given as (north_m, east_m) pairs.

        ``sources`` labels each point (default: its index) in notes, errors and :class:`WaypointReached` events.
        Consecutive points closer than ``merge_distance_m`` are merged into the first of them.
        """
        pts = [tuple(p) for p in points]
        labels = list(range(len(pts))) if sources is None else list(sources)
        if len(labels) != len(pts):
            raise ValueError(f"sources has {len(labels)} labels for {len(pts)} points")
        if not pts:
            raise ValueError("a path needs at least one waypoint, got none")
        if not (math.isfinite(merge_distance_m) and merge_distance_m >= 0.0):
            raise ValueError(f"merge_distance_m must be a finite distance >= 0, got {merge_distance_m!r}")
        waypoints: list[Waypoint] = []
        all_notes = list(notes)
        for label, p in zip(labels, pts, strict=True):
            if len(p) != 2:
                raise ValueError(f"waypoint {label}: expected (north_m, east_m), got {p!r}")
            north, east = float(p[0]), float(p[1])
            if not (math.isfinite(north) and math.isfinite(east)):
                raise ValueError(f"waypoint {label}: coordinates must be finite numbers, got ({north!r}, {east!r})")
            last = waypoints[-1] if waypoints else None
            if last is not None and math.hypot(north - last.north_m, east - last.east_m) <= merge_distance_m:
                waypoints[-1] = Waypoint(last.north_m, last.east_m, last.sources + (label,))
                all_notes.append(f"waypoint {label} repeats waypoint {last.sources[0]}: merged")
                continue
            waypoints.append(Waypoint(north, east, (label,)))
        return cls(tuple(waypoints), tuple(all_notes), frame)

    @classmethod
    def from_wgs84(
        cls,
        lat_lon_deg: Iterable[Sequence[float]],
        frame: LocalFrame | None = None,
        *,
        sources: Sequence[int] | None = None,
        merge_distance_m: float = DEFAULT_MERGE_DISTANCE_M,
    ) -> WaypointPath:
        """Path through (lat, lon) degree pairs, in ``frame`` (default: a frame centred on the first point)."""
        pairs = [tuple(p) for p in lat_lon_deg]
        labels = list(range(len(pairs))) if sources is None else list(sources)
        if len(labels) != len(pairs):
            raise ValueError(f"sources has {len(labels)} labels for {len(pairs)} points")
        for label, p in zip(labels, pairs, strict=True):
            if len(p) != 2:
                raise ValueError(f"waypoint {label}: expected (lat_deg, lon_deg), got {p!r}")
            try:
                check_lat_lon(float(p[0]), float(p[1]))
            except ValueError as exc:
                raise ValueError(f"waypoint {label}: {exc}") from None
        if not pairs:
            raise ValueError("a path needs at least one waypoint, got none")
        if frame is None:
            frame = LocalFrame(float(pairs[0][0]), float(pairs[0][1]))
        points = [frame.to_ne(float(lat), float(lon)) for lat, lon in pairs]
        return cls.from_ne(points, sources=labels, merge_distance_m=merge_distance_m, frame=frame)

    @classmethod
    def from_mission(
        cls,
        items: Iterable[MissionItem],
        frame: LocalFrame | None = None,
        *,
        include_home: bool = False,
        merge_distance_m: float = DEFAULT_MERGE_DISTANCE_M,
    ) -> WaypointPath:
        """Path through the positions of a mission's WAYPOINT and LOITER items (by ``rover_handling``).

        Waypoint sources are the items' ``seq``. Item seq 0 is home on ArduPilot and is not navigated to unless
        ``include_home``; a global home item still serves as the frame origin when ``frame`` is None (else the first
        positioned item does). Global items are converted to North-East, LOCAL_NED items use x = north, y = east,
        LOCAL_ENU items x = east, y = north. Items without a usable position (lat = lon = 0, which ArduPilot reads as
        "here", or another frame) are skipped with a note; so are commands that carry no path position.
        """
        items = list(items)
        notes: list[str] = []
        home = next((i for i in items if i.seq == 0 and i.is_global), None)
        nav: list[MissionItem] = []
        for item in items:
            if item.seq == 0 and not include_home:
                continue
            if rover_handling(item.command) not in (Handling.WAYPOINT, Handling.LOITER):
                continue
            if not (math.isfinite(item.x) and math.isfinite(item.y)):
                raise ValueError(f"mission item {item.seq} ({command_name(item.command)}): position is not finite "
                                 f"(x={item.x!r}, y={item.y!r})")  # fmt: skip
            if item.frame in GLOBAL_FRAMES and item.x == 0.0 and item.y == 0.0:
                notes.append(f"mission item {item.seq} ({command_name(item.command)}) has no position (0, 0): skipped")
                continue
            if item.frame not in GLOBAL_FRAMES | {mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_ENU}:
                notes.append(f"mission item {item.seq} ({command_name(item.command)}) is in frame {item.frame}, "
                             "which has no fixed position: skipped")  # fmt: skip
                continue
            nav.append(item)
        if not nav:
            raise ValueError("the mission has no WAYPOINT or LOITER item with a position: nothing to follow")
        if frame is None and any(i.frame in GLOBAL_FRAMES for i in nav):
            origin = home if home is not None else next(i for i in nav if i.frame in GLOBAL_FRAMES)
            try:
                frame = LocalFrame(origin.x, origin.y)
            except ValueError as exc:
                raise ValueError(f"mission item {origin.seq}: {exc}") from None
        points = []
        for item in nav:
            if item.frame in GLOBAL_FRAMES:
                try:
                    check_lat_lon(item.x, item.y)
                except ValueError as exc:
                    raise ValueError(f"mission item {item.seq}: {exc}") from None
                assert frame is not None  # set above whenever an item is global
                points.append(frame.to_ne(item.x, item.y))
            elif item.frame == mavlink.MAV_FRAME_LOCAL_NED:
                points.append((item.x, item.y))
            else:
                points.append((item.y, item.x))
        return cls.from_ne(points, sources=[i.seq for i in nav], merge_distance_m=merge_distance_m, frame=frame,
                           notes=notes)  # fmt: skip


class SwitchReason(enum.Enum):
    """Why the tracker moved on from a waypoint."""

    ACCEPTANCE_RADIUS = "within the acceptance radius"
    PASSED_END = "passed the perpendicular at the segment's end"
    WHEEL_OVER = "reached the wheel-over point before the course change"


def wheel_over_distance(turn_radius_m: float, active: Segment, following: Segment) -> float:
    """Along-track distance before the end of ``active`` at which to start turning onto ``following``.

    A boat that turns on a circle of radius R from one straight leg onto the next, course change
    delta_chi = psi_SF(next) - psi_SF(active), is tangent to both legs when the circle's tangent points lie
    R tan(|delta_chi| / 2) before and after the corner (the classic wheel-over distance of a fillet, the same
    geometry as :func:`autopilot.curves.corner_arc`). Switching legs there lets the controller's turn follow the
    fillet instead of starting at the corner and overshooting the new leg by about R (1 - cos delta_chi) plus the
    rudder's lag. The distance is capped at half the shorter leg (tan grows without bound towards a reversal, and
    the turn must not begin before the active leg's midpoint nor need more than half of the next one). It is 0 for
    R = 0 or when either leg is degenerate (no tangent to turn onto).
    """
    if active.is_degenerate or following.is_degenerate:
        return 0.0
    return fillet.wheel_over_distance(turn_radius_m, active.tangent_rad, following.tangent_rad, active.length_m,
                                      following.length_m)  # fmt: skip


@dataclass(frozen=True)
class WaypointReached:
    """The target waypoint ``index`` (with its ``sources``: mission seq numbers) was reached. Empty ``sources``
    mark an intermediate vertex (a curve sample from :mod:`autopilot.curves`): no mission item to report."""

    index: int
    sources: tuple[int, ...]
    reason: SwitchReason


@dict_init  # built every control step
@dataclass(frozen=True)
class TrackStep:
    """One :meth:`PathTracker.update`: errors to the active segment, its target index, switch events."""

    error: PathError
    target_index: int
    events: tuple[WaypointReached, ...]
    finished: bool


class PathTracker:
    """Follows a :class:`WaypointPath` waypoint by waypoint (ArduPilot-style), one :meth:`update` per step.

    The active segment runs from the previous waypoint to ``target_index``. The first target's segment starts at
    the vessel's position when tracking begins (go-to-point), so a single-waypoint path is "go there". Pass
    ``start_index=1`` to follow a path from its first waypoint (the paper's straight line). A target is reached
    when the vessel is within ``acceptance_radius_m`` of it or has passed the perpendicular through it (along-track
    beyond the segment's length). After the last waypoint the tracker is ``finished`` and keeps reporting errors to
    the last segment (station keeping at the end point).

    Turn anticipation: with ``turn_radius_m`` R > 0 (about the boat's turning circle at the rudder the controller
    uses in a turn, U / (K delta) for a Nomoto model), an intermediate target is also reached when the along-track
    distance still to go falls to the wheel-over distance R tan(|delta_chi| / 2) of the course change delta_chi onto
    the next leg, capped at half the shorter leg (:func:`wheel_over_distance`), reported with
    :attr:`SwitchReason.WHEEL_OVER`. Without it a boat turns only at the corner and overshoots the next leg by about
    its turning radius. The last waypoint has no next leg and is still reached by radius or by passing it.
    ``turn_radius_m = 0`` (the default) switches exactly as without anticipation.
    """

    def __init__(
        self,
        path: WaypointPath,
        acceptance_radius_m: float = 2.0,
        *,
        start_index: int = 0,
        turn_radius_m: float = 0.0,
    ) -> None:
        if not (math.isfinite(acceptance_radius_m) and acceptance_radius_m >= 0.0):
            raise ValueError(f"acceptance_radius_m must be a finite distance >= 0, got {acceptance_radius_m!r}")
        if not (math.isfinite(turn_radius_m) and turn_radius_m >= 0.0):
            raise ValueError(f"turn_radius_m must be a finite distance >= 0 (0 = no turn anticipation), "
                             f"got {turn_radius_m!r}")  # fmt: skip
        self.path = path
        self.acceptance_radius_m = float(acceptance_radius_m)
        self.turn_radius_m = float(turn_radius_m)
        self._segments = path.segments
        self._finished = False
        self._segment: Segment | None = None
        self._wheel_over: tuple[Segment, Segment, float] | None = None
        self._target = 0
        self.set_target(start_index)

    @property
    def target_index(self) -> int:
        """Index (into ``path.waypoints``) of the waypoint being steered to."""
        return self._target

    @property
    def target(self) -> Waypoint:
        return self.path.waypoints[self._target]

    @property
    def finished(self) -> bool:
        return self._finished

    @property
    def active_segment(self) -> Segment | None:
        """The leg being followed (None until the first update fixes a go-to-point leg's start)."""
        return self._segment

    def set_target(self, index: int, north_m: float | None = None, east_m: float | None = None) -> None:
        """Make waypoint ``index`` the target (MISSION_SET_CURRENT). For index 0, or when a position is given, the
        segment starts at that position (or at the next update's position); else at the previous waypoint."""
        if not 0 <= index < len(self.path):
            raise ValueError(f"waypoint index {index} is outside the path's 0..{len(self.path) - 1}")
        self._target = index
        self._finished = False
        if north_m is not None and east_m is not None:
            end = self.path.waypoints[index]
            self._segment = Segment.between(north_m, east_m, end.north_m, end.east_m)
        elif index == 0:
            self._segment = None  # go-to-point from wherever the vessel is at the next update
        else:
            self._segment = self._segments[index - 1]

    def _wheel_over_m(self) -> float:
        """Wheel-over distance from the active leg onto the one after the target (the target is not the last);
        kept for the pair of legs, which only a waypoint switch changes (it is asked every update)."""
        assert self._segment is not None  # update() called errors(), which fixes the leg's start
        following = self._segments[self._target]
        cached = self._wheel_over
        if cached is None or cached[0] is not self._segment or cached[1] is not following:
            cached = self._wheel_over = (self._segment, following,
                                         wheel_over_distance(self.turn_radius_m, self._segment, following))  # fmt: skip
        return cached[2]

    def errors(self, north_m: float, east_m: float, heading_rad: float) -> PathError:
        """Errors to the active segment without advancing to the next waypoint. A go-to-point leg that has no start
        yet starts here."""
        if self._segment is None:
            end = self.target
            self._segment = Segment.between(north_m, east_m, end.north_m, end.east_m)
        return segment_errors(self._segment, north_m, east_m, heading_rad)

    def update(self, north_m: float, east_m: float, heading_rad: float) -> TrackStep:
        """Advance past every waypoint the vessel has reached, then return the errors to the active segment.

        Raises ValueError for a non-finite position or heading (a lost GPS fix must not steer the boat)."""
        if not (math.isfinite(north_m) and math.isfinite(east_m) and math.isfinite(heading_rad)):
            raise ValueError(f"vessel state must be finite: north {north_m!r} m, east {east_m!r} m, "
                             f"heading {heading_rad!r} rad")  # fmt: skip
        error = self.errors(north_m, east_m, heading_rad)
        events: list[WaypointReached] = []
        last = len(self.path) - 1
        while not self._finished:  # bounded: each pass advances the target or finishes
            assert self._segment is not None  # errors() fixed the leg's start
            if error.distance_to_end_m <= self.acceptance_radius_m or self._segment.is_degenerate:
                reason = SwitchReason.ACCEPTANCE_RADIUS  # a zero-length leg began at its end: nothing to follow
            elif error.remaining_m <= 0.0:
                reason = SwitchReason.PASSED_END
            elif self._target < last and error.remaining_m <= self._wheel_over_m():
                reason = SwitchReason.WHEEL_OVER
            else:
                break
            events.append(WaypointReached(self._target, self.target.sources, reason))
            if self._target == last:
                self._finished = True
                break
            self.set_target(self._target + 1)
            error = self.errors(north_m, east_m, heading_rad)
        return TrackStep(error, self._target, tuple(events), self._finished)
