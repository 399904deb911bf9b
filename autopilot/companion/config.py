"""The companion's one typed configuration: back-end, boat model, controller, guidance, timeouts, logs.

A TOML file (every key optional; the fields below document them with units and ranges, ``to_toml`` writes them all)
and dotted
``--set section.key=value`` overrides build one frozen :class:`CompanionConfig`. Angles are degrees in the file
(an edge, DESIGN.md); the dataclasses offer radians for the math. A wrong key, type or value raises
:class:`ConfigError` naming the key, the value and what is allowed, so ``run`` refuses to start rather than fly a
half-read file.

The model of each back-end is its own section, because the plant differs: ``[steering]`` holds the rudder's
Nomoto K and T (the boat), ``[yaw_rate]`` the flight controller's closed rate loop r' = (K u - r) / T with u the
commanded yaw rate. ``identify-vehicle`` writes the section of the back-end it identified. The yaw-rate defaults
are a deliberately slow rate loop (T = 1 s, K = 1), so that an unidentified ordinary ArduPilot boat is steered
gently rather than driven into oscillation.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from autopilot.config import HEU3, RUDDER_LIMIT_RAD, RUDDER_RATE_LIMIT_RAD_S
from autopilot.controller_config import PAPER, RECOMMENDED, ControllerConfig, MpcWeights
from autopilot.nomoto import NomotoModel
from autopilot.sensors import SENSOR_PRESETS

BACKENDS = ("steering", "yaw-rate")
PRESETS = ("recommended", "paper")


class ConfigError(ValueError):
    """A configuration key, type or value is wrong; the message names the key and what is allowed."""


def _num(default: float, lo: float, hi: float, unit: str, doc: str) -> Any:
    return field(default=default, metadata={"range": (lo, hi), "unit": unit, "doc": doc})


def _int(default: int, lo: int, hi: int, doc: str) -> Any:
    return field(default=default, metadata={"range": (lo, hi), "unit": "", "doc": doc, "integer": True})


def _choice(default: str, choices: Sequence[str], doc: str) -> Any:
    return field(default=default, metadata={"choices": tuple(choices), "doc": doc})


def _flag(default: bool, doc: str) -> Any:
    return field(default=default, metadata={"bool": True, "doc": doc})


def _optional(default: float | None, lo: float, hi: float, unit: str, doc: str) -> Any:
    """A number in [lo, hi] or unset (TOML has no null: the key is left out, or set to 0 to mean unset)."""
    return field(default=default, metadata={"range": (lo, hi), "unit": unit, "doc": doc, "optional": True})


def _check(obj: Any, section: str) -> None:
    """Validate every field of a config dataclass against its metadata (type and range)."""
    for f in fields(obj):
        value = getattr(obj, f.name)
        key = f"{section}.{f.name}" if section else f.name
        meta = f.metadata
        if "choices" in meta:
            if value not in meta["choices"]:
                raise ConfigError(f"{key} = {value!r} is not one of {', '.join(map(repr, meta['choices']))}")
        elif meta.get("bool"):
            if value is None and meta.get("optional"):
                continue
            if not isinstance(value, bool):
                raise ConfigError(f"{key} = {value!r} must be true or false")
        elif "range" in meta:
            if value is None and meta.get("optional"):
                continue
            lo, hi = meta["range"]
            if meta.get("integer"):
                if isinstance(value, bool) or not isinstance(value, int):
                    raise ConfigError(f"{key} = {value!r} must be an integer in [{lo}, {hi}]")
            elif isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"{key} = {value!r} must be a number in [{lo}, {hi}] {meta['unit']}".rstrip())
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ConfigError(f"{key} = {value!r} is out of range: allowed [{lo}, {hi}] {meta['unit']}".rstrip())


@dataclass(frozen=True)
class SteeringConfig:
    """Back-end ``steering``: the MPC's rudder angle as RC override (MANUAL only), the boat's Nomoto model."""

    K_1_s: float = _num(HEU3.K, 0.001, 100.0, "1/s", "Nomoto rudder gain at cruise speed")
    T_s: float = _num(HEU3.T, 0.01, 60.0, "s", "Nomoto time constant at cruise speed")
    rudder_limit_deg: float = _num(math.degrees(RUDDER_LIMIT_RAD), 1.0, 60.0, "deg", "rudder limit (+/-); full stick")
    rudder_rate_deg_s: float = _num(math.degrees(RUDDER_RATE_LIMIT_RAD_S), 1.0, 1000.0, "deg/s", "rudder rate limit")
    steering_channel: int = _int(1, 1, 8, "RC channel of steering (RCMAP_ROLL; ArduPilot Rover: 1)")
    throttle_channel: int = _int(3, 1, 8, "RC channel of throttle (RCMAP_THROTTLE; ArduPilot Rover: 3)")
    speed_gain: float = _num(0.3, 0.0, 10.0, "1/(m/s)", "throttle per m/s of speed error (feed-forward from CRUISE_*)")

    def __post_init__(self) -> None:
        _check(self, "steering")
        if self.steering_channel == self.throttle_channel:
            raise ConfigError(f"steering.steering_channel and steering.throttle_channel are both "
                              f"{self.steering_channel}: they must differ")  # fmt: skip


@dataclass(frozen=True)
class YawRateConfig:
    """Back-end ``yaw-rate``: GUIDED SET_ATTITUDE_TARGET body yaw rate; the FC's closed rate loop as the model."""

    K: float = _num(1.0, 0.05, 20.0, "-", "rate-loop gain: steady yaw rate per commanded yaw rate")
    T_s: float = _num(1.0, 0.01, 60.0, "s", "rate-loop time constant (default: a conservative slow loop)")
    rate_limit_deg_s: float = _num(20.0, 1.0, 360.0, "deg/s", "largest yaw-rate command (+/-)")
    rate_change_deg_s2: float = _num(40.0, 1.0, 3600.0, "deg/s^2", "largest change of the yaw-rate command")

    def __post_init__(self) -> None:
        _check(self, "yaw_rate")


@dataclass(frozen=True)
class ControlConfig:
    """The MPC and estimators: a preset (``recommended`` or ``paper``) and optional explicit overrides."""

    preset: str = _choice("recommended", PRESETS, "base controller (autopilot.controller_config)")
    sample_time_s: float = _num(0.08, 0.01, 1.0, "s", "control period (the paper: 0.08 s)")
    np_: int | None = field(default=None, metadata={"range": (1, 500), "unit": "", "doc": "prediction horizon",
                                                    "integer": True, "optional": True})  # fmt: skip
    nc: int | None = field(default=None, metadata={"range": (1, 500), "unit": "", "doc": "control horizon",
                                                   "integer": True, "optional": True})  # fmt: skip
    q_yaw_rate: float | None = _optional(None, 0.0, 1e6, "", "weight on r")
    q_heading: float | None = _optional(None, 0.0, 1e6, "", "weight on psi_bar")
    q_cross_track: float | None = _optional(None, 0.0, 1e6, "", "weight on e")
    r_command: float | None = _optional(None, 0.0, 1e6, "", "weight on the command (eq. 17's R)")
    r_rate: float | None = _optional(None, 0.0, 1e6, "", "weight on the command change")
    observer_convergence_s: float | None = _optional(None, 0.01, 100.0, "s", "observer 2 % time (sets l1, eq. 12)")
    use_observer: bool = _flag(True, "feed the disturbance observer into the prediction")
    use_drift: bool | None = field(default=None, metadata={"bool": True, "optional": True,
                                                           "doc": "lateral drift estimate + offset-free target"})
    cross_track_cap_m: float | None = _optional(None, 0.1, 1000.0, "m", "cross-track error the MPC sees, capped")

    def __post_init__(self) -> None:
        _check(self, "controller")


@dataclass(frozen=True)
class GuidanceConfig:
    """Waypoint switching (autopilot.path.PathTracker)."""

    acceptance_radius_m: float = _num(2.0, 0.0, 1000.0, "m", "a waypoint is reached within this distance")
    anticipate_turns: bool = _flag(True, "switch legs at the wheel-over point before a corner")
    ground_velocity: bool = _flag(True, "give the estimator the velocity over ground (GLOBAL_POSITION_INT vx, vy); "
                                  "off: position, heading and gyro only")
    turn_radius_m: float | None = _optional(None, 0.1, 1000.0, "m",
                                            "turning radius for the wheel-over point (unset: the model's)")  # fmt: skip

    def __post_init__(self) -> None:
        _check(self, "guidance")


@dataclass(frozen=True)
class TimeoutConfig:
    """What the companion watches, in wall seconds (peers beat at wall rates)."""

    telemetry_stale_s: float = _num(0.5, 0.05, 10.0, "s", "no fresh position/attitude for this long: stop commanding")
    fc_heartbeat_s: float = _num(3.0, 0.5, 30.0, "s", "no flight-controller HEARTBEAT for this long: disengage")
    shore_heartbeat_s: float = _num(3.0, 0.5, 60.0, "s",
                                    "steering: no shore (SYSID_MYGCS) HEARTBEAT for this long: stop overriding, so the "
                                    "flight controller's GCS failsafe sees the dead shore link")  # fmt: skip
    mission_check_s: float = _num(5.0, 0.5, 600.0, "s", "while engaged, re-read the mission this often to see changes")

    def __post_init__(self) -> None:
        _check(self, "timeouts")


@dataclass(frozen=True)
class CompanionConfig:
    """Everything ``python -m autopilot run`` needs."""

    backend: str = _choice("steering", BACKENDS, "actuation back-end")
    fc_system_id: int = _int(1, 1, 255, "the flight controller's system id (the companion uses it too, as 191)")
    cruise_speed_m_s: float = _num(HEU3.U, 0.1, 20.0, "m/s", "speed U of the model until DO_CHANGE_SPEED / telemetry")
    log_dir: str = field(default="companion-logs", metadata={"doc": "one CSV per engagement goes here"})
    sensors: str = _choice("gnss", tuple(SENSOR_PRESETS), "sensor-noise preset of the estimator (autopilot.sensors)")
    steering: SteeringConfig = field(default_factory=SteeringConfig)
    yaw_rate: YawRateConfig = field(default_factory=YawRateConfig)
    controller: ControlConfig = field(default_factory=ControlConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    timeouts: TimeoutConfig = field(default_factory=TimeoutConfig)

    def __post_init__(self) -> None:
        _check(self, "")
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

    def with_backend(self, backend: str) -> CompanionConfig:
        """A copy for ``--backend`` (validated)."""
        return replace(self, backend=backend)


_SECTIONS: dict[str, type] = {"steering": SteeringConfig, "yaw_rate": YawRateConfig, "controller": ControlConfig,
                              "guidance": GuidanceConfig, "timeouts": TimeoutConfig}  # fmt: skip
#: TOML names that differ from the field names (``np`` reads better than ``np_``)
_ALIASES = {"controller": {"np": "np_"}}


def _build(cls: type, values: Mapping[str, Any], section: str) -> Any:
    aliases = _ALIASES.get(section, {})
    known = {f.name: f for f in fields(cls)}
    shown = sorted({next((a for a, n in aliases.items() if n == name), name) for name in known})
    kwargs: dict[str, Any] = {}
    for name, value in values.items():
        field_name = aliases.get(name, name)
        if field_name not in known:
            where = f"{section}.{name}" if section else name
            close = difflib.get_close_matches(name, shown, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(f"unknown key {where!r}{hint}; allowed keys{' in ' + section if section else ''}: "
                              f"{', '.join(shown)}")  # fmt: skip
        meta = known[field_name].metadata
        if "range" in meta and not meta.get("integer") and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if meta.get("optional") and value == 0 and not isinstance(value, bool):
            value = None  # TOML has no null: 0 means "the preset's value" for an optional setting
        kwargs[field_name] = value
    try:
        return cls(**kwargs)
    except TypeError as exc:  # a section given as a value, or the like
        raise ConfigError(f"{section or 'config'}: {exc}") from None


def config_from_dict(tree: Mapping[str, Any]) -> CompanionConfig:
    """Build a ``CompanionConfig`` from a nested dict as TOML gives it; ``ConfigError`` on anything wrong."""
    top: dict[str, Any] = {}
    for key, value in tree.items():
        if key in _SECTIONS:
            if not isinstance(value, Mapping):
                raise ConfigError(f"{key} must be a table of settings ([{key}]), got {value!r}")
            top[key] = _build(_SECTIONS[key], value, key)
        else:
            top[key] = value
    config: CompanionConfig = _build(CompanionConfig, top, "")
    return config


def _parse_value(text: str) -> Any:
    """A ``--set`` value as TOML reads it (numbers, booleans, quoted strings); a bare word stays a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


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
    try:
        config = config_from_dict(tree)
    except ConfigError as exc:
        raise ConfigError(f"{name}: {exc}") from None
    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.strip()
        parts = key.split(".")
        if not sep or not all(parts) or len(parts) > 2:
            raise ConfigError(f"override {item!r} must look like 'section.key=value' or 'key=value'")
        value = _parse_value(text.strip())
        if len(parts) == 2:
            section = tree.setdefault(parts[0], {})
            if not isinstance(section, dict):
                raise ConfigError(f"override {item!r}: {parts[0]} is a value, not a section")
            section[parts[1]] = value
        else:
            tree[parts[0]] = value
        try:
            config = config_from_dict(tree)
        except ConfigError as exc:
            raise ConfigError(f"override {item!r}: {exc}") from None
    return config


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
