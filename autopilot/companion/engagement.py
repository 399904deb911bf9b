"""The companion's engagement state machine (pure): typed events in, actions out.

:class:`Engagement` decides when the companion engages, re-plans, disengages and what it tells the crew; it owns the
engage state, the plan being followed, the mission re-check schedule and the timeouts it watches. It does no I/O,
starts no thread and reads no clock: every call gets ``now`` (wall seconds, monotonic) and an :class:`Observed`
snapshot of what the receive thread has seen, and returns the actions to carry out, in order. The runtime
(``autopilot.companion.companion``) owns the threads, the link, the control step and the logs; it turns what arrives
into events, feeds them here one at a time from its worker thread and carries the actions out.

The texts are the companion's contract with crews and tests: "engaged: ...", "engaged (<back-end>, <controller>):
...", "disengaged: <reason>", "companion: not engaged: <reason>" (``engage.Refusal``), "flight controller <id> ...",
"started: standby, ...".

A flight controller that reboots quickly (back within the heartbeat timeout) forgets the stream rates the companion
asked for (ArduPilot drops SET_MESSAGE_INTERVAL rates on reboot, and a companion port's SRn rates may be 0), and
without telemetry the companion cannot see the reboot (a backstep of time_boot_ms): while the FC beats (a HEARTBEAT
within ``FC_BEATING_S``) and no position or attitude has come for ``TELEMETRY_GAP_S``, the streams are asked for
again (every ``TELEMETRY_GAP_S`` at most) and the crew is told once per gap.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, replace

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.companion.backends import Backend
from autopilot.companion.config import TimeoutConfig
from autopilot.companion.engage import FcView, Refusal, engage_refusal
from autopilot.companion.mission_plan import RoutePlan, RoutePlanError, plan_mission
from gcs.connection import LinkState, Message
from usvcore.geo import check_lat_lon
from usvcore.mission import MissionItem
from usvcore.rover_modes import mode_name

M = mavlink
#: the same warning (bad telemetry, failed solves) at most this often (wall)
WARNING_PERIOD_S = 2.0
#: heartbeat fresh but no ATTITUDE or GLOBAL_POSITION_INT for this long (wall): ask for the streams again
TELEMETRY_GAP_S = 3.0
#: a flight-controller HEARTBEAT (1 Hz, whatever the stream rates) within this long (wall): it is up, not dead
FC_BEATING_S = 1.5


class EngageState(enum.Enum):
    STANDBY = "standby"
    ENGAGED = "engaged"


# ============================================================ what the runtime sees when it hands an event over
@dataclass(frozen=True)
class Observed:
    """The receive thread's view of the flight controller when an event is handled.

    ``fc.mission_items`` is None (the mission is downloaded by the engagement itself); ``telemetry_age_s`` is the
    wall age of the older of the last ATTITUDE and the last GLOBAL_POSITION_INT (None: one of them never came);
    ``fc_heartbeat_age_s`` the wall age of the FC's last HEARTBEAT (None: none heard).
    """

    fc: FcView
    mission_current: tuple[int, int] | None = None  # (seq, total) of the last MISSION_CURRENT
    telemetry_age_s: float | None = None
    fc_heartbeat_age_s: float | None = None


# ============================================================ events
@dataclass(frozen=True)
class Shutdown:
    """The companion is closing."""


@dataclass(frozen=True)
class FcLinkChanged:
    """The flight controller's link changed (heartbeat protocol: connected, lost, regained)."""

    state: LinkState


@dataclass(frozen=True)
class FcRebooted:
    """time_boot_ms went back: the flight controller rebooted."""

    time_boot_ms: int


@dataclass(frozen=True)
class ModeProblem:
    """The FC's HEARTBEAT shows a mode or arming that the back-end cannot steer in (output already halted)."""

    reason: str


@dataclass(frozen=True)
class Warn:
    """A warning from another thread (refused telemetry, failed re-check); said at most every WARNING_PERIOD_S."""

    key: str
    text: str


@dataclass(frozen=True)
class MissionCurrentChanged:
    seq: int
    total: int


@dataclass(frozen=True)
class MissionChecked:
    """The while-engaged re-check's download (None: it failed)."""

    items: tuple[MissionItem, ...] | None


@dataclass(frozen=True)
class StreamsRequested:
    """The stream request finished; ``failed`` names what the FC refused or did not answer."""

    failed: tuple[str, ...] = ()


@dataclass(frozen=True)
class HoldRefused:
    reason: str


@dataclass(frozen=True)
class CommandArrived:
    """A COMMAND_LONG/COMMAND_INT addressed to the companion (the runtime keeps the message to ACK it)."""

    command: int
    param1: float = 0.0
    param2: float = 0.0
    param4: float = 0.0
    lat_deg: float = 0.0  # param5 / x (COMMAND_INT: degE7 converted)
    lon_deg: float = 0.0  # param6 / y


@dataclass(frozen=True)
class EngageMissionDownloaded:
    """The answer to :class:`DownloadForEngage`: the mission, or why it could not be read."""

    items: tuple[MissionItem, ...] | None
    error: str | None = None


@dataclass(frozen=True)
class Stepped:
    """A control step steered (a finite command): the follower's target now, a waypoint reached, the path done."""

    target_index: int
    reached: bool = False
    finished: bool = False


@dataclass(frozen=True)
class Tick:
    """The worker's periodic look at the timeouts."""


@dataclass(frozen=True)
class InternalError:
    """An exception in the runtime's handling (a bug): say it, disengage."""

    text: str


Event = (Shutdown | FcLinkChanged | FcRebooted | ModeProblem | Warn | MissionCurrentChanged | MissionChecked
         | StreamsRequested | HoldRefused | CommandArrived | EngageMissionDownloaded | Stepped | Tick
         | InternalError)  # fmt: skip


# ============================================================ actions
@dataclass(frozen=True)
class Say:
    """A local log line (the process's stdout)."""

    text: str


@dataclass(frozen=True)
class Tell:
    """A STATUSTEXT to the shore (through the FC)."""

    text: str
    severity: int = M.MAV_SEVERITY_INFO


@dataclass(frozen=True)
class Ack:
    """COMMAND_ACK for the command being handled."""

    result: int


@dataclass(frozen=True)
class DownloadForEngage:
    """Download the mission now and hand it back as :class:`EngageMissionDownloaded` (the ACK waits for it)."""


@dataclass(frozen=True)
class EnsureGcsParams:
    """Steering: read SYSID_MYGCS and the cruise parameters if not read yet (before the first override)."""


@dataclass(frozen=True)
class Follow:
    """Follow ``plan`` from now on (a new follower, a log if none is open, output enabled, a HEARTBEAT).

    ``new``: a new engagement (False: a re-plan of the running one)."""

    plan: RoutePlan
    new: bool


@dataclass(frozen=True)
class Release:
    """Stop commanding: release the overrides (steering) or, with ``stop_output``, send a zero yaw-rate target
    (yaw-rate); drop the follower, close the log, send a HEARTBEAT."""

    stop_output: bool = True


@dataclass(frozen=True)
class PrepareFc:
    """In the background: ask for the streams, then read the FC parameters the companion uses."""


@dataclass(frozen=True)
class RequestStreams:
    """In the background: ask for the streams again (no parameters)."""


@dataclass(frozen=True)
class CheckMission:
    """In the background: download the mission and hand it back as :class:`MissionChecked`."""


@dataclass(frozen=True)
class SetCurrent:
    seq: int


@dataclass(frozen=True)
class Hold:
    """In the background: switch the FC to HOLD (a refusal comes back as :class:`HoldRefused`)."""


@dataclass(frozen=True)
class HoldHere:
    """The operator's "hold here": keep station at (lat, lon) (None: where the boat is), at ``heading_rad``
    (None: into the current), until the mission is continued or changed."""

    lat_deg: float | None
    lon_deg: float | None
    heading_rad: float | None


@dataclass(frozen=True)
class Continue:
    """The operator's "continue": end an operator's hold and fly the mission on from where it was left."""


@dataclass(frozen=True)
class Exit:
    """The worker stops."""


Action = (Say | Tell | Ack | DownloadForEngage | EnsureGcsParams | Follow | Release | PrepareFc | RequestStreams
          | CheckMission | SetCurrent | Hold | HoldHere | Continue | Exit)  # fmt: skip


def same_mission(a: Sequence[MissionItem], b: Sequence[MissionItem]) -> bool:
    """Equal missions, whatever item is current (the ``current`` flag moves as the mission is flown)."""
    return len(a) == len(b) and all(replace(x, current=0) == replace(y, current=0) for x, y in zip(a, b, strict=True))


def mode_problem(backend: Backend, heartbeat: Message) -> str | None:
    """Why the back-end cannot steer in what the FC's HEARTBEAT shows (None: it can)."""
    if not heartbeat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
        return "vehicle disarmed"
    mode = mode_name(heartbeat.custom_mode, heartbeat.type, heartbeat.autopilot)
    return None if mode == backend.fc_mode else f"mode changed to {mode}"


def _note_severity(note: str) -> int:
    return int(M.MAV_SEVERITY_WARNING if "skipped" in note else M.MAV_SEVERITY_INFO)


class Engagement:
    """The engage state of one companion on one flight controller. One thread calls it (the runtime's worker)."""

    def __init__(self, backend: Backend, timeouts: TimeoutConfig, *, fc_system_id: int, controller_name: str) -> None:
        self.backend = backend
        self.timeouts = timeouts
        self.fc_system_id = fc_system_id
        self.controller_name = controller_name
        self.state = EngageState.STANDBY  # read by other threads (the companion's HEARTBEAT): one assignment
        self._plan: RoutePlan | None = None
        self._items: tuple[MissionItem, ...] = ()
        self._target_index = 0
        self._engaging = False  # a MISSION_START waits for its download
        self._known_total: int | None = None
        self._expected_seqs: deque[int] = deque(maxlen=8)  # MISSION_SET_CURRENTs we sent: not another station's
        self._last_good = 0.0
        self._last_mission_check = 0.0
        self._mission_check_running = False
        self._warned: dict[str, float] = {}
        # the streams (re-)request after a quick FC reboot
        self._streams_pending = False
        self._streams_asked: float | None = None  # when the last request finished, or the gap's watch began
        self._gap_told = False

    @property
    def engaged(self) -> bool:
        return self.state is EngageState.ENGAGED

    @property
    def plan(self) -> RoutePlan | None:
        """The plan being followed (None in STANDBY)."""
        return self._plan

    # ------------------------------------------------------------ the one entry
    def handle(self, event: Event, now: float, seen: Observed) -> list[Action]:
        """The actions for ``event`` at wall time ``now``, in the order they are to be carried out."""
        match event:
            case Tick():
                return self._watch(now, seen)
            case Stepped():
                return self._stepped(event, now)
            case CommandArrived():
                return self._command(event, now, seen)
            case EngageMissionDownloaded():
                return self._downloaded(event, now, seen)
            case MissionCurrentChanged():
                return self._mission_current(event, now, seen)
            case MissionChecked():
                return self._mission_checked(event, now, seen)
            case ModeProblem():
                return self._disengage(event.reason, stop_output=False) if self.engaged else []
            case Warn():
                return self.warn(event.key, event.text, now)
            case StreamsRequested():
                self._streams_pending = False
                self._streams_asked = now
                return self.warn("streams", "stream request failed: " + "; ".join(event.failed), now) \
                    if event.failed else []  # fmt: skip
            case FcLinkChanged():
                return self._link_changed(event.state)
            case FcRebooted():
                actions: list[Action] = [
                    Say(f"flight controller {self.fc_system_id} rebooted: asking for its streams again")]
                if self.engaged:
                    actions += self._disengage("flight controller rebooted")
                return actions + self._prepare()
            case HoldRefused():
                return [Tell(f"mission complete, but HOLD was refused: {event.reason}", M.MAV_SEVERITY_WARNING)]
            case InternalError():
                actions = [Say(f"internal error: {event.text}")]
                return actions + self._disengage(f"internal error ({event.text})") if self.engaged else actions
            case Shutdown():
                return [*(self._disengage("companion shutting down") if self.engaged else []), Exit()]
        raise TypeError(f"not an engagement event: {event!r}")

    def warn(self, key: str, text: str, now: float, severity: int = M.MAV_SEVERITY_WARNING) -> list[Action]:
        """Say and tell ``text`` unless the same ``key`` was warned about less than WARNING_PERIOD_S ago."""
        if now - self._warned.get(key, -math.inf) < WARNING_PERIOD_S:
            return []
        self._warned[key] = now
        return [Say(text), Tell(text, severity)]

    # ------------------------------------------------------------ the flight controller's link
    def _link_changed(self, state: LinkState) -> list[Action]:
        if state is LinkState.LOST:
            actions: list[Action] = [Say("flight controller heartbeat lost")]
            return actions + self._disengage("flight controller heartbeat lost") if self.engaged else actions
        actions = [Say(f"flight controller {self.fc_system_id} {state.value}")]
        if not self.engaged:
            # tell the crew this companion is not steering: after a start (a reboot of the companion computer
            # mid-mission comes back here, never engaged) or when the FC's link comes back. No "engaged" or
            # "disengaged" in it: those words report engagements (the tests and crews look for them)
            why = "started" if state is LinkState.CONNECTED else "flight controller link back"
            text = f"{why}: standby, not steering ({self.backend.value} back-end); engage it from the shore app"
            actions += [Say(text), Tell(text, M.MAV_SEVERITY_NOTICE)]
        return actions + self._prepare()

    def _prepare(self) -> list[Action]:
        self._streams_pending = True
        return [PrepareFc()]

    # ------------------------------------------------------------ commands addressed to us
    def _command(self, cmd: CommandArrived, now: float, seen: Observed) -> list[Action]:
        if cmd.command == M.MAV_CMD_MISSION_START:
            return self._engage(cmd.param1, cmd.param2, seen)
        if cmd.command == M.MAV_CMD_DO_PAUSE_CONTINUE and cmd.param1 == 0:
            return [*(self._disengage("stopped by request") if self.engaged else []), Ack(M.MAV_RESULT_ACCEPTED)]
        if cmd.command == M.MAV_CMD_DO_PAUSE_CONTINUE and cmd.param1 == 1:
            return [Continue(), Ack(M.MAV_RESULT_ACCEPTED)] if self.engaged else self._engage(0.0, 0.0, seen)
        if cmd.command == M.MAV_CMD_NAV_LOITER_UNLIM:
            return self._hold_here(cmd)
        return [Ack(M.MAV_RESULT_UNSUPPORTED)]

    def _hold_here(self, cmd: CommandArrived) -> list[Action]:
        """NAV_LOITER_UNLIM as a command: hold at param5/6 (0, 0: here), param4 the heading (NaN or 0: into the
        current), as the mission item of that name is held (autopilot.companion.mission_plan)."""
        if not self.engaged:
            text = "hold refused: not engaged (the companion holds station only while it steers)"
            return [Ack(M.MAV_RESULT_DENIED), Tell(text, M.MAV_SEVERITY_WARNING), Say(text)]
        here = cmd.lat_deg == 0.0 and cmd.lon_deg == 0.0
        if not here:
            try:
                check_lat_lon(cmd.lat_deg, cmd.lon_deg)
            except ValueError as exc:
                text = f"hold refused: {exc}"
                return [Ack(M.MAV_RESULT_DENIED), Tell(text, M.MAV_SEVERITY_WARNING), Say(text)]
        fixed = math.isfinite(cmd.param4) and cmd.param4 != 0.0
        heading = math.radians(cmd.param4) if fixed else None
        return [HoldHere(None if here else cmd.lat_deg, None if here else cmd.lon_deg, heading),
                Ack(M.MAV_RESULT_ACCEPTED)]  # fmt: skip

    def _refused(self, refusal: Refusal) -> list[Action]:
        self._engaging = False
        return [Ack(refusal.result), Tell(refusal.text, M.MAV_SEVERITY_WARNING), Say(refusal.text)]

    def _refusal(self, fc: FcView) -> Refusal | None:
        shore = self.timeouts.shore_heartbeat_s if self.backend is Backend.STEERING else None
        return engage_refusal(self.backend, fc, position_max_age_s=self.timeouts.telemetry_stale_s,
                              shore_max_age_s=shore)  # fmt: skip

    def _engage(self, first_item: float, last_item: float, seen: Observed) -> list[Action]:
        if self.engaged:
            return [Ack(M.MAV_RESULT_ACCEPTED)]  # a repeated MISSION_START (a lost ACK) changes nothing
        if first_item != 0 or last_item != 0:
            return self._refused(Refusal(M.MAV_RESULT_DENIED, f"first/last item {first_item:g}/{last_item:g}: only "
                                         "0, 0 (the whole mission from the current item) is supported"))  # fmt: skip
        refusal = self._refusal(seen.fc)
        if refusal is not None:
            return self._refused(refusal)
        self._engaging = True
        # reading the mission takes round trips (seconds on a lossy radio): IN_PROGRESS first, so that the sender
        # waits for the final ACK instead of timing out and resending
        return [Ack(M.MAV_RESULT_IN_PROGRESS), DownloadForEngage()]

    def _downloaded(self, got: EngageMissionDownloaded, now: float, seen: Observed) -> list[Action]:
        if not self._engaging:
            return []
        if got.items is None:
            return self._refused(Refusal(M.MAV_RESULT_TEMPORARILY_REJECTED, f"mission download failed: {got.error}"))
        items = got.items
        refusal = self._refusal(replace(seen.fc, mission_items=len(items)))
        if refusal is not None:
            return self._refused(refusal)
        current = seen.mission_current[0] if seen.mission_current is not None else 1
        try:
            plan = plan_mission(items, current)
        except RoutePlanError as exc:
            return self._refused(Refusal(M.MAV_RESULT_DENIED, f"mission: {exc}"))
        self._engaging = False
        actions: list[Action] = [EnsureGcsParams()] if self.backend is Backend.STEERING else []
        actions += self._follow(plan, items, now, seen, new=True)
        first, last = plan.seq_of(0), plan.seq_of(len(plan.path) - 1)
        actions.append(Tell(f"engaged ({self.backend.value}, {self.controller_name}): items {first}..{last}, "
                            f"{len(plan.path)} waypoints"))  # fmt: skip
        actions += [Tell(note, _note_severity(note)) for note in plan.notes]
        return [*actions, Ack(M.MAV_RESULT_ACCEPTED)]

    # ------------------------------------------------------------ engaged / standby
    def _follow(self, plan: RoutePlan, items: tuple[MissionItem, ...], now: float, seen: Observed, *,
                new: bool) -> list[Action]:  # fmt: skip
        self._plan, self._items, self._target_index = plan, items, 0
        self._known_total = seen.mission_current[1] if seen.mission_current is not None else None
        self._expected_seqs.clear()
        self._expected_seqs.append(plan.seq_of(0))
        self._last_good = now
        self._last_mission_check = now
        self.state = EngageState.ENGAGED
        return [Follow(plan, new), Say(f"engaged: {len(plan.path)} waypoints from item {plan.start_seq}")]

    def _disengage(self, reason: str, *, stop_output: bool = True) -> list[Action]:
        """Back to STANDBY: stop (or, after a mode change, only release) the output, say why."""
        self.state = EngageState.STANDBY
        self._plan = None
        text = f"disengaged: {reason}"
        return [Release(stop_output), Tell(text, M.MAV_SEVERITY_WARNING), Say(text)]

    def _stepped(self, step: Stepped, now: float) -> list[Action]:
        if not self.engaged or self._plan is None:
            return []
        self._last_good = now
        self._target_index = step.target_index
        if step.finished:
            return [*self._disengage("mission complete, HOLD"), Hold()]
        if step.reached:
            seq = self._plan.seq_of(step.target_index)
            self._expected_seqs.append(seq)
            return [SetCurrent(seq)]
        return []

    # ------------------------------------------------------------ the mission while engaged
    def _mission_current(self, current: MissionCurrentChanged, now: float, seen: Observed) -> list[Action]:
        if not self.engaged or self._plan is None:
            return []
        seq, total = current.seq, current.total
        if self._known_total is not None and total != self._known_total:
            self._known_total = total
            return self._check_mission(now)
        self._known_total = total
        if seq in self._expected_seqs or seq == self._plan.seq_of(self._target_index):
            return []
        try:
            plan = plan_mission(self._items, seq)
        except RoutePlanError as exc:
            return self._disengage(f"current item set to {seq}: {exc}")
        return [Tell(f"current item set to {seq} by another station: following from there"),
                *self._follow(plan, self._items, now, seen, new=False)]  # fmt: skip

    def _check_mission(self, now: float) -> list[Action]:
        if self._mission_check_running:
            return []
        self._mission_check_running = True
        self._last_mission_check = now
        return [CheckMission()]

    def _mission_checked(self, checked: MissionChecked, now: float, seen: Observed) -> list[Action]:
        self._mission_check_running = False
        items = checked.items
        if items is None or not self.engaged or self._plan is None or same_mission(items, self._items):
            return []
        seq = seen.mission_current[0] if seen.mission_current is not None else 1
        try:
            plan = plan_mission(items, seq)
        except RoutePlanError as exc:
            return self._disengage(f"the mission changed: {exc}")
        return [Tell(f"mission changed: following it from item {plan.start_seq}"),
                *(Tell(note, _note_severity(note)) for note in plan.notes),
                *self._follow(plan, items, now, seen, new=False)]  # fmt: skip

    # ------------------------------------------------------------ timeouts
    def _watch(self, now: float, seen: Observed) -> list[Action]:
        actions = self._watch_streams(now, seen)
        if not self.engaged:
            return actions
        t = self.timeouts
        if now - self._last_good > t.telemetry_stale_s:
            return actions + self._disengage(
                f"telemetry stale: no usable position and attitude for {now - self._last_good:.1f} s")
        shore_age = seen.fc.shore_heartbeat_age_s
        if self.backend is Backend.STEERING and (shore_age is None or shore_age > t.shore_heartbeat_s):
            return actions + self._disengage("shore heartbeat lost: overrides released so that the flight "
                                             "controller's GCS failsafe sees the dead shore link")  # fmt: skip
        if now - self._last_mission_check > t.mission_check_s:
            actions += self._check_mission(now)
        return actions

    def _watch_streams(self, now: float, seen: Observed) -> list[Action]:
        """The FC beats but no position or attitude for TELEMETRY_GAP_S since the last ask: ask again."""
        age = math.inf if seen.telemetry_age_s is None else seen.telemetry_age_s
        if age < TELEMETRY_GAP_S:
            self._gap_told = False  # the streams flow: a later gap is a new episode
        if not seen.fc.heartbeat_fresh:
            self._streams_asked = None  # the link's return asks for them (FcLinkChanged)
            self._gap_told = False
            return []
        if seen.fc_heartbeat_age_s is None or seen.fc_heartbeat_age_s > FC_BEATING_S:
            return []  # silent altogether (dead, or a gap in the radio): not a matter of streams
        if self._streams_pending:
            return []
        if self._streams_asked is None:
            self._streams_asked = now  # a fresh heartbeat seen before the link's event: watch from here
        waited = min(age, now - self._streams_asked)
        if waited <= TELEMETRY_GAP_S:
            return []
        self._streams_pending = True
        actions: list[Action] = []
        if not self._gap_told:
            self._gap_told = True
            text = (f"flight controller {self.fc_system_id} heartbeat but no telemetry for {waited:.1f} s: "
                    "asking for its streams again")  # fmt: skip
            actions += [Say(text), Tell(text, M.MAV_SEVERITY_WARNING)]
        return [*actions, RequestStreams()]
