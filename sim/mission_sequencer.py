"""Mission sequencing for the simulator's AUTO mode, the way ArduPilot's ``AP_Mission`` runs a Rover mission.

Pure logic, no guidance: which NAV command is the active leg, the DO/CONDITION commands that run while it is
flown, DO_JUMP, arrival and hold times, and the end of the mission. ``sim.navigator.Navigator`` owns a
``MissionSequencer`` and steers along its ``leg``; everything the sequence does to the rest of the vehicle (say a
message, report an item reached, change speed or home, end the mission) goes through the ``SequencerHost`` the
navigator implements.

Rules (ArduPilot Rover): seq 0 is home; one NAV command is active at a time; the DO commands after it run while it
is flown, and a CONDITION_DELAY / CONDITION_DISTANCE holds back the DO commands after it; DO_JUMP (param1 target,
param2 repeats, -1 for ever) is resolved while looking for the next NAV command; a waypoint is reached inside
``wp_radius_m`` or once the boat has passed the line through it perpendicular to the leg; WAYPOINT param1 and
LOITER_TIME param1 are hold times, LOITER_UNLIM holds for ever; NAV_RETURN_TO_LAUNCH goes home and ends the
mission; commands a boat cannot fly are skipped with a message naming the item.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.sensors import Measurement
from usvcore.geo import LocalFrame, check_lat_lon
from usvcore.mission import Handling, MissionItem, check_item, command_name, normalise_item, rover_handling
from usvcore.segment import Segment

if TYPE_CHECKING:
    from sim.nav_params import NavParams

MAX_JUMP_SEARCH = 1000  # bound on DO_JUMP chains while looking for the next NAV command
_NAV_HANDLING = (Handling.WAYPOINT, Handling.LOITER, Handling.RTL)


@dataclass
class Leg:
    """A NAV target: from ``origin`` to ``target`` (north, east metres), and what to do on arrival."""

    seq: int
    origin: tuple[float, float]
    target: tuple[float, float]
    hold_s: float | None = None  # seconds to hold after arrival; inf for LOITER_UNLIM, GUIDED and RTL
    is_rtl: bool = False
    arrived_at_s: float | None = None
    last: bool = False  # no NAV command follows: the mission ends here
    segment: Segment = field(init=False)

    def __post_init__(self) -> None:
        self.segment = Segment.between(self.origin[0], self.origin[1], self.target[0], self.target[1])

    @property
    def stops(self) -> bool:
        """Whether the boat stops at the target (hold, loiter, RTL, mission end) instead of driving on."""
        return self.hold_s is not None or self.is_rtl or self.last


def arrived(leg: Leg, pos: tuple[float, float], wp_radius_m: float) -> bool:
    """Inside ``wp_radius_m``, or past the line through the target perpendicular to the leg (Rover's rule)."""
    if math.dist(pos, leg.target) <= wp_radius_m:
        return True
    segment = leg.segment
    if segment.is_degenerate:
        return False
    # segment_errors' remaining_m, without the rest of its errors (this runs every navigation step)
    along = (pos[0] - segment.start_n) * segment.cos_t + (pos[1] - segment.start_e) * segment.sin_t
    return segment.length_m - along < 0.0


def _valid_lat_lon(lat_deg: float, lon_deg: float) -> bool:
    try:
        check_lat_lon(lat_deg, lon_deg)
    except ValueError:
        return False
    return True


class SequencerHost(Protocol):
    """What the mission sequence reads from and does to the vehicle (implemented by the navigator)."""

    @property
    def position_ne(self) -> tuple[float, float]: ...

    @property
    def home(self) -> tuple[float, float]: ...

    def set_home(self, lat_deg: float, lon_deg: float) -> None: ...

    def mission_speed(self, speed_m_s: float) -> None: ...

    def say(self, text: str) -> None: ...

    def item_reached(self, seq: int) -> None: ...

    def mission_finished(self, end_ne: tuple[float, float]) -> None: ...


@dataclass
class _DoQueue:
    """DO/CONDITION commands that run while the current NAV command is flown."""

    indices: list[int] = field(default_factory=list)
    wait_until_s: float | None = None
    wait_within_m: float | None = None


class MissionSequencer:
    """The mission list and where the boat is in it; ``update`` once per navigation step while in AUTO."""

    def __init__(self, frame: LocalFrame, host: SequencerHost):
        self.frame = frame
        self._host = host
        self.items: list[MissionItem] = []
        self._refused: dict[int, str] = {}  # seq -> why ``check_item`` refuses it (never flown; skipped with a message)
        self.leg: Leg | None = None
        self.current_seq = 0
        self._do = _DoQueue()
        self._do_range: frozenset[int] = frozenset()
        self._jumps_done: dict[int, int] = {}
        self._pending_start: int | None = None

    def start(self, items: Sequence[MissionItem], current_seq: int = 1) -> None:
        """Fly ``items`` (``items[0]`` is home) from ``current_seq`` on; the next update starts it.

        Items are flown as ``usvcore.mission.normalise_item`` gives them (NaN that means "default" replaced by it);
        an item the mission server would have refused is skipped with a message naming it and the field."""
        self.items, self._refused = [], {}
        for index, item in enumerate(items):
            check = check_item(item)
            if check.ok:
                self.items.append(normalise_item(item))
            else:
                self.items.append(item)
                self._refused[index] = check.reason
        self._jumps_done.clear()
        self._pending_start = max(1, int(current_seq))
        self.leg = None

    def set_current(self, seq: int, restart: bool) -> None:
        """Continue from item ``seq`` at the next update; ``restart`` drops the active leg at once (in AUTO)."""
        if not 0 <= seq < max(1, len(self.items)):
            raise ValueError(f"mission item {seq} does not exist (mission has {len(self.items)} items)")
        self._pending_start = max(1, seq)
        if restart:
            self.leg = None

    def update(self, meas: Measurement, params: NavParams) -> None:
        """Start a pending item, run due DO commands, check arrival and hold times; may end the mission."""
        if self._pending_start is not None:
            start, self._pending_start = self._pending_start, None
            self._begin_nav_search(start, meas, params)
        if self.leg is not None:
            self._run_do_queue(meas, params)
            self._check_arrival(meas, params)

    # --- finding the next NAV command -------------------------------------------------------------------------
    def _begin_nav_search(self, start: int, meas: Measurement, params: NavParams) -> None:
        """Run DO items and resolve jumps from ``start`` until a NAV command is found; that becomes the leg."""
        say, index, steps = self._host.say, start, 0
        origin = self.leg.target if self.leg is not None else self._host.position_ne
        # the DO items after the NAV command just flown were run (or dropped) while it was active, not again here
        already = self._do_range if self.leg is not None else frozenset()
        while index < len(self.items):
            steps += 1
            if steps > MAX_JUMP_SEARCH:
                say(f"Mission stopped: DO_JUMP loop without a waypoint at item {index}")
                break
            item = self.items[index]
            handling = rover_handling(item.command)
            if index in self._refused:  # never acted on (a DO_JUMP with a NaN count, a NaN position...)
                if index not in already:
                    say(f"Skipping {self._refused[index]}")
                index += 1
                continue
            if item.command == mavlink.MAV_CMD_DO_JUMP:
                index = self._jump(item, index)
                already = frozenset()  # items reached through a jump run again
                continue
            if index in already:
                index += 1
                continue
            if handling in _NAV_HANDLING:
                leg = self._make_leg(item, index, origin)
                if leg is not None:
                    self.leg = leg
                    self.current_seq = index
                    self._do = _DoQueue(indices=self._following_do_items(index))
                    self._do_range = frozenset(self._do.indices)
                    leg.last = self._is_last_nav(index)
                    return
            elif handling in (Handling.DO, Handling.CONDITION):
                self._do_item(item, meas, params)  # DO items before the first NAV command run at once
            else:
                why = "a boat cannot fly it" if handling is Handling.SKIPPED else "not a Rover command"
                say(f"Skipping {command_name(item.command)} at item {index}: {why}")
            index += 1
        self._finish()

    def _jump(self, item: MissionItem, index: int) -> int:
        target, repeat = int(item.param1), int(item.param2)
        done = self._jumps_done.get(index, 0)
        if not 1 <= target < len(self.items):
            self._host.say(f"Skipping DO_JUMP at item {index}: target {target} does not exist")
            return index + 1
        if repeat < 0 or done < repeat:  # -1 repeats for ever
            self._jumps_done[index] = done + 1
            return target
        return index + 1

    def _is_last_nav(self, nav_index: int) -> bool:
        """No NAV command (and no DO_JUMP that could lead to one) after ``nav_index``."""
        return not any(
            item.command == mavlink.MAV_CMD_DO_JUMP or rover_handling(item.command) in _NAV_HANDLING
            for item in self.items[nav_index + 1 :]
        )

    def _following_do_items(self, nav_index: int) -> list[int]:
        """The DO/CONDITION items after ``nav_index``, up to the next NAV command (skipped ones included) or jump."""
        out = []
        for i in range(nav_index + 1, len(self.items)):
            cmd = self.items[i].command
            if cmd < mavlink.MAV_CMD_NAV_LAST or cmd == mavlink.MAV_CMD_DO_JUMP:
                break  # a NAV command, or a jump resolved during the next NAV search
            out.append(i)
        return out

    def _make_leg(self, item: MissionItem, seq: int, origin: tuple[float, float]) -> Leg | None:
        if item.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return Leg(seq, origin, self.frame.to_ne(*self._host.home), hold_s=math.inf, is_rtl=True)
        target = self._item_position(item, seq)
        if target is None:
            return None
        hold: float | None = None
        if item.command == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
            hold = math.inf
        elif item.command == mavlink.MAV_CMD_NAV_LOITER_TIME:
            hold = max(0.0, item.param1) if math.isfinite(item.param1) else 0.0
        elif math.isfinite(item.param1) and item.param1 > 0.0:
            hold = item.param1  # WAYPOINT param1: hold time at the point
        return Leg(seq, origin, target, hold_s=hold)

    def _item_position(self, item: MissionItem, seq: int) -> tuple[float, float] | None:
        """The item's target in the local frame, or None (with a message) if it has none a boat can use."""
        name = command_name(item.command)
        pos = self._host.position_ne
        if item.is_global:
            if item.x == 0.0 and item.y == 0.0:  # ArduPilot: lat = lon = 0 means "here"
                return pos
            if not _valid_lat_lon(item.x, item.y):
                self._host.say(f"Skipping {name} at item {seq}: bad position {item.x}, {item.y}")
                return None
            return self.frame.to_ne(item.x, item.y)
        if item.frame == mavlink.MAV_FRAME_LOCAL_NED:  # x north, y east, metres from home
            hn, he = self.frame.to_ne(*self._host.home)
            return hn + item.x, he + item.y
        if item.frame == mavlink.MAV_FRAME_LOCAL_ENU:  # x east, y north
            hn, he = self.frame.to_ne(*self._host.home)
            return hn + item.y, he + item.x
        if item.frame == mavlink.MAV_FRAME_LOCAL_OFFSET_NED:  # offset from the boat
            return pos[0] + item.x, pos[1] + item.y
        self._host.say(f"Skipping {name} at item {seq}: frame {item.frame} has no position a boat can use")
        return None

    # --- DO commands ----------------------------------------------------------------------------------------------
    def _do_item(self, item: MissionItem, meas: Measurement, params: NavParams) -> None:
        cmd, host = item.command, self._host
        if cmd == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            if math.isfinite(item.param2) and item.param2 > 0.0:  # -1 / 0: no change, as Rover
                speed = min(item.param2, params.speed_max_m_s)
                host.mission_speed(speed)
                host.say(f"Speed set to {speed:.1f} m/s by item {item.seq}")
        elif cmd == mavlink.MAV_CMD_DO_SET_HOME:
            self._set_home(item, meas)
        elif cmd == mavlink.MAV_CMD_CONDITION_DELAY:
            self._do.wait_until_s = meas.time_s + max(0.0, item.param1)
        elif cmd == mavlink.MAV_CMD_CONDITION_DISTANCE:
            self._do.wait_within_m = max(0.0, item.param1)
        elif rover_handling(cmd) is Handling.DO:  # servo, relay, reverse: nothing to move on this boat
            host.say(f"{command_name(cmd)} at item {item.seq} done (no such actuator on this boat)")
        else:
            host.say(f"Skipping {command_name(cmd)} at item {item.seq}: not a Rover command")

    def _set_home(self, item: MissionItem, meas: Measurement) -> None:
        """DO_SET_HOME: param1 = 1 (or lat = lon = 0) is "here", else the item's global position."""
        host = self._host
        if item.param1 == 1.0 or (item.x == 0.0 and item.y == 0.0):
            lat, lon = meas.lat_deg, meas.lon_deg
        elif item.is_global and _valid_lat_lon(item.x, item.y):
            lat, lon = item.x, item.y
        else:
            host.say(f"Skipping DO_SET_HOME at item {item.seq}: bad position {item.x}, {item.y} (frame {item.frame})")
            return
        host.set_home(lat, lon)
        host.say(f"Home set to {lat:.7f}, {lon:.7f} by item {item.seq}")

    def _run_do_queue(self, meas: Measurement, params: NavParams) -> None:
        q = self._do
        while q.indices:
            if q.wait_until_s is not None:
                if meas.time_s < q.wait_until_s:
                    return
                q.wait_until_s = None
            if q.wait_within_m is not None and self.leg is not None:
                if math.dist(self._host.position_ne, self.leg.target) > q.wait_within_m:
                    return
                q.wait_within_m = None
            index = q.indices.pop(0)
            if index in self._refused:
                self._host.say(f"Skipping {self._refused[index]}")
                continue
            self._do_item(self.items[index], meas, params)

    # --- arrival and the end ------------------------------------------------------------------------------------
    def _check_arrival(self, meas: Measurement, params: NavParams) -> None:
        leg, host = self.leg, self._host
        if leg is None:
            return
        if leg.arrived_at_s is None:
            if not arrived(leg, host.position_ne, params.wp_radius_m):
                return
            leg.arrived_at_s = meas.time_s
            host.item_reached(leg.seq)
            if leg.is_rtl:
                host.say("Reached home")
                self._finish(say=False)
                return
            host.say(f"Reached waypoint #{leg.seq} dist {math.dist(host.position_ne, leg.target):.0f}m")
            if leg.hold_s is None or leg.hold_s == 0.0:
                self._begin_nav_search(self.current_seq + 1, meas, params)
                return
            if math.isinf(leg.hold_s):
                host.say(f"Loitering at item {leg.seq}")
                return
            host.say(f"Holding at item {leg.seq} for {leg.hold_s:.0f} s")
        if leg.hold_s is not None and meas.time_s - leg.arrived_at_s >= leg.hold_s:
            self._begin_nav_search(self.current_seq + 1, meas, params)

    def _finish(self, say: bool = True) -> None:
        """Mission end: the host keeps station at the last target (Rover with a boat holds position)."""
        end = self.leg.target if self.leg is not None else self._host.position_ne
        self.leg = None
        if say:
            self._host.say("Mission complete")
        self._host.mission_finished(end)
