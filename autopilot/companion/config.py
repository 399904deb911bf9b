"""The companion's one typed configuration: back-end, boat model, controller, guidance, timeouts, logs.

A TOML file (every key optional; the fields below document them with units and ranges, ``to_toml`` writes them all)
and dotted
``--set section.key=value`` overrides build one frozen :class:`CompanionConfig`. Angles are degrees in the file
(an edge: docs/index.md#conventions); the dataclasses offer radians for the math. A wrong key, type or value raises
:class:`ConfigError` naming the key, the value and what is allowed, so ``run`` refuses to start rather than fly a
half-read file.

The model of each back-end is its own section, because the plant differs: ``[steering]`` holds the rudder's
Nomoto K and T (the boat), ``[yaw_rate]`` the flight controller's closed rate loop r' = (K u - r) / T with u the
commanded yaw rate. ``identify-vehicle`` writes the section of the back-end it identified. The yaw-rate defaults
are a deliberately slow rate loop (T = 1 s, K = 1), so that an unidentified ordinary ArduPilot boat is steered
gently rather than driven into oscillation.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from autopilot.config import HEU3, RUDDER_LIMIT_RAD, RUDDER_RATE_LIMIT_RAD_S
from autopilot.controller_config import PAPER, RECOMMENDED, ControllerConfig, MpcWeights
from autopilot.nomoto import NomotoModel
from usvcore.companion_contract import BACKENDS
from usvcore.sensors import SENSOR_PRESETS
from usvcore.typed_config import (
    ConfigError,
    build_tree,
    check_fields,
    choice,
    flag,
    integer,
    load_with_overrides,
    number,
)

PRESETS = ("recommended", "paper")
#: where the estimator's measurement noise comes from
SENSOR_NOISE_SOURCES = ("reported", "preset")


@dataclass(frozen=True)
class SteeringConfig:
    """Back-end ``steering``: the MPC's rudder angle as RC override (MANUAL only), the boat's Nomoto model."""

    K_1_s: float = number(HEU3.K, 0.001, 100.0, "1/s", "Nomoto rudder gain at cruise speed")
    T_s: float = number(HEU3.T, 0.01, 60.0, "s", "Nomoto time constant at cruise speed")
    rudder_limit_deg: float = number(math.degrees(RUDDER_LIMIT_RAD), 1.0, 60.0, "deg", "rudder limit (+/-); full stick")
    rudder_rate_deg_s: float = number(math.degrees(RUDDER_RATE_LIMIT_RAD_S), 1.0, 1000.0, "deg/s", "rudder rate limit")
    steering_channel: int = integer(1, 1, 8, "RC channel of steering (RCMAP_ROLL; ArduPilot Rover: 1)")
    throttle_channel: int = integer(3, 1, 8, "RC channel of throttle (RCMAP_THROTTLE; ArduPilot Rover: 3)")
    speed_gain: float = number(0.3, 0.0, 10.0, "1/(m/s)",
                               "throttle per m/s of speed error (feed-forward from CRUISE_*)")  # fmt: skip

    def __post_init__(self) -> None:
        check_fields(self, "steering")
        if self.steering_channel == self.throttle_channel:
            raise ConfigError(f"steering.steering_channel and steering.throttle_channel are both "
                              f"{self.steering_channel}: they must differ")  # fmt: skip


@dataclass(frozen=True)
class YawRateConfig:
    """Back-end ``yaw-rate``: GUIDED SET_ATTITUDE_TARGET body yaw rate; the FC's closed rate loop as the model."""

    K: float = number(1.0, 0.05, 20.0, "-", "rate-loop gain: steady yaw rate per commanded yaw rate")
    T_s: float = number(1.0, 0.01, 60.0, "s", "rate-loop time constant (default: a conservative slow loop)")
    rate_limit_deg_s: float = number(20.0, 1.0, 360.0, "deg/s", "largest yaw-rate command (+/-)")
    rate_change_deg_s2: float = number(40.0, 1.0, 3600.0, "deg/s^2", "largest change of the yaw-rate command")

    def __post_init__(self) -> None:
        check_fields(self, "yaw_rate")


@dataclass(frozen=True)
class ControlConfig:
    """The MPC and estimators: a preset (``recommended`` or ``paper``) and optional explicit overrides."""

    preset: str = choice("recommended", PRESETS, "base controller (autopilot.controller_config)")
    sample_time_s: float = number(0.08, 0.01, 1.0, "s", "control period (the paper: 0.08 s)")
    np_: int | None = integer(None, 1, 500, "prediction horizon", optional=True)
    nc: int | None = integer(None, 1, 500, "control horizon", optional=True)
    q_yaw_rate: float | None = number(None, 0.0, 1e6, "", "weight on r", optional=True)
    q_heading: float | None = number(None, 0.0, 1e6, "", "weight on psi_bar", optional=True)
    q_cross_track: float | None = number(None, 0.0, 1e6, "", "weight on e", optional=True)
    r_command: float | None = number(None, 0.0, 1e6, "", "weight on the command (eq. 17's R)", optional=True)
    r_rate: float | None = number(None, 0.0, 1e6, "", "weight on the command change", optional=True)
    observer_convergence_s: float | None = number(None, 0.01, 100.0, "s", "observer 2 % time (sets l1, eq. 12)",
                                                  optional=True)  # fmt: skip
    use_observer: bool = flag(True, "feed the disturbance observer into the prediction")
    use_drift: bool | None = flag(None, "lateral drift estimate + offset-free target", optional=True)
    cross_track_cap_m: float | None = number(None, 0.1, 1000.0, "m", "cross-track error the MPC sees, capped",
                                             optional=True)  # fmt: skip

    def __post_init__(self) -> None:
        check_fields(self, "controller")


@dataclass(frozen=True)
class GuidanceConfig:
    """Waypoint switching (autopilot.path.PathTracker)."""

    acceptance_radius_m: float = number(2.0, 0.0, 1000.0, "m", "a waypoint is reached within this distance")
    anticipate_turns: bool = flag(True, "switch legs at the wheel-over point before a corner")
    ground_velocity: bool = flag(True, "give the estimator the velocity over ground (GLOBAL_POSITION_INT vx, vy); "
                                 "off: position, heading and gyro only")
    turn_radius_m: float | None = number(None, 0.1, 1000.0, "m",
                                         "turning radius for the wheel-over point (unset: the model's)",
                                         optional=True)  # fmt: skip

    def __post_init__(self) -> None:
        check_fields(self, "guidance")


@dataclass(frozen=True)
class TimeoutConfig:
    """What the companion watches, in wall seconds (peers beat at wall rates)."""

    telemetry_stale_s: float = number(0.5, 0.05, 10.0, "s", "no fresh position/attitude for this long: stop commanding")
    fc_heartbeat_s: float = number(3.0, 0.5, 30.0, "s", "no flight-controller HEARTBEAT for this long: disengage")
    shore_heartbeat_s: float = number(3.0, 0.5, 60.0, "s",
                                      "steering: no shore (SYSID_MYGCS) HEARTBEAT for this long: stop overriding, so "
                                      "the flight controller's GCS failsafe sees the dead shore link")  # fmt: skip
    mission_check_s: float = number(5.0, 0.5, 600.0, "s",
                                    "while engaged, re-read the mission this often to see changes")  # fmt: skip

    def __post_init__(self) -> None:
        check_fields(self, "timeouts")


@dataclass(frozen=True)
class CompanionConfig:
    """Everything ``python -m autopilot run`` needs."""

    backend: str = choice("steering", BACKENDS, "actuation back-end")
    fc_system_id: int = integer(1, 1, 255, "the flight controller's system id (the companion uses it too, as 191)")
    cruise_speed_m_s: float = number(HEU3.U, 0.1, 20.0, "m/s", "speed U of the model until DO_CHANGE_SPEED / telemetry")
    log_dir: str = field(default="companion-logs", metadata={"doc": "one CSV per engagement goes here"})
    sensors: str = choice("gnss", tuple(SENSOR_PRESETS), "sensor-noise preset of the estimator (usvcore.sensors); "
                          "with sensor_noise = reported, the fallback when no fix is reported")
    sensor_noise: str = choice("reported", SENSOR_NOISE_SOURCES,
                               "reported: from the fix type and accuracies of GPS_RAW_INT / GPS2_RAW "
                               "(autopilot.gnss_quality), the position one grade worse while EKF_STATUS_REPORT says "
                               "the EKF rejects the fix (autopilot.ekf_health), the preset when none arrive; preset: "
                               "the preset always")
    steering: SteeringConfig = field(default_factory=SteeringConfig)
    yaw_rate: YawRateConfig = field(default_factory=YawRateConfig)
    controller: ControlConfig = field(default_factory=ControlConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    timeouts: TimeoutConfig = field(default_factory=TimeoutConfig)

    def __post_init__(self) -> None:
        check_fields(self, "")
        if not isinstance(self.log_dir, str) or not self.log_dir.strip():
            raise ConfigError(f"log_dir = {self.log_dir!r} must be a non-empty path")

    # --- what the math needs --------------------------------------------------------------------------------
    def model(self) -> NomotoModel:
        """The plant the MPC predicts for the configured back-end, at the cruise speed."""
        if self.backend == "steering":
            return NomotoModel(K=self.steering.K_1_s, T=self.steering.T_s, U=self.cruise_speed_m_s)
        return NomotoModel(K=self.yaw_rate.K, T=self.yaw_rate.T_s, U=self.cruise_speed_m_s)

    def controller_config(self) -> ControllerConfig:
        """The preset with the explicit overrides and the back-end's command limits."""
        c = self.controller
        base = RECOMMENDED if c.preset == "recommended" else PAPER
        q = list(base.weights.q)
        for index, value in enumerate((c.q_yaw_rate, c.q_heading, c.q_cross_track)):
            if value is not None:
                q[index] = value
        r_command = base.weights.r_rudder if c.r_command is None else c.r_command
        r_rate = base.weights.r_rate if c.r_rate is None else c.r_rate
        try:
            weights = MpcWeights(q=(q[0], q[1], q[2]), r_rudder=r_command, r_rate=r_rate)
            np_ = base.np_ if c.np_ is None else c.np_
            nc = base.nc if c.nc is None else c.nc
            if c.np_ is not None and c.nc is None:
                nc = min(nc, np_)
            if self.backend == "steering":
                limit = math.radians(self.steering.rudder_limit_deg)
                rate = math.radians(self.steering.rudder_rate_deg_s)
            else:
                limit = math.radians(self.yaw_rate.rate_limit_deg_s)
                rate = math.radians(self.yaw_rate.rate_change_deg_s2)
            return base.with_(
                name=f"{base.name}{'' if c.use_observer else ' (no observer)'}",
                sample_time_s=c.sample_time_s, np_=np_, nc=nc, weights=weights,
                rudder_limit_rad=limit, rudder_rate_limit_rad_s=rate, use_observer=c.use_observer,
                use_drift=base.use_drift if c.use_drift is None else c.use_drift,
                observer_convergence_s=base.observer_convergence_s if c.observer_convergence_s is None
                else c.observer_convergence_s,
                cross_track_cap_m=base.cross_track_cap_m if c.cross_track_cap_m is None else c.cross_track_cap_m,
            )  # fmt: skip
        except ValueError as exc:
            raise ConfigError(f"controller: {exc}") from None


_SECTIONS: dict[str, type] = {"steering": SteeringConfig, "yaw_rate": YawRateConfig, "controller": ControlConfig,
                              "guidance": GuidanceConfig, "timeouts": TimeoutConfig}  # fmt: skip
#: TOML names that differ from the field names (``np`` reads better than ``np_``)
_ALIASES = {"controller": {"np": "np_"}}


def config_from_dict(tree: Mapping[str, Any]) -> CompanionConfig:
    """Build a ``CompanionConfig`` from a nested dict as TOML gives it; ``ConfigError`` on anything wrong."""
    return build_tree(CompanionConfig, tree, _SECTIONS, _ALIASES)


def load_config(path: str | Path | None = None, overrides: Sequence[str] = ()) -> CompanionConfig:
    """Read ``path`` (None: every default) and apply ``section.key=value`` overrides, one at a time so that an error
    names the override that caused it.

    >>> load_config(overrides=["backend=yaw-rate", "yaw_rate.T_s=0.6"]).model().T
    0.6
    """
    tree: dict[str, Any] = {}
    name = "defaults"
    if path is not None:
        path = Path(path)
        name = path.name
        try:
            tree = tomllib.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise ConfigError(f"cannot read config file {str(path)!r}: {exc.strerror or exc}") from exc
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"config file {str(path)!r} is not valid TOML: {exc}") from exc
    return load_with_overrides(tree, name, overrides, config_from_dict)


def to_toml(config: CompanionConfig) -> str:
    """The configuration as a TOML document that :func:`load_config` reads back to an equal config (unset
    optional settings are left out)."""
    lines: list[str] = []

    def value_text(value: Any) -> str:
        if isinstance(value, bool):
            return "true" if value else "false"
        if isinstance(value, str):
            return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
        return repr(value)

    sections = []
    for f in fields(config):
        value = getattr(config, f.name)
        if f.name in _SECTIONS:
            sections.append((f.name, value))
        elif value is not None:
            lines.append(f"{f.name} = {value_text(value)}")
    for name, obj in sections:
        lines.append("")
        lines.append(f"[{name}]")
        aliases = {v: k for k, v in _ALIASES.get(name, {}).items()}
        for f in fields(obj):
            value = getattr(obj, f.name)
            if value is not None:
                lines.append(f"{aliases.get(f.name, f.name)} = {value_text(value)}")
    return "\n".join(lines) + "\n"
