"""Mission files on disk: QGC WPL 110 (.waypoints, .txt) and QGroundControl .plan, read and written.

The parsers (``gcs.files.waypoints.parse_waypoints``, ``gcs.files.plan.parse_plan``) are pure: text in,
``gcs.files.model.MissionPlan`` or ``MissionFileError`` out.
This module adds the file handling around them:

* ``load_mission(path)`` refuses a file over ``MAX_MISSION_FILE_BYTES`` (10 MB; a 500-item mission is ~50 kB)
  before reading it, decodes UTF-8 (a bad byte is reported with its line), and picks the format from the
  content (JSON object -> .plan, ``QGC WPL`` header -> waypoints), falling back to the extension so a broken
  file gets the error of the format it claims to be.
* ``save_mission(plan, path)`` picks the format from the extension (``.plan`` or ``.waypoints``/``.txt``) and
  replaces the file atomically, so a failed save never leaves half a mission where the old one was.

Every item keeps its fields across ``load -> save -> load`` in either format and across formats (a .plan's
``plannedHomePosition`` and a waypoints file's row 0 are the same item 0).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

from gcs.errors import MissionFileError
from gcs.files.model import MissionFormat, MissionPlan, home_of, item_problem
from gcs.files.plan import dump_plan, parse_plan
from gcs.files.waypoints import dump_waypoints, parse_waypoints
from usvcore.mission import MissionItem

MAX_MISSION_FILE_BYTES = 10_000_000
WAYPOINTS_SUFFIXES = frozenset({".waypoints", ".txt", ".mission"})
PLAN_SUFFIXES = frozenset({".plan"})


def format_for_path(path: str | Path) -> MissionFormat | None:
    """The format a file name claims (by extension), or None if it claims none."""
    suffix = Path(path).suffix.lower()
    if suffix in PLAN_SUFFIXES:
        return MissionFormat.PLAN
    if suffix in WAYPOINTS_SUFFIXES:
        return MissionFormat.WAYPOINTS
    return None


def sniff_format(text: str, path: str | Path | None = None) -> MissionFormat:
    """The format of ``text``: by content first, then by the extension of ``path``, else QGC WPL."""
    head = text.lstrip("\ufeff \t\r\n")
    if head.startswith("{"):
        return MissionFormat.PLAN
    if head.startswith("QGC WPL"):
        return MissionFormat.WAYPOINTS
    return (format_for_path(path) if path is not None else None) or MissionFormat.WAYPOINTS


def parse_mission(text: str, source: str = "<string>", fmt: MissionFormat | None = None) -> MissionPlan:
    """Parse mission text in ``fmt`` (sniffed from the content when None)."""
    fmt = fmt or sniff_format(text, source)
    return parse_plan(text, source) if fmt is MissionFormat.PLAN else parse_waypoints(text, source)


def dump_mission(plan: MissionPlan, fmt: MissionFormat | None = None) -> str:
    """Mission text in ``fmt`` (the plan's own format when None)."""
    fmt = fmt or plan.format
    return dump_plan(plan) if fmt is MissionFormat.PLAN else dump_waypoints(plan)


def plan_from_items(
    items: Sequence[MissionItem], *, path: str | Path | None = None, fmt: MissionFormat | None = None
) -> MissionPlan:
    """A plan from items as a vehicle holds them (a download), ready for ``save_mission``.

    Item 0 is taken as home when it is a positioned NAV_WAYPOINT, as ArduPilot returns it. ``fmt`` (default: from
    the extension of ``path``, else QGC WPL) is only the plan's own format; ``save_mission`` still follows the
    extension it is given. Items must be numbered 0, 1, 2, ... in order (ValueError otherwise).
    """
    items = tuple(items)
    fmt = fmt or (format_for_path(path) if path is not None else None) or MissionFormat.WAYPOINTS
    return MissionPlan(items=items, home=home_of(items[0]) if items else None, format=fmt)


def load_mission(path: str | Path, *, max_bytes: int = MAX_MISSION_FILE_BYTES) -> MissionPlan:
    """Read a mission file (either format). Raises MissionFileError naming the file, line and field."""
    path = Path(path)
    source = str(path)
    try:
        size = path.stat().st_size
        if size > max_bytes:
            raise MissionFileError(source, None, None, _too_large(size, max_bytes))
        with path.open("rb") as f:
            data = f.read(max_bytes + 1)  # the size may have grown since stat(), or the file is a pipe
    except FileNotFoundError:
        raise MissionFileError(source, None, None, "mission file not found") from None
    except IsADirectoryError:
        raise MissionFileError(source, None, None, "is a directory, not a mission file") from None
    except OSError as exc:
        raise MissionFileError(source, None, None, f"cannot read: {exc.strerror or exc}") from exc
    if len(data) > max_bytes:
        raise MissionFileError(source, None, None, _too_large(len(data), max_bytes))
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise MissionFileError(source, line, None, f"not UTF-8 text (byte 0x{data[exc.start]:02x})") from None
    return parse_mission(text, source)


def _too_large(size: int, limit: int) -> str:
    return f"file is {size / 1e6:.1f} MB, over the {limit / 1e6:.1f} MB limit for mission files; not read"


def save_mission(plan: MissionPlan, path: str | Path, fmt: MissionFormat | None = None) -> Path:
    """Write ``plan`` to ``path`` in ``fmt`` (default: from the extension, else the plan's format), atomically.

    A plan with a fence or rally points is only written as .plan (a QGC WPL file would silently lose them).
    Never writes a file that ``load_mission`` (and so an upload) would refuse: an item a vehicle cannot act on
    (``usvcore.mission.check_item``; e.g. what a faulty vehicle sent on a download) raises MissionFileError naming
    the item and field, and the text is read back before it is written. Nothing is written then.
    """
    path = Path(path)
    for item in plan.items:
        problem = item_problem(item)
        if problem is not None:
            raise MissionFileError(str(path), None, f"item {item.seq} {problem.field.value}",
                                   f"{problem.reason}; nothing written")  # fmt: skip
    chosen = fmt or format_for_path(path) or plan.format
    if chosen is MissionFormat.WAYPOINTS and (plan.fence or plan.rally):
        raise MissionFileError(str(path), None, None, "a QGC WPL file cannot hold the plan's geofence and rally "
                               "points: save it as .plan; nothing written")  # fmt: skip
    text = dump_mission(plan, chosen)
    try:
        parse_mission(text, str(path), chosen)
    except MissionFileError as exc:
        raise MissionFileError(str(path), None, None, f"would not read back ({exc.reason}); nothing written") from exc
    directory = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise MissionFileError(str(path), None, None, f"cannot write: {exc.strerror or exc}") from exc
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(text)
        os.chmod(tmp_name, 0o644)  # mkstemp makes it owner-only; a mission file is an ordinary document
        os.replace(tmp_name, path)
    except OSError as exc:
        Path(tmp_name).unlink(missing_ok=True)
        raise MissionFileError(str(path), None, None, f"cannot write: {exc.strerror or exc}") from exc
    return path


__all__ = [
    "MAX_MISSION_FILE_BYTES",
    "dump_mission",
    "format_for_path",
    "load_mission",
    "parse_mission",
    "plan_from_items",
    "save_mission",
    "sniff_format",
]
