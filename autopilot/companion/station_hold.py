"""Station keeping at run time (``autopilot.station`` on the companion): LOITER_TIME / LOITER_UNLIM items and the
operator's hold here / continue, with the hold's state (the companion's worker thread only).

The companion's control step hands each sample here while a hold is kept. Everything that goes out -- the command,
the telemetry and the log, the STATUSTEXTs, the step's event for the engagement -- goes through ``HoldHost``, the
companion's callbacks, so this module owns the hold's state and decisions and sends nothing itself.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from autopilot.companion.engagement import HoldHere, Stepped
from autopilot.companion.mission_plan import RoutePlan, StationHold
from autopilot.companion.samples import Sample
from autopilot.controller_config import ControllerConfig
from autopilot.follower import NavSample, PathFollower
from autopilot.nomoto import NomotoModel
from autopilot.station import HOLD_APPROACH_M, StationKeeper, StationStep

#: while not holding station, the hold values sent (HOLD_TELEMETRY): distance -1 m, seconds left -1
NOT_HOLDING = (-1.0, -1.0)


@dataclass
class ActiveHold:
    """A station hold being kept: at path waypoint ``index`` (an operator's: the waypoint the mission goes on to),
    from FC time ``started_s`` (None: from the next sample)."""

    index: int
    hold: StationHold
    started_s: float | None
    operator: bool = False


class Steer(Protocol):
    def __call__(self, plan: RoutePlan, s: Sample, sample: NavSample, step: StationStep, speed_m_s: float,
                 target_index: int, *, holding: bool, failed: bool) -> None: ...  # fmt: skip


@dataclass(frozen=True)
class HoldHost:
    """The companion's side of a station hold (called on its worker thread)."""

    item_reached: Callable[[int], None]  # a mission item reached (MISSION_ITEM_REACHED)
    inform: Callable[[str], None]  # said locally and told to the crew (STATUSTEXT, info)
    warn: Callable[[str, str], None]  # a warning under a key (the engagement limits their rate)
    refuse: Callable[[ValueError], None]  # a sample the keeper refused: counted and said, not steered on
    follow_noise: Callable[[StationKeeper, float], None]  # the estimator's noise from the receivers' reports
    applied: Callable[[], tuple[float, float]]  # the last command sent and its speed
    steer: Steer  # send one step's command, count it, publish the telemetry, log the step
    stepped: Callable[[Stepped], object]  # the step's event for the engagement
    restart_speed: Callable[[], None]  # the mission goes on: the applied speed starts again from 0


class StationHolds:
    """The station hold being kept (``active``), its keeper and what the shore is sent of it (``values``)."""

    def __init__(self, host: HoldHost, model: NomotoModel, controller: ControllerConfig, *,
                 cruise_speed_m_s: float) -> None:  # fmt: skip
        self._host = host
        self._model, self._controller, self._cruise_speed_m_s = model, controller, cruise_speed_m_s
        self._station: StationKeeper | None = None
        self.active: ActiveHold | None = None
        self.values = NOT_HOLDING  # (distance m, seconds left) for the shore; see HOLD_TELEMETRY
        self.last_ne: tuple[float, float] | None = None  # the last sample's position in the plan's frame

    def reset(self) -> None:
        """No hold and no keeper: a new or changed mission ends a hold (LOITER_UNLIM: "until the mission is
        changed"), so does a release."""
        self._station = None
        self.active, self.values = None, NOT_HOLDING

    def maybe_begin(self, plan: RoutePlan, follower: PathFollower, north: float, east: float, time_s: float) -> None:
        """Begin the hold of the follower's target waypoint once the boat is within ``HOLD_APPROACH_M`` of it."""
        index = follower.target_index
        if plan.hold_at(index) is None or follower.finished:
            return
        waypoint = plan.path.waypoints[index]
        if math.hypot(north - waypoint.north_m, east - waypoint.east_m) <= HOLD_APPROACH_M:
            self.begin_mission_hold(plan, follower, index, time_s)

    def begin_mission_hold(self, plan: RoutePlan, follower: PathFollower, index: int, time_s: float) -> None:
        hold = plan.hold_at(index)
        assert hold is not None
        waypoint = plan.path.waypoints[index]
        self._host.item_reached(hold.seq)  # ArduPilot reports a loiter item reached on arrival
        self._begin_hold(ActiveHold(index, hold, time_s), follower, waypoint.north_m, waypoint.east_m,
                         f"holding station at item {hold.seq}")  # fmt: skip

    def _keeper(self, follower: PathFollower) -> StationKeeper:
        if self._station is None:
            self._station = StationKeeper(self._model, self._controller, follower.sensors,
                                          cruise_speed_m_s=self._cruise_speed_m_s)  # fmt: skip
        return self._station

    def hold_here(self, action: HoldHere, plan: RoutePlan | None, follower: PathFollower | None) -> None:
        """The operator's hold: at the given point, else where the boat is, until continued or the mission
        changes (the engagement checked we are engaged)."""
        if plan is None or follower is None:
            return
        if action.lat_deg is not None and action.lon_deg is not None:
            north, east = plan.frame.to_ne(action.lat_deg, action.lon_deg)
            where = f"at {action.lat_deg:.6f}, {action.lon_deg:.6f}"
        else:
            if self.last_ne is None:
                self._host.warn("hold", "hold here: no position yet")
                return
            north, east = self.last_ne
            where = "here"
        index = min(follower.target_index, len(plan.path) - 1)
        hold = StationHold(plan.seq_of(index), math.inf, action.heading_rad)
        self._begin_hold(ActiveHold(index, hold, None, operator=True), follower, north, east,
                         f"holding station {where}")  # fmt: skip

    def end_operator_hold(self, follower: PathFollower | None) -> None:
        """End an operator's hold (Continue): the mission goes on to the waypoint it was flying to."""
        active = self.active
        if active is None or not active.operator or follower is None:
            return
        self.active, self.values = None, NOT_HOLDING
        follower.set_target(active.index)
        self._host.restart_speed()
        self._host.inform("station hold ended by the operator: continuing the mission")

    def _begin_hold(self, active: ActiveHold, follower: PathFollower, north: float, east: float, what: str) -> None:
        self._keeper(follower).hold(north, east, active.hold.heading_rad)
        self.active = active
        hold = active.hold
        how = "until continued or the mission is changed" if active.operator else \
            "until the mission is changed" if hold.unlimited else f"for {hold.seconds:.0f} s"  # fmt: skip
        heading = "into the current" if hold.heading_rad is None else \
            f"heading {math.degrees(hold.heading_rad) % 360:.0f}"  # fmt: skip
        self._host.inform(f"{what} {how} ({heading})")

    def keep(self, plan: RoutePlan, follower: PathFollower, s: Sample, sample: NavSample) -> None:
        """One control step of the hold being kept; at a LOITER_TIME's end the mission goes on (or finishes)."""
        active, keeper = self.active, self._station
        assert active is not None and keeper is not None
        self._host.follow_noise(keeper, sample.time_s)
        try:
            step = keeper.step(sample, *self._host.applied())
        except ValueError as exc:
            self._host.refuse(exc)
            return
        if active.started_s is None:
            active.started_s = sample.time_s
        command, speed = step.command, step.speed_m_s
        if not (math.isfinite(command) and math.isfinite(speed)):
            self._host.warn("solver", f"the station keeper returned {command!r}, {speed!r} m/s: not sent")
            return
        held_s = sample.time_s - active.started_s
        if math.isfinite(step.distance_m):  # nan until the keeper has a position and heading
            left = -1.0 if active.hold.unlimited else max(0.0, active.hold.seconds - held_s)
            self.values = (step.distance_m, left)
        # the hold's steps are logged with their errors to the hold line (the log has no gap)
        self._host.steer(plan, s, sample, step, speed, active.index, holding=True,
                         failed=step.estimate.initialised and step.fallback)  # fmt: skip
        done = not active.hold.unlimited and held_s >= active.hold.seconds
        if not done:
            self._host.stepped(Stepped(active.index))
            return
        self.active, self.values = None, NOT_HOLDING
        last = active.index >= len(plan.path) - 1
        self._host.inform(f"station hold at item {active.hold.seq} done" + ("" if last else ": continuing the mission"))
        if last:
            self._host.stepped(Stepped(active.index, reached=True, finished=True))
            return
        follower.set_target(active.index + 1)
        self._host.restart_speed()
        self._host.stepped(Stepped(active.index + 1, reached=True))
