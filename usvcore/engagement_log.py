"""The companion's engagement log format: the CSV's columns and the checked parse of a log's text and its JSON
sidecar. Pure (no files): the companion writes and reads logs with it (``autopilot.companion.log``), the shore app
checks uploaded ones with it (``web.companion_logs``).
"""

from __future__ import annotations

import csv
import json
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


__all__ = ["COLUMNS", "TEXT_COLUMNS", "TIME_COLUMNS", "Columns", "parse_log", "parse_meta"]
