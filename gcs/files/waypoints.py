"""QGC WPL 110 mission files (.waypoints, .txt): Mission Planner, MAVProxy, ArduPilot's autotest suite.

Layout: the header line ``QGC WPL 110``, then one item per line, 12 columns separated by tabs::

    INDEX  CURRENT  FRAME  COMMAND  PARAM1  PARAM2  PARAM3  PARAM4  X/LAT  Y/LON  Z/ALT  AUTOCONTINUE

Row 0 is home in files written for ArduPilot (Mission Planner, MAVProxy); the vehicle replaces it with its own
home on upload, and it is kept here as item 0 so a file round-trips unchanged.

Reading accepts what real files contain: CRLF or LF line ends, a UTF-8 byte-order mark, trailing whitespace,
runs of spaces instead of tabs (as MAVProxy's reader does), blank lines and ``#`` comment lines, ``nan``.
It refuses, naming line and column: a bad header, a wrong column count, non-numeric or infinite numbers,
CURRENT/AUTOCONTINUE other than 0/1, unknown frames and command ids, NaN or out-of-range coordinates on a NAV
item, and indices that are not 0, 1, 2, ... in file order. Indices are not renumbered: DO_JUMP targets refer
to them, and a renumbered mission would jump somewhere else.

Writing uses tabs, 8 decimals for latitude/longitude (a MISSION_ITEM_INT's 1e-7 degrees round-trips exactly)
and 6 for everything else (as MAVProxy and Mission Planner), falling back to the shortest exact form when 6
decimals would change a value; LF line ends by default (MAVProxy, QGroundControl on Linux), CRLF on request
(Mission Planner on Windows). All of these tools read both.
"""

from __future__ import annotations

import math
import re
from dataclasses import replace

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import MissionFileError
from gcs.files.model import ItemField, MissionFormat, MissionPlan, boat_warning, home_of, item_problem
from usvcore.mission import MissionItem

HEADER = "QGC WPL 110"
COLUMNS = (
    "INDEX", "CURRENT", "FRAME", "COMMAND", "PARAM1", "PARAM2", "PARAM3", "PARAM4",
    "X/LAT", "Y/LON", "Z/ALT", "AUTOCONTINUE",
)  # fmt: skip
_INT_COLUMNS = frozenset({0, 1, 2, 3, 11})
_COLUMN_OF_FIELD = {
    ItemField.FRAME: 2,
    ItemField.COMMAND: 3,
    ItemField.PARAM1: 4,
    ItemField.PARAM2: 5,
    ItemField.PARAM3: 6,
    ItemField.PARAM4: 7,
    ItemField.X: 8,
    ItemField.Y: 9,
    ItemField.Z: 10,
}
NEWLINES = ("\n", "\r\n")
_LINE_END = re.compile(r"\r\n|\r|\n")


def _column(index: int) -> str:
    return f"column {index + 1} {COLUMNS[index]}"


def _parse_row(fields: list[str], source: str, line: int) -> MissionItem:
    values: list[float | int] = []
    for index, text in enumerate(fields):
        if index in _INT_COLUMNS:
            try:
                values.append(int(text))
            except ValueError:
                raise MissionFileError(source, line, _column(index), f"{text!r} is not an integer") from None
        else:
            try:
                value = float(text)
            except ValueError:
                raise MissionFileError(source, line, _column(index), f"{text!r} is not a number") from None
            if math.isinf(value):
                raise MissionFileError(source, line, _column(index), f"{text!r} is not finite")
            values.append(value)
    seq, current, frame, command, p1, p2, p3, p4, x, y, z, autocontinue = values
    for index, flag in ((1, current), (11, autocontinue)):
        if flag not in (0, 1):
            raise MissionFileError(source, line, _column(index), f"{flag} must be 0 or 1")
    return MissionItem(
        seq=int(seq), command=int(command), frame=int(frame), current=int(current), autocontinue=int(autocontinue),
        param1=p1, param2=p2, param3=p3, param4=p4, x=x, y=y, z=z,
    )  # fmt: skip


def parse_waypoints(text: str, source: str = "<string>") -> MissionPlan:
    """Read QGC WPL 110 text. ``source`` names the file in errors and warnings. Raises MissionFileError."""
    lines = _LINE_END.split(text.removeprefix("\ufeff"))  # not splitlines(): \f or \x1c must not shift line numbers
    if not any(line.strip() for line in lines):
        raise MissionFileError(
            source, None, None, f"file is empty: expected the header {HEADER!r} and one line per item"
        )
    header = lines[0].strip()
    if header != HEADER:
        if header.startswith("QGC WPL"):
            reason = f"unsupported version {header!r}: this reader knows {HEADER!r}"
        else:
            reason = f"bad header {header[:40]!r}: expected {HEADER!r}"
        raise MissionFileError(source, 1, "header", reason)

    items: list[MissionItem] = []
    line_of_seq: dict[int, int] = {}
    warnings: list[str] = []
    for line_number, line in enumerate(lines[1:], start=2):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        fields = stripped.split()
        if len(fields) != len(COLUMNS):
            raise MissionFileError(
                source, line_number, "columns",
                f"expected {len(COLUMNS)} tab-separated columns ({' '.join(COLUMNS)}), found {len(fields)}",
            )  # fmt: skip
        item = _parse_row(fields, source, line_number)
        if item.seq == 0 and not items and item.command == 0:
            # Mission Planner has written its home row with command 0; MAVProxy's loader reads it as a waypoint too
            item = replace(item, command=mavlink.MAV_CMD_NAV_WAYPOINT)
            warnings.append(f"{source}:{line_number}: home row has command 0; read as NAV_WAYPOINT (as MAVProxy does)")
        if item.seq != len(items):
            if item.seq in line_of_seq:
                reason = f"duplicate index {item.seq} (also on line {line_of_seq[item.seq]})"
            else:
                reason = (
                    f"index {item.seq} out of order: expected {len(items)} (indices run 0, 1, 2, ... in file order)"
                )
            raise MissionFileError(source, line_number, _column(0), reason)
        problem = item_problem(item)
        if problem is not None:
            raise MissionFileError(source, line_number, _column(_COLUMN_OF_FIELD[problem.field]), problem.reason)
        line_of_seq[item.seq] = line_number
        items.append(item)

    if not items:
        raise MissionFileError(source, None, None, f"no mission items after the header {HEADER!r}")
    home = home_of(items[0])
    for item in items[1:] if home is not None else items:
        if item.command == mavlink.MAV_CMD_DO_JUMP:
            target = item.param1
            if not (target.is_integer() and 0 <= target < len(items)):
                raise MissionFileError(
                    source, line_of_seq[item.seq], _column(4),
                    f"DO_JUMP target {target:g} is not an item index (the mission has items 0..{len(items) - 1})",
                )  # fmt: skip
        warning = boat_warning(item)
        if warning is not None:
            warnings.append(f"{source}:{line_of_seq[item.seq]}: {warning}")
    if home is None:
        warnings.append(f"{source}:{line_of_seq[0]}: row 0 is not a home position; items are kept as numbered")
    return MissionPlan(items=tuple(items), home=home, format=MissionFormat.WAYPOINTS, warnings=tuple(warnings))


def format_number(value: float, decimals: int) -> str:
    """``value`` with ``decimals`` decimals, or its shortest exact form if those would change it; NaN as 'nan'."""
    if math.isnan(value):
        return "nan"
    text = f"{value:.{decimals}f}"
    return text if float(text) == value else repr(float(value))


def dump_waypoints(plan: MissionPlan, *, newline: str = "\n") -> str:
    """QGC WPL 110 text for ``plan`` (item 0 = home row when the plan has a home). ``newline``: '\\n' or '\\r\\n'."""
    if newline not in NEWLINES:
        raise ValueError(f"newline must be '\\n' or '\\r\\n', got {newline!r}")
    rows = [HEADER]
    for item in plan.items:
        xy_decimals = 8 if item.is_global else 6
        rows.append(
            "\t".join(
                [
                    str(item.seq), str(item.current), str(item.frame), str(item.command),
                    *(format_number(p, 6) for p in (item.param1, item.param2, item.param3, item.param4)),
                    format_number(item.x, xy_decimals), format_number(item.y, xy_decimals), format_number(item.z, 6),
                    str(item.autocontinue),
                ]
            )
        )  # fmt: skip
    return newline.join(rows) + newline


__all__ = ["COLUMNS", "HEADER", "dump_waypoints", "format_number", "parse_waypoints"]
