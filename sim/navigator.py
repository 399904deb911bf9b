"""The simulated flight controller's navigator: what AUTO, GUIDED, RTL and HOLD fly, ArduPilot Rover style.

Pure logic: ``update(measurement, params)`` turns a sensor reading into an actuator command plus what the flight
controller reports (NAV_CONTROLLER_OUTPUT fields, MISSION_CURRENT seq, reached items, STATUSTEXT messages).
It is the baseline the companion's MPC has to beat.

Mission execution follows ArduPilot's ``AP_Mission``: seq 0 is home; one NAV command is active at a time; the DO
commands after it run while it is flown (a CONDITION_DELAY / CONDITION_DISTANCE holds back the DO commands after it);
DO_JUMP is resolved while looking for the next NAV command; a waypoint is reached inside ``wp_radius_m`` or once the
boat has passed the line through it perpendicular to the leg; at the end the boat holds position at the last
waypoint and reports "Mission complete". Commands a boat cannot fly are skipped with a message naming the item.
Guidance is L1 (``sim.steering``), then a turn-rate controller on the rudder and a speed controller on the throttle.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.geo import LocalFrame
from autopilot.mission import Handling, MissionItem, command_name, rover_handling
from autopilot.path import Segment, segment_errors
from sim.sensors import Measurement
from sim.steering import SpeedController, TurnRateController, l1_lateral_acceleration
from sim.vessel import ActuatorCommand

GRAVITY_M_S2 = 9.81
_MAX_JUMP_SEARCH = 1000  # bound on DO_JUMP chains while looking for the next NAV command
_REVERSE_THROTTLE = 0.5  # station keeping: most astern throttle when the point is behind


@dataclass(frozen=True)
class NavParams:
    """Navigator tuning, named after the ArduPilot Rover parameters they mirror (units in the names)."""

    wp_radius_m: float = 2.0  # WP_RADIUS
    l1_period_s: float = 10.0  # NAVL1_PERIOD
    l1_damping: float = 0.75  # NAVL1_DAMPING
    cruise_speed_m_s: float = 1.55  # WP_SPEED / CRUISE_SPEED
    cruise_throttle: float = 0.6  # CRUISE_THROTTLE (fraction): throttle that gives cruise speed
    speed_max_m_s: float = 30.0  # highest speed DO_CHANGE_SPEED may set
    turn_max_g: float = 0.3  # TURN_MAX_G: lateral acceleration limit
    str_rat_ff: float = 2.0  # ATC_STR_RAT_FF: steering (-1..1) per rad/s of turn rate at cruise speed
    str_rat_p: float = 0.5  # ATC_STR_RAT_P
    str_rat_i: float = 0.5  # ATC_STR_RAT_I
    str_rat_imax: float = 0.5  # ATC_STR_RAT_IMAX
    str_rat_max_deg_s: float = 30.0  # ATC_STR_RAT_MAX
    speed_p: float = 0.3  # ATC_SPEED_P (throttle per m/s)
    speed_i: float = 0.2  # ATC_SPEED_I
    speed_imax: float = 0.5  # ATC_SPEED_IMAX
    loiter_radius_m: float = 2.0  # LOIT_RADIUS: hold position within this distance
    stop_decel_m_s2: float = 0.25  # approach deceleration before a point the boat stops at (loiter, RTL, last)
    rudder_limit_rad: float = math.radians(35.0)  # full steering output

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"NavParams.{name} = {value!r} must be a finite number >= 0")
        for name in ("wp_radius_m", "l1_period_s", "l1_damping", "cruise_speed_m_s", "rudder_limit_rad"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"NavParams.{name} = {getattr(self, name)!r} must be > 0")


class Activity(enum.Enum):
    """What the navigator is doing now."""

    IDLE = "motors stopped, rudder centred (HOLD)"
    MISSION = "flying the mission (AUTO)"
    GOTO = "driving to a point, then holding it (GUIDED)"
    RATE = "following a turn rate and throttle (GUIDED attitude target)"
    RTL = "returning to home, then holding it"
    STATION = "holding position at a point"


@dataclass(frozen=True)
class NavOutput:
    """One navigator step: the actuator command and what the flight controller reports."""

    command: ActuatorCommand
    current_seq: int
    reached: tuple[int, ...] = ()
    messages: tuple[str, ...] = ()
    xtrack_error_m: float = 0.0  # signed, + = right of the leg
    nav_bearing_rad: float = 0.0
    target_bearing_rad: float = 0.0
    wp_dist_m: float = 0.0
    finished: bool = False
    target_speed_m_s: float = 0.0
    desired_turn_rate_rad_s: float = 0.0
    activity: Activity = Activity.IDLE


@dataclass(frozen=True, slots=True)
class _Guidance:
    """What one control step decided: the command and the geometry it was computed from."""

    command: ActuatorCommand
    nav_bearing_rad: float
    target_bearing_rad: float
    xtrack_error_m: float = 0.0
    wp_dist_m: float = 0.0
    target_speed_m_s: float = 0.0
    desired_turn_rate_rad_s: float = 0.0


@dataclass
class _Leg:
    """The active NAV target: from ``origin`` to ``target`` (north, east), what to do on arrival."""

    seq: int
    origin: tuple[float, float]
    target: tuple[float, float]
    hold_s: float | None = None  # LOITER_TIME: seconds to hold after arrival; inf for LOITER_UNLIM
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


@dataclass
class _DoQueue:
    """DO/CONDITION commands that run while the current NAV command is flown."""

    indices: list[int] = field(default_factory=list)
    wait_until_s: float | None = None
    wait_within_m: float | None = None


class Navigator:
    """ArduPilot-Rover-like navigation on a local North-East frame around ``frame`` (the simulator's home)."""

    def __init__(self, frame: LocalFrame, params: NavParams | None = None):
        self.frame = frame
        self.home: tuple[float, float] = (frame.lat0_deg, frame.lon0_deg)
        self.activity = Activity.IDLE
        self._items: list[MissionItem] = []
        self._leg: _Leg | None = None
        self._do = _DoQueue()
        self._do_range: frozenset[int] = frozenset()
        self._jumps_done: dict[int, int] = {}
        self._current_seq = 0
        self._finished = False
        self._speed_override: float | None = None
        self._station: tuple[float, float] | None = None
        self._rate_target = (0.0, 0.0)
        self._turn = TurnRateController()
        self._speed = SpeedController()
        self._last_time: float | None = None
        self._pos = (0.0, 0.0)
        self._pending_messages: list[str] = []
        self._pending_reached: list[int] = []
        self._pending_start: int | None = None
        self._params = params or NavParams()  # the last update's parameters (the flight controller's table)

    # --- commands from the flight controller ---------------------------------------------------------------
    def start_mission(self, items: Sequence[MissionItem], current_seq: int = 1) -> None:
        """Fly ``items`` (``items[0]`` is home) from ``current_seq`` on; the first update starts it."""
        self._items = list(items)
        self._jumps_done.clear()
        self._speed_override = None  # AUTO starts at WP_SPEED, as Rover does
        self._finished = False
        self.activity = Activity.MISSION
        self._pending_start = max(1, int(current_seq))
        self._leg = None

    def set_current(self, seq: int) -> None:
        """MISSION_SET_CURRENT: continue the mission from item ``seq`` (takes effect at the next update)."""
        if not 0 <= seq < max(1, len(self._items)):
            raise ValueError(f"mission item {seq} does not exist (mission has {len(self._items)} items)")
        self._pending_start = max(1, seq)
        self._finished = False
        if self.activity is Activity.MISSION:
            self._leg = None

    def goto(self, lat_deg: float, lon_deg: float) -> None:
        """GUIDED: drive from here to the point, then hold it."""
        target = self.frame.to_ne(lat_deg, lon_deg)
        self._leg = _Leg(seq=self._current_seq, origin=self._pos, target=target, hold_s=math.inf)
        self.activity = Activity.GOTO

    def hold(self) -> None:
        """HOLD: stop the motor, centre the rudder."""
        self.activity = Activity.IDLE
        self._leg = None

    def hold_position(self) -> None:
        """Keep station where the boat is now (LOITER-like); before any update: where the first update finds it."""
        self._station = self._pos if self._last_time is not None else None
        self._leg = None
        self.activity = Activity.STATION

    def rtl(self, home: tuple[float, float] | None = None) -> None:
        """RTL: drive to ``home`` (lat, lon; default the navigator's home), then hold there."""
        if home is not None:
            self.home = home
        target = self.frame.to_ne(*self.home)
        self._leg = _Leg(seq=self._current_seq, origin=self._pos, target=target, hold_s=math.inf, is_rtl=True)
        self.activity = Activity.RTL
        self._finished = False

    def set_speed(self, speed_m_s: float) -> None:
        """DO_CHANGE_SPEED / MAV_CMD_DO_CHANGE_SPEED: new target speed (<= 0 means no change)."""
        if math.isfinite(speed_m_s) and speed_m_s > 0.0:
            self._speed_override = speed_m_s

    def turn_rate_command(self, yaw_rate_rad_s: float, throttle: float) -> None:
        """GUIDED SET_ATTITUDE_TARGET: follow a body yaw rate with a throttle (-1..1)."""
        self._rate_target = (float(yaw_rate_rad_s), max(-1.0, min(1.0, float(throttle))))
        self.activity = Activity.RATE

    @property
    def current_seq(self) -> int:
        return self._current_seq

    @property
    def target_speed_m_s(self) -> float:
        return self._speed_override if self._speed_override is not None else self._params.cruise_speed_m_s

    # --- the step ----------------------------------------------------------------------------------------------
    def update(self, meas: Measurement, params: NavParams | None = None) -> NavOutput:
        """One navigation step on a fresh measurement (dt from the measurement's simulated timestamps)."""
        p = self._params = params or self._params
        dt = 0.0 if self._last_time is None else max(0.0, meas.time_s - self._last_time)
        self._last_time = meas.time_s
        self._pos = self.frame.to_ne(meas.lat_deg, meas.lon_deg)
        vel = (meas.vel_north_m_s, meas.vel_east_m_s)
        if self.activity is Activity.MISSION and self._pending_start is not None:
            start, self._pending_start = self._pending_start, None
            self._begin_nav_search(start, meas)
        if self.activity is Activity.MISSION and self._leg is not None:
            self._run_do_queue(meas)
            self._check_arrival(meas, p)
        elif self.activity in (Activity.GOTO, Activity.RTL) and self._leg is not None:
            self._check_guided_arrival(meas, p)

        g = self._control(meas, p, vel, dt)
        messages, self._pending_messages = tuple(self._pending_messages), []
        reached, self._pending_reached = tuple(self._pending_reached), []
        return NavOutput(
            command=g.command, current_seq=self._current_seq, reached=reached, messages=messages,
            xtrack_error_m=g.xtrack_error_m, nav_bearing_rad=g.nav_bearing_rad, target_bearing_rad=g.target_bearing_rad,
            wp_dist_m=g.wp_dist_m, finished=self._finished, target_speed_m_s=g.target_speed_m_s,
            desired_turn_rate_rad_s=g.desired_turn_rate_rad_s, activity=self.activity,
        )  # fmt: skip

    # --- mission sequencing --------------------------------------------------------------------------------------
    def _say(self, text: str) -> None:
        self._pending_messages.append(text)

    def _begin_nav_search(self, start: int, meas: Measurement) -> None:
        """Run DO items and resolve jumps from ``start`` until a NAV command is found; that becomes the leg."""
        index, steps = start, 0
        origin = self._leg.target if self._leg is not None else self._pos
        # the DO items after the NAV command just flown were run (or dropped) while it was active, not again here
        already = self._do_range if self._leg is not None else frozenset()
        while index < len(self._items):
            steps += 1
            if steps > _MAX_JUMP_SEARCH:
                self._say(f"Mission stopped: DO_JUMP loop without a waypoint at item {index}")
                break
            item = self._items[index]
            handling = rover_handling(item.command)
            if item.command == mavlink.MAV_CMD_DO_JUMP:
                index = self._jump(item, index)
                already = frozenset()  # items reached through a jump run again
                continue
            if index in already:
                index += 1
                continue
            if handling in (Handling.WAYPOINT, Handling.LOITER, Handling.RTL):
                leg = self._make_leg(item, index, origin)
                if leg is not None:
                    self._leg = leg
                    self._current_seq = index
                    self._do = _DoQueue(indices=self._following_do_items(index))
                    self._do_range = frozenset(self._do.indices)
                    leg.last = self._is_last_nav(index)
                    return
            elif handling in (Handling.DO, Handling.CONDITION):
                self._do_item(item, meas)  # DO items before the first NAV command run at once
            else:
                why = "a boat cannot fly it" if handling is Handling.SKIPPED else "not a Rover command"
                self._say(f"Skipping {command_name(item.command)} at item {index}: {why}")
            index += 1
        self._finish()

    def _jump(self, item: MissionItem, index: int) -> int:
        target, repeat = int(item.param1), int(item.param2)
        done = self._jumps_done.get(index, 0)
        if not 1 <= target < len(self._items):
            self._say(f"Skipping DO_JUMP at item {index}: target {target} does not exist")
            return index + 1
        if repeat < 0 or done < repeat:  # -1 repeats for ever
            self._jumps_done[index] = done + 1
            return target
        return index + 1

    def _is_last_nav(self, nav_index: int) -> bool:
        """No NAV command (and no DO_JUMP that could lead to one) after ``nav_index``."""
        for item in self._items[nav_index + 1 :]:
            if item.command == mavlink.MAV_CMD_DO_JUMP or rover_handling(item.command) in (
                Handling.WAYPOINT, Handling.LOITER, Handling.RTL,
            ):  # fmt: skip
                return False
        return True

    def _following_do_items(self, nav_index: int) -> list[int]:
        """The DO/CONDITION items after ``nav_index``, up to the next NAV command (skipped ones included) or jump."""
        out = []
        for i in range(nav_index + 1, len(self._items)):
            cmd = self._items[i].command
            if cmd < mavlink.MAV_CMD_NAV_LAST or cmd == mavlink.MAV_CMD_DO_JUMP:
                break  # a NAV command, or a jump resolved during the next NAV search
            out.append(i)
        return out

    def _make_leg(self, item: MissionItem, seq: int, origin: tuple[float, float]) -> _Leg | None:
        if item.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return _Leg(seq, origin, self.frame.to_ne(*self.home), hold_s=math.inf, is_rtl=True)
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
        return _Leg(seq, origin, target, hold_s=hold)

    def _item_position(self, item: MissionItem, seq: int) -> tuple[float, float] | None:
        """The item's target in the local frame, or None (with a message) if it has none a boat can use."""
        name = command_name(item.command)
        if item.is_global:
            if item.x == 0.0 and item.y == 0.0:  # ArduPilot: lat = lon = 0 means "here"
                return self._pos
            if not (math.isfinite(item.x) and math.isfinite(item.y) and -90 <= item.x <= 90 and -180 <= item.y <= 180):
                self._say(f"Skipping {name} at item {seq}: bad position {item.x}, {item.y}")
                return None
            return self.frame.to_ne(item.x, item.y)
        if item.frame == mavlink.MAV_FRAME_LOCAL_NED:  # x north, y east, metres from home
            hn, he = self.frame.to_ne(*self.home)
            return hn + item.x, he + item.y
        if item.frame == mavlink.MAV_FRAME_LOCAL_ENU:  # x east, y north
            hn, he = self.frame.to_ne(*self.home)
            return hn + item.y, he + item.x
        if item.frame == mavlink.MAV_FRAME_LOCAL_OFFSET_NED:  # offset from the boat
            return self._pos[0] + item.x, self._pos[1] + item.y
        self._say(f"Skipping {name} at item {seq}: frame {item.frame} has no position a boat can use")
        return None

    def _do_item(self, item: MissionItem, meas: Measurement) -> None:
        cmd = item.command
        if cmd == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            if math.isfinite(item.param2) and item.param2 > 0.0:
                speed = min(item.param2, self._params.speed_max_m_s)
                self._speed_override = speed
                self._say(f"Speed set to {speed:.1f} m/s by item {item.seq}")
        elif cmd == mavlink.MAV_CMD_DO_SET_HOME:
            if item.param1 == 1.0 or (item.x == 0.0 and item.y == 0.0):
                self.home = (meas.lat_deg, meas.lon_deg)
            elif item.is_global:
                self.home = (item.x, item.y)
            self._say(f"Home set to {self.home[0]:.7f}, {self.home[1]:.7f} by item {item.seq}")
        elif cmd == mavlink.MAV_CMD_CONDITION_DELAY:
            self._do.wait_until_s = meas.time_s + max(0.0, item.param1)
        elif cmd == mavlink.MAV_CMD_CONDITION_DISTANCE:
            self._do.wait_within_m = max(0.0, item.param1)
        elif rover_handling(cmd) is Handling.DO:  # servo, relay, reverse: nothing to move on this boat
            self._say(f"{command_name(cmd)} at item {item.seq} done (no such actuator on this boat)")
        else:
            self._say(f"Skipping {command_name(cmd)} at item {item.seq}: not a Rover command")

    def _run_do_queue(self, meas: Measurement) -> None:
        q = self._do
        while q.indices:
            if q.wait_until_s is not None:
                if meas.time_s < q.wait_until_s:
                    return
                q.wait_until_s = None
            if q.wait_within_m is not None and self._leg is not None:
                if math.dist(self._pos, self._leg.target) > q.wait_within_m:
                    return
                q.wait_within_m = None
            self._do_item(self._items[q.indices.pop(0)], meas)

    def _arrived(self, leg: _Leg, p: NavParams) -> bool:
        """Inside WP_RADIUS, or past the line through the target perpendicular to the leg (Rover's rule)."""
        if math.dist(self._pos, leg.target) <= p.wp_radius_m:
            return True
        if leg.segment.is_degenerate:
            return False
        return segment_errors(leg.segment, self._pos[0], self._pos[1], 0.0).remaining_m < 0.0

    def _check_guided_arrival(self, meas: Measurement, p: NavParams) -> None:
        leg = self._leg
        if leg.arrived_at_s is None and self._arrived(leg, p):
            leg.arrived_at_s = meas.time_s
            if leg.is_rtl:
                self._say("Reached home")
                self._finished = True
            else:
                self._say("Reached destination")

    def _check_arrival(self, meas: Measurement, p: NavParams) -> None:
        leg = self._leg
        if leg.arrived_at_s is None:
            if not self._arrived(leg, p):
                return
            dist = math.dist(self._pos, leg.target)
            leg.arrived_at_s = meas.time_s
            if leg.is_rtl:
                self._say("Reached home")
                self._pending_reached.append(leg.seq)
                self._finish(say=False)
                return
            self._say(f"Reached waypoint #{leg.seq} dist {dist:.0f}m")
            self._pending_reached.append(leg.seq)
            if leg.hold_s is None or leg.hold_s == 0.0:
                self._next_nav(meas)
                return
            if math.isinf(leg.hold_s):
                self._say(f"Loitering at item {leg.seq}")
                return
            self._say(f"Holding at item {leg.seq} for {leg.hold_s:.0f} s")
        if leg.hold_s is not None and meas.time_s - leg.arrived_at_s >= leg.hold_s:
            self._next_nav(meas)

    def _next_nav(self, meas: Measurement) -> None:
        self._begin_nav_search(self._current_seq + 1, meas)

    def _finish(self, say: bool = True) -> None:
        """Mission end: keep station at the last target (Rover with a boat holds position) and report it."""
        if self._leg is not None:
            self._station = self._leg.target
        else:
            self._station = self._pos
        self._leg = None
        self.activity = Activity.STATION
        self._finished = True
        if say:
            self._say("Mission complete")

    # --- guidance and control ------------------------------------------------------------------------------------
    def _control(self, meas: Measurement, p: NavParams, vel: tuple[float, float], dt: float) -> _Guidance:
        speed = meas.ground_speed_m_s
        target_speed = min(self.target_speed_m_s, p.speed_max_m_s)
        act = self.activity
        if act is Activity.IDLE:
            self._turn.reset()
            self._speed.reset()
            return _Guidance(ActuatorCommand(0.0, 0.0), meas.heading_rad, meas.heading_rad)
        if act is Activity.RATE:
            rate, throttle = self._rate_target
            steer = self._turn.update(rate, meas.yaw_rate_rad_s, meas.surge_m_s, p.cruise_speed_m_s, p, dt)
            command = ActuatorCommand(steer * p.rudder_limit_rad, throttle)
            return _Guidance(command, meas.heading_rad, meas.heading_rad, desired_turn_rate_rad_s=rate)
        leg = self._leg
        if leg is None or leg.arrived_at_s is not None:
            if leg is None and self._station is None:
                self._station = self._pos
            return self._station_keep(meas, p, self._station if leg is None else leg.target, dt)
        target = leg.target
        l1 = l1_lateral_acceleration(self._pos, vel, meas.heading_rad, leg.segment, p.l1_period_s, p.l1_damping)
        max_acc = p.turn_max_g * GRAVITY_M_S2
        accel = max(-max_acc, min(max_acc, l1.lateral_accel_m_s2))
        rate = accel / max(speed, 0.3)
        steer = self._turn.update(rate, meas.yaw_rate_rad_s, meas.surge_m_s, p.cruise_speed_m_s, p, dt)
        if leg.stops:  # slow down to stop at the point rather than coast past it
            braking = math.sqrt(2.0 * p.stop_decel_m_s2 * math.dist(self._pos, target))
            target_speed = min(target_speed, max(0.3, braking))
        throttle = self._speed.update(target_speed, speed, p, dt)
        return _Guidance(
            command=ActuatorCommand(steer * p.rudder_limit_rad, throttle),
            nav_bearing_rad=l1.nav_bearing_rad,
            target_bearing_rad=math.atan2(target[1] - self._pos[1], target[0] - self._pos[0]),
            xtrack_error_m=l1.xtrack_error_m,
            wp_dist_m=math.dist(self._pos, target),
            target_speed_m_s=target_speed,
            desired_turn_rate_rad_s=rate,
        )

    def _station_keep(self, meas: Measurement, p: NavParams, point: tuple[float, float], dt: float) -> _Guidance:
        """Hold a point like Rover's loiter for boats: drive back slowly when drifted beyond the loiter radius."""
        dn, de = point[0] - self._pos[0], point[1] - self._pos[1]
        dist = math.hypot(dn, de)
        bearing = math.atan2(de, dn)
        if dist <= p.loiter_radius_m:
            self._speed.reset()
            return _Guidance(ActuatorCommand(0.0, 0.0), bearing, bearing, wp_dist_m=dist)
        # speed grows with the distance outside the radius, up to cruise
        target_speed = min(p.cruise_speed_m_s, 0.3 * (dist - p.loiter_radius_m) + 0.3)
        heading_error = math.atan2(math.sin(bearing - meas.heading_rad), math.cos(bearing - meas.heading_rad))
        if abs(heading_error) > math.pi / 2:
            # the point is behind: back towards it, as Rover's loiter may (a rudder without slipstream barely
            # steers astern, so keep it centred and let the heading be)
            self._turn.reset()
            self._speed.reset()
            rate, steer = 0.0, 0.0
            throttle = -_REVERSE_THROTTLE * min(1.0, (dist - p.loiter_radius_m) / p.loiter_radius_m + 0.3)
        else:
            rate = 1.0 * heading_error
            steer = self._turn.update(rate, meas.yaw_rate_rad_s, meas.surge_m_s, p.cruise_speed_m_s, p, dt)
            throttle = max(0.0, self._speed.update(target_speed * math.cos(heading_error), meas.surge_m_s, p, dt))
        command = ActuatorCommand(steer * p.rudder_limit_rad, throttle)
        return _Guidance(command, bearing, bearing, wp_dist_m=dist, target_speed_m_s=target_speed,
                         desired_turn_rate_rad_s=rate)  # fmt: skip
