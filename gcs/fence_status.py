"""One geofence state for the crew from what an ArduPilot vehicle reports: FENCE_STATUS and SYS_STATUS's
MAV_SYS_STATUS_GEOFENCE bits (both folded in by ``gcs.state``). Pure: a ``VehicleState`` in, a ``FenceView`` out.

ArduPilot sends FENCE_STATUS (in the EXT_STAT stream, with SYS_STATUS) only while the fence is enabled
(``GCS_MAVLINK::send_fence_status``), and sets SYS_STATUS's GEOFENCE bits: present (a fence is configured), enabled
(on *and* FENCE_ACTION not report-only), healthy (no breach). So:

- a FENCE_STATUS received no more than ``stale_after_s`` before the newest SYS_STATUS is current: the fence is on,
  INSIDE or BREACHED as it says (a report-only fence too, whose "enabled" bit is clear);
- otherwise SYS_STATUS decides: its enabled bit set (FENCE_STATUS not streamed) -> INSIDE or BREACHED from the
  health bit; a fence present but not enabled -> DISABLED; none present -> NONE;
- nothing heard -> UNKNOWN.

A link that goes quiet ages both alike, so the last state stays shown, marked ``stale`` once the message it comes
from is older than ``stale_after_s``, like every other status the page shows.
"""

from __future__ import annotations

import enum
from dataclasses import asdict, dataclass
from typing import Any

from gcs.state import VehicleState


class FenceState(enum.StrEnum):
    UNKNOWN = "unknown"  # no FENCE_STATUS nor SYS_STATUS yet
    NONE = "none"  # the vehicle has no fence
    DISABLED = "disabled"  # a fence, switched off (FENCE_ENABLE 0, or MAV_CMD_DO_FENCE_ENABLE 0)
    INSIDE = "inside"
    BREACHED = "breached"


@dataclass(frozen=True)
class FenceView:
    """The fence state, the message it comes from (``source``) and that message's age; the breach figures of the
    latest FENCE_STATUS (None before one came)."""

    state: FenceState
    stale: bool
    age_s: float | None
    source: str | None  # "FENCE_STATUS" or "SYS_STATUS"
    breach_count: int | None
    breach_type: str | None
    breach_time_ms: int | None

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["state"] = self.state.value
        return out


def fence_view(state: VehicleState, stale_after_s: float) -> FenceView:
    """The fence as the crew should see it now (see the module's rules)."""
    f, g = state.fence_age_s, state.geofence_age_s

    def view(kind: FenceState, age_s: float | None, source: str | None) -> FenceView:
        stale = age_s is None or age_s > stale_after_s
        return FenceView(kind, stale, age_s, source, state.fence_breach_count, state.fence_breach_type,
                         state.fence_breach_time_ms)  # fmt: skip

    if f is not None and (g is None or f <= g + stale_after_s):
        return view(FenceState.BREACHED if state.fence_breached else FenceState.INSIDE, f, "FENCE_STATUS")
    if g is None:
        return view(FenceState.UNKNOWN, None, None)
    if state.geofence_enabled:
        kind = FenceState.INSIDE if state.geofence_healthy else FenceState.BREACHED
    else:
        kind = FenceState.DISABLED if state.geofence_present else FenceState.NONE
    return view(kind, g, "SYS_STATUS")


__all__ = ["FenceState", "FenceView", "fence_view"]
