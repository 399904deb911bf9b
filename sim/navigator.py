"""The simulated flight controller's navigator: what AUTO, GUIDED, RTL and HOLD fly, ArduPilot Rover style.

Pure logic: ``update(measurement, params)`` turns a sensor reading into an actuator command plus what the flight
controller reports (NAV_CONTROLLER_OUTPUT fields, MISSION_CURRENT seq, reached items, STATUSTEXT messages).
It is the baseline the companion's MPC has to beat.

The navigator holds the modes (``Activity``), the vehicle's home (the one source of truth: DO_SET_HOME items, RTL
and local-frame items all use ``Navigator.home``) and the guidance: L1 along the active leg (``sim.steering``), then
a turn-rate controller on the rudder and a speed controller on the throttle, or station keeping at a point. Which
leg is active in AUTO is decided by ``sim.mission_sequencer.MissionSequencer`` (ArduPilot's ``AP_Mission`` rules).
A target behind the boat (AUTO, GUIDED or RTL) gets a full-rate turn the shorter way, to starboard when exactly
astern, and the turn is not reversed half-way (``sim.steering.decide_side``). The tuning is ``sim.nav_params.NavParams``
(importable from here too).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

from sim.mission_sequencer import Leg, MissionSequencer, arrived
from sim.nav_params import NavParams
from sim.sensors import Measurement
from sim.steering import SpeedController, TurnRateController, l1_lateral_acceleration
from sim.vessel import ActuatorCommand
from usvcore.frozen_init import dict_init
from usvcore.geo import LocalFrame, check_lat_lon
from usvcore.mission import MissionItem

GRAVITY_M_S2 = 9.81
_REVERSE_THROTTLE = 0.5  # station keeping: most astern throttle when the point is behind
_REVERSE_MIN_SHARE = 0.3  # station keeping astern: share of _REVERSE_THROTTLE just outside the loiter radius
_MIN_GUIDANCE_SPEED_M_S = 0.3  # speeds below this are treated as this in rate = a_lat / V and when braking
_STATION_SPEED_GAIN_1_S = 0.3  # station keeping: target speed per metre outside the loiter radius
_STATION_HEADING_GAIN_1_S = 1.0  # station keeping: desired turn rate per radian of heading error


class Activity(enum.Enum):
    """What the navigator is doing now."""

    IDLE = "motors stopped, rudder centred (HOLD)"
    MISSION = "flying the mission (AUTO)"
    GOTO = "driving to a point, then holding it (GUIDED)"
    RATE = "following a turn rate and throttle (GUIDED attitude target)"
    RTL = "returning to home, then holding it"
    STATION = "holding position at a point"


@dict_init  # built every navigation step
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
    home_changed: bool = False  # ``Navigator.home`` moved since the last update (a DO_SET_HOME item, set_home)

    @property
    def mavlink_xtrack_error_m(self) -> float:
        """NAV_CONTROLLER_OUTPUT.xtrack_error with ArduPilot's sign: + = LEFT of the track.

        ArduPilot computes ``vehicle_from_origin % track_unit`` (AR_WPNav::calc_crosstrack_error, and
        AP_L1_Control::update_waypoint), with ``a % b = a.x b.y - a.y b.x`` in North-East: a vehicle east of a
        northbound leg (right of it) reports a negative error. ``xtrack_error_m`` is ``autopilot.path``'s + = right.
        """
        return -self.xtrack_error_m


@dict_init
@dataclass(frozen=True)
class _Guidance:
    """What one control step decided: the command and the geometry it was computed from."""

    command: ActuatorCommand
    nav_bearing_rad: float
    target_bearing_rad: float
    xtrack_error_m: float = 0.0
    wp_dist_m: float = 0.0
    target_speed_m_s: float = 0.0
    desired_turn_rate_rad_s: float = 0.0


class Navigator:
    """ArduPilot-Rover-like navigation on a local North-East frame around ``frame`` (the simulator's home)."""

    def __init__(self, frame: LocalFrame, params: NavParams | None = None):
        self.frame = frame
        self._home: tuple[float, float] = (frame.lat0_deg, frame.lon0_deg)
        self._home_changed = False
        self.activity = Activity.IDLE
        self._mission = MissionSequencer(frame, self)
        self._leg: Leg | None = None  # the GUIDED / RTL target (AUTO flies ``self._mission.leg``)
        self._finished = False
        self._speed_override: float | None = None
        self._station: tuple[float, float] | None = None
        self._rate_target = (0.0, 0.0)
        self._turn = TurnRateController()
        self._speed = SpeedController()
        self._last_eta = 0.0  # the L1 law's previous eta (its turn decision); 0 while it is not steering
        self._last_time: float | None = None
        self._pos = (0.0, 0.0)
        self._pending_messages: list[str] = []
        self._pending_reached: list[int] = []
        self._params = params or NavParams()  # the last update's parameters (the flight controller's table)

    # --- home: the one source of truth -----------------------------------------------------------------------
    @property
    def home(self) -> tuple[float, float]:
        """Home (lat, lon in degrees): where RTL goes and what local-frame mission items are relative to."""
        return self._home

    @home.setter
    def home(self, lat_lon: tuple[float, float]) -> None:
        self.set_home(*lat_lon)

    def set_home(self, lat_deg: float, lon_deg: float) -> None:
        """Move home (MAV_CMD_DO_SET_HOME, or a DO_SET_HOME mission item); ValueError naming a bad coordinate."""
        check_lat_lon(lat_deg, lon_deg)
        if (lat_deg, lon_deg) != self._home:
            self._home = (float(lat_deg), float(lon_deg))
            self._home_changed = True

    # --- commands from the flight controller ---------------------------------------------------------------
    def start_mission(self, items: Sequence[MissionItem], current_seq: int = 1) -> None:
        """Fly ``items`` (``items[0]`` is home) from ``current_seq`` on; the first update starts it."""
        self._mission.start(items, current_seq)
        self._speed_override = None  # AUTO starts at WP_SPEED, as Rover does
        self._finished = False
        self.activity = Activity.MISSION

    def set_current(self, seq: int) -> None:
        """MISSION_SET_CURRENT: continue the mission from item ``seq`` (takes effect at the next update)."""
        self._mission.set_current(seq, restart=self.activity is Activity.MISSION)
        self._finished = False

    def goto(self, lat_deg: float, lon_deg: float) -> None:
        """GUIDED: drive from here to the point, then hold it."""
        target = self.frame.to_ne(lat_deg, lon_deg)
        self._leg = Leg(seq=self.current_seq, origin=self._pos, target=target, hold_s=math.inf)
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
        """RTL: drive to ``Navigator.home``, then hold there.

        ``home`` (lat, lon) is accepted for callers that keep a copy; it moves the navigator's home first (the
        one source of truth), so passing the same value is harmless.
        """
        if home is not None:
            self.set_home(*home)
        target = self.frame.to_ne(*self._home)
        self._leg = Leg(seq=self.current_seq, origin=self._pos, target=target, hold_s=math.inf, is_rtl=True)
        self.activity = Activity.RTL
        self._finished = False

    def set_speed(self, speed_m_s: float) -> None:
        """DO_CHANGE_SPEED / MAV_CMD_DO_CHANGE_SPEED: new target speed (<= 0 means no change)."""
        if math.isfinite(speed_m_s) and speed_m_s > 0.0:
            self._speed_override = speed_m_s

    def turn_rate_command(self, yaw_rate_rad_s: float, thrust: float) -> None:
        """GUIDED SET_ATTITUDE_TARGET: follow a body yaw rate at ``thrust`` (-1..1) times the default speed, as Rover's
        ``handle_set_attitude_target`` reads it (target speed = thrust * WP_SPEED, CRUISE_SPEED when that is 0), the
        speed held by the speed controller like any other target speed."""
        self._rate_target = (float(yaw_rate_rad_s), max(-1.0, min(1.0, float(thrust))))
        self.activity = Activity.RATE

    @property
    def current_seq(self) -> int:
        return self._mission.current_seq

    @property
    def target_speed_m_s(self) -> float:
        return self._speed_override if self._speed_override is not None else self._params.cruise_speed_m_s

    # --- what the mission sequencer reads and does (``sim.mission_sequencer.SequencerHost``) -------------------
    @property
    def position_ne(self) -> tuple[float, float]:
        return self._pos

    def mission_speed(self, speed_m_s: float) -> None:
        self._speed_override = speed_m_s

    def say(self, text: str) -> None:
        self._pending_messages.append(text)

    def item_reached(self, seq: int) -> None:
        self._pending_reached.append(seq)

    def mission_finished(self, end_ne: tuple[float, float]) -> None:
        """Mission end: keep station at the last target (Rover with a boat holds position) and report finished."""
        self._station = end_ne
        self.activity = Activity.STATION
        self._finished = True

    # --- the step ----------------------------------------------------------------------------------------------
    def update(self, meas: Measurement, params: NavParams | None = None) -> NavOutput:
        """One navigation step on a fresh measurement (dt from the measurement's simulated timestamps)."""
        p = self._params = params or self._params
        dt = 0.0 if self._last_time is None else max(0.0, meas.time_s - self._last_time)
        self._last_time = meas.time_s
        self._pos = self.frame.to_ne(meas.lat_deg, meas.lon_deg)
        vel = (meas.vel_north_m_s, meas.vel_east_m_s)
        if self.activity is Activity.MISSION:
            self._mission.update(meas, p)
        elif self.activity in (Activity.GOTO, Activity.RTL) and self._leg is not None:
            self._check_guided_arrival(self._leg, meas, p)

        g = self._control(meas, p, vel, dt)
        messages, self._pending_messages = tuple(self._pending_messages), []
        reached, self._pending_reached = tuple(self._pending_reached), []
        home_changed, self._home_changed = self._home_changed, False
        return NavOutput(
            command=g.command, current_seq=self.current_seq, reached=reached, messages=messages,
            xtrack_error_m=g.xtrack_error_m, nav_bearing_rad=g.nav_bearing_rad, target_bearing_rad=g.target_bearing_rad,
            wp_dist_m=g.wp_dist_m, finished=self._finished, target_speed_m_s=g.target_speed_m_s,
            desired_turn_rate_rad_s=g.desired_turn_rate_rad_s, activity=self.activity, home_changed=home_changed,
        )  # fmt: skip

    def _check_guided_arrival(self, leg: Leg, meas: Measurement, p: NavParams) -> None:
        if leg.arrived_at_s is None and arrived(leg, self._pos, p.wp_radius_m):
            leg.arrived_at_s = meas.time_s
            if leg.is_rtl:
                self.say("Reached home")
                self._finished = True
            else:
                self.say("Reached destination")

    # --- guidance and control ------------------------------------------------------------------------------------
    def _control(self, meas: Measurement, p: NavParams, vel: tuple[float, float], dt: float) -> _Guidance:
        speed = meas.ground_speed_m_s
        target_speed = min(self.target_speed_m_s, p.speed_max_m_s)
        act = self.activity
        self._last_eta, last_eta = 0.0, self._last_eta  # set again below only while L1 steers
        if act is Activity.IDLE:
            self._turn.reset()
            self._speed.reset()
            return _Guidance(ActuatorCommand(0.0, 0.0), meas.heading_rad, meas.heading_rad)
        if act is Activity.RATE:
            rate, thrust = self._rate_target
            rate_speed = thrust * p.cruise_speed_m_s
            steer = self._turn.update(rate, meas.yaw_rate_rad_s, meas.surge_m_s, p.cruise_speed_m_s, p, dt)
            throttle = self._speed.update(rate_speed, meas.surge_m_s, p, dt)
            command = ActuatorCommand(steer * p.rudder_limit_rad, throttle)
            return _Guidance(command, meas.heading_rad, meas.heading_rad, target_speed_m_s=rate_speed,
                             desired_turn_rate_rad_s=rate)  # fmt: skip
        leg = self._mission.leg if act is Activity.MISSION else self._leg
        if leg is None or leg.arrived_at_s is not None:
            if leg is not None:
                return self._station_keep(meas, p, leg.target, dt)
            if self._station is None:
                self._station = self._pos
            return self._station_keep(meas, p, self._station, dt)
        target = leg.target
        l1 = l1_lateral_acceleration(
            self._pos, vel, meas.heading_rad, leg.segment, p.l1_period_s, p.l1_damping, last_eta_rad=last_eta
        )
        self._last_eta = l1.eta_rad
        max_acc = p.turn_max_g * GRAVITY_M_S2
        accel = max(-max_acc, min(max_acc, l1.lateral_accel_m_s2))
        rate = accel / max(speed, _MIN_GUIDANCE_SPEED_M_S)
        steer = self._turn.update(rate, meas.yaw_rate_rad_s, meas.surge_m_s, p.cruise_speed_m_s, p, dt)
        if leg.stops:  # slow down to stop at the point rather than coast past it
            braking = math.sqrt(2.0 * p.stop_decel_m_s2 * math.dist(self._pos, target))
            target_speed = min(target_speed, max(_MIN_GUIDANCE_SPEED_M_S, braking))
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
        target_speed = min(
            p.cruise_speed_m_s, _STATION_SPEED_GAIN_1_S * (dist - p.loiter_radius_m) + _MIN_GUIDANCE_SPEED_M_S
        )
        heading_error = math.atan2(math.sin(bearing - meas.heading_rad), math.cos(bearing - meas.heading_rad))
        if abs(heading_error) > math.pi / 2:
            # the point is behind: back towards it, as Rover's loiter may (a rudder without slipstream barely
            # steers astern, so keep it centred and let the heading be)
            self._turn.reset()
            self._speed.reset()
            rate, steer = 0.0, 0.0
            outside = (dist - p.loiter_radius_m) / p.loiter_radius_m
            throttle = -_REVERSE_THROTTLE * min(1.0, outside + _REVERSE_MIN_SHARE)
        else:
            rate = _STATION_HEADING_GAIN_1_S * heading_error
            steer = self._turn.update(rate, meas.yaw_rate_rad_s, meas.surge_m_s, p.cruise_speed_m_s, p, dt)
            throttle = max(0.0, self._speed.update(target_speed * math.cos(heading_error), meas.surge_m_s, p, dt))
        command = ActuatorCommand(steer * p.rudder_limit_rad, throttle)
        return _Guidance(command, bearing, bearing, wp_dist_m=dist, target_speed_m_s=target_speed,
                         desired_turn_rate_rad_s=rate)  # fmt: skip
