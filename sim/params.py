"""Parameters of the simulated flight controller, as ArduPilot Rover names them.

A fixed table (name, default, allowed range, MAVLink type, meaning); values are set through the MAVLink parameter
protocol (PARAM_SET) or loaded from a JSON file, and only inside their range. Every range is one the vehicle can
fly with at both ends (a zero that would divide, or a speed of 0 where motion needs one, is outside it). The
file is written after every accepted change and read at start. A file that is not valid JSON, or not the expected
shape, is moved aside to ``<file>.bad`` with a warning and the defaults are used: a corrupt file never stops the
simulator.

Values travel in PARAM_VALUE as floats cast from the value (``MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT``, as
ArduPilot), with the declared ``MAV_PARAM_TYPE``.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.modes import FenceAction, FsAction, FsGcsEnable
from sim.nav_params import NavParams

INT8 = mavlink.MAV_PARAM_TYPE_INT8
INT16 = mavlink.MAV_PARAM_TYPE_INT16
INT32 = mavlink.MAV_PARAM_TYPE_INT32
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
_INT_TYPES = frozenset({INT8, INT16, INT32})
FILE_VERSION = 1
#: streams rates per link, as ArduPilot's SRn_ groups (Hz)
STREAM_GROUPS = ("RAW_SENS", "EXT_STAT", "RC_CHAN", "RAW_CTRL", "POSITION", "EXTRA1", "EXTRA2", "EXTRA3")
STREAM_DEFAULT_HZ = {"RAW_SENS": 0, "EXT_STAT": 2, "RC_CHAN": 2, "RAW_CTRL": 0, "POSITION": 4,
                     "EXTRA1": 4, "EXTRA2": 4, "EXTRA3": 1}  # fmt: skip
MAX_STREAM_LINKS = 4
#: Lowest values the navigator can fly with: these two divide (steering feed-forward, station keeping), so 0 is
#: refused on PARAM_SET as any out-of-range value is (the unchanged value and a STATUSTEXT with the range).
MIN_CRUISE_SPEED_M_S = 0.1
MIN_LOITER_RADIUS_M = 0.5


class ParamRefused(ValueError):
    """A parameter set that is refused; the message names the parameter and why."""


@dataclass(frozen=True)
class ParamDef:
    name: str
    default: float
    minimum: float
    maximum: float
    mav_type: int = REAL32
    doc: str = ""
    range_reason: str = ""  # why the range ends where it does, said when a value outside it is refused

    def __post_init__(self) -> None:
        if len(self.name) > 16:
            raise ValueError(f"parameter name {self.name!r} is longer than MAVLink's 16 characters")
        if not self.minimum <= self.default <= self.maximum:
            raise ValueError(f"parameter {self.name}: default {self.default} outside [{self.minimum}, {self.maximum}]")

    def coerce(self, value: float) -> float:
        """``value`` as this parameter stores it; ParamRefused naming the parameter if it is not allowed."""
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise ParamRefused(f"{self.name}: {value!r} is not a number") from None
        if not math.isfinite(number):
            raise ParamRefused(f"{self.name}: {value!r} is not a finite number")
        if self.mav_type in _INT_TYPES:
            if number != round(number):
                raise ParamRefused(f"{self.name}: {value!r} is not an integer")
            number = float(round(number))
        if not self.minimum <= number <= self.maximum:
            why = f" ({self.range_reason})" if self.range_reason else ""
            raise ParamRefused(
                f"{self.name}: {value:g} is outside the allowed range [{self.minimum:g}, {self.maximum:g}]{why}"
            )
        return number


_NAV = NavParams()  # the navigator's defaults are the parameters' defaults (one source of truth)


def _table() -> tuple[ParamDef, ...]:
    base = (
        ParamDef("SYSID_THISMAV", 1, 1, 255, INT16, "MAVLink system id of this vehicle"),
        ParamDef("SYSID_MYGCS", 255, 1, 255, INT16, "system id whose RC override / MANUAL_CONTROL is accepted"),
        ParamDef("ARMING_CHECK", 1, 0, 1, INT8, "1: run pre-arm checks, 0: skip them"),
        ParamDef(
            "FS_GCS_ENABLE",
            FsGcsEnable.DISABLED,
            min(FsGcsEnable),
            max(FsGcsEnable),
            INT8,
            "GCS heartbeat failsafe: 0 off, 1 on, 2 on but continue in AUTO",
        ),
        ParamDef("FS_TIMEOUT", 5.0, 1.0, 100.0, REAL32, "seconds without a GCS heartbeat before the failsafe acts"),
        ParamDef(
            "FS_ACTION",
            FsAction.HOLD,
            min(FsAction),
            max(FsAction),
            INT8,
            "failsafe action: 0 none, 1 RTL, 2 HOLD, 3 SmartRTL->RTL, 4 SmartRTL->HOLD",
        ),
        ParamDef("FENCE_ENABLE", 0, 0, 1, INT8, "geofence: 0 off, 1 on (the uploaded FENCE list)"),
        ParamDef("FENCE_ACTION", FenceAction.RTL, min(FenceAction), max(FenceAction), INT8,
                 "fence breach action: 0 report, 1 RTL, 2 HOLD, 3 SmartRTL->RTL, 4 SmartRTL->HOLD, 5 disarm, 6 LOITER"),
        ParamDef("FENCE_MARGIN", 2.0, 0.0, 100.0, REAL32, "distance to keep from the fence, m (closer is a breach)"),
        ParamDef("RC_OVERRIDE_TIME", 3.0, -1.0, 120.0, REAL32, "seconds an RC override stays valid (-1: forever)"),
        ParamDef("WP_RADIUS", _NAV.wp_radius_m, 0.1, 100.0, REAL32, "waypoint acceptance radius, m"),
        ParamDef("WP_SPEED", 0.0, 0.0, 20.0, REAL32, "AUTO speed, m/s (0: CRUISE_SPEED)"),
        ParamDef("RTL_SPEED", 0.0, 0.0, 20.0, REAL32, "RTL speed, m/s (0: WP_SPEED)"),
        ParamDef("CRUISE_SPEED", _NAV.cruise_speed_m_s, MIN_CRUISE_SPEED_M_S, 20.0, REAL32,
                 "cruise speed, m/s (HEU-3: 1.55)", "AUTO and GUIDED need a speed; the steering scales by it"),
        ParamDef("CRUISE_THROTTLE", _NAV.cruise_throttle * 100, 1.0, 100.0, REAL32,
                 "throttle at cruise speed, %", "no throttle cannot give a cruise speed"),
        ParamDef("NAVL1_PERIOD", _NAV.l1_period_s, 1.0, 60.0, REAL32, "L1 navigation period, s"),
        ParamDef("NAVL1_DAMPING", _NAV.l1_damping, 0.6, 1.0, REAL32, "L1 navigation damping ratio"),
        ParamDef("TURN_MAX_G", _NAV.turn_max_g, 0.1, 10.0, REAL32, "lateral acceleration limit, g"),
        ParamDef("LOIT_RADIUS", _NAV.loiter_radius_m, MIN_LOITER_RADIUS_M, 100.0, REAL32,
                 "loiter radius, m", "station keeping scales its astern throttle by it"),
        ParamDef("ATC_STR_RAT_FF", _NAV.str_rat_ff, 0.0, 10.0, REAL32, "turn-rate controller feed-forward"),
        ParamDef("ATC_STR_RAT_P", _NAV.str_rat_p, 0.0, 10.0, REAL32, "turn-rate controller P gain"),
        ParamDef("ATC_STR_RAT_I", _NAV.str_rat_i, 0.0, 10.0, REAL32, "turn-rate controller I gain"),
        ParamDef("ATC_STR_RAT_IMAX", _NAV.str_rat_imax, 0.0, 1.0, REAL32, "turn-rate controller I limit"),
        ParamDef("ATC_STR_RAT_MAX", _NAV.str_rat_max_deg_s, 1.0, 1000.0, REAL32,
                 "turn-rate limit, deg/s", "a limit of 0 would never let the boat turn"),
        ParamDef("ATC_SPEED_P", _NAV.speed_p, 0.0, 10.0, REAL32, "speed controller P gain"),
        ParamDef("ATC_SPEED_I", _NAV.speed_i, 0.0, 10.0, REAL32, "speed controller I gain"),
        ParamDef("ATC_SPEED_IMAX", _NAV.speed_imax, 0.0, 1.0, REAL32, "speed controller I limit"),
    )
    streams = tuple(
        ParamDef(f"SR{n}_{group}", STREAM_DEFAULT_HZ[group], 0, 50, INT16, f"link {n} {group} stream rate, Hz")
        for n in range(MAX_STREAM_LINKS)
        for group in STREAM_GROUPS
    )
    return base + streams


PARAM_TABLE: tuple[ParamDef, ...] = _table()
_BY_NAME = {p.name: p for p in PARAM_TABLE}
_NAME_RE = re.compile(r"^[A-Z0-9_]{1,16}$")


class ParamStore:
    """The current values, their persistence, and change listeners.

    ``warn`` receives one line per problem found while loading (a bad file, an unknown name, a value out of
    range); the simulator prints it and sends it as STATUSTEXT.
    """

    def __init__(self, path: Path | None = None, warn: Callable[[str], None] = lambda _line: None) -> None:
        self.path = path
        self._values = {p.name: float(p.default) for p in PARAM_TABLE}
        self._listeners: list[Callable[[str, float], None]] = []
        self._warn = warn
        if path is not None:
            self._load(path)

    # --- queries ---------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(PARAM_TABLE)

    def __getitem__(self, name: str) -> float:
        return self._values[self.definition(name).name]

    def __iter__(self) -> Iterator[tuple[int, ParamDef, float]]:
        for index, definition in enumerate(PARAM_TABLE):
            yield index, definition, self._values[definition.name]

    def definition(self, name: str) -> ParamDef:
        try:
            return _BY_NAME[name]
        except KeyError:
            raise ParamRefused(f"unknown parameter {name!r}") from None

    def index_of(self, name: str) -> int:
        return PARAM_TABLE.index(self.definition(name))

    def by_index(self, index: int) -> ParamDef:
        if not 0 <= index < len(PARAM_TABLE):
            raise ParamRefused(f"parameter index {index} is not in 0..{len(PARAM_TABLE) - 1}")
        return PARAM_TABLE[index]

    def get_int(self, name: str) -> int:
        return int(self[name])

    # --- changes ---------------------------------------------------------------------------------------
    def on_change(self, listener: Callable[[str, float], None]) -> None:
        self._listeners.append(listener)

    def set(self, name: str, value: float, *, persist: bool = True) -> float:
        """Set ``name``; return the stored value. ParamRefused naming it if unknown or not allowed."""
        definition = self.definition(name)
        stored = definition.coerce(value)
        changed = stored != self._values[name]
        self._values[name] = stored
        if changed:
            if persist:
                self.save()
            for listener in self._listeners:
                listener(name, stored)
        return stored

    # --- persistence -----------------------------------------------------------------------------------
    def save(self) -> bool:
        """Write all non-default values atomically (temp file + rename); False (and a warning) if it cannot be
        written -- the values stay set in memory, as a vehicle whose storage failed keeps flying."""
        if self.path is None:
            return True
        changed = {p.name: self._values[p.name] for p in PARAM_TABLE if self._values[p.name] != p.default}
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_text(json.dumps({"version": FILE_VERSION, "params": changed}, indent=1, sort_keys=True) + "\n")
            os.replace(tmp, self.path)
        except OSError as exc:
            self._warn(f"params file {self.path} could not be written ({exc.strerror or exc}); changes kept in memory")
            return False
        return True

    def _load(self, path: Path) -> None:
        if not path.exists():
            return
        try:
            data = json.loads(path.read_text())
            if not isinstance(data, dict) or not isinstance(data.get("params"), dict):
                raise ValueError('expected {"version": 1, "params": {NAME: value, ...}}')
            if data.get("version") != FILE_VERSION:
                raise ValueError(f"version {data.get('version')!r} is not {FILE_VERSION}")
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            backup = path.with_name(path.name + ".bad")
            try:
                os.replace(path, backup)
                kept = f"kept it as {backup}"
            except OSError as move_exc:
                kept = f"could not move it aside ({move_exc.strerror or move_exc})"
            self._warn(f"params file {path} is unreadable ({exc}); using defaults, {kept}")
            return
        for name, value in data["params"].items():
            if not isinstance(name, str) or not _NAME_RE.match(name) or name not in _BY_NAME:
                self._warn(f"params file {path}: unknown parameter {name!r} ignored")
                continue
            try:
                self._values[name] = _BY_NAME[name].coerce(value)
            except ParamRefused as exc:
                self._warn(f"params file {path}: {exc}; keeping default {_BY_NAME[name].default:g}")


def param_id_text(param_id: str | bytes) -> str:
    """PARAM_SET/PARAM_REQUEST_READ ``param_id`` as text (NUL-padded, up to 16 characters)."""
    if isinstance(param_id, bytes):
        param_id = param_id.decode("ascii", errors="replace")
    return param_id.split("\x00", 1)[0].strip()
