"""On-board sensors: GPS position and velocity, compass heading, gyro yaw rate, with seeded white noise.

``Measurement`` is what the flight controller knows about the boat (and puts into GLOBAL_POSITION_INT, ATTITUDE,
VFR_HUD, GPS_RAW_INT ...). Noise is zero-mean Gaussian with the standard deviations of ``SensorConfig``; with all of
them zero the measurement is the true state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.config import SensorConfig
from sim.vessel import ActuatorCommand, VesselState
from usvcore.geo import LocalFrame


@dataclass(frozen=True)
class Measurement:
    """One sensor reading at ``time_s`` (simulated clock). Angles in radians, heading wrapped to (-pi, pi]."""

    time_s: float
    lat_deg: float
    lon_deg: float
    north_m: float
    east_m: float
    heading_rad: float
    yaw_rate_rad_s: float
    ground_speed_m_s: float
    course_rad: float
    vel_north_m_s: float
    vel_east_m_s: float
    surge_m_s: float  # speed through the water along the bow (a paddle-wheel log; noise-free)
    rudder_rad: float  # actual rudder angle (servo feedback)
    throttle: float  # last commanded throttle, -1..1
    rudder_cmd_rad: float  # last commanded rudder angle


class Sensors:
    """Turns the true state into a noisy ``Measurement``; all noise from one seeded Generator."""

    def __init__(self, cfg: SensorConfig, frame: LocalFrame, rng: np.random.Generator):
        self.cfg = cfg
        self.frame = frame
        self._rng = rng
        self._heading_std = math.radians(cfg.heading_noise_deg)
        self._rate_std = math.radians(cfg.yaw_rate_noise_deg_s)
        self._noisy = any((cfg.gps_noise_m, cfg.gps_speed_noise_m_s, cfg.heading_noise_deg, cfg.yaw_rate_noise_deg_s))

    def measure(
        self, time_s: float, state: VesselState, command: ActuatorCommand, current_ne: tuple[float, float]
    ) -> Measurement:
        psi = state.heading_rad
        c, s = math.cos(psi), math.sin(psi)
        vn = state.u_m_s * c - state.v_m_s * s + current_ne[0]
        ve = state.u_m_s * s + state.v_m_s * c + current_ne[1]
        north, east, heading, rate = state.north_m, state.east_m, psi, state.r_rad_s
        if self._noisy:
            n = self._rng.standard_normal(6)
            north += self.cfg.gps_noise_m * n[0]
            east += self.cfg.gps_noise_m * n[1]
            vn += self.cfg.gps_speed_noise_m_s * n[2]
            ve += self.cfg.gps_speed_noise_m_s * n[3]
            heading = math.atan2(math.sin(psi + self._heading_std * n[4]), math.cos(psi + self._heading_std * n[4]))
            rate += self._rate_std * n[5]
        lat, lon = self.frame.to_wgs84(north, east)
        return Measurement(
            time_s=time_s, lat_deg=lat, lon_deg=lon, north_m=north, east_m=east, heading_rad=heading,
            yaw_rate_rad_s=rate, ground_speed_m_s=math.hypot(vn, ve), course_rad=math.atan2(ve, vn),
            vel_north_m_s=vn, vel_east_m_s=ve, surge_m_s=state.u_m_s, rudder_rad=state.rudder_rad,
            throttle=command.throttle, rudder_cmd_rad=command.rudder_rad,
        )  # fmt: skip
