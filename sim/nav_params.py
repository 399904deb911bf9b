"""The simulated flight controller's navigator parameters (``NavParams``), in a module of their own.

The navigator (``sim.navigator``), its low-level controllers (``sim.steering``) and the mission sequencer
(``sim.mission_sequencer``) all read them, and the flight controller (``sim.flight_controller``, ``sim.params``)
builds them from its ArduPilot-named parameter table: keeping them here lets every one of those import them one
way, with no module circle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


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
        for name in ("wp_radius_m", "l1_period_s", "l1_damping", "cruise_speed_m_s", "rudder_limit_rad",
                     "loiter_radius_m"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"NavParams.{name} = {getattr(self, name)!r} must be > 0")
