"""The simulator's one typed configuration: vessel, environment, sensors, home, seed and physics step.

Defaults are the HEU-3 boat of the paper (Table I, K and T from ``usvcore.boats``). Settings come from a TOML
file (``sim/default.toml`` documents every key with its unit) and dotted command-line overrides such as
``environment.current_speed_m_s=0.2``. Angles are in degrees in the file and on the command line (an edge, see
docs/index.md#conventions); the dataclasses keep the file's units and offer ``*_rad`` properties for the math.

Every field carries its allowed range in its metadata; a wrong key, type or value raises ``ConfigError`` naming the
key, the value and what is allowed.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from usvcore.boats import (
    HEU3_BEAM_M,
    HEU3_CRUISE_SPEED_M_S,
    HEU3_INERTIA_KG_M2,
    HEU3_K_1_S,
    HEU3_LENGTH_M,
    HEU3_MASS_KG,
    HEU3_T_S,
)
from usvcore.sensors import SENSOR_PRESETS
from usvcore.typed_config import (
    ConfigError,
    build,
    build_tree,
    check_fields,
    choice,
    custom,
    integer,
    load_with_overrides,
    number,
)

DEFAULT_CONFIG_PATH = Path(__file__).with_name("default.toml")

VESSEL_MODELS = ("nomoto", "3dof")
SENSOR_PRESET_NAMES = tuple(SENSOR_PRESETS)


@dataclass(frozen=True)
class VesselConfig:
    """The boat: which model, Nomoto K/T, speeds, actuators and 3-DOF maneuvering coefficients (HEU-3)."""

    model: str = choice("3dof", VESSEL_MODELS, "plant model")
    # Nomoto model (eq. 4), identified at cruise speed; K and T scale with speed as K ~ U, T ~ 1/U
    K_1_s: float = number(HEU3_K_1_S, 0.01, 100.0, "1/s", "Nomoto rudder gain at cruise speed")
    T_s: float = number(HEU3_T_S, 0.01, 30.0, "s", "Nomoto time constant at cruise speed")
    cruise_speed_m_s: float = number(HEU3_CRUISE_SPEED_M_S, 0.1, 20.0, "m/s", "speed K and T belong to")
    max_speed_m_s: float = number(3.0, 0.2, 30.0, "m/s", "steady speed at full throttle in calm water")
    # actuators
    rudder_limit_deg: float = number(35.0, 1.0, 60.0, "deg", "rudder angle limit (+/-)")
    rudder_rate_deg_s: float = number(40.0, 1.0, 1000.0, "deg/s", "rudder servo rate limit")
    prop_time_constant_s: float = number(0.5, 0.01, 10.0, "s", "propeller speed first-order time constant")
    max_thrust_n: float = number(60.0, 1.0, 10000.0, "N", "thrust at full forward throttle (reverse: half)")
    # particulars (Table I)
    length_m: float = number(HEU3_LENGTH_M, 0.3, 100.0, "m", "length")
    beam_m: float = number(HEU3_BEAM_M, 0.1, 30.0, "m", "beam")
    mass_kg: float = number(HEU3_MASS_KG, 1.0, 1e6, "kg", "mass")
    inertia_kg_m2: float = number(HEU3_INERTIA_KG_M2, 0.01, 1e8, "kg m^2", "yaw moment of inertia Iz")
    # 3-DOF maneuvering model (Fossen): added mass, hull damping at cruise speed, rudder. Chosen so that a
    # +/-15 deg zigzag at cruise identifies as K = 0.52 1/s, T = 0.46 s and a 15 deg turn is a 20 m circle
    added_mass_surge_kg: float = number(5.0, 0.0, 1e6, "kg", "-X_udot")
    added_mass_sway_kg: float = number(45.0, 0.0, 1e6, "kg", "-Y_vdot")
    added_inertia_yaw_kg_m2: float = number(5.0, 0.0, 1e8, "kg m^2", "-N_rdot")
    surge_linear_damping_n_s_m: float = number(8.0, 0.0, 1e6, "N s/m", "-X_u")
    sway_damping_n_s_m: float = number(130.0, 0.0, 1e6, "N s/m", "-Y_v at cruise speed (scales with speed)")
    sway_yaw_damping_n_s: float = number(10.0, -1e6, 1e6, "N s", "-Y_r at cruise speed (scales with speed)")
    yaw_sway_damping_n_s: float = number(-20.0, -1e6, 1e6, "N s", "-N_v at cruise speed (scales with speed)")
    yaw_damping_n_m_s: float = number(60.0, 0.0, 1e6, "N m s", "-N_r at cruise speed (scales with speed)")
    sway_quadratic_damping_n_s2_m2: float = number(150.0, 0.0, 1e6, "N s^2/m^2", "-Y_|v|v cross-flow drag")
    yaw_quadratic_damping_n_m_s2: float = number(1.0, 0.0, 1e6, "N m s^2", "-N_|r|r")
    rudder_area_m2: float = number(0.005, 0.0001, 100.0, "m^2", "rudder area")
    rudder_lift_slope_1_rad: float = number(3.0, 0.1, 10.0, "1/rad", "rudder lift coefficient slope dC_L/dalpha")
    rudder_x_m: float = number(-1.0, -100.0, 0.0, "m", "rudder position aft of the centre of gravity")
    prop_wash: float = number(0.5, 0.0, 5.0, "-", "share of thrust-induced slipstream over the rudder")
    prop_diameter_m: float = number(0.15, 0.01, 10.0, "m", "propeller diameter (assumed), for the slipstream speed")
    rudder_stall_deg: float = number(35.0, 5.0, 90.0, "deg", "angle of attack where the rudder's lift stops growing")

    def __post_init__(self) -> None:
        check_fields(self, "vessel")
        if self.max_speed_m_s < self.cruise_speed_m_s:
            raise ConfigError(
                f"vessel.max_speed_m_s = {self.max_speed_m_s} must be >= vessel.cruise_speed_m_s = "
                f"{self.cruise_speed_m_s}"
            )
        if self.surge_linear_damping_n_s_m * self.max_speed_m_s >= self.max_thrust_n:
            raise ConfigError(
                f"vessel.surge_linear_damping_n_s_m = {self.surge_linear_damping_n_s_m} is too large: at "
                f"max_speed_m_s = {self.max_speed_m_s} its drag exceeds max_thrust_n = {self.max_thrust_n}; "
                f"lower it below {self.max_thrust_n / self.max_speed_m_s:.3g}"
            )

    @property
    def rudder_limit_rad(self) -> float:
        return math.radians(self.rudder_limit_deg)

    @property
    def rudder_rate_rad_s(self) -> float:
        return math.radians(self.rudder_rate_deg_s)


@dataclass(frozen=True)
class EnvironmentConfig:
    """Current, wind and waves: the disturbance d(t) of the paper, all seeded. Directions in degrees from North.

    The defaults are a light sea for flying missions (0.1 m/s current, 3 m/s wind with 0.5 m/s gusts, 0.1 m waves);
    ``CALM_SEA`` zeroes them for tests of one effect at a time."""

    current_speed_m_s: float = number(0.1, 0.0, 5.0, "m/s", "mean ocean current speed (drift)")
    current_to_deg: float = number(90.0, -360.0, 360.0, "deg", "direction the current flows TO (set)")
    current_variation_m_s: float = number(0.0, 0.0, 5.0, "m/s", "amplitude of a slow sinusoidal speed variation")
    current_period_s: float = number(600.0, 1.0, 1e6, "s", "period of the current variation")
    wind_speed_m_s: float = number(3.0, 0.0, 40.0, "m/s", "mean wind speed at 10 m")
    wind_from_deg: float = number(0.0, -360.0, 360.0, "deg", "direction the wind blows FROM")
    gust_std_m_s: float = number(0.5, 0.0, 20.0, "m/s", "standard deviation of the gust speed (Gauss-Markov)")
    gust_time_constant_s: float = number(10.0, 0.1, 1e4, "s", "correlation time of the gusts")
    wave_height_m: float = number(0.1, 0.0, 5.0, "m", "significant wave height (slow drift force)")
    wave_period_s: float = number(3.0, 0.5, 30.0, "s", "peak wave period")
    wave_from_deg: float = number(0.0, -360.0, 360.0, "deg", "direction the waves come FROM")
    wave_drift_time_constant_s: float = number(30.0, 1.0, 1e4, "s", "correlation time of the slow drift force")
    air_density_kg_m3: float = number(1.225, 0.5, 2.0, "kg/m^3", "air density")
    water_density_kg_m3: float = number(1025.0, 990.0, 1050.0, "kg/m^3", "water density")
    wind_area_front_m2: float = number(0.15, 0.0, 1e4, "m^2", "projected area above water, head on")
    wind_area_side_m2: float = number(0.45, 0.0, 1e4, "m^2", "projected area above water, side on")
    # the paper's own test disturbance (Fig. 6): a yaw acceleration d(t) = A sin(w t) added to r' (eq. 6)
    yaw_sine_amplitude_rad_s2: float = number(0.0, 0.0, 100.0, "rad/s^2", "A of the paper's sinusoidal d(t)")
    yaw_sine_frequency_rad_s: float = number(0.1, 0.0, 100.0, "rad/s", "w of the paper's sinusoidal d(t)")

    def __post_init__(self) -> None:
        check_fields(self, "environment")


#: overrides of EnvironmentConfig for calm water (no current, wind or waves)
CALM_SEA: dict[str, float] = {
    "current_speed_m_s": 0.0,
    "wind_speed_m_s": 0.0,
    "gust_std_m_s": 0.0,
    "wave_height_m": 0.0,
}


#: most entries in a sensor-grade schedule
MAX_SCHEDULE_ENTRIES = 100


def parse_sensor_schedule(key: str, text: object) -> tuple[tuple[float, str], ...]:
    """``"60:gnss, 120:rtk"`` -> ((60.0, "gnss"), (120.0, "rtk")): from each time (simulated s) on, the grade named;
    ConfigError names ``key`` and what is wrong (times must increase, names must be presets)."""
    if not isinstance(text, str):
        raise ConfigError(f"{key} = {text!r} must be text such as \"60:gnss, 120:rtk\" (time s:preset, ...)")
    entries: list[tuple[float, str]] = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        time_text, sep, name = part.partition(":")
        try:
            time_s = float(time_text) if sep else math.nan
        except ValueError:
            time_s = math.nan
        if not (math.isfinite(time_s) and time_s >= 0.0):
            raise ConfigError(f"{key}: {part!r} must be time:preset with a time >= 0 s, e.g. 60:gnss")
        if name.strip() not in SENSOR_PRESET_NAMES:
            raise ConfigError(f"{key}: {name.strip()!r} is not one of {', '.join(SENSOR_PRESET_NAMES)}")
        if entries and time_s <= entries[-1][0]:
            raise ConfigError(f"{key}: times must increase ({time_s:g} s after {entries[-1][0]:g} s)")
        entries.append((time_s, name.strip()))
    if len(entries) > MAX_SCHEDULE_ENTRIES:
        raise ConfigError(f"{key}: {len(entries)} entries, at most {MAX_SCHEDULE_ENTRIES}")
    return tuple(entries)


def _check_schedule(key: str, value: object) -> str:
    parse_sensor_schedule(key, value)
    assert isinstance(value, str)
    return value


@dataclass(frozen=True)
class SensorConfig:
    """The on-board sensors as the flight controller reports them: a preset of ``usvcore.sensors`` (Gauss-Markov
    plus white position error, GNSS update rate, heading noise, gyro noise and bias; the companion's estimator
    knows the same presets), plus optional extra white noise on top of it (standard deviations)."""

    preset: str = choice("gnss", SENSOR_PRESET_NAMES, "sensor-noise preset")
    gps_noise_m: float = number(0.0, 0.0, 100.0, "m", "extra white GPS position noise (per axis)")
    gps_speed_noise_m_s: float = number(0.0, 0.0, 10.0, "m/s", "extra white GPS velocity noise (per axis)")
    heading_noise_deg: float = number(0.0, 0.0, 45.0, "deg", "extra white compass heading noise")
    yaw_rate_noise_deg_s: float = number(0.0, 0.0, 45.0, "deg/s", "extra white gyro yaw rate noise")
    schedule: str = custom(_check_schedule, "grade changes mid-run, time s:preset, e.g. \"60:gnss, 120:rtk\" (RTK "
                           "lost at 60 s, back at 120 s); empty: the preset throughout", default="")

    @property
    def grade_changes(self) -> tuple[tuple[float, str], ...]:
        """The schedule parsed: (simulated time s, preset), times increasing."""
        return parse_sensor_schedule("sensors.schedule", self.schedule)

    def __post_init__(self) -> None:
        check_fields(self, "sensors")


@dataclass(frozen=True)
class SimConfig:
    """Everything the physics needs: vessel, environment, sensors, home, seed, physics step."""

    vessel: VesselConfig = field(default_factory=VesselConfig)
    environment: EnvironmentConfig = field(default_factory=EnvironmentConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    home_lat_deg: float = number(45.7745, -89.0, 89.0, "deg", "home latitude (origin of the local frame)")
    home_lon_deg: float = number(126.6780, -180.0, 180.0, "deg", "home longitude")
    home_alt_m: float = number(0.0, -500.0, 9000.0, "m", "home altitude AMSL")
    seed: int = integer(1, 0, 2**63 - 1, "random seed")
    physics_dt_s: float = number(
        0.05, 0.001, 0.1, "s", "RK4 step; 0.05 is within 2 cm of a 0.002 s reference after a 2 min zigzag"
    )

    def __post_init__(self) -> None:
        check_fields(self, "")


_SECTIONS: dict[str, type] = {"vessel": VesselConfig, "environment": EnvironmentConfig, "sensors": SensorConfig}


def config_from_dict(tree: Mapping[str, Any]) -> SimConfig:
    """Build a ``SimConfig`` from a nested dict as TOML gives it; raises ``ConfigError`` on anything wrong."""
    return build_tree(SimConfig, tree, _SECTIONS)


def load_config(path: str | Path | None = None, overrides: Sequence[str] = ()) -> SimConfig:
    """Read ``path`` (default: ``sim/default.toml``) and apply dotted ``key=value`` overrides.

    >>> load_config(overrides=["environment.current_speed_m_s=0.2"]).environment.current_speed_m_s
    0.2
    """
    path = Path(path) if path is not None else DEFAULT_CONFIG_PATH
    try:
        tree = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"cannot read config file {str(path)!r}: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {str(path)!r} is not valid TOML: {exc}") from exc
    return load_with_overrides(tree, path.name, overrides, config_from_dict)


def with_overrides(config: SimConfig, **sections: Any) -> SimConfig:
    """Copy ``config`` with some fields of its sections replaced, e.g. ``vessel={"model": "nomoto"}``, or top-level
    fields (``physics_dt_s=0.02``).

    Validated like a file: an unknown key or a bad value raises ``ConfigError`` naming it.
    """

    def current(obj: Any) -> dict[str, Any]:
        return {f.name: getattr(obj, f.name) for f in fields(obj)}

    changes: dict[str, Any] = {}
    for name, values in sections.items():
        if name in _SECTIONS and isinstance(values, Mapping):
            changes[name] = build(_SECTIONS[name], {**current(getattr(config, name)), **values}, name)
        else:
            changes[name] = values
    return build(SimConfig, {**current(config), **changes}, "")
