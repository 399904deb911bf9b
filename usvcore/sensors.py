"""Sensor-noise models of what a flight controller reports, as presets shared by the estimator and the simulator.

A flight controller (ArduPilot's EKF, or the bundled simulator) reports position and velocity over ground
(GLOBAL_POSITION_INT), heading and yaw rate (ATTITUDE). What reaches the companion is not the receiver's raw fix but
the EKF's output, so the position error has two parts:

    p_meas = p + b_p + w_p,    b_p' = -b_p / tau_p + sqrt(2 / tau_p) sigma_gm xi   (first-order Gauss-Markov)

a slowly wandering part b_p (multipath, ionosphere, the EKF's smoothing and lag: stationary standard deviation
sigma_gm, correlation time tau_p) and a white part w_p (sigma_w), both per axis; the position and velocity are new
only at the GNSS update rate. Heading carries white noise (compass or dual-antenna), the gyro white noise plus a
bias (turn-on bias, slowly walking).

Presets (``SENSOR_PRESETS``; ``GNSS`` is the default everywhere):

- ``ideal``: perfect measurements (the paper's case);
- ``rtk``: an RTK-fixed receiver with a dual-antenna heading: 2 cm white, 2 cm wander, 10 Hz, 0.3 deg heading;
- ``gnss``: an ordinary single-band receiver (u-blox M8/M9 class) behind the EKF with a compass: 0.3 m white,
  0.8 m wander over a minute, 5 Hz, 0.05 m/s velocity, 1 deg heading, a MEMS gyro of 0.3 deg/s noise and up to
  0.5 deg/s bias;
- ``phone``: a phone-grade receiver and IMU: 1.5 m white, 2.5 m wander, 1 Hz, 0.3 m/s velocity, 3 deg heading,
  1 deg/s gyro noise and 2 deg/s bias.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace


@dataclass(frozen=True)
class SensorModel:
    """Noise of the measurements a flight controller reports (standard deviations, SI units, radians).

    Parameters
    ----------
    name
        label for tables
    position_white_m
        white position error per axis (each GNSS update)
    position_wander_m
        stationary standard deviation of the Gauss-Markov position error per axis
    position_wander_time_s
        its correlation time
    velocity_std_m_s
        white velocity error per axis (each GNSS update)
    heading_std_rad
        white heading error
    gyro_std_rad_s
        white yaw-rate error per sample
    gyro_bias_rad_s
        standard deviation of the gyro's turn-on bias
    gyro_bias_walk_rad_s_sqrt_s
        random walk of the bias, rad/s per sqrt(s)
    gnss_rate_hz
        position/velocity update rate (heading and gyro come with every sample)
    """

    name: str
    position_white_m: float = 0.0
    position_wander_m: float = 0.0
    position_wander_time_s: float = 60.0
    velocity_std_m_s: float = 0.0
    heading_std_rad: float = 0.0
    gyro_std_rad_s: float = 0.0
    gyro_bias_rad_s: float = 0.0
    gyro_bias_walk_rad_s_sqrt_s: float = 0.0
    gnss_rate_hz: float = 10.0

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "name":
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
                raise ValueError(f"sensor model {self.name!r}: {f.name} must be a finite number >= 0, got {value!r}")
        for name in ("position_wander_time_s", "gnss_rate_hz"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"sensor model {self.name!r}: {name} must be > 0, got {getattr(self, name)!r}")

    @property
    def position_std_m(self) -> float:
        """Total position error per axis (white and wander together)."""
        return math.hypot(self.position_white_m, self.position_wander_m)

    @property
    def is_ideal(self) -> bool:
        return not any(
            (self.position_white_m, self.position_wander_m, self.velocity_std_m_s, self.heading_std_rad,
             self.gyro_std_rad_s, self.gyro_bias_rad_s, self.gyro_bias_walk_rad_s_sqrt_s)
        )  # fmt: skip

    def with_(self, **changes: float | str) -> SensorModel:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)  # type: ignore[arg-type]  # replace() types **changes per field; ours is a dict


IDEAL = SensorModel(name="ideal", gnss_rate_hz=50.0)
RTK = SensorModel(
    name="rtk",
    position_white_m=0.02,
    position_wander_m=0.02,
    position_wander_time_s=60.0,
    velocity_std_m_s=0.02,
    heading_std_rad=math.radians(0.3),
    gyro_std_rad_s=math.radians(0.1),
    gyro_bias_rad_s=math.radians(0.2),
    gyro_bias_walk_rad_s_sqrt_s=math.radians(0.005),
    gnss_rate_hz=10.0,
)
GNSS = SensorModel(
    name="gnss",
    position_white_m=0.3,
    position_wander_m=0.8,
    position_wander_time_s=60.0,
    velocity_std_m_s=0.05,
    heading_std_rad=math.radians(1.0),
    gyro_std_rad_s=math.radians(0.3),
    gyro_bias_rad_s=math.radians(0.5),
    gyro_bias_walk_rad_s_sqrt_s=math.radians(0.01),
    gnss_rate_hz=5.0,
)
PHONE = SensorModel(
    name="phone",
    position_white_m=1.5,
    position_wander_m=2.5,
    position_wander_time_s=30.0,
    velocity_std_m_s=0.3,
    heading_std_rad=math.radians(3.0),
    gyro_std_rad_s=math.radians(1.0),
    gyro_bias_rad_s=math.radians(2.0),
    gyro_bias_walk_rad_s_sqrt_s=math.radians(0.05),
    gnss_rate_hz=1.0,
)

#: presets by name (the simulator's ``sensors.preset`` and the companion's option name them)
SENSOR_PRESETS: dict[str, SensorModel] = {m.name: m for m in (IDEAL, RTK, GNSS, PHONE)}
DEFAULT_SENSORS = GNSS


def sensor_preset(name: str) -> SensorModel:
    """The preset called ``name``; a ValueError lists the known ones."""
    try:
        return SENSOR_PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown sensor preset {name!r}; known: {', '.join(SENSOR_PRESETS)}") from None
