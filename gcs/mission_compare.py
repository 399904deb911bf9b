"""Is the mission read back from a vehicle the one that was sent? Allowing for what the wire and an ArduPilot-style
vehicle do to it: 1e-7 degree quantisation of MISSION_ITEM_INT, float32 in MISSION_ITEM, *_INT frames returned as
their plain twins, item 0 of a MISSION replaced by home. Pure functions, used to verify uploads.

``item_key`` is the exact comparison (no tolerance; NaN, the spec's "unset" param, equals NaN), for missions that
did not cross the wire: a file read back after writing, a plan converted between formats.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from usvcore.mission import LOCAL_FRAMES, PLAIN_FRAME, MissionItem

#: 1e-7 degree quantisation of MISSION_ITEM_INT, with a little room for the float64 -> int rounding
INT_DEG_TOLERANCE = 1.5e-7


@dataclass(frozen=True)
class ItemMismatch:
    seq: int
    field: str
    sent: float
    received: float

    def __str__(self) -> str:
        return f"item {self.seq}: {self.field} sent {self.sent!r}, vehicle holds {self.received!r}"


#: the fields ``item_key`` compares, in MissionItem order
KEY_FIELDS = ("seq", "command", "frame", "current", "autocontinue", "param1", "param2", "param3", "param4", "x", "y",
              "z")  # fmt: skip


def item_key(item: MissionItem, *, with_current: bool = True) -> tuple[object, ...]:
    """Every field of ``item`` as a tuple that compares exactly, NaN equal to NaN (``MissionItem ==`` is not, since
    NaN != NaN). ``with_current=False`` leaves out the ``current`` flag (formats that do not carry it)."""
    fields = KEY_FIELDS if with_current else tuple(f for f in KEY_FIELDS if f != "current")
    values = (getattr(item, name) for name in fields)
    return tuple("NaN" if isinstance(v, float) and math.isnan(v) else v for v in values)


def _float32_equal(a: float, b: float) -> bool:
    """Params and z travel as float32 in both wire forms; NaN (the spec's "unset") equals NaN."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= max(abs(a), abs(b)) * 2.0**-23 + 1e-30


def _coordinate_equal(sent: MissionItem, field: str, received: MissionItem, int_form: bool) -> bool:
    """x/y: MISSION_ITEM_INT carries degrees * 1e7, local metres * 1e4, other frames raw integers."""
    a, b = getattr(sent, field), getattr(received, field)
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if not int_form:
        return _float32_equal(a, b)
    if sent.is_global:
        return abs(a - b) <= INT_DEG_TOLERANCE
    if sent.frame in LOCAL_FRAMES:
        return abs(a - b) <= 0.6e-4
    return abs(a - b) <= 0.5


def compare_missions(
    sent: Sequence[MissionItem], received: Sequence[MissionItem], *, int_form: bool = True, home_replaced: bool = True
) -> list[ItemMismatch]:
    """Differences between the mission sent and the one read back, allowing for what the wire does to it.

    Allowed: 1e-7 degree quantisation of MISSION_ITEM_INT (float32 precision for the MISSION_ITEM form), *_INT
    frames read back as their plain twins (ArduPilot), and item 0 of a MISSION replaced by the vehicle's home
    (``home_replaced``: only its command is compared). ``current`` is not compared (the vehicle sets it).
    """
    mismatches: list[ItemMismatch] = []
    if len(sent) != len(received):
        return [ItemMismatch(min(len(sent), len(received)), "count", len(sent), len(received))]
    for seq, (a, b) in enumerate(zip(sent, received, strict=True)):
        if a.command != b.command:
            mismatches.append(ItemMismatch(seq, "command", a.command, b.command))
            continue
        if seq == 0 and home_replaced:
            continue
        if PLAIN_FRAME.get(a.frame, a.frame) != PLAIN_FRAME.get(b.frame, b.frame):
            mismatches.append(ItemMismatch(seq, "frame", a.frame, b.frame))
        if a.autocontinue != b.autocontinue:
            mismatches.append(ItemMismatch(seq, "autocontinue", a.autocontinue, b.autocontinue))
        for name in ("param1", "param2", "param3", "param4", "z"):
            if not _float32_equal(getattr(a, name), getattr(b, name)):
                mismatches.append(ItemMismatch(seq, name, getattr(a, name), getattr(b, name)))
        for name in ("x", "y"):
            if not _coordinate_equal(a, name, b, int_form):
                mismatches.append(ItemMismatch(seq, name, getattr(a, name), getattr(b, name)))
    return mismatches


__all__ = ["INT_DEG_TOLERANCE", "KEY_FIELDS", "ItemMismatch", "compare_missions", "item_key"]
