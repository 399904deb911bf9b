"""The companion's engagement log format: the CSV's columns and the checked parse of a log's text and its JSON
sidecar. Pure (no files): the companion writes and reads logs with it (``autopilot.companion.log``), the shore app
checks uploaded ones with it (``web.companion_logs``).
"""

from __future__ import annotations

import csv
import json
import math
from typing import Any

COLUMNS = (
    "wall_time_s", "fc_time_s", "north_m", "east_m", "heading_deg", "yaw_rate_deg_s", "speed_m_s", "target_index",
    "target_seq", "cross_track_m", "heading_error_deg", "disturbance", "drift_m_s", "command", "status", "fallback",
    "latency_ms",
)  # fmt: skip
TIME_COLUMNS = frozenset({"wall_time_s", "fc_time_s"})
TEXT_COLUMNS = frozenset({"status"})

Columns = dict[str, list[float | str]]


def parse_log(text: str, source: str) -> Columns:
    """The columns of a log's text (numbers as floats, ``status`` as text).

    Raises ValueError naming ``source`` and the line for text that is not a companion log."""
    rows = list(csv.reader(text.splitlines()))
    if not rows or tuple(rows[0]) != COLUMNS:
        raise ValueError(f"{source}: line 1: not a companion log (expected the header {','.join(COLUMNS)})")
    columns: Columns = {name: [] for name in COLUMNS}
    for number, row in enumerate(rows[1:], start=2):
        if len(row) != len(COLUMNS):
            raise ValueError(f"{source}: line {number}: {len(row)} fields, expected {len(COLUMNS)}")
        for name, value in zip(COLUMNS, row, strict=True):
            if name in TEXT_COLUMNS:
                columns[name].append(value)
                continue
            try:
                columns[name].append(float(value))
            except ValueError:
                raise ValueError(f"{source}: line {number}: {name} {value!r} is not a number") from None
    return columns


def parse_meta(text: str, source: str) -> dict[str, Any]:
    """A sidecar's metadata (a JSON object). Raises ValueError naming ``source``."""
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{source}: not readable JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{source}: not a JSON object")
    return meta


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def route_of(meta: dict[str, Any], source: str) -> list[tuple[float, float]]:
    """The path the engagement followed, (north, east) metres in the log's frame, from the sidecar's ``path``
    ([[north, east, sources], ...]; [] when it has none). Raises ValueError naming the waypoint."""
    path = meta.get("path", [])
    if not isinstance(path, list):
        raise ValueError(f"{source}: path: expected a list of [north_m, east_m, sources]")
    out = []
    for index, point in enumerate(path):
        if not isinstance(point, list) or len(point) < 2 or not (_number(point[0]) and _number(point[1])):
            raise ValueError(f"{source}: path[{index}]: expected [north_m, east_m, sources], got {point!r}")
        out.append((float(point[0]), float(point[1])))
    return out


def frame_of(meta: dict[str, Any], source: str) -> tuple[float, float] | None:
    """The sidecar's local frame origin [lat_deg, lon_deg] (None when it has none). Raises ValueError."""
    frame = meta.get("frame")
    if frame is None:
        return None
    if (not isinstance(frame, list) or len(frame) != 2 or not all(_number(v) for v in frame)
            or not (-90 <= frame[0] <= 90 and -180 <= frame[1] <= 180)):  # fmt: skip
        raise ValueError(f"{source}: frame: expected [lat_deg, lon_deg], got {frame!r}")
    return float(frame[0]), float(frame[1])


def path_length_m(route: list[tuple[float, float]]) -> float:
    return sum(math.dist(a, b) for a, b in zip(route, route[1:], strict=False))


def route_distance_m(route: list[tuple[float, float]], columns: Columns) -> list[float | None]:
    """Each step's distance along ``route`` (m): the legs before the step's leg (the one ending at its
    ``target_index``), then its position projected onto that leg, clamped to it; before the first waypoint (target
    0), minus the distance still to go to it. None for a step whose target is not a waypoint of the route (or
    whose position is not a finite number)."""
    ahead = [0.0]
    for a, b in zip(route, route[1:], strict=False):
        ahead.append(ahead[-1] + math.dist(a, b))
    out: list[float | None] = []
    for north, east, target in zip(columns["north_m"], columns["east_m"], columns["target_index"], strict=True):
        if not (_number(north) and _number(east) and _number(target)) or not 0 <= int(target) < len(route):
            out.append(None)
            continue
        k, p = int(target), (float(north), float(east))
        if k == 0:
            out.append(-math.dist(p, route[0]))
            continue
        (an, ae), (bn, be) = route[k - 1], route[k]
        length = ahead[k] - ahead[k - 1]
        along = 0.0 if length == 0.0 else ((p[0] - an) * (bn - an) + (p[1] - ae) * (be - ae)) / length
        out.append(ahead[k - 1] + min(max(along, 0.0), length))
    return out


__all__ = ["COLUMNS", "TEXT_COLUMNS", "TIME_COLUMNS", "Columns", "frame_of", "parse_log", "parse_meta",
           "path_length_m", "route_distance_m", "route_of"]
