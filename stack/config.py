"""The deployment config: which parts run, where the vehicle is, the boat model, the controller, the shore app.

One TOML file (``deploy/sim.toml`` for the bundled simulator, ``deploy/rover.example.toml`` for a real ArduPilot
Rover boat) with dotted ``--set section.key=value`` overrides on the command line. Every key not given takes the
default below, which is the bundled simulator on 127.0.0.1, so an empty file is a working deployment.

The vehicle's addresses are written once, as the clients see them (``vehicle.shore`` for the shore app,
``vehicle.companion`` for the companion); when the simulator runs it listens on exactly those addresses
(``udpout:H:P`` -> ``udpin:H:P``, ``tcp:H:P`` -> ``tcpin:H:P``), so the two sides cannot disagree.

A wrong key, type or value raises ``ConfigError`` naming the key, the value and what is allowed.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from usvcore.typed_config import ConfigError, build_tree, choice, custom, flag, integer, load_with_overrides, number

#: the deployment file ``python -m stack`` reads without ``--config`` (the bundled simulator)
DEFAULT_CONFIG_PATH = Path(__file__).resolve().parent.parent / "deploy" / "sim.toml"
BACKENDS = ("yaw-rate", "steering")
SIM_MODELS = ("3dof", "nomoto")
#: a value of a pass-through table (``companion.settings``, ``sim.settings``, ``sim.params``)
Scalar = bool | int | float | str
_NETWORK = re.compile(r"^(udpin|udpout|udp|udpbcast|tcp|tcpin):([^:\s]+):(\d{1,5})$")
_SERIAL = re.compile(r"^(/dev/[\w./-]+|COM\d+)(,(\d{3,7}))?$")
_PARAM_NAME = re.compile(r"^[A-Z][A-Z0-9_]{0,15}$")
_SETTING_KEY = re.compile(r"^[a-z_][a-z0-9_]*(\.[a-z_][a-z0-9_]*)*$", re.IGNORECASE)


def check_connection(key: str, text: object) -> str:
    """``text`` if it is a pymavlink connection string (udpin/udpout/tcp/tcpin:HOST:PORT or a serial device with
    an optional ``,BAUD``); ConfigError naming ``key`` otherwise."""
    if not isinstance(text, str):
        raise ConfigError(f"{key} = {text!r} must be a connection string such as 'udpout:127.0.0.1:14550'")
    network = _NETWORK.match(text)
    if network:
        if not 1 <= int(network[3]) <= 65535:
            raise ConfigError(f"{key} = {text!r}: port {network[3]} is not in 1..65535")
        return text
    if _SERIAL.match(text):
        return text
    raise ConfigError(
        f"{key} = {text!r} is not a connection: expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
        "tcpin:HOST:PORT, or a serial device such as /dev/ttyUSB0,57600"
    )


def listening_twin(key: str, connection: str) -> str:
    """The address the simulator must listen on for a client that connects with ``connection``."""
    network = _NETWORK.match(connection)
    if network and network[1] in ("udpout", "udp", "tcp"):
        kind = "tcpin" if network[1] == "tcp" else "udpin"
        return f"{kind}:{network[2]}:{network[3]}"
    raise ConfigError(
        f"{key} = {connection!r}: with sim.enabled the simulator listens where the client connects, so this must "
        "be udpout:HOST:PORT or tcp:HOST:PORT (a serial device or a listening address is for a real vehicle)"
    )


def check_radio(key: str, value: object) -> str:
    """``value`` if it is "" (no radio) or a simulated radio as ``python -m sim --link ...,radio=VALUE`` takes it
    (``sik`` or ``sik:NAME=VALUE,...``, checked by the simulator's own parser); ConfigError naming ``key``."""
    if not isinstance(value, str):
        raise ConfigError(f"{key} = {value!r} must be a string: \"\" (no radio), \"sik\" or \"sik:NAME=VALUE,...\"")
    if value:
        from sim.radio_model import parse_radio  # only a simulated deployment needs it

        try:
            parse_radio(value)
        except ValueError as exc:
            raise ConfigError(f"{key} = {value!r}: {exc}") from None
    return value


def _text(kind: str) -> Callable[[str, Any], str]:
    """The check of a ``path`` or ``host`` field: a string (a host: name or address characters only)."""

    def check(key: str, value: Any) -> str:
        if not isinstance(value, str) or "\x00" in value or (kind == "host" and not re.fullmatch(r"[\w.:-]+", value)):
            raise ConfigError(f"{key} = {value!r} must be a {'host name or address' if kind == 'host' else 'path'}")
        return value

    return check


def _check_latlon(key: str, value: Any) -> tuple[float, float] | None:
    if value is None:
        return None
    ok = isinstance(value, list | tuple) and len(value) == 2
    ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    if not ok or not (-89.0 <= value[0] <= 89.0 and -180.0 <= value[1] <= 180.0):
        raise ConfigError(f"{key} = {value!r} must be [LAT, LON] with LAT in [-89, 89], LON in [-180, 180]")
    return (float(value[0]), float(value[1]))


def _path(default: str, doc: str) -> Any:
    return custom(_text("path"), doc, default=default)


def _table(doc: str, *, params: bool, default_factory: Callable[[], Mapping[str, Scalar]] = dict) -> Any:
    return custom(lambda key, value: _check_table(key, value, params=params), doc, default_factory=default_factory)


@dataclass(frozen=True)
class StackSettings:
    """Where the launcher keeps what the parts write, and how long it waits for each to answer."""

    state_dir: str = _path("out/stack", "sim parameters, shore database, logs")
    ready_timeout_s: float = number(90.0, 1.0, 3600.0, "s", "wall seconds a part may take to answer")
    signing: bool = flag(True, "MAVLink 2 signing on every link the stack opens")
    signing_key: str = _path("", "the signing key file; '' = STATE_DIR/mavlink-signing.key")


@dataclass(frozen=True)
class SimSettings:
    """The bundled simulator (``python -m sim``); ``enabled = false`` for a real flight controller."""

    enabled: bool = flag(True, "start the simulator")
    model: str = choice("3dof", SIM_MODELS, "boat model")
    speedup: float = number(1.0, 0.1, 1000.0, "x", "simulated seconds per wall second")
    seed: int = integer(1, 0, 2**63 - 1, "random seed")
    home: tuple[float, float] | None = custom(_check_latlon, "[lat, lon] in degrees", default=None)
    truth_hz: float = number(0.0, 0.0, 1000.0, "Hz", "also send the true position and disturbance "
                             "(NAMED_VALUE_FLOAT SIM_*), simulated Hz; 0 off")  # fmt: skip
    shore_radio: str = custom(check_radio, "the shore link through a simulated SiK radio: '' off, 'sik' or "
                              "'sik:loss=0.1,latency_ms=120' (sim/radio_model.py)", default="")  # fmt: skip
    #: simulator config overrides (``python -m sim --set KEY=VALUE``), e.g. environment.current_speed_m_s
    settings: Mapping[str, Scalar] = _table("sim --set", params=False)
    #: flight-controller parameters written into the simulator's parameter file at every start
    params: Mapping[str, Scalar] = _table(
        "FC parameters", params=True, default_factory=lambda: {"FS_GCS_ENABLE": 1, "FS_ACTION": 2, "FS_TIMEOUT": 5.0}
    )


@dataclass(frozen=True)
class VehicleSettings:
    """The flight controller as each client reaches it."""

    system_id: int = integer(1, 1, 255, "the FC's SYSID_THISMAV")
    shore: str = custom(check_connection, "shore app -> FC (telemetry radio)", default="udpout:127.0.0.1:14550")
    companion: str = custom(check_connection, "companion -> FC", default="udpout:127.0.0.1:14551")
    gcs_system_id: int = integer(255, 1, 255, "the shore app's system id = FC's SYSID_MYGCS")


@dataclass(frozen=True)
class CompanionSettings:
    """The MPC companion (``python -m autopilot run``)."""

    enabled: bool = flag(True, "start the companion")
    backend: str = choice("yaw-rate", BACKENDS, "actuation back-end")
    config: str = _path("", "companion TOML (boat model, controller); '' = defaults")
    #: companion config overrides (``python -m autopilot run --set KEY=VALUE``): boat model, controller, timeouts
    settings: Mapping[str, Scalar] = _table("companion --set", params=False)


@dataclass(frozen=True)
class ShoreSettings:
    """The shore app (``python -m web``)."""

    enabled: bool = flag(True, "start the shore app")
    host: str = custom(_text("host"), "address the app listens on", default="127.0.0.1")
    port: int = integer(8000, 1, 65535, "HTTP port")
    stop_port: int = integer(8001, 1, 65535, "the emergency stop's own listener (a port of its own)")
    config: str = _path("", "shore app settings file; '' = defaults")
    db: str = _path("", "SQLite file; '' = STATE_DIR/shore.db")


@dataclass(frozen=True)
class DeployConfig:
    stack: StackSettings = field(default_factory=StackSettings)
    sim: SimSettings = field(default_factory=SimSettings)
    vehicle: VehicleSettings = field(default_factory=VehicleSettings)
    companion: CompanionSettings = field(default_factory=CompanionSettings)
    shore: ShoreSettings = field(default_factory=ShoreSettings)

    def __post_init__(self) -> None:
        if self.sim.enabled:  # the simulator must be able to listen where the clients connect
            listening_twin("vehicle.shore", self.vehicle.shore)
            listening_twin("vehicle.companion", self.vehicle.companion)
            if self.vehicle.shore == self.vehicle.companion:
                raise ConfigError("vehicle.shore and vehicle.companion must be different addresses")
            if self.vehicle.system_id != 1:
                raise ConfigError(f"vehicle.system_id = {self.vehicle.system_id}: the simulator is system 1 "
                                  "(sim.enabled = true)")  # fmt: skip
        if self.shore.stop_port == self.shore.port:
            raise ConfigError(f"shore.stop_port = shore.port = {self.shore.port}: the stop listener needs a port of "
                              "its own")  # fmt: skip
        gcs_id = self.sim.params.get("SYSID_MYGCS")
        if self.sim.enabled and gcs_id is not None and gcs_id != self.vehicle.gcs_system_id:
            raise ConfigError(f"sim.params.SYSID_MYGCS = {gcs_id!r} differs from vehicle.gcs_system_id = "
                              f"{self.vehicle.gcs_system_id}: the FC would ignore the shore app")  # fmt: skip

    @property
    def state_dir(self) -> Path:
        return Path(self.stack.state_dir)

    @property
    def signing_key_path(self) -> Path | None:
        """The MAVLink 2 signing key file every part is given; None when the links run unsigned."""
        if not self.stack.signing:
            return None
        return Path(self.stack.signing_key) if self.stack.signing_key else self.state_dir / "mavlink-signing.key"

    @property
    def shore_db(self) -> Path:
        return Path(self.shore.db) if self.shore.db else self.state_dir / "shore.db"

    @property
    def shore_url(self) -> str:
        host = self.shore.host if self.shore.host not in ("0.0.0.0", "::") else "127.0.0.1"
        return f"http://{host}:{self.shore.port}"


_SECTIONS: dict[str, type] = {
    "stack": StackSettings,
    "sim": SimSettings,
    "vehicle": VehicleSettings,
    "companion": CompanionSettings,
    "shore": ShoreSettings,
}


def _check_table(key: str, value: Any, *, params: bool) -> dict[str, Scalar]:
    if not isinstance(value, Mapping):
        raise ConfigError(f"{key} must be a table of NAME = value")
    table: dict[str, Scalar] = {}
    for name, item in _flatten(value).items():
        where = f"{key}.{name}"
        if params and not _PARAM_NAME.match(name):
            raise ConfigError(f"{where}: {name!r} is not a parameter name (A-Z, 0-9, _; at most 16 characters)")
        if not params and not _SETTING_KEY.match(name):
            raise ConfigError(f"{where}: {name!r} is not a dotted setting name")
        if params and (isinstance(item, bool) or not isinstance(item, int | float) or not math.isfinite(item)):
            raise ConfigError(f"{where} = {item!r} must be a finite number")
        if not isinstance(item, bool | int | float | str) or (isinstance(item, float) and not math.isfinite(item)):
            raise ConfigError(f"{where} = {item!r} must be a number, a boolean or a string")
        table[name] = item
    return table


def _flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for name, item in tree.items():
        dotted = f"{prefix}{name}"
        if isinstance(item, Mapping):
            flat.update(_flatten(item, dotted + "."))
        else:
            flat[dotted] = item
    return flat


def config_from_dict(tree: Mapping[str, Any]) -> DeployConfig:
    """A validated DeployConfig from a parsed TOML tree (missing keys take their defaults)."""
    for name in tree:
        if name not in _SECTIONS:
            close = difflib.get_close_matches(name, _SECTIONS, n=1)
            hint = f" (did you mean [{close[0]}]?)" if close else f"; sections: {', '.join(_SECTIONS)}"
            raise ConfigError(f"unknown section [{name}]{hint}")
    return build_tree(DeployConfig, tree, _SECTIONS)


def load_config(path: str | Path | None = None, overrides: Sequence[str] = ()) -> DeployConfig:
    """Read ``path`` (default ``deploy/sim.toml``) and apply ``section.key=value`` overrides, one at a time so
    an error names the override that caused it.

    >>> load_config(overrides=["shore.port=8123"]).shore.port
    8123
    """
    if path is None and not DEFAULT_CONFIG_PATH.exists():
        # installed from a wheel, without deploy/: sim.toml holds exactly the defaults (tests/stack/test_config.py)
        source, text = "<defaults>", ""
    else:
        chosen = Path(path) if path is not None else DEFAULT_CONFIG_PATH
        source = str(chosen)
        try:
            text = chosen.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            why = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
            raise ConfigError(f"cannot read deployment config {source!r}: {why}") from None
    try:
        tree = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"deployment config {source!r} is not valid TOML: {exc}") from None
    return load_with_overrides(tree, source, overrides, config_from_dict, top_level=False, nested=True,
                               example="shore.port=8080")  # fmt: skip


__all__ = [
    "BACKENDS", "CompanionSettings", "ConfigError", "DEFAULT_CONFIG_PATH", "DeployConfig", "ShoreSettings",
    "SimSettings", "StackSettings", "VehicleSettings", "check_connection", "config_from_dict", "listening_twin",
    "load_config",
]  # fmt: skip
