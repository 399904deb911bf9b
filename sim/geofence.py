"""Geofence enforcement and rally points of the simulated flight controller, as ArduPilot Rover does them
(``Rover/fence.cpp``, ``AC_Fence``, ``AP_Rally``). Pure: the flight controller hands in the mission store and the
boat's position and acts on what comes back.

- The fence is the stored FENCE list (``usvcore.fence_items``), re-read whenever the store changes; the rally points
  are the RALLY list. FENCE_ENABLE 0 turns the checks off (Rover's default).
- Checked at 10 Hz of simulated time while enabled, armed or not, as Rover (a breach while disarmed is counted and
  reported in FENCE_STATUS, never acted on). A position outside an inclusion shape or inside an exclusion shape, or
  closer than FENCE_MARGIN to the wrong side, is a breach; only a *new* breach acts (the boat must be back inside,
  CLEAR_HYSTERESIS_M past the margin, for the next one to count: GPS noise at the line is one breach, not many).
- Enabled: FENCE_ENABLE at start and whenever it changes; MAV_CMD_DO_FENCE_ENABLE switches it without touching the
  parameter, as Rover's ``AC_Fence::enable`` (not persisted). Disabling clears the breach in force.
- What the shore sees (``status``): SYS_STATUS's MAV_SYS_STATUS_GEOFENCE bits as Rover sets them (present: a fence
  is stored; enabled: present, enabled and FENCE_ACTION not report-only; healthy: no breach in force) and, while
  enabled, FENCE_STATUS (breach_status, breach_count, breach_type BOUNDARY or NONE, breach_time of the latest new
  breach in ms since boot), in the EXT_STAT stream and at once on every new breach.
- FENCE_ACTION, Rover's values (``FailsafeAction``, its parameter documentation): 0 report only, 1 RTL (or HOLD),
  2 HOLD, 3 SmartRTL or RTL or HOLD, 4 SmartRTL or HOLD, 5 disarm (Terminate), 6 LOITER or HOLD. The simulator has no
  SmartRTL mode, so each takes Rover's fallback: 3 returns as RTL does (SmartRTL retraces the path home; RTL goes
  straight, to the same place), 4 holds, as FS_ACTION 3 and 4 do. More than 100 m outside the fence
  (``AC_FENCE_GIVE_UP_DISTANCE``) any action but report-only becomes HOLD, as Rover.
- RTL goes to the nearest rally point when there is one, else home (``nearest_rally``).
- With FENCE_ENABLE 1, arming outside the fence is refused ("vehicle outside fence", Rover's pre-arm check).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from sim.mission_server import FENCE, RALLY
from sim.modes import FenceAction, Mode
from usvcore.fence import Breach, FenceError, FenceGeometry, LatLon, RallyPoint, nearest_rally
from usvcore.fence_items import fence_from_items, rally_from_items

log = logging.getLogger(__name__)

#: Rover checks the fence at 10 Hz
CHECK_PERIOD_S = 0.1
#: a breach clears once the boat is this much further inside than FENCE_MARGIN (position noise at the line)
CLEAR_HYSTERESIS_M = 1.0
#: further outside than this, Rover gives up on its action and holds (AC_FENCE_GIVE_UP_DISTANCE)
GIVE_UP_DISTANCE_M = 100.0


class Geofence:
    """The vehicle's fence and rally points, kept in step with the mission store, and the breach latch."""

    def __init__(self) -> None:
        self._version: int | None = None
        self.geometry: FenceGeometry | None = None
        self.rally: tuple[RallyPoint, ...] = ()
        self.breach: Breach | None = None  # the breach in force (latched until the boat is back inside)
        self.breach_count = 0
        self.breach_time_s = 0.0  # simulated time of the latest new breach (FENCE_STATUS.breach_time)
        self._next_check_s = 0.0

    def refresh(self, store) -> None:
        """Re-read the FENCE and RALLY lists when ``store.version`` moved (the server checked them on upload)."""
        if store.version == self._version:
            return
        self._version = store.version
        try:
            fence = fence_from_items(store.items(FENCE))
            self.geometry = FenceGeometry(fence) if fence else None
            self.rally = rally_from_items(store.items(RALLY))
        except FenceError as exc:  # the server refuses such lists; a bug if one got in: no fence rather than a crash
            log.error("stored fence or rally list unusable, fence off: %s", exc)
            self.geometry, self.rally = None, ()
        self.breach = None

    def check(self, time_s: float, lat_deg: float, lon_deg: float, margin_m: float) -> Breach | None:
        """A *new* breach at this position (at most every CHECK_PERIOD_S of simulated time), else None."""
        if time_s < self._next_check_s:
            return None
        self._next_check_s = time_s + CHECK_PERIOD_S
        if self.geometry is None:
            self.breach = None
            return None
        breach = self.geometry.breach(lat_deg, lon_deg, margin_m)
        if breach is None and self.breach is not None and self.geometry.breach(
            lat_deg, lon_deg, margin_m + CLEAR_HYSTERESIS_M
        ):
            breach = self.breach  # not yet clearly back inside: GPS noise at the line must not make one breach many
        new = breach is not None and self.breach is None
        self.breach = breach
        if new:
            self.breach_count += 1
            self.breach_time_s = time_s
        return breach if new else None

    def outside(self, store, here: LatLon) -> Breach | None:
        """The breach at ``here`` (no margin), whatever the latch: Rover's pre-arm "vehicle outside fence"."""
        self.refresh(store)
        if self.geometry is None or not all(map(math.isfinite, here)):
            return None
        return self.geometry.breach(*here)

    def present(self, store) -> bool:
        """A fence is stored."""
        self.refresh(store)
        return self.geometry is not None

    def status(self, store, *, enabled: bool, action: int) -> FenceStatus:
        """What SYS_STATUS and FENCE_STATUS report now (``enabled``: the fence is switched on; ``action``:
        FENCE_ACTION)."""
        present = self.present(store)
        breached = enabled and self.breach is not None
        enforcing = present and enabled and action != FenceAction.REPORT
        return FenceStatus(present=present, enabled=enabled, enforcing=enforcing, breached=breached,
                           breach_count=self.breach_count, breach_time_s=self.breach_time_s)

    def return_point(self, here: LatLon, home: LatLon) -> tuple[LatLon, str]:
        """Where RTL goes from ``here``: the nearest rally point, else home; and its name for the crew."""
        rally = nearest_rally(self.rally, *here) if all(map(math.isfinite, here)) else None
        if rally is None:
            return home, "home"
        return (rally.lat_deg, rally.lon_deg), f"rally point {self.rally.index(rally) + 1}"

    def respond(self, store, time_s: float, here: LatLon, home: LatLon, *, armed: bool, enabled: bool, action: int,
                margin_m: float) -> FenceResponse | None:  # fmt: skip
        """What a flight controller does now: None, or the STATUSTEXT and action of a new breach (armed, enabled,
        a fence stored). ``action`` is FENCE_ACTION, ``margin_m`` FENCE_MARGIN."""
        if not enabled:
            self.breach = None
            return None
        self.refresh(store)
        if not all(map(math.isfinite, here)):
            return None
        breach = self.check(time_s, *here, margin_m)
        if breach is None or not armed:  # Rover counts a breach while disarmed and acts on none
            return None
        chosen = action_for(FenceAction(action), breach)
        if chosen is FenceAction.TERMINATE:
            return FenceResponse(f"Fence breached: {breach}, disarming", None, disarm=True)
        target = chosen.target
        if target is Mode.RTL:
            what = f"RTL to {self.return_point(here, home)[1]}"
        else:
            what = f"switching to {target.name}" if target is not None else "report only"
        return FenceResponse(f"Fence breached: {breach}, {what}", target)


@dataclass(frozen=True)
class FenceStatus:
    """The fence as the vehicle reports it (``Geofence.status``): a fence stored, switched on, enforcing (on, with an
    action other than report-only: SYS_STATUS's "enabled" bit), a breach in force, new breaches so far and the
    simulated time of the latest."""

    present: bool = False
    enabled: bool = False
    enforcing: bool = False
    breached: bool = False
    breach_count: int = 0
    breach_time_s: float = 0.0


@dataclass(frozen=True)
class FenceResponse:
    """A breach's STATUSTEXT and what to do: switch to ``mode`` (None: stay), or disarm."""

    text: str
    mode: Mode | None
    disarm: bool = False


def action_for(action: FenceAction, breach: Breach) -> FenceAction:
    """Rover's rule: further than GIVE_UP_DISTANCE_M outside, any action but report-only holds."""
    if action is not FenceAction.REPORT and breach.outside_m > GIVE_UP_DISTANCE_M:
        return FenceAction.HOLD
    return action


__all__ = ["CHECK_PERIOD_S", "CLEAR_HYSTERESIS_M", "GIVE_UP_DISTANCE_M", "FenceResponse", "FenceStatus", "Geofence",
           "action_for"]
