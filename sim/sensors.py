"""On-board sensors as a flight controller reports them: GNSS position and velocity, heading, gyro yaw rate, seeded.

``Measurement`` is what the flight controller knows about the boat (and puts into GLOBAL_POSITION_INT, ATTITUDE,
VFR_HUD, GPS_RAW_INT ...). The noise follows a preset of :mod:`usvcore.sensors` (the companion's estimator knows
the same presets), per axis:

    position = true + b_p + w_p,   b_p(t + h) = a b_p(t) + sigma_gm sqrt(1 - a^2) xi,   a = exp(-h / tau_p)

a first-order Gauss-Markov wander b_p (the EKF's smoothing and lag, multipath) and a white part w_p drawn anew at
each GNSS update and held until the next (the EKF's output moves with the boat between fixes, its error jumps at a
fix); the velocity error likewise. Heading carries white noise at every reading; the gyro white noise plus a bias
(drawn once from the preset's turn-on spread, then a random walk). ``SensorConfig``'s extra white standard
deviations are added on top. With the ``ideal`` preset and no extra noise the measurement is the true state.

The receiver reports its grade as ArduPilot's GPS_RAW_INT does (``usvcore.gnss_grades.sensor_accuracies``: fix
type 6 for an RTK-grade fix, 3 otherwise, and the true accuracies, extra noise included). ``SensorConfig.schedule``
changes the grade mid-run (RTK lost under a bridge): from its time on, the noise is the new grade's; the wander
keeps its normalised value (``b_p / sigma_gm``), so the reported position jumps by what the two grades' wanders
differ by, as a receiver's does when it loses or regains its RTK fix; the gyro (the IMU) keeps its noise and bias.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.config import SensorConfig
from sim.vessel import ActuatorCommand, VesselState
from usvcore.frozen_init import dict_init
from usvcore.geo import LocalFrame
from usvcore.gnss_grades import sensor_accuracies
from usvcore.sensors import SensorModel, sensor_preset

#: normals drawn from the generator per numpy call; taken one by one in the generator's order, so a seed gives the
#: same noise whatever the block size (a numpy call costs a microsecond, a reading takes two to nine normals)
_NORMAL_BLOCK = 256


class NormalStream:
    """The standard normals of ``rng`` in its own order, drawn ``_NORMAL_BLOCK`` at a time (the hot loop's source)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._left: list[float] = []  # the block's normals not yet taken, last first

    def take(self) -> float:
        if not self._left:
            block = self._rng.standard_normal(_NORMAL_BLOCK).tolist()
            block.reverse()
            self._left = block
        return self._left.pop()


@dict_init  # built at every reading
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
    # the receiver's report (GPS_RAW_INT): fix type, accuracies in mm, mm/s, degE5 (0 = unknown)
    fix_type: int = 3
    h_acc_mm: int = 0
    vel_acc_mm_s: int = 0
    hdg_acc_deg_e5: int = 0
    # the last fix's horizontal innovation as an EKF sees it (sim.ekf_status): its error's change from the fix before
    position_innovation_m: float = 0.0
    velocity_innovation_m_s: float = 0.0


class Sensors:
    """Turns the true state into a noisy ``Measurement``; all noise from one seeded Generator.

    The noise processes advance with the simulated time between readings (several readings at one instant see
    the same errors except the heading's and gyro's white parts)."""

    def __init__(self, cfg: SensorConfig, frame: LocalFrame, rng: np.random.Generator):
        self.cfg = cfg
        self.frame = frame
        self._normal = NormalStream(rng).take
        self._schedule = list(cfg.grade_changes)
        self._noisy = False
        self._set_grade(sensor_preset(cfg.preset))
        # state of the noise processes: wander (n, e), held white fix errors (pos n, e, vel n, e), gyro bias
        self._time: float | None = None
        self._next_fix = -math.inf
        self._wander_ne = [0.0, 0.0]
        self._fix = [0.0, 0.0, 0.0, 0.0]
        self._last_fix_error: tuple[float, float, float, float] | None = None  # pos n, e, vel n, e at the last fix
        self._innovation = (0.0, 0.0)  # the last fix's position (m) and velocity (m/s) innovation
        self._bias = 0.0
        if self._noisy or self._schedule:
            normal = self._normal
            if self._wander:
                self._wander_ne = [self._wander * normal(), self._wander * normal()]
            self._bias = self.model.gyro_bias_rad_s * normal()

    def _set_grade(self, model: SensorModel) -> None:
        """The noise levels of a grade (with the config's extra white noise on top); the processes' states stay."""
        cfg = self.cfg
        self.model = model
        self._white_pos = math.hypot(model.position_white_m, cfg.gps_noise_m)
        self._white_vel = math.hypot(model.velocity_std_m_s, cfg.gps_speed_noise_m_s)
        self._heading_std = math.hypot(model.heading_std_rad, math.radians(cfg.heading_noise_deg))
        self._rate_std = math.hypot(model.gyro_std_rad_s, math.radians(cfg.yaw_rate_noise_deg_s))
        self._wander = model.position_wander_m
        self._wander_time = model.position_wander_time_s
        self._wander_h, self._wander_ak = -1.0, (0.0, 0.0)  # the wander's (a, k) for the last step h
        self._bias_walk = model.gyro_bias_walk_rad_s_sqrt_s
        self._fix_period = 1.0 / model.gnss_rate_hz
        self._noisy = self._noisy or any((self._white_pos, self._white_vel, self._heading_std, self._rate_std,
                                          self._wander, model.gyro_bias_rad_s, self._bias_walk))  # fmt: skip
        reported = model.with_(position_white_m=self._white_pos, velocity_std_m_s=self._white_vel,
                               heading_std_rad=self._heading_std)  # fmt: skip
        self.fix_type, self.h_acc_mm, self.vel_acc_mm_s, self.hdg_acc_deg_e5 = sensor_accuracies(reported)

    def _change_grade(self, time_s: float) -> None:
        while self._schedule and time_s >= self._schedule[0][0]:
            _, name = self._schedule.pop(0)
            old_wander, imu = self._wander, self.model
            # the receiver changes, not the IMU: the gyro keeps its noise and bias
            self._set_grade(sensor_preset(name).with_(gyro_std_rad_s=imu.gyro_std_rad_s,
                                                      gyro_bias_rad_s=imu.gyro_bias_rad_s,
                                                      gyro_bias_walk_rad_s_sqrt_s=imu.gyro_bias_walk_rad_s_sqrt_s))
            if old_wander > 0.0:  # the same normalised wander at the new grade's spread
                self._wander_ne = [w * self._wander / old_wander for w in self._wander_ne]
            elif self._wander:  # from a grade without wander: a stationary draw
                self._wander_ne = [self._wander * self._normal(), self._wander * self._normal()]
            self._next_fix = -math.inf  # the new grade's first fix now

    @property
    def gyro_bias_rad_s(self) -> float:
        """The gyro's bias now (for comparing with the companion's estimate)."""
        return self._bias

    @property
    def position_error_ne_m(self) -> tuple[float, float]:
        """The reported position's error now (wander plus the held white part), north and east."""
        return self._wander_ne[0] + self._fix[0], self._wander_ne[1] + self._fix[1]

    @property
    def position_wander_ne_m(self) -> tuple[float, float]:
        """The slow part of the position error now (the Gauss-Markov wander), north and east: what a filter
        cannot average away, so the floor under any hold of a point on these sensors."""
        return self._wander_ne[0], self._wander_ne[1]

    def _advance(self, time_s: float) -> None:
        normal = self._normal
        h = 0.0 if self._time is None else max(0.0, time_s - self._time)
        self._time = time_s
        if h > 0.0:
            if self._wander:
                if h != self._wander_h:  # readings come at one period: exp and sqrt once
                    a = math.exp(-h / self._wander_time)
                    self._wander_h, self._wander_ak = h, (a, self._wander * math.sqrt(1.0 - a * a))
                a, k = self._wander_ak
                wander = self._wander_ne
                self._wander_ne = [a * wander[0] + k * normal(), a * wander[1] + k * normal()]
            if self._bias_walk:
                self._bias += self._bias_walk * math.sqrt(h) * normal()
        if time_s >= self._next_fix:  # a new GNSS fix: new white errors, held until the next one
            wp, wv = self._white_pos, self._white_vel
            self._fix = [wp * normal(), wp * normal(), wv * normal(), wv * normal()]
            error = (self._wander_ne[0] + self._fix[0], self._wander_ne[1] + self._fix[1], self._fix[2], self._fix[3])
            last = self._last_fix_error
            if last is not None:
                self._innovation = (math.hypot(error[0] - last[0], error[1] - last[1]),
                                    math.hypot(error[2] - last[2], error[3] - last[3]))  # fmt: skip
            self._last_fix_error = error
            # fixes on the receiver's own grid (a late reading does not shift it)
            period = self._fix_period
            self._next_fix = (math.floor(time_s / period + 1e-9) + 1.0) * period

    def measure(
        self, time_s: float, state: VesselState, command: ActuatorCommand, current_ne: tuple[float, float]
    ) -> Measurement:
        psi = state.heading_rad
        c, s = math.cos(psi), math.sin(psi)
        vn = state.u_m_s * c - state.v_m_s * s + current_ne[0]
        ve = state.u_m_s * s + state.v_m_s * c + current_ne[1]
        north, east, heading, rate = state.north_m, state.east_m, psi, state.r_rad_s
        if self._schedule:
            self._change_grade(time_s)
        if self._noisy:
            self._advance(time_s)
            fix, wander = self._fix, self._wander_ne
            north += wander[0] + fix[0]
            east += wander[1] + fix[1]
            vn += fix[2]
            ve += fix[3]
            noisy_heading = psi + self._heading_std * self._normal()
            heading = math.atan2(math.sin(noisy_heading), math.cos(noisy_heading))
            rate += self._bias + self._rate_std * self._normal()
        lat, lon = self.frame.to_wgs84(north, east)
        return Measurement(
            time_s=time_s, lat_deg=lat, lon_deg=lon, north_m=north, east_m=east, heading_rad=heading,
            yaw_rate_rad_s=rate, ground_speed_m_s=math.hypot(vn, ve), course_rad=math.atan2(ve, vn),
            vel_north_m_s=vn, vel_east_m_s=ve, surge_m_s=state.u_m_s, rudder_rad=state.rudder_rad,
            throttle=command.throttle, rudder_cmd_rad=command.rudder_rad, fix_type=self.fix_type,
            h_acc_mm=self.h_acc_mm, vel_acc_mm_s=self.vel_acc_mm_s, hdg_acc_deg_e5=self.hdg_acc_deg_e5,
            position_innovation_m=self._innovation[0], velocity_innovation_m_s=self._innovation[1],
        )  # fmt: skip
