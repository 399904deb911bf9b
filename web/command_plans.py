"""Vehicle commands as logged steps: what each command of ``POST /api/vehicles/{id}/commands/{command}`` sends
(``plan``), and running them (``run_logged``, blocking: the fleet's thread pool).

Every command is logged (``web.command_log.CommandRecorder``) before it is sent and completed with the answer; the
sequences (``start_auto``: AUTO, arm; ``start_mpc``: the companion back-end's mode, arm, MISSION_START to 191) are a
row per step and transactions: the first refusal ends them and what ran is undone (a boat they armed ends disarmed
in HOLD, rows "undo: ..."), the answer saying both; a companion's refusal carries its own STATUSTEXT reason. No HTTP
here: the router (``web.api.vehicle_commands``) turns ``SequenceFailed`` into its status.
"""

from __future__ import annotations

import enum
import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.commands import CommandSender
from gcs.errors import CommandDenied
from gcs.vehicle import Vehicle
from usvcore.companion_contract import BACKEND_OF_CUSTOM_MODE
from usvcore.companion_contract import COMPONENT_ID as COMPANION_COMPONENT
from usvcore.rover_modes import RoverMode, mode_from_name
from web.command_log import CommandRecorder
from web.errors import status_for
from web.fleet import BACKEND_FC_MODE, BoatEntry


class Command(enum.StrEnum):
    """The ``{command}`` of ``POST /api/vehicles/{id}/commands/{command}``."""

    arm = "arm"
    disarm = "disarm"
    start_auto = "start_auto"  # the flight controller's own follower: AUTO, then arm
    hold = "hold"
    resume = "resume"  # back to AUTO from the item the boat holds
    rtl = "rtl"
    set_mode = "set_mode"
    start_mpc = "start_mpc"  # the MPC companion: the mode its back-end needs, arm, then companion_start
    companion_start = "companion_start"  # MAV_CMD_MISSION_START to component 191 alone
    companion_stop = "companion_stop"  # MAV_CMD_DO_PAUSE_CONTINUE 0 to component 191
    companion_hold = "companion_hold"  # "hold here": MAV_CMD_NAV_LOITER_UNLIM at 0, 0 (here) to component 191
    companion_continue = "companion_continue"  # end the companion's hold: MAV_CMD_DO_PAUSE_CONTINUE 1 to 191
    fence_enable = "fence_enable"  # MAV_CMD_DO_FENCE_ENABLE 1 (FENCE_ENABLE itself unchanged)
    fence_disable = "fence_disable"  # MAV_CMD_DO_FENCE_ENABLE 0


class Note(str):
    """A step's result that is no vehicle's acknowledgement (a reading, a step not needed): logged as it is."""


@dataclass(frozen=True)
class Step:
    """One command of a sequence: ``label`` names it in the log and the answer; ``call`` sends it and waits for
    the answer (raising the vehicle's refusal), returning a ``Note``, a string shown after the ACK, or anything."""

    label: str
    call: Callable[[], Any]


@dataclass(frozen=True)
class Rollback:
    """How a one-tap start that failed part-way is undone, from the boat's state before it began: a boat this
    sequence armed ends disarmed (forced: it may be moving) in HOLD; one that was armed already goes back to the mode
    it was in (or HOLD when that is not known). ``arm_at``/``mode_at`` are the indexes of those steps."""

    vehicle: Vehicle
    was_armed: bool
    was_mode: RoverMode | None
    mode_at: int
    arm_at: int

    def steps(self, failed_at: int) -> tuple[list[Step], str]:
        """The steps that undo what ran before step ``failed_at`` (that one included when it is the arm: an arm
        whose ACK was lost may have armed), and what they achieve, for the answer."""
        v = self.vehicle
        if failed_at >= self.arm_at and not self.was_armed:
            return [Step("disarm (forced)", lambda: v.disarm(force=True)),
                    Step("mode HOLD", lambda: v.set_mode(RoverMode.HOLD))], "disarmed and set HOLD"  # fmt: skip
        if failed_at > self.mode_at:
            back = self.was_mode or RoverMode.HOLD
            return [Step(f"mode {back.name}", lambda: v.set_mode(back))], f"mode set back to {back.name}"
        return [], ""


@dataclass(frozen=True)
class Plan:
    """The steps of a command, and (for a one-tap sequence) how a failure part-way is undone."""

    steps: list[Step]
    rollback: Rollback | None = None


class SequenceFailed(Exception):
    """A step failed (and what ran before it was undone): the message says both; ``status`` is the failed step's
    HTTP status (409 for a refusal, 504 for no answer...)."""

    def __init__(self, message: str, status: int) -> None:
        super().__init__(message)
        self.status = status


def _answer(result: Any) -> str:
    if isinstance(result, Note):
        return str(result)
    return "MAV_RESULT_ACCEPTED" + (f" ({result})" if isinstance(result, str) else "")


def run_logged(recorder: CommandRecorder, who: str, boat: BoatEntry, name: str, plan: Plan) -> tuple[str, float]:
    """Run the plan's steps in order (blocking: call it in the fleet's pool), each one a row of the command log
    (command ``name``, the step in its detail) written before it is sent and completed with its answer. The first
    refusal ends the sequence: its row records the reason, the plan's rollback undoes what ran before (rows of their
    own, "undo: ..."), and SequenceFailed says both (so the HTTP answer carries them)."""
    steps = plan.steps
    answers: list[str] = []
    total_ms = 0.0
    for number, step in enumerate(steps, start=1):
        detail = step.label if len(steps) == 1 else f"step {number}/{len(steps)}: {step.label}"
        row = recorder.begin(who, boat.system_id, name, detail)
        started = time.monotonic()
        try:
            result = step.call()
        except Exception as exc:  # a refusal, or a bug: either way a sequence that armed the boat is undone
            recorder.end(row, False, str(exc) or type(exc).__name__, (time.monotonic() - started) * 1000.0)
            if plan.rollback is None:
                raise
            undone = _undo(recorder, who, boat, name, plan.rollback, number - 1)
            raise SequenceFailed(f"{exc}{'; ' + undone if undone else ''}", status_for(exc)) from exc
        latency = (time.monotonic() - started) * 1000.0
        total_ms += latency
        answer = _answer(result)
        recorder.end(row, True, answer, latency)
        answers.append(answer if len(steps) == 1 else f"{step.label}: {answer}")
    return "; ".join(answers), total_ms


def _undo(recorder: CommandRecorder, who: str, boat: BoatEntry, name: str, rollback: Rollback, failed_at: int) -> str:
    """Run the rollback's steps (each logged "undo: ..."; one failing does not stop the next) and say what they did,
    or that the boat may still be armed."""
    steps, achieved = rollback.steps(failed_at)
    failures = []
    for step in steps:
        row = recorder.begin(who, boat.system_id, name, f"undo: {step.label}")
        started = time.monotonic()
        try:
            answer = _answer(step.call())
        except Exception as exc:  # go on with the next undo step whatever this one raised
            recorder.end(row, False, str(exc) or type(exc).__name__, (time.monotonic() - started) * 1000.0)
            failures.append(f"{step.label}: {exc}")
            continue
        recorder.end(row, True, answer, (time.monotonic() - started) * 1000.0)
    if not failures:
        return achieved
    armed = boat.vehicle.state.armed
    warning = " and the boat is still ARMED" if armed else "" if armed is False else " and the boat may be ARMED"
    return f"undo failed ({'; '.join(failures)}){warning}"


#: how long a companion's refusal waits for its "companion: ..." STATUSTEXT when the ACK came without it
COMPANION_REASON_WAIT_S = 1.5


def _companion_call(boat: BoatEntry, command: int, *params: float) -> str:
    name = mavlink.enums["MAV_CMD"][command].name.removeprefix("MAV_CMD_")
    _require_companion(boat, name)
    sender = CommandSender(boat.conn, boat.system_id, COMPANION_COMPONENT)
    since = time.time()
    try:
        sender.send(command, *params)
    except CommandDenied as refusal:
        if "companion:" in str(refusal):
            raise
        # the STATUSTEXT that says why trailed the ACK past the sender's short wait: the companion's own words,
        # never a bare MAV_RESULT
        texts = boat.companion_texts_since(since, COMPANION_REASON_WAIT_S)
        if not texts:
            raise
        raise CommandDenied(name, refusal.result or "MAV_RESULT_DENIED", "; ".join(texts)) from None
    return "companion acknowledged"


def _companion_continue(boat: BoatEntry) -> str:
    """DO_PAUSE_CONTINUE 1 ends the companion's hold; to a companion standing by it would engage it, which is the
    Start MPC button's job: refused here."""
    if not _require_companion(boat, "DO_PAUSE_CONTINUE")["engaged"]:
        raise CommandDenied("DO_PAUSE_CONTINUE", "MAV_RESULT_DENIED",
                            "companion not engaged: no hold to continue from (Start MPC engages it)")  # fmt: skip
    return _companion_call(boat, mavlink.MAV_CMD_DO_PAUSE_CONTINUE, 1)


def _require_companion(boat: BoatEntry, command: str) -> dict[str, Any]:
    """The companion's view; CommandDenied ("companion absent") when its HEARTBEAT is missing or too old."""
    comp = boat.companion_view()
    if not comp["present"]:
        raise CommandDenied(command, "MAV_RESULT_DENIED", f"companion absent: no HEARTBEAT from component "
                            f"{COMPANION_COMPONENT} of vehicle {boat.system_id}")  # fmt: skip
    return comp


def _raise(error: Exception) -> None:
    raise error


def _mode_then_arm(v: Vehicle, mode: RoverMode, first: int = 0) -> tuple[list[Step], Rollback]:
    """The flight controller into ``mode`` (confirmed by its HEARTBEAT), then armed (not sent when it already is):
    the start shared by the flight controller's own AUTO and the MPC companion; ``first`` is the mode step's index
    in the whole sequence, for the rollback (from the boat's state now, before anything is sent)."""
    state = v.state

    def arm() -> Any:
        return Note("not sent: already armed") if v.state.armed else v.arm()

    try:
        was_mode: RoverMode | None = mode_from_name(state.mode) if state.mode else None
    except ValueError:
        was_mode = None
    rollback = Rollback(v, was_armed=bool(state.armed), was_mode=was_mode, mode_at=first, arm_at=first + 1)
    return [Step(f"mode {mode.name}", lambda: v.set_mode(mode)), Step("arm", arm)], rollback


def _start_mpc(boat: BoatEntry) -> Plan:
    """Start with the MPC companion in one go: its back-end (from its HEARTBEAT's custom_mode) says which mode the
    flight controller needs (``BACKEND_FC_MODE``); that mode, arm, then MISSION_START to component 191. A companion
    that is absent, or reports a back-end this app does not know, is refused before anything is sent; a step that
    fails later is undone (``Rollback``: a boat armed by it ends disarmed in HOLD)."""
    label = "companion back-end (component 191's HEARTBEAT)"
    try:
        comp = _require_companion(boat, "start_mpc")
        backend = comp["backend"]
        if backend not in BACKEND_FC_MODE:
            known = ", ".join(f"{number} {name}" for number, name in BACKEND_OF_CUSTOM_MODE.items())
            raise CommandDenied("start_mpc", "MAV_RESULT_DENIED", f"companion back-end unknown: its HEARTBEAT "
                                f"custom_mode is {boat.companion.custom_mode} (known: {known})")  # fmt: skip
    except CommandDenied as refusal:
        return Plan([Step(label, functools.partial(_raise, refusal))])  # logged as refused; nothing sent or armed
    mode = BACKEND_FC_MODE[backend]
    start, rollback = _mode_then_arm(boat.vehicle, mode, first=1)
    return Plan([
        Step(label, lambda: Note(f"{backend}, needs {mode.name}")),
        *start,
        Step("MISSION_START to component 191", lambda: _companion_call(boat, mavlink.MAV_CMD_MISSION_START, 0, 0)),
    ], rollback)  # fmt: skip


def _resume(boat: BoatEntry) -> Plan:
    """Continue the mission from the item the boat holds (after a failsafe HOLD, a Hold): the item its
    MISSION_CURRENT reports now, made current again (DO_SET_MISSION_CURRENT, confirmed by MISSION_CURRENT: ArduPilot
    keeps it across HOLD, so this makes sure rather than moves it), then AUTO, which flies on from the current
    item. With no item yet (0 is home) only AUTO."""
    v = boat.vehicle
    item = v.state.mission_seq
    steps = [Step("AUTO", lambda: v.set_mode(RoverMode.AUTO))]
    if item is not None and item > 0:
        steps.insert(0, Step(f"current item {item} (where the boat holds)", lambda: v.set_current(item)))
    return Plan(steps)


def plan(boat: BoatEntry, command: Command, mode_name: str | None) -> Plan:
    """The steps of ``command`` (``mode_name``: set_mode's mode); a ValueError or CommandDenied when it is refused
    before anything is sent (no mode name, an unknown one)."""
    v = boat.vehicle
    if command is Command.set_mode:
        if not mode_name:
            raise ValueError("mode: set_mode needs a mode name, e.g. {\"mode\": \"MANUAL\"}")
        mode = mode_from_name(mode_name)  # ValueError listing the names
        return Plan([Step(mode.name, lambda: v.set_mode(mode))])
    if command is Command.start_auto:
        return Plan(*_mode_then_arm(v, RoverMode.AUTO))
    if command is Command.start_mpc:
        return _start_mpc(boat)
    if command is Command.resume:
        return _resume(boat)
    plans: dict[Command, tuple[str, Callable[[], Any]]] = {
        Command.arm: ("", v.arm),
        Command.disarm: ("", v.disarm),
        Command.hold: ("HOLD", lambda: v.set_mode(RoverMode.HOLD)),
        Command.rtl: ("RTL", v.rtl),
        Command.fence_enable: ("DO_FENCE_ENABLE 1", lambda: v.fence_enable(True)),
        Command.fence_disable: ("DO_FENCE_ENABLE 0", lambda: v.fence_enable(False)),
        Command.companion_start: ("MISSION_START to component 191",
                                  lambda: _companion_call(boat, mavlink.MAV_CMD_MISSION_START, 0, 0)),
        Command.companion_stop: ("DO_PAUSE_CONTINUE 0 to component 191",
                                 lambda: _companion_call(boat, mavlink.MAV_CMD_DO_PAUSE_CONTINUE, 0)),
        # the companion's station keeping (autopilot.station): the loiter it holds in a mission, sent as a command;
        # param4 NaN: heading into the current, param5/6 0, 0: where the boat is
        Command.companion_hold: ("NAV_LOITER_UNLIM here to component 191",
                                 lambda: _companion_call(boat, mavlink.MAV_CMD_NAV_LOITER_UNLIM, 0, 0, 0, math.nan,
                                                         0, 0, 0)),
        Command.companion_continue: ("DO_PAUSE_CONTINUE 1 to component 191", lambda: _companion_continue(boat)),
    }  # fmt: skip
    return Plan([Step(*plans[command])])
