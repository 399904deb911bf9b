"""QGroundControl .plan mission files (JSON, plan file version 1, mission version 2).

What is read, as QGroundControl reads it:

* ``mission.plannedHomePosition`` ``[lat, lon, alt AMSL]`` becomes item 0 (NAV_WAYPOINT, frame GLOBAL), and the
  mission items follow from seq 1 -- the numbering QGroundControl uses when it uploads to ArduPilot.
* ``SimpleItem``: ``command``, ``frame``, ``autoContinue`` and the 7 ``params``; ``null`` params are NaN (QGC
  writes NaN as null, e.g. "yaw unchanged"). ``params[6]`` is the altitude that goes on the wire; the UI fields
  ``Altitude``/``AltitudeMode``/``AMSLAltAboveTerrain`` are only checked against it (a boat ignores altitude).
* ``doJumpId``: a DO_JUMP's param1 in the file is the doJumpId of its target; it is turned into the target's
  seq, as QGroundControl does after loading.
* ``ComplexItem`` (survey, corridor scan): QGC stores the flight path it computed in
  ``TransectStyleComplexItem.Items``; those simple items are used, with a warning that the pattern itself (its
  polygon and camera settings) is not kept. A complex item without that list is refused, naming its index.
* ``geoFence`` (inclusion / exclusion polygons and circles) and ``rallyPoints`` become ``MissionPlan.fence`` and
  ``.rally`` (``gcs.files.plan_fence``: what QGroundControl writes), checked as a vehicle would use them.

Errors name the file, the line of the JSON object concerned (1-based) and the field path, for example
``mission.plan:42: mission.items[3].params[4]: latitude nan is not a number in [-90, 90] degrees``.

Writing gives what QGroundControl accepts: fileType ``Plan``, version 1, ``geoFence`` and ``rallyPoints``
(the plan's, empty lists when it has none), mission version 2 with firmwareType 3 (ArduPilot), vehicleType 11
(MAV_TYPE_SURFACE_BOAT), cruise and hover speeds, plannedHomePosition, keys sorted and indented by 4 as QGC writes them.
"""

from __future__ import annotations

import bisect
import json
import json.decoder
import json.scanner
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import MissionFileError
from gcs.files.model import Home, ItemField, MissionFormat, MissionPlan, boat_warning, home_item, item_problem
from gcs.files.plan_fence import dump_fence, dump_rally, read_fence, read_rally
from usvcore.geo import check_lat_lon
from usvcore.mission import MissionItem

PLAN_FILE_VERSION = 1
MISSION_VERSION = 2
FIRMWARE_ARDUPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
VEHICLE_SURFACE_BOAT = mavlink.MAV_TYPE_SURFACE_BOAT
GROUND_STATION = "usv-gcs"
DEFAULT_CRUISE_SPEED_M_S = 2.0
DEFAULT_HOVER_SPEED_M_S = 1.0

#: QGroundControl's AltitudeMode for a frame: 1 relative to home, 2 AMSL, 4 terrain frame
_ALTITUDE_MODE = {
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: 1,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: 1,
    mavlink.MAV_FRAME_GLOBAL: 2,
    mavlink.MAV_FRAME_GLOBAL_INT: 2,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT: 4,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: 4,
}
_PARAM_OF_FIELD = {
    ItemField.PARAM1: 0,
    ItemField.PARAM2: 1,
    ItemField.PARAM3: 2,
    ItemField.PARAM4: 3,
    ItemField.X: 4,
    ItemField.Y: 5,
    ItemField.Z: 6,
}
_FIRMWARE_NAMES = {3: "ArduPilot", 12: "PX4", 0: "generic"}


# --- JSON with line numbers ---------------------------------------------------------------------------------
#: what the reader takes for a JSON object
JsonObject = dict[str, Any]


class _Object(dict[str, Any]):
    """A JSON object that knows the 1-based line of its opening brace (``_Reader`` takes any dict: parsed from
    text every object is an ``_Object``, built in code it may be a plain dict)."""

    line: int = 1


def _loads_with_lines(text: str) -> Any:
    """json.loads, but every object is an ``_Object`` carrying its line (the pure-Python scanner is hooked)."""
    newlines = [m.start() for m in re.finditer("\n", text)]
    decoder = json.JSONDecoder()

    def parse_object(s_and_end: tuple[str, int], *args: Any) -> tuple[_Object, int]:
        start = s_and_end[1] - 1  # index of "{"
        pairs, end = json.decoder.JSONObject(s_and_end, *args)  # type: ignore[attr-defined]  # stdlib, not in typeshed
        obj = _Object(pairs)
        obj.line = bisect.bisect_right(newlines, start) + 1
        return obj, end

    # the pure-Python scanner's hooks (JSONObject, parse_object, py_make_scanner) are stdlib but not in typeshed
    decoder.parse_object = parse_object  # type: ignore[attr-defined]  # see above
    decoder.scan_once = json.scanner.py_make_scanner(decoder)  # type: ignore[attr-defined]  # see above
    return decoder.decode(text)


# --- reading ------------------------------------------------------------------------------------------------
@dataclass
class _Reader:
    source: str
    warnings: list[str]

    def fail(self, obj: Any, field: str | None, reason: str) -> MissionFileError:
        return MissionFileError(self.source, getattr(obj, "line", None), field, reason)

    def warn(self, obj: Any, text: str) -> None:
        line = getattr(obj, "line", None)
        self.warnings.append(f"{self.source}:{line}: {text}" if line else f"{self.source}: {text}")

    def get(self, obj: JsonObject, key: str, path: str, kind: type | tuple[type, ...], *, required: bool = True) -> Any:
        if key not in obj:
            if required:
                raise self.fail(obj, f"{path}{key}", "missing")
            return None
        value = obj[key]
        ok = isinstance(value, kind) and not (isinstance(value, bool) and bool not in _as_tuple(kind))
        if not ok:
            raise self.fail(obj, f"{path}{key}", f"{_json_type(value)} where {_kind_name(kind)} was expected")
        return value

    def number(self, obj: JsonObject, value: Any, field: str, *, nullable: bool) -> float:
        if value is None and nullable:
            return math.nan
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(obj, field, f"{_json_type(value)} where a number was expected")
        try:
            number = float(value)  # a JSON integer can be too large for a float
        except OverflowError:
            number = math.inf
        if math.isinf(number):
            raise self.fail(obj, field, f"{str(value)[:20]} is not finite")
        return number


_TYPE_NAMES = {
    bool: "true/false",
    dict: "an object",
    list: "an array",
    str: "a string",
    int: "an integer",
    float: "a number",
}


def _as_tuple(kind: type | tuple[type, ...]) -> tuple[type, ...]:
    return kind if isinstance(kind, tuple) else (kind,)


def _kind_name(kind: type | tuple[type, ...]) -> str:
    return " or ".join(_TYPE_NAMES.get(k, k.__name__) for k in _as_tuple(kind))


def _json_type(value: Any) -> str:
    """What a JSON value is, in words ('null', 'a string', ...); bool is tested before int as JSON sees it."""
    if value is None:
        return "null"
    return next((name for kind, name in _TYPE_NAMES.items() if isinstance(value, kind)), type(value).__name__)


@dataclass(frozen=True)
class _FileItem:
    item: MissionItem
    jump_id: int | None
    path: str
    obj: JsonObject


def _simple_item(reader: _Reader, obj: Any, path: str, seq: int) -> _FileItem:
    if not isinstance(obj, dict):
        raise reader.fail(obj, path, f"{_json_type(obj)} where a mission item object was expected")
    command = reader.get(obj, "command", f"{path}.", int)
    frame = reader.get(obj, "frame", f"{path}.", int)
    auto_continue = reader.get(obj, "autoContinue", f"{path}.", bool)
    params = reader.get(obj, "params", f"{path}.", list)
    if len(params) != 7:
        raise reader.fail(obj, f"{path}.params", f"has {len(params)} values, a mission item needs 7")
    values = [reader.number(obj, v, f"{path}.params[{i}]", nullable=True) for i, v in enumerate(params)]
    jump_id = reader.get(obj, "doJumpId", f"{path}.", int, required=False)
    item = MissionItem(
        seq=seq, command=command, frame=frame, autocontinue=int(auto_continue),
        param1=values[0], param2=values[1], param3=values[2], param4=values[3], x=values[4], y=values[5], z=values[6],
    )  # fmt: skip
    problem = item_problem(item)
    if problem is not None:
        field = "frame" if problem.field is ItemField.FRAME else "command"
        if problem.field in _PARAM_OF_FIELD:
            field = f"params[{_PARAM_OF_FIELD[problem.field]}]"
        raise reader.fail(obj, f"{path}.{field}", problem.reason)
    altitude = obj.get("Altitude")
    if isinstance(altitude, bool) or not isinstance(altitude, int | float):
        altitude = None  # not a number: nothing to compare
    if altitude is not None and not math.isnan(item.z) and not math.isclose(altitude, item.z, abs_tol=1e-3):
        reader.warn(obj, f"{path}: Altitude {altitude:g} differs from params[6] {item.z:g}; params[6] is uploaded")
    return _FileItem(item, jump_id, path, obj)


def _complex_items(reader: _Reader, obj: JsonObject, path: str, first_seq: int) -> list[_FileItem]:
    kind = obj.get("complexItemType", "?")
    transect = obj.get("TransectStyleComplexItem")
    inner = transect.get("Items") if isinstance(transect, dict) else None
    if not isinstance(inner, list) or not inner:
        raise reader.fail(
            obj, path,
            f"ComplexItem {kind!r} is not supported: only complex items that carry their flight path "
            "(TransectStyleComplexItem.Items, as QGroundControl saves surveys and corridor scans) can be read",
        )  # fmt: skip
    items = [
        _simple_item(reader, sub, f"{path}.TransectStyleComplexItem.Items[{j}]", first_seq + j)
        for j, sub in enumerate(inner)
    ]
    last_seq = first_seq + len(items) - 1
    reader.warn(
        obj,
        f"{path}: ComplexItem {kind!r} expanded into its {len(items)} items (seq {first_seq}..{last_seq}); "
        "its pattern settings are not kept when saving",
    )
    return items


def _resolve_jumps(reader: _Reader, file_items: list[_FileItem]) -> list[MissionItem]:
    """DO_JUMP param1: the target's doJumpId in the file -> the target's seq (QGroundControl's load fix-up)."""
    seq_of_id: dict[int, _FileItem] = {}
    for fi in file_items:
        if fi.jump_id is None:
            continue
        if fi.jump_id in seq_of_id:
            raise reader.fail(
                fi.obj, f"{fi.path}.doJumpId", f"{fi.jump_id} is used twice (also {seq_of_id[fi.jump_id].path})"
            )
        seq_of_id[fi.jump_id] = fi
    items = []
    for fi in file_items:
        item = fi.item
        if item.command == mavlink.MAV_CMD_DO_JUMP:
            target_id = item.param1
            target = seq_of_id.get(int(target_id)) if target_id.is_integer() else None
            if target is None:
                raise reader.fail(
                    fi.obj, f"{fi.path}.params[0]", f"DO_JUMP target doJumpId {target_id:g} matches no item"
                )
            item = replace(item, param1=float(target.item.seq))
        items.append(item)
    return items


def parse_plan(text: str, source: str = "<string>") -> MissionPlan:
    """Read QGroundControl .plan JSON. ``source`` names the file in errors and warnings. Raises MissionFileError."""
    text = text.removeprefix("\ufeff")
    if not text.strip():
        raise MissionFileError(source, None, None, "file is empty: expected QGroundControl .plan JSON")
    try:  # fast path: the C JSON parser, objects without line numbers
        plan = _read_plan(_decode(text, source, json.loads), source)
    except MissionFileError:
        plan = None
    if plan is None or plan.warnings:
        # an error or warning names the line of its JSON object: read again keeping lines (pure Python, ~5x slower)
        plan = _read_plan(_decode(text, source, _loads_with_lines), source)
    return plan


def _decode(text: str, source: str, loads: Callable[[str], Any]) -> Any:
    try:
        return loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(
            source, exc.lineno, None, f"JSON syntax error at column {exc.colno}: {exc.msg}"
        ) from None
    except RecursionError:
        raise MissionFileError(source, None, None, "JSON nested too deeply") from None
    except ValueError as exc:  # e.g. an integer literal over Python's 4300-digit limit
        raise MissionFileError(source, None, None, f"JSON cannot be read: {exc}") from None


def _read_plan(root: Any, source: str) -> MissionPlan:
    reader = _Reader(source, [])
    if not isinstance(root, dict):
        raise reader.fail(None, None, f"top level is {_json_type(root)}: a .plan file is a JSON object")
    if root.get("fileType") != "Plan":
        raise reader.fail(root, "fileType", f"{root.get('fileType')!r}: a .plan file has fileType 'Plan'")
    version = reader.get(root, "version", "", int)
    if version != PLAN_FILE_VERSION:
        raise reader.fail(root, "version", f"plan file version {version} is not supported (this reader knows 1)")
    mission = reader.get(root, "mission", "", dict)
    mission_version = reader.get(mission, "version", "mission.", int)
    if mission_version != MISSION_VERSION:
        raise reader.fail(mission, "mission.version", f"mission version {mission_version} is not supported (need 2)")
    firmware = reader.get(mission, "firmwareType", "mission.", int)
    if firmware != FIRMWARE_ARDUPILOT:
        name = _FIRMWARE_NAMES.get(firmware, f"MAV_AUTOPILOT {firmware}")
        reader.warn(mission, f"mission.firmwareType {firmware} ({name}): items are used as ArduPilot Rover treats them")
    cruise = reader.get(mission, "cruiseSpeed", "mission.", (int, float), required=False)
    hover = reader.get(mission, "hoverSpeed", "mission.", (int, float), required=False)

    home_values = reader.get(mission, "plannedHomePosition", "mission.", list)
    if len(home_values) != 3:
        raise reader.fail(
            mission, "mission.plannedHomePosition", f"has {len(home_values)} values, need [lat, lon, alt]"
        )
    lat, lon, alt = (
        reader.number(mission, v, f"mission.plannedHomePosition[{i}]", nullable=(i == 2))
        for i, v in enumerate(home_values)
    )
    try:
        check_lat_lon(lat, lon)
    except ValueError as exc:
        raise reader.fail(mission, "mission.plannedHomePosition", str(exc)) from None
    home = Home(lat, lon, alt)

    file_items: list[_FileItem] = []
    for i, obj in enumerate(reader.get(mission, "items", "mission.", list)):
        path = f"mission.items[{i}]"
        if not isinstance(obj, dict):
            raise reader.fail(mission, path, f"{_json_type(obj)} where a mission item object was expected")
        kind = reader.get(obj, "type", f"{path}.", str)
        seq = len(file_items) + 1
        if kind == "SimpleItem":
            file_items.append(_simple_item(reader, obj, path, seq))
        elif kind == "ComplexItem":
            file_items.extend(_complex_items(reader, obj, path, seq))
        else:
            raise reader.fail(obj, f"{path}.type", f"unknown item type {kind!r} (SimpleItem or ComplexItem)")
    items = [home_item(home), *_resolve_jumps(reader, file_items)]
    for fi, item in zip(file_items, items[1:], strict=True):
        warning = boat_warning(item)
        if warning is not None:
            reader.warn(fi.obj, f"{fi.path}: {warning}")
    fence, rally = read_fence(reader, root), read_rally(reader, root)
    return MissionPlan(
        items=tuple(items),
        home=home,
        format=MissionFormat.PLAN,
        warnings=tuple(reader.warnings),
        cruise_speed_m_s=None if cruise is None else float(cruise),
        hover_speed_m_s=None if hover is None else float(hover),
        fence=fence,
        rally=rally,
    )


# --- writing ------------------------------------------------------------------------------------------------
def _json_number(value: float) -> float | int | None:
    """NaN as null (QGroundControl's convention); whole numbers as integers, as QGC writes them."""
    value = float(value)  # items built in code may hold ints
    if math.isnan(value):
        return None
    return int(value) if value.is_integer() and abs(value) < 2**53 else value


def _fallback_home(plan: MissionPlan) -> Home:
    """A .plan needs a home; without one, the first positioned item's position stands in (0, 0, 0 if none)."""
    for item in plan.items:
        if item.is_global and item.command < mavlink.MAV_CMD_NAV_LAST:
            return Home(item.x, item.y, 0.0)
    return Home(0.0, 0.0, 0.0)


def dump_plan(plan: MissionPlan) -> str:
    """QGroundControl .plan JSON for ``plan``; item 0 (home) becomes plannedHomePosition."""
    home = plan.home if plan.home is not None else _fallback_home(plan)
    offset = 0 if plan.home is not None else 1  # without a home item, reloading shifts every seq by one
    entries = []
    for item in plan.mission_items:
        params = [item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z]
        if item.command == mavlink.MAV_CMD_DO_JUMP:
            params[0] = item.param1 + offset  # doJumpId of the target, which is its seq (+ offset)
        entry: dict[str, Any] = {
            "autoContinue": bool(item.autocontinue),
            "command": item.command,
            "doJumpId": item.seq + offset,
            "frame": item.frame,
            "params": [_json_number(p) for p in params],
            "type": "SimpleItem",
        }
        if item.frame in _ALTITUDE_MODE and item.command < mavlink.MAV_CMD_NAV_LAST:
            entry["AMSLAltAboveTerrain"] = None
            entry["Altitude"] = _json_number(item.z)
            entry["AltitudeMode"] = _ALTITUDE_MODE[item.frame]
        entries.append(entry)
    document = {
        "fileType": "Plan",
        "geoFence": dump_fence(plan.fence),
        "groundStation": GROUND_STATION,
        "mission": {
            "cruiseSpeed": _json_number(plan.cruise_speed_m_s or DEFAULT_CRUISE_SPEED_M_S),
            "firmwareType": FIRMWARE_ARDUPILOT,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": _json_number(plan.hover_speed_m_s or DEFAULT_HOVER_SPEED_M_S),
            "items": entries,
            "plannedHomePosition": [_json_number(home.lat_deg), _json_number(home.lon_deg), _json_number(home.alt_m)],
            "vehicleType": VEHICLE_SURFACE_BOAT,
            "version": MISSION_VERSION,
        },
        "rallyPoints": dump_rally(plan.rally),
        "version": PLAN_FILE_VERSION,
    }
    return json.dumps(document, indent=4, sort_keys=True, allow_nan=False) + "\n"


__all__ = ["dump_plan", "parse_plan"]
