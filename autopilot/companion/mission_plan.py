"""A downloaded mission turned into the path the companion follows (pure: items in, plan out, no I/O).

The flight controller's mission is walked from its current item the way ArduPilot's ``AP_Mission`` runs it:

- NAV_WAYPOINT, SPLINE_WAYPOINT, LOITER_TIME and LOITER_UNLIM become path waypoints whose ``sources`` are the
  items' ``seq``; a loiter is also a ``StationHold`` at its waypoint (the companion keeps station there:
  ``autopilot.station``): LOITER_TIME for param1 seconds, LOITER_UNLIM until the mission is changed (nothing after
  it is flown, as in ArduPilot); param4 a fixed heading in degrees, NaN or 0 into the current (0 is what most
  planners write for "unset": a hold due north is 360);
- DO_CHANGE_SPEED (param2 > 0, m/s) sets the speed U for the waypoints after it, and so the MPC's model;
- DO_JUMP (param1 target seq, param2 repeat count, -1 = for ever) is followed: the path is unrolled, each jump
  taken as many times as it says (a jump for ever, or one that would unroll past ``max_waypoints``, is cut there
  with a note);
- RETURN_TO_LAUNCH ends the path at home;
- every item a boat under the companion cannot fly (TAKEOFF, LAND, unknown commands, CONDITION_* delays, DO items
  only the flight controller can run, items whose position is 0, 0 or in a local frame) is skipped with a note
  the companion sends as STATUSTEXT, and so is any item ``usvcore.mission.validate_item`` refuses.

Positions are in the North-East frame of the mission's home (item 0; else the first positioned item), the frame
``NavSample`` positions are given in.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.path import WaypointPath
from usvcore.geo import LocalFrame, check_lat_lon
from usvcore.mission import GLOBAL_FRAMES, Handling, MissionItem, command_name, rover_handling, validate_item

#: an unrolled path longer than this is cut (a DO_JUMP repeated for ever would never end)
MAX_WAYPOINTS = 2000
#: the item walk stops after this many steps (a loop of DO_JUMPs with no waypoint in it)
MAX_WALK_STEPS = 20000


#: skipped-item notes named in a "nothing to follow" refusal (one STATUSTEXT: ArduPilot's chunking keeps it whole)
MAX_NOTES_IN_REFUSAL = 3


class RoutePlanError(ValueError):
    """The mission cannot be flown at all (no waypoint with a position from the current item on)."""


@dataclass(frozen=True)
class StationHold:
    """Keep station at a path waypoint: for ``seconds`` (inf: until the mission is changed), at ``heading_rad``
    (None: into the current)."""

    seq: int
    seconds: float
    heading_rad: float | None

    @property
    def unlimited(self) -> bool:
        return math.isinf(self.seconds)


def station_hold(item: MissionItem) -> StationHold | None:
    """The hold a LOITER_TIME / LOITER_UNLIM item asks for (None for other items)."""
    if item.command == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
        seconds = math.inf
    elif item.command == mavlink.MAV_CMD_NAV_LOITER_TIME:
        seconds = max(0.0, float(item.param1))  # validate_item refused a NaN or a negative one
    else:
        return None
    heading = item.param4
    fixed = math.isfinite(heading) and heading != 0.0
    return StationHold(item.seq, seconds, math.radians(heading) if fixed else None)


@dataclass(frozen=True)
class RoutePlan:
    """What the companion follows.

    Attributes
    ----------
    path
        the waypoints from the current item on (``sources`` = mission seq numbers)
    speeds_m_s
        per waypoint of ``path``, the speed set by the last DO_CHANGE_SPEED before it (None: cruise)
    notes
        what was skipped or changed, one line each (sent as STATUSTEXT)
    frame
        the North-East frame of positions
    start_seq
        the item the walk started from
    holds
        per waypoint of ``path``, the station hold there (None: fly on)
    """

    path: WaypointPath
    speeds_m_s: tuple[float | None, ...]
    notes: tuple[str, ...]
    frame: LocalFrame
    start_seq: int
    holds: tuple[StationHold | None, ...] = ()

    def hold_at(self, index: int) -> StationHold | None:
        return self.holds[index] if 0 <= index < len(self.holds) else None

    def seq_of(self, index: int) -> int:
        """The mission item a path waypoint came from (the last one, when repeated waypoints were merged)."""
        return self.path.waypoints[index].sources[-1]


def _frame_for(items: Sequence[MissionItem]) -> LocalFrame:
    home = next((i for i in items if i.seq == 0 and i.is_global and (i.x, i.y) != (0.0, 0.0)), None)
    origin = home or next((i for i in items if i.is_global and (i.x, i.y) != (0.0, 0.0)
                           and rover_handling(i.command) in (Handling.WAYPOINT, Handling.LOITER)), None)  # fmt: skip
    if origin is None:
        raise RoutePlanError("the mission has no item with a global position: nothing to follow")
    try:
        return LocalFrame(origin.x, origin.y)
    except ValueError as exc:
        raise RoutePlanError(f"mission item {origin.seq}: {exc}") from None


def plan_mission(items: Sequence[MissionItem], start_seq: int = 1, *, max_waypoints: int = MAX_WAYPOINTS,
                 frame: LocalFrame | None = None) -> RoutePlan:  # fmt: skip
    """Walk ``items`` (index = seq, item 0 = home) from ``start_seq`` and build the path; RoutePlanError if
    nothing from there on can be followed."""
    items = list(items)
    for index, item in enumerate(items):
        if item.seq != index:
            raise RoutePlanError(f"mission item at position {index} has seq {item.seq}: the list must be in order")
    if len(items) <= 1:
        raise RoutePlanError("no mission (only home)")
    if not 1 <= start_seq < len(items):
        start_seq = 1  # ArduPilot starts a mission whose current item is home (0) or gone at item 1
    frame = frame or _frame_for(items)
    notes: list[str] = []
    noted: set[tuple[int, str]] = set()

    def note(seq: int, text: str) -> None:
        if (seq, text) not in noted:  # an unrolled loop passes an item many times: say it once
            noted.add((seq, text))
            notes.append(f"item {seq} ({command_name(items[seq].command)}): {text}")

    home = items[0]
    points: list[tuple[float, float]] = []
    sources: list[int] = []
    speeds: list[float | None] = []
    holds: list[StationHold | None] = []
    speed: float | None = None
    jumps_done: dict[int, int] = {}
    seq = start_seq
    for _ in range(MAX_WALK_STEPS):
        if seq >= len(items) or len(points) >= max_waypoints:
            break
        item = items[seq]
        result = validate_item(item)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            note(seq, f"refused ({mavlink.enums['MAV_MISSION_RESULT'][result].name}): skipped")
            seq += 1
            continue
        handling = rover_handling(item.command)
        if handling in (Handling.WAYPOINT, Handling.LOITER):
            position = _position(item, frame)
            if isinstance(position, str):
                note(seq, position)
            else:
                points.append(position)
                sources.append(seq)
                speeds.append(speed)
                holds.append(station_hold(item))
                if item.command == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
                    break  # held until the mission is changed: nothing after it is flown
            seq += 1
        elif handling is Handling.RTL:
            if home.is_global and (home.x, home.y) != (0.0, 0.0):
                points.append(frame.to_ne(home.x, home.y))
                sources.append(seq)
                speeds.append(speed)
                holds.append(None)
            else:
                note(seq, "no home position: the return is skipped")
            break  # Rover stops at home: nothing after RTL is flown
        elif item.command == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            new = item.param2
            if math.isfinite(new) and 0.0 < new <= 20.0:
                speed = float(new)
            elif not (new == -1.0 or new == 0.0 or math.isnan(new)):
                note(seq, f"speed {new!r} m/s is not in (0, 20]: ignored")
            seq += 1
        elif item.command == mavlink.MAV_CMD_DO_JUMP:
            target, repeat = item.param1, item.param2
            if not (math.isfinite(target) and target == int(target) and 1 <= target < len(items)):
                note(seq, f"jump target {target!r} is not an item of 1..{len(items) - 1}: skipped")
                seq += 1
                continue
            done = jumps_done.get(seq, 0)
            forever = repeat == -1
            if forever or (math.isfinite(repeat) and done < repeat):
                jumps_done[seq] = done + 1
                seq = int(target)
            else:
                seq += 1
        else:
            if handling is Handling.DO or handling is Handling.CONDITION:
                note(seq, "not run by the companion (only the flight controller's AUTO runs it): skipped")
            else:
                note(seq, "a boat cannot fly it: skipped")
            seq += 1
    if len(points) >= max_waypoints and seq < len(items):
        notes.append(f"the mission unrolls past {max_waypoints} waypoints (a DO_JUMP for ever?): cut there")
    if not points:
        # the notes say why each item was dropped (too far from home, no position...): the refusal carries them, as
        # "nothing to follow" alone hides the cause from the crew
        shown = notes[:MAX_NOTES_IN_REFUSAL]
        more = f"; and {len(notes) - len(shown)} more" if len(notes) > len(shown) else ""
        why = f" ({'; '.join(shown)}{more})" if shown else ""
        raise RoutePlanError(f"no waypoint with a position from item {start_seq} on: nothing to follow{why}")
    path = WaypointPath.from_ne(points, sources=sources, frame=frame)
    # from_ne merges repeated consecutive waypoints: keep the speed of the first of each merged group
    # and the hold of the last (a loiter repeated at the same point holds there)
    merged_speeds: list[float | None] = []
    merged_holds: list[StationHold | None] = []
    first = 0
    for waypoint in path.waypoints:
        merged_speeds.append(speeds[first])
        first += len(waypoint.sources)
        merged_holds.append(holds[first - 1])
    return RoutePlan(path, tuple(merged_speeds), tuple(notes) + path.notes, frame, start_seq, tuple(merged_holds))


def _position(item: MissionItem, frame: LocalFrame) -> tuple[float, float] | str:
    """North-East metres of a positioned item, or why it has none."""
    if item.frame not in GLOBAL_FRAMES:
        return f"frame {item.frame} has no fixed position: skipped"
    if item.x == 0.0 and item.y == 0.0:
        return "position 0, 0 (ArduPilot: 'here'), which a path cannot use: skipped"
    try:
        check_lat_lon(item.x, item.y)
    except ValueError as exc:
        return f"{exc}: skipped"
    north, east = frame.to_ne(item.x, item.y)
    if math.hypot(north, east) > 100_000.0:
        return f"{math.hypot(north, east) / 1000:.0f} km from home: skipped"
    return north, east
