"""gcs.fence_status: one fence state from FENCE_STATUS and SYS_STATUS's GEOFENCE bits, as ArduPilot sends them
(FENCE_STATUS only while enabled; the "enabled" bit clear for a report-only fence), stale with its message."""

from __future__ import annotations

import pytest

from gcs.fence_status import FenceState, fence_view
from gcs.state import VehicleState

STALE_S = 3.0


def state(fence_age_s=None, sys_age_s=None, *, breached=False, present=True, enabled=True, healthy=True):
    fence = {} if fence_age_s is None else {"fence_age_s": fence_age_s, "fence_breached": breached,
                                             "fence_breach_count": 2, "fence_breach_type": "BOUNDARY",
                                             "fence_breach_time_ms": 1234}  # fmt: skip
    geofence = {} if sys_age_s is None else {"geofence_age_s": sys_age_s, "geofence_present": present,
                                              "geofence_enabled": enabled, "geofence_healthy": healthy}  # fmt: skip
    return VehicleState(system_id=1, time_s=0.0, **fence, **geofence)


@pytest.mark.parametrize(
    ("vehicle", "expected", "source"),
    [
        (state(), FenceState.UNKNOWN, None),
        (state(0.2, 0.1), FenceState.INSIDE, "FENCE_STATUS"),
        (state(0.2, 0.1, breached=True, healthy=False), FenceState.BREACHED, "FENCE_STATUS"),
        # report only: FENCE_STATUS flows, the "enabled" bit is clear; FENCE_STATUS decides
        (state(0.2, 0.1, breached=True, enabled=False, healthy=False), FenceState.BREACHED, "FENCE_STATUS"),
        # switched off: FENCE_STATUS stopped while SYS_STATUS goes on
        (state(10.0, 0.1, enabled=False), FenceState.DISABLED, "SYS_STATUS"),
        (state(None, 0.1, enabled=False), FenceState.DISABLED, "SYS_STATUS"),
        (state(None, 0.1, present=False, enabled=False), FenceState.NONE, "SYS_STATUS"),
        # enforcing but no FENCE_STATUS streamed: the health bit says whether it is breached
        (state(None, 0.1, healthy=False), FenceState.BREACHED, "SYS_STATUS"),
        (state(None, 0.1), FenceState.INSIDE, "SYS_STATUS"),
    ],
)
def test_the_fence_state_follows_ardupilot_s_reports(vehicle, expected, source):
    view = fence_view(vehicle, STALE_S)
    assert (view.state, view.source) == (expected, source)
    if source == "FENCE_STATUS":
        assert (view.breach_count, view.breach_type, view.breach_time_ms) == (2, "BOUNDARY", 1234)


def test_a_quiet_link_keeps_the_last_state_marked_stale():
    view = fence_view(state(12.0, 11.9, breached=True, healthy=False), STALE_S)  # both aged alike: link quiet
    assert (view.state, view.stale, view.age_s) == (FenceState.BREACHED, True, 12.0)
    assert fence_view(state(None, 20.0, enabled=False), STALE_S).stale
    assert not fence_view(state(0.5, 0.4), STALE_S).stale
    assert fence_view(state(), STALE_S).to_dict()["state"] == "unknown"
