"""The flight controller's clock as the companion reads it: is a telemetry time stamp new, late or a new boot?

Pure: stamps (``time_boot_ms``) and the wall time since the last accepted one in, a verdict out.

A datagram that a link reordered arrives within a fraction of a second of the newer one that overtook it, and is at
most that much older. A stamp that goes back after the telemetry was silent for longer than ``REORDER_WINDOW_S`` is
not a reordered datagram: the flight controller booted again. Judging only by the size of the step back misses a
quick reboot whose new clock lands just below the old one (the old boot had run a few seconds, the new one has
too); its messages would all be dropped as late until the new clock passed the old, and the companion would
neither say that the flight controller rebooted nor ask for its streams again.
"""

from __future__ import annotations

import enum

#: a stamp this much older than the newest accepted one is a new boot, however soon it arrives
REBOOT_BACKSTEP_S = 1.0
#: wall seconds within which an older stamp may be a reordered datagram; after a longer silence it is a new boot
REORDER_WINDOW_S = 1.0


class StampVerdict(enum.Enum):
    NEW = "new"  # newer than the newest accepted (or the first): use it
    LATE = "late"  # a reordered datagram, older than what was already used: drop it
    REBOOT = "reboot"  # the flight controller's clock started again: use it, and treat the FC as rebooted


def judge_stamp(stamp_ms: int, last_ms: int | None, silent_s: float) -> StampVerdict:
    """``last_ms``: the newest stamp accepted so far (None: none yet); ``silent_s``: wall seconds since then."""
    if last_ms is None or stamp_ms >= last_ms:
        return StampVerdict.NEW
    if stamp_ms < last_ms - REBOOT_BACKSTEP_S * 1000 or silent_s > REORDER_WINDOW_S:
        return StampVerdict.REBOOT
    return StampVerdict.LATE
