"""Campaign files: what to run, checked where it enters, expanded into one ``RunSpec`` per closed-loop run.

A campaign is a TOML file (``examples/campaigns/`` has one)::

    [campaign]
    name = "sea-sweep"
    seeds = 3                      # 1, 2, 3; or a list such as [7, 11]
    boats = ["nomoto"]             # "nomoto" and/or "3dof" (sim.vessel)
    controllers = ["mpc-recommended", "los-pid", "auto"]
    max_duration_s = 600           # simulated seconds before a run counts as not completed (default: from length)
    corner_radius_m = 10           # samples this close to an inner waypoint count as "at a corner"
    settle_band_m = 0.5            # a leg has settled once |XTE| stays inside this band
    sitl_speedup = 20              # simulated seconds per wall second at SITL fidelity

    [[mission]]
    name = "mower"
    lawnmower = { legs = 4, length_m = 60, spacing_m = 20, heading_deg = 0 }

    [[mission]]
    file = "square.plan"           # QGC WPL 110 or .plan, relative to the campaign file

    [sea]                          # a value, a list (a grid axis), or a distribution drawn per run from its seed
    current_speed_m_s = [0.0, 0.2, 0.4]
    current_to_deg = { uniform = [0, 360] }
    wind_speed_m_s = 5.0

The sea grid is the product of every list; each (mission, boat, grid point, seed, controller) is one run. Sea keys
are the simulator's ``environment`` and ``sensors`` settings (same names, units and ranges as ``sim/default.toml``;
``preset``, the sensor-noise preset, takes a name or a list of names, which the controllers' estimators assume too)
plus ``K_factor`` and ``T_factor``: the controller's model of the boat is (K_factor K, T_factor T), the mismatch a
real identification leaves. Distributions (``uniform = [lo, hi]``, ``normal = [mean, std]``, the latter clipped to
the key's range) are drawn from ``SeedSequence([seed, grid point, key])``: every controller meets the same sea.

Everything wrong (an unknown key or controller, a negative wave height, an empty grid) raises ``SpecError`` naming
the file and the key. ``[campaign]`` and each ``[[mission]]`` are typed-config sections (:mod:`usvcore.typed_config`,
as the simulator's settings): their errors give the key's range and unit as ``usv-sim --set`` does; as there, 0 for
the optional ``max_duration_s`` means unset.
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from experiments.campaign.controllers import CONTROLLERS, FIDELITIES, check_fidelity
from sim.config import SENSOR_PRESET_NAMES, VESSEL_MODELS, EnvironmentConfig, SensorConfig
from usvcore.geo import LocalFrame
from usvcore.mission import MissionItem
from usvcore.typed_config import Check, ConfigError, build, custom, integer, number, unknown_key

#: where generated missions start (the simulator's default home)
DEFAULT_HOME = (45.7745, 126.6780)
MAX_RUNS = 1_000_000
MAX_SEEDS = 100_000
T = TypeVar("T")

#: model-mismatch keys of ``[sea]``: (allowed range, unit, meaning)
MISMATCH_KEYS: dict[str, tuple[tuple[float, float], str, str]] = {
    "K_factor": ((0.1, 10.0), "-", "controller's K / boat's K"),
    "T_factor": ((0.1, 10.0), "-", "controller's T / boat's T"),
}


class SpecError(ConfigError):
    """A campaign file is wrong; the message names the file and the key."""


def _sea_ranges() -> dict[str, tuple[str, float, float, str]]:
    """Every ``[sea]`` key: (config section, low, high, unit), from the simulator's typed config (one source)."""
    out: dict[str, tuple[str, float, float, str]] = {}
    for section, cls in (("environment", EnvironmentConfig), ("sensors", SensorConfig)):
        for f in fields(cls):
            if "range" in f.metadata:
                lo, hi = f.metadata["range"]
                out[f.name] = (section, float(lo), float(hi), f.metadata["unit"])
    for name, ((lo, hi), unit, _doc) in MISMATCH_KEYS.items():
        out[name] = ("controller", lo, hi, unit)
    return out


SEA_KEYS = _sea_ranges()
#: ``[sea]`` keys that take a name, not a number: (config section, allowed names)
SEA_CHOICE_KEYS: dict[str, tuple[str, tuple[str, ...]]] = {"preset": ("sensors", SENSOR_PRESET_NAMES)}

#: a resolved ``[sea]`` value: a number, or a name for a ``SEA_CHOICE_KEYS`` key
SeaValue = float | str


@dataclass(frozen=True)
class Mission:
    """A mission as a vehicle holds it: item 0 is home, then the waypoints (global frame)."""

    name: str
    items: tuple[MissionItem, ...]

    @property
    def home(self) -> tuple[float, float]:
        return self.items[0].x, self.items[0].y


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run: everything the pure run function needs (picklable, sent to Ray workers).

    ``sea`` holds the resolved values of every ``[sea]`` key (distributions already drawn), ``sea_label`` names the
    grid point (the varied keys only, for tables).
    """

    run_id: str
    index: int
    campaign: str
    fidelity: str
    mission: Mission
    boat: str
    controller: str
    seed: int
    sea_index: int
    sea_label: str
    sea: tuple[tuple[str, SeaValue], ...]
    max_duration_s: float | None
    corner_radius_m: float
    settle_band_m: float
    sitl_speedup: float = 20.0

    def sea_value(self, key: str, default: float) -> float:
        """The run's value of a numeric ``[sea]`` key (``default`` when the spec does not set it)."""
        value = dict(self.sea).get(key, default)
        if isinstance(value, str):
            raise TypeError(f"sea key {key!r} holds a name ({value!r}), not a number")
        return value

    def describe(self) -> dict[str, Any]:
        """The columns of a result row that say what was run."""
        return {
            "run_id": self.run_id, "index": self.index, "campaign": self.campaign, "fidelity": self.fidelity,
            "mission": self.mission.name, "boat": self.boat, "controller": self.controller, "seed": self.seed,
            "sea_index": self.sea_index, "sea_label": self.sea_label, **dict(self.sea),
        }  # fmt: skip


@dataclass(frozen=True)
class CampaignSpec:
    """A checked campaign file and its runs, in a fixed order."""

    name: str
    path: Path
    fidelity: str
    runs: tuple[RunSpec, ...]
    sea_keys: tuple[str, ...]

    def fingerprint(self) -> str:
        """SHA-256 of everything that decides the runs: a resumed campaign must match it."""
        rows = [{**asdict(r), "mission": [r.mission.name, [asdict(i) for i in r.mission.items]]} for r in self.runs]
        blob = json.dumps(rows, sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()


# --- reading ---------------------------------------------------------------------------------------------------


def _fail(where: str, key: str, message: str) -> SpecError:
    return SpecError(f"{where}: {key} {message}")


def _unknown(where: str, section: str, name: str, known: Sequence[str]) -> SpecError:
    return SpecError(f"{where}: {unknown_key(section, name, known)}")


def _section(where: str, cls: type[T], values: Mapping[str, Any], section: str) -> T:
    """``build(cls, values, section)``, its ConfigError a SpecError naming the file."""
    try:
        return build(cls, values, section)
    except ConfigError as exc:
        raise SpecError(f"{where}: {exc}") from None


def _number(where: str, key: str, value: Any, lo: float, hi: float, unit: str = "") -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _fail(where, key, f"= {value!r} must be a number in [{lo:g}, {hi:g}] {unit}".rstrip())
    if not lo <= value <= hi:
        raise _fail(where, key, f"= {value!r} is out of range: allowed [{lo:g}, {hi:g}] {unit}".rstrip())
    return float(value)


def _names(allowed: Sequence[str]) -> Check:
    """The check of a field naming one or more of ``allowed`` (a name or a list), stored as a tuple."""

    def check(key: str, value: Any) -> tuple[str, ...]:
        items = [value] if isinstance(value, str) else value
        if not isinstance(items, list) or not items:
            raise ConfigError(f"{key} = {value!r} must be a non-empty list of names from: {', '.join(allowed)}")
        for name in items:
            if name not in allowed:
                close = difflib.get_close_matches(str(name), allowed, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise ConfigError(f"{key} names unknown {name!r}{hint}; allowed: {', '.join(allowed)}")
        if len(set(items)) != len(items):
            raise ConfigError(f"{key} = {value!r} names one entry twice")
        return tuple(items)

    return check


def _seeds(key: str, value: Any) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool):
        if not 1 <= value <= MAX_SEEDS:
            raise ConfigError(f"{key} = {value} must be a count in [1, {MAX_SEEDS}] or a list of seeds")
        return tuple(range(1, value + 1))
    if isinstance(value, list) and value:
        for s in value:
            if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < 2**63:
                raise ConfigError(f"{key} entry {s!r} must be an integer in [0, 2^63)")
        if len(set(value)) != len(value):
            raise ConfigError(f"{key} = {value!r} repeats a seed")
        return tuple(value)
    raise ConfigError(f"{key} = {value!r} must be a count >= 1 or a non-empty list of integers")


def _text(key: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{key} = {value!r} must be a non-empty text")
    return value


def _run_name(key: str, value: Any) -> str:
    if not isinstance(value, str) or not value or "/" in value:  # a run id joins names with '/'
        raise ConfigError(f"{key} = {value!r} must be a non-empty text without '/'")
    return value


@dataclass(frozen=True)
class CampaignSection:
    """The ``[campaign]`` table: what to run and how a run is judged."""

    seeds: tuple[int, ...] = custom(_seeds, "a count n (seeds 1..n) or a list of seeds, each run once per seed")
    controllers: tuple[str, ...] = custom(_names(tuple(CONTROLLERS)), "the controllers to compare (CONTROLLERS)")
    name: str | None = custom(_text, "the campaign's name (default: the file's stem)", default=None)
    boats: tuple[str, ...] = custom(_names(VESSEL_MODELS), "the simulated boats (sim.vessel)", default=("nomoto",))
    max_duration_s: float | None = number(None, 1.0, 1e6, "s", "simulated time before a run counts as not completed "
                                          "(unset: from the mission's length)", optional=True)  # fmt: skip
    corner_radius_m: float = number(10.0, 0.0, 1e4, "m", "samples this close to an inner waypoint are 'at a corner'")
    settle_band_m: float = number(0.5, 0.01, 1e3, "m", "a leg has settled once |XTE| stays inside this band")
    sitl_speedup: float = number(20.0, 1.0, 200.0, "x", "simulated seconds per wall second at SITL fidelity")


@dataclass(frozen=True)
class _Axis:
    """One ``[sea]`` key: grid values, or a distribution (kind, a, b) drawn per run."""

    key: str
    values: tuple[SeaValue, ...] = ()
    distribution: tuple[str, float, float] | None = None


def _choice_axis(where: str, key: str, value: Any) -> _Axis:
    names = SEA_CHOICE_KEYS[key][1]
    full = f"sea.{key}"
    values = value if isinstance(value, list) else [value]
    if not values:
        raise _fail(where, full, "= [] is an empty grid: give at least one name")
    for i, v in enumerate(values):
        if not isinstance(v, str) or v not in names:
            at = f"{full}[{i}]" if isinstance(value, list) else full
            raise _fail(where, at, f"= {v!r} is not one of {', '.join(names)}")
    if len(set(values)) != len(values):
        raise _fail(where, full, f"= {value!r} repeats a name")
    return _Axis(key, values=tuple(values))


def _sea_axis(where: str, key: str, value: Any) -> _Axis:
    if key in SEA_CHOICE_KEYS:
        return _choice_axis(where, key, value)
    if key not in SEA_KEYS:
        raise _unknown(where, "sea", key, [*SEA_KEYS, *SEA_CHOICE_KEYS])
    _section, lo, hi, unit = SEA_KEYS[key]
    full = f"sea.{key}"
    if isinstance(value, Mapping):
        if len(value) != 1 or next(iter(value)) not in ("uniform", "normal"):
            raise _fail(where, full, f"= {dict(value)!r}: a distribution is {{ uniform = [lo, hi] }} or "
                                     "{ normal = [mean, std] }")  # fmt: skip
        kind, params = next(iter(value.items()))
        if not isinstance(params, list) or len(params) != 2:
            raise _fail(where, f"{full}.{kind}", f"= {params!r} must be two numbers")
        if kind == "uniform":
            a = _number(where, f"{full}.uniform[0]", params[0], lo, hi, unit)
            b = _number(where, f"{full}.uniform[1]", params[1], lo, hi, unit)
            if b < a:
                raise _fail(where, f"{full}.uniform", f"= {params!r}: the upper bound is below the lower")
        else:
            a = _number(where, f"{full}.normal[0]", params[0], lo, hi, unit)
            b = _number(where, f"{full}.normal[1]", params[1], 0.0, math.inf, unit)
        return _Axis(key, distribution=(kind, a, b))
    if isinstance(value, list):
        if not value:
            raise _fail(where, full, "= [] is an empty grid: give at least one value")
        values = tuple(_number(where, f"{full}[{i}]", v, lo, hi, unit) for i, v in enumerate(value))
        if len(set(values)) != len(values):
            raise _fail(where, full, f"= {value!r} repeats a value")
        return _Axis(key, values=values)
    return _Axis(key, values=(_number(where, full, value, lo, hi, unit),))


def lawnmower(name: str, home: tuple[float, float], *, legs: int, length_m: float, spacing_m: float,
              heading_deg: float) -> Mission:  # fmt: skip
    """A boustrophedon survey from home: ``legs`` parallel legs of ``length_m``, ``spacing_m`` apart, the first
    towards ``heading_deg``, each next one to its right."""
    frame = LocalFrame(*home)
    h = math.radians(heading_deg)
    along, across = (math.cos(h), math.sin(h)), (math.cos(h + math.pi / 2), math.sin(h + math.pi / 2))
    points: list[tuple[float, float]] = []
    for leg in range(legs):
        start, end = (0.0, length_m) if leg % 2 == 0 else (length_m, 0.0)
        offset = leg * spacing_m
        for a in (start, end):
            points.append((a * along[0] + offset * across[0], a * along[1] + offset * across[1]))
    items = [MissionItem(0, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL, x=home[0], y=home[1])]
    for north, east in points[1:]:  # points[0] is home itself
        lat, lon = frame.to_wgs84(north, east)
        items.append(MissionItem(len(items), mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                 x=lat, y=lon))  # fmt: skip
    return Mission(name, tuple(items))


@dataclass(frozen=True)
class Lawnmower:
    """A ``[[mission]]``'s ``lawnmower = { ... }``: the survey :func:`lawnmower` generates from the default home."""

    legs: int = integer(4, 1, 100, "parallel legs")
    length_m: float = number(60.0, 1.0, 10_000.0, "m", "length of each leg")
    spacing_m: float = number(20.0, 1.0, 10_000.0, "m", "distance between neighbouring legs")
    heading_deg: float = number(0.0, -360.0, 360.0, "deg", "direction of the first leg")


def _lawnmower(key: str, value: Any) -> Lawnmower:
    if not isinstance(value, Mapping):
        raise ConfigError(f"{key} must be a table {{ legs, length_m, spacing_m, heading_deg }}")
    return build(Lawnmower, value, key)


def _mission_path(key: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{key} = {value!r} must be a path")
    return value


@dataclass(frozen=True)
class MissionTable:
    """One ``[[mission]]`` table: a mission file or a generated survey (exactly one), and an optional name."""

    name: str | None = custom(_run_name, "the mission's name in run ids (default: the file's stem, lawnmower<i>)",
                              default=None)  # fmt: skip
    file: str | None = custom(_mission_path, "a QGC WPL 110 or .plan file, relative to the campaign file",
                              default=None)  # fmt: skip
    lawnmower: Lawnmower | None = custom(_lawnmower, "a generated boustrophedon survey", default=None)


def _mission(where: str, base: Path, index: int, table: Any) -> Mission:
    key = f"mission[{index}]"
    if not isinstance(table, Mapping):
        raise _fail(where, key, "must be a table ([[mission]])")
    entry = _section(where, MissionTable, table, key)
    if (entry.file is None) == (entry.lawnmower is None):
        raise _fail(where, key, "needs exactly one of 'file' (a mission file) and 'lawnmower' (a generated survey)")
    name = entry.name
    if entry.lawnmower is not None:
        mower = entry.lawnmower
        return lawnmower(name or f"lawnmower{index}", DEFAULT_HOME, legs=mower.legs, length_m=mower.length_m,
                         spacing_m=mower.spacing_m, heading_deg=mower.heading_deg)  # fmt: skip
    from gcs.errors import GcsError  # the one reader of mission files, shared with the ground station
    from gcs.mission_files import load_mission

    file = entry.file
    assert file is not None  # exactly one of file and lawnmower, checked above
    path = (base / file) if not Path(file).is_absolute() else Path(file)
    try:
        plan = load_mission(path)
    except GcsError as exc:
        raise _fail(where, f"{key}.file", f"= {file!r}: {exc}") from None
    if plan.home is None:
        raise _fail(where, f"{key}.file", f"= {file!r}: the mission has no home position (item 0) to start from")
    items = list(plan.items)
    home = MissionItem(0, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL, x=plan.home.lat_deg,
                       y=plan.home.lon_deg)  # fmt: skip
    items[0] = home
    mission = Mission(name or path.stem, tuple(items))
    from autopilot.path import WaypointPath

    try:
        WaypointPath.from_mission(mission.items, LocalFrame(*mission.home), include_home=True)
    except ValueError as exc:
        raise _fail(where, f"{key}.file", f"= {file!r}: {exc}") from None
    return mission


_TOP_KEYS = ("campaign", "mission", "sea")


def _label(value: SeaValue) -> str:
    return value if isinstance(value, str) else f"{value:g}"


def _draw(axis: _Axis, seed: int, sea_index: int, key_index: int) -> float:
    assert axis.distribution is not None
    kind, a, b = axis.distribution
    rng = np.random.default_rng(np.random.SeedSequence([seed, sea_index, key_index]))
    if kind == "uniform":
        return float(rng.uniform(a, b))
    _section, lo, hi, _unit = SEA_KEYS[axis.key]
    return float(min(hi, max(lo, rng.normal(a, b))))


def load_spec(path: str | Path, fidelity: str = "in-process") -> CampaignSpec:
    """Read and check a campaign file; raises ``SpecError`` naming the key that is wrong."""
    path = Path(path)
    where = str(path)
    try:
        tree = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SpecError(f"{where}: cannot read the campaign file: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise SpecError(f"{where}: the campaign file is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{where}: not valid TOML: {exc}") from None
    return spec_from_dict(tree, where=where, base=path.resolve().parent, fidelity=fidelity, path=path)


def spec_from_dict(tree: Mapping[str, Any], *, where: str, base: Path, fidelity: str = "in-process",
                   path: Path | None = None) -> CampaignSpec:  # fmt: skip
    """``load_spec`` on an already parsed TOML tree (``base`` resolves relative mission files)."""
    if fidelity not in FIDELITIES:
        raise SpecError(f"fidelity {fidelity!r} is not one of {', '.join(FIDELITIES)}")
    for key in tree:
        if key not in _TOP_KEYS:
            raise _unknown(where, "", key, _TOP_KEYS)
    camp = tree.get("campaign")
    if not isinstance(camp, Mapping):
        raise _fail(where, "campaign", "table is missing: it names the seeds, boats and controllers")
    section = _section(where, CampaignSection, camp, "campaign")
    name = section.name or (path.stem if path else "campaign")
    seeds, boats, controllers = section.seeds, section.boats, section.controllers
    for c in controllers:
        problem = check_fidelity(c, fidelity)
        if problem:
            raise _fail(where, "campaign.controllers", f"names {c!r}: {problem}")
    max_duration, corner = section.max_duration_s, section.corner_radius_m
    band, speedup = section.settle_band_m, section.sitl_speedup

    raw_missions = tree.get("mission")
    if raw_missions is None:
        raise _fail(where, "mission", "is missing: add at least one [[mission]] (file = ... or lawnmower = {...})")
    if not isinstance(raw_missions, list) or not raw_missions:
        raise _fail(where, "mission", "must be a non-empty array of tables ([[mission]])")
    missions = [_mission(where, base, i, m) for i, m in enumerate(raw_missions)]
    names = [m.name for m in missions]
    if len(set(names)) != len(names):
        raise _fail(where, "mission", f"names {names!r} are not unique: give each [[mission]] a name")

    sea = tree.get("sea", {})
    if not isinstance(sea, Mapping):
        raise _fail(where, "sea", "must be a table of sea settings")
    axes = [_sea_axis(where, key, value) for key, value in sea.items()]
    grid_axes = [a for a in axes if a.distribution is None]
    varied = [a.key for a in grid_axes if len(a.values) > 1]
    grid = list(itertools.product(*(a.values for a in grid_axes)))
    total = len(missions) * len(boats) * len(grid) * len(seeds) * len(controllers)
    if total > MAX_RUNS:
        raise SpecError(f"{where}: the campaign has {total} runs, more than {MAX_RUNS}: split it")

    runs: list[RunSpec] = []
    for mission in missions:
        for boat in boats:
            for sea_index, point in enumerate(grid):
                fixed = dict(zip((a.key for a in grid_axes), point, strict=True))
                label = ", ".join(f"{k}={_label(fixed[k])}" for k in varied) or "all"
                for seed in seeds:
                    values: dict[str, SeaValue] = dict(fixed)
                    for key_index, axis in enumerate(axes):
                        if axis.distribution is not None:
                            values[axis.key] = _draw(axis, seed, sea_index, key_index)
                    sea_items = tuple(sorted(values.items()))
                    for controller in controllers:
                        run_id = f"{mission.name}/{boat}/sea{sea_index:03d}/{controller}/seed{seed}"
                        runs.append(RunSpec(run_id, len(runs), name, fidelity, mission, boat, controller, seed,
                                            sea_index, label, sea_items, max_duration, corner, band,
                                            speedup))  # fmt: skip
    return CampaignSpec(name, path or Path(where), fidelity, tuple(runs), tuple(a.key for a in axes))
