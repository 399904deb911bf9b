"""Low-level controllers of the simulated flight controller, the way ArduPilot Rover structures them.

- ``l1_lateral_acceleration``: the L1 guidance law (Park, Deyst, How 2004; ArduPilot ``AP_L1_Control``):
  ``L1 = damping * period * V / pi``, ``a_lat = 4 damping^2 V^2 / L1 * sin(eta)``, with ``eta`` the angle between
  the ground velocity and the line to a reference point on the track L1 ahead. Using the ground velocity (not the
  heading) makes the boat crab into a cross current. As ArduPilot's ``AP_L1_Control``: ``eta`` is bounded to
  +/-90 deg before ``sin`` (a target behind commands the full turn, not none); below 0.1 m/s the velocity is taken
  along the heading (a boat at rest still knows which way it points); and while the target is behind (more than
  120 deg off the bow) and ``|eta|`` stays beyond 162 deg, a change of sign of ``eta`` is ignored, so the turn the
  boat started is finished rather than reversed every step (the sway of a 3-DOF hull swings the course the "wrong"
  way for a moment when the rudder goes over). Exactly astern (``|eta|`` within ``ASTERN_TIE_RAD`` of 180 deg,
  which noise-free sensors give) the boat turns towards the side of the bow the target is on (a boat at rest in a
  current has its course along the current, not its bow), and to starboard when it is exactly astern of the bow
  too: always the same side, not the sign of a rounding error.
- ``TurnRateController``: desired turn rate -> steering -1..1 as ``ATC_STR_RAT_FF/P/I/IMAX/MAX`` do, the
  feed-forward scaled by cruise speed / speed because the boat's rudder gain grows with speed (Nomoto K ~ U).
- ``SpeedController``: target speed -> throttle -1..1, cruise-throttle feed-forward + PI (``ATC_SPEED_P/I/IMAX``).
Pure: they keep only their integrators.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from usvcore.angles import wrap_pi
from usvcore.frozen_init import dict_init
from usvcore.segment import Segment, segment_errors

if TYPE_CHECKING:  # the gains live in the navigator's parameters
    from sim.nav_params import NavParams

_MIN_GROUND_SPEED_M_S = 0.1  # L1 works with at least this speed (ArduPilot's floor), so a stopped boat still steers
_MIN_L1_M = 0.5  # shortest L1 distance
_CAPTURE_SIN = 0.7071  # sin(45 deg): the largest track intercept angle, and "far behind the start" (135 deg)
_FF_MIN_SPEED_SHARE = 0.3  # the turn-rate feed-forward's speed scaling stops growing below 30 % of cruise speed
_ETA_LIMIT_RAD = math.pi / 2  # the angle the L1 law acts on is bounded to +/-90 deg (ArduPilot)
_INDECISION_ETA_RAD = 0.9 * math.pi  # beyond 162 deg a change of sign of eta is indecision, not a new decision
_INDECISION_BEARING_RAD = math.radians(120.0)  # ... while the target is this far or more off the bow
#: |eta| this close to 180 deg counts as exactly astern: the side is then chosen (``decide_side``), not left to the
#: sign of a rounding error
ASTERN_TIE_RAD = 1e-9


@dict_init  # built every navigation step
@dataclass(frozen=True)
class L1Result:
    """Lateral acceleration demand (m/s^2, + = to starboard) and the geometry for NAV_CONTROLLER_OUTPUT."""

    lateral_accel_m_s2: float
    xtrack_error_m: float  # signed: + = boat is right (starboard side) of the track A -> B
    nav_bearing_rad: float  # the bearing the L1 law steers towards
    along_track_m: float  # distance travelled from the start along the leg
    remaining_m: float  # along-track distance still to go (negative once past the end's perpendicular)
    eta_rad: float = 0.0  # the angle to the L1 point, before the +/-90 deg bound: pass it back as ``last_eta_rad``


def l1_lateral_acceleration(
    pos: tuple[float, float],
    vel: tuple[float, float],
    heading_rad: float,
    segment: Segment,
    period_s: float,
    damping: float,
    last_eta_rad: float = 0.0,
) -> L1Result:
    """L1 guidance along ``segment`` (North-East metres), as ArduPilot's ``update_waypoint``.

    The cross-track and along-track errors are the Serret-Frenet ones of ``usvcore.segment.segment_errors``.
    ``last_eta_rad`` is the previous step's ``L1Result.eta_rad`` (0 when the law was not running): it keeps a turn
    away from a target behind going the way it started (see the module docstring).
    """
    speed = math.hypot(vel[0], vel[1])
    if speed < _MIN_GROUND_SPEED_M_S:  # too slow for the GPS course to mean anything: use the heading
        speed = _MIN_GROUND_SPEED_M_S
        vel = (speed * math.cos(heading_rad), speed * math.sin(heading_rad))
    l1 = max(damping * period_s * speed / math.pi, _MIN_L1_M)
    k_l1 = 4.0 * damping * damping
    err = segment_errors(segment, pos[0], pos[1], heading_rad)
    un, ue = math.cos(err.tangent_rad), math.sin(err.tangent_rad)
    dn, de = pos[0] - segment.start_n, pos[1] - segment.start_e
    dist_a = math.hypot(dn, de)
    course = math.atan2(vel[1], vel[0])
    if not segment.is_degenerate and dist_a > l1 and err.along_track_m / max(dist_a, 1.0) < -_CAPTURE_SIN:
        # far behind the leg's start: head for it first
        nav_bearing = math.atan2(-de, -dn)
        eta = nav_bearing - course
    else:
        xtrack_vel = vel[1] * un - vel[0] * ue  # + when moving to the right of the track
        along_vel = vel[0] * un + vel[1] * ue
        eta2 = math.atan2(-xtrack_vel, along_vel)
        eta1 = math.asin(max(-_CAPTURE_SIN, min(_CAPTURE_SIN, -err.cross_track_m / l1)))  # at most 45 deg intercept
        eta = eta1 + eta2
        nav_bearing = err.tangent_rad + eta1
    eta = wrap_pi(eta)
    if abs(eta) > _INDECISION_ETA_RAD:  # else decide_side keeps eta as it is: no need for the angles off the bow
        off_bow = wrap_pi(nav_bearing - heading_rad), wrap_pi(err.bearing_to_end_rad - heading_rad)
        eta = decide_side(eta, last_eta_rad, *off_bow)
    bounded = max(-_ETA_LIMIT_RAD, min(_ETA_LIMIT_RAD, eta))
    accel = k_l1 * speed * speed / l1 * math.sin(bounded)
    return L1Result(accel, err.cross_track_m, wrap_pi(nav_bearing), err.along_track_m, err.remaining_m, eta)


def decide_side(eta_rad: float, last_eta_rad: float, nav_off_bow_rad: float, target_off_bow_rad: float) -> float:
    """Which way to turn: ``eta_rad`` (wrapped), or ``last_eta_rad`` where ``eta_rad`` merely flipped sign behind.

    ArduPilot's ``_prevent_indecision``: when ``eta`` and the previous step's ``eta`` are both beyond 162 deg with
    opposite signs and the target (``target_off_bow_rad``, its bearing minus the heading) is more than 120 deg off
    the bow, the previous decision stands. A tie (``eta`` within ``ASTERN_TIE_RAD`` of 180 deg: the L1 point
    exactly behind the course over ground) goes to the side the L1 point is on off the bow (``nav_off_bow_rad``,
    which differs from ``eta`` when a current sets the course), and to starboard (+pi) when that is a tie too;
    the rule above may still keep a turn already under way.
    """
    if math.pi - abs(eta_rad) < ASTERN_TIE_RAD:
        port = nav_off_bow_rad < 0.0 and math.pi - abs(nav_off_bow_rad) >= ASTERN_TIE_RAD
        eta_rad = -math.pi if port else math.pi
    if (
        abs(eta_rad) > _INDECISION_ETA_RAD
        and abs(last_eta_rad) > _INDECISION_ETA_RAD
        and abs(target_off_bow_rad) > _INDECISION_BEARING_RAD
        and eta_rad * last_eta_rad < 0.0
    ):
        return last_eta_rad
    return eta_rad


class TurnRateController:
    """Turn rate (rad/s) -> steering -1..1, ArduPilot ``ATC_STR_RAT_*`` style (FF + PI, integrator clamp)."""

    def __init__(self) -> None:
        self.integrator = 0.0

    def reset(self) -> None:
        self.integrator = 0.0

    def update(
        self,
        desired_rad_s: float,
        measured_rad_s: float,
        speed_m_s: float,
        cruise_speed_m_s: float,
        gains: NavParams,
        dt: float,
    ) -> float:
        max_rate = math.radians(gains.str_rat_max_deg_s)
        desired = max(-max_rate, min(max_rate, desired_rad_s))
        scale = cruise_speed_m_s / max(abs(speed_m_s), _FF_MIN_SPEED_SHARE * cruise_speed_m_s)
        error = desired - measured_rad_s
        out_unlimited = gains.str_rat_ff * desired * scale + gains.str_rat_p * error + self.integrator
        # integrate only while the output is not saturated in the same direction (anti-windup)
        if dt > 0.0 and not (abs(out_unlimited) >= 1.0 and error * out_unlimited > 0.0):
            lim = gains.str_rat_imax
            self.integrator = max(-lim, min(lim, self.integrator + gains.str_rat_i * error * dt))
        out = gains.str_rat_ff * desired * scale + gains.str_rat_p * error + self.integrator
        return max(-1.0, min(1.0, out))


class SpeedController:
    """Target speed (m/s) -> throttle -1..1: cruise-throttle feed-forward + PI (``ATC_SPEED_*``)."""

    def __init__(self) -> None:
        self.integrator = 0.0

    def reset(self) -> None:
        self.integrator = 0.0

    def update(self, target_m_s: float, speed_m_s: float, gains: NavParams, dt: float) -> float:
        if target_m_s == 0.0:
            self.integrator = 0.0
            return 0.0
        ff = gains.cruise_throttle * target_m_s / gains.cruise_speed_m_s
        error = target_m_s - speed_m_s
        out_unlimited = ff + gains.speed_p * error + self.integrator
        if dt > 0.0 and not (abs(out_unlimited) >= 1.0 and error * out_unlimited > 0.0):
            lim = gains.speed_imax
            self.integrator = max(-lim, min(lim, self.integrator + gains.speed_i * error * dt))
        return max(-1.0, min(1.0, ff + gains.speed_p * error + self.integrator))
