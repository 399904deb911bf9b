"""Vehicles: list and state, mission upload (a job with progress) / download / compare, commands, emergency stop.

Every command is logged (``web.command_log.CommandRecorder``) before it is sent and completed with the answer; the
sequences (``start_auto``: AUTO, arm; ``start_mpc``: the companion back-end's mode, arm, MISSION_START to 191) are a
row per step and transactions: the first refusal ends them and what ran is undone (a boat they armed ends disarmed
in HOLD, rows "undo: ..."), the answer saying both; a companion's refusal carries its own STATUSTEXT reason.
Blocking calls run in the fleet's own thread pool (``asyncio.wrap_future``), never on the event loop. The emergency
stop does not use that pool, the database or anything else that could be busy: the endpoint pokes the boat's stop
thread (``web.stop``), which sends at once, then waits for the forced disarm's COMMAND_ACK without holding anything.
"""

from __future__ import annotations

import asyncio
import enum
import functools
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from fastapi import APIRouter, HTTPException, Path, Query
from pydantic import BaseModel, ConfigDict, Field
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.commands import CommandSender
from gcs.errors import CommandDenied
from gcs.mission_compare import compare_missions
from gcs.modes import RoverMode, mode_from_name
from gcs.plan_transfer import read_fence_and_rally
from gcs.vehicle import Vehicle
from usvcore.fence import Fence, FenceError
from usvcore.mission import MissionItem
from web import auth, mission_checks
from web.api.missions import MAX_ID, VersionQuery, get_version
from web.command_log import CommandRecorder
from web.deps import AppContext, Ctx, Db, Operator, StopAnyone, Viewer
from web.errors import status_for
from web.fleet import BACKEND_FC_MODE, COMPANION_BACKENDS, COMPANION_COMPONENT, BoatEntry, UploadJob
from web.missions import MissionDocument, Position, fence_doc, from_items, to_fence, to_items, to_rally
from web.stop import PRESS_ID_PATTERN
from web.threads import in_own_thread

router = APIRouter(prefix="/api", tags=["vehicles"])
SystemId = Path(ge=1, le=255, description="the vehicle's MAVLink system id")
#: how long the stop endpoint waits for the forced disarm's ACK before answering "sent, not yet acknowledged"
STOP_ANSWER_WAIT_S = 3.5


class Command(enum.StrEnum):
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


class CommandBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    mode: str | None = Field(None, max_length=20, description="for set_mode: a Rover mode name, e.g. MANUAL")


class CommandAnswer(BaseModel):
    command: str
    ok: bool
    answer: str
    latency_ms: float | None


class UploadRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    mission_id: int = Field(ge=1, le=MAX_ID)
    version: int | None = Field(None, ge=1, le=MAX_ID)


def _item_dict(item: MissionItem) -> dict[str, Any]:
    from dataclasses import asdict

    return {k: (None if isinstance(v, float) and v != v else v) for k, v in asdict(item).items()}


@router.get("/vehicles")
def list_vehicles(ctx: Ctx, _who: Viewer) -> list[dict[str, Any]]:
    return [boat.view(ctx.settings.stale_after_s) for _sid, boat in sorted(ctx.fleet.boats.items())]


@router.get("/vehicles/{system_id}", responses={404: {}})
def vehicle_state(ctx: Ctx, _who: Viewer, system_id: int = SystemId) -> dict[str, Any]:
    return ctx.fleet.boat(system_id).view(ctx.settings.stale_after_s)


async def _blocking(ctx: AppContext, call: Callable[[], Any]) -> Any:
    return await asyncio.wrap_future(ctx.fleet.pool.submit(call))


def _recorder(ctx: AppContext) -> CommandRecorder:
    return ctx.recorder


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


def _run_logged(recorder: CommandRecorder, who: str, boat: BoatEntry, name: str, plan: Plan) -> CommandAnswer:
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
    return CommandAnswer(command=name, ok=True, answer="; ".join(answers), latency_ms=total_ms)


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
            known = ", ".join(f"{number} {name}" for number, name in COMPANION_BACKENDS.items())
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


def _plan(boat: BoatEntry, command: Command, body: CommandBody | None) -> Plan:
    v = boat.vehicle
    if command is Command.set_mode:
        if body is None or not body.mode:
            raise ValueError("mode: set_mode needs a mode name, e.g. {\"mode\": \"MANUAL\"}")
        mode = mode_from_name(body.mode)  # ValueError listing the names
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
        Command.companion_start: ("MISSION_START to component 191",
                                  lambda: _companion_call(boat, mavlink.MAV_CMD_MISSION_START, 0, 0)),
        Command.companion_stop: ("DO_PAUSE_CONTINUE 0 to component 191",
                                 lambda: _companion_call(boat, mavlink.MAV_CMD_DO_PAUSE_CONTINUE, 0)),
    }  # fmt: skip
    return Plan([Step(*plans[command])])


@router.post("/vehicles/{system_id}/commands/{command}",
             responses={404: {}, 409: {"description": "refused by the vehicle (reason)"}, 504: {}})  # fmt: skip
async def send_command(ctx: Ctx, who: Operator, command: Command, body: CommandBody | None = None,
                       system_id: int = SystemId) -> CommandAnswer:  # fmt: skip
    boat = ctx.fleet.boat(system_id)
    plan = _plan(boat, command, body)  # a refusal before anything is sent (bad mode name, companion absent) raises
    recorder = _recorder(ctx)
    try:
        return await _blocking(ctx, lambda: _run_logged(recorder, who.username, boat, command.value, plan))
    except SequenceFailed as failed:
        raise HTTPException(failed.status, str(failed)) from None


@router.post("/vehicles/{system_id}/upload", status_code=202,
             responses={404: {}, 409: {"description": "busy, or no position"},
                        422: {"description": "a sanity check over its limit"}})  # fmt: skip
def start_upload(body: UploadRequest, ctx: Ctx, db: Db, who: Operator, system_id: int = SystemId) -> dict[str, Any]:
    """Upload a saved mission version (latest if none given) in the background; watch ``GET .../upload``."""
    boat = ctx.fleet.boat(system_id)
    row = get_version(db, body.mission_id, body.version)
    doc = MissionDocument.model_validate(row.document)
    items = to_items(doc)  # ValueError (no waypoint) -> 422
    recorder = _recorder(ctx)
    detail = f"mission {row.mission_id} v{row.version} ({row.name}), {len(items)} items"
    figures = _checked(ctx, boat, items, to_fence(doc), lambda problem: recorder.record(
        who.username, system_id, "upload", detail, False, f"refused before sending: {problem}"))  # fmt: skip
    log_row = recorder.begin(who.username, system_id, "upload", detail)

    def ended(job: UploadJob) -> None:
        answer = (f"verified, {job.total} items in {job.report.elapsed_s:.1f} s" if job.report is not None
                  else job.error or "failed")  # fmt: skip
        recorder.end(log_row, job.state == "done", answer)

    try:
        job = ctx.fleet.start_upload(boat, items, row.mission_id, row.version, who.username, ended,
                                     fence=to_fence(doc), rally=to_rally(doc))  # fmt: skip
    except Exception as exc:
        recorder.end(log_row, False, str(exc))
        raise
    return {**job.to_dict(), "checks": figures.to_dict()}


def _checked(ctx: AppContext, boat: BoatEntry, items: list[MissionItem], fence: Fence,
             refused: Callable[[str], None]) -> mission_checks.Figures:  # fmt: skip
    """The sanity checks (``web.mission_checks``) against the settings' limits and the mission's own ``fence``: 422
    naming every value over its limit and the first waypoint leaving the fence (logged by ``refused``), and 409 when
    the boat has sent no position to measure from; nothing is sent."""
    s = ctx.settings
    limits = mission_checks.Limits(s.max_distance_from_vehicle_m, s.max_leg_m, s.max_total_length_m,
                                   s.min_speed_m_s, s.max_speed_m_s)  # fmt: skip
    state = boat.vehicle.state
    if state.lat_deg is None or state.lon_deg is None:
        problem = f"vehicle {boat.system_id} has sent no position yet: its distance to the mission cannot be checked"
        refused(problem)
        raise HTTPException(409, f"system_id: {problem}; nothing was sent")
    figures = mission_checks.measure(items, (state.lat_deg, state.lon_deg))
    found = mission_checks.problems(figures, limits)
    outside = mission_checks.fence_problem(items, fence, s.fence_margin_m)
    if outside is not None:
        found.append(outside)
    if found:
        refused("; ".join(found))
        raise HTTPException(422, f"mission: {'; '.join(found)}; nothing was sent, the boat keeps its mission")
    return figures


@router.get("/vehicles/{system_id}/upload", responses={404: {"description": "no vehicle, or no upload yet"}})
def upload_status(ctx: Ctx, _who: Viewer, system_id: int = SystemId) -> dict[str, Any]:
    boat = ctx.fleet.boat(system_id)
    if boat.upload is None:
        raise HTTPException(404, f"system_id: no upload to vehicle {system_id} since the app started")
    return boat.upload.to_dict()


@router.get("/vehicles/{system_id}/mission", responses={404: {}, 409: {}, 502: {}})
async def download_mission(ctx: Ctx, _who: Viewer, system_id: int = SystemId) -> dict[str, Any]:
    """What the vehicle holds (item 0 is its home), read from it now, as items and as an editor document (kept as
    the held copy too, ``GET .../mission/held``)."""
    boat = ctx.fleet.boat(system_id)
    _refuse_if_busy(boat)
    items = await _blocking(ctx, lambda: boat.read_mission("download"))
    doc, warnings = from_items(items, has_home=bool(items))
    try:  # its geofence and rally points too, into the document (the held copy keeps the mission only)
        fence, rally = await _blocking(ctx, lambda: read_fence_and_rally(boat.vehicle.missions))
        doc = doc.model_copy(update={"fence": fence_doc(fence), "rally": [Position(lat=r.lat_deg, lon=r.lon_deg)
                                                                             for r in rally]})  # fmt: skip
    except FenceError as exc:
        warnings.append(f"the boat's geofence or rally points cannot be shown: {exc}")
    return {"items": [_item_dict(i) for i in items], "document": doc.model_dump(), "warnings": warnings}


@router.get("/vehicles/{system_id}/mission/held", responses={404: {}})
def held_mission(ctx: Ctx, _who: Viewer, system_id: int = SystemId) -> dict[str, Any]:
    """The mission the boat holds as last read from it (on connect, after every verified upload, on a download),
    without asking the boat: its items, as an editor document, when it was read (``read_at``, wall time) and why,
    and ``error`` if the latest read failed. ``items`` is None when it could never be read."""
    boat = ctx.fleet.boat(system_id)
    held = boat.held
    out: dict[str, Any] = {**held.summary(), "items": None, "document": None, "warnings": [], "checks": None}
    if held.items is not None:
        doc, warnings = from_items(held.items, has_home=bool(held.items))
        state = boat.vehicle.state
        position = None if state.lat_deg is None or state.lon_deg is None else (state.lat_deg, state.lon_deg)
        out.update(items=[_item_dict(i) for i in held.items], document=doc.model_dump(), warnings=warnings,
                   checks=mission_checks.measure(held.items, position).to_dict() if len(held.items) > 1 else None)
    return out


@router.get("/vehicles/{system_id}/mission/compare", responses={404: {}, 409: {}, 502: {}})
async def compare_mission(ctx: Ctx, db: Db, _who: Viewer, mission_id: int = Query(ge=1, le=MAX_ID),
                          version: int | None = VersionQuery,
                          system_id: int = SystemId) -> dict[str, Any]:  # fmt: skip
    """Does the vehicle hold this saved mission version? (allowing for what the wire does to it)"""
    boat = ctx.fleet.boat(system_id)
    row = get_version(db, mission_id, version)
    sent = to_items(MissionDocument.model_validate(row.document))
    _refuse_if_busy(boat)
    held = await _blocking(ctx, boat.vehicle.missions.download)
    mismatches = compare_missions(sent, held)
    return {"match": not mismatches, "mission_id": mission_id, "version": row.version, "vehicle_items": len(held),
            "mission_items": len(sent), "differences": [str(m) for m in mismatches[:20]]}  # fmt: skip


def _refuse_if_busy(boat: BoatEntry) -> None:
    if boat.vehicle.missions.busy:
        from web.fleet import Busy

        raise Busy(f"vehicle {boat.system_id}: a mission transfer is running; try again when it ends")


class StopBody(BaseModel):
    """One press of EMERGENCY STOP: the page sends the same ``press_id`` to this app and to the stop listener, and
    both get the one attempt it started (without one, every request is a press of its own)."""

    model_config = ConfigDict(extra="forbid")
    press_id: str | None = Field(None, pattern=PRESS_ID_PATTERN, description="made by the page: a random UUID")


async def _stop_one(boat: BoatEntry, who: auth.Principal, press_id: str | None) -> dict[str, Any]:
    attempt = boat.stop.trigger(who.username, press_id, who.role)  # sent from the boat's stop thread now
    await in_own_thread(lambda: attempt.acked_event.wait(STOP_ANSWER_WAIT_S), "estop answer")
    return attempt.to_dict()


@router.post("/vehicles/{system_id}/estop", responses={404: {}})
async def emergency_stop(ctx: Ctx, who: StopAnyone, body: StopBody | None = None,
                         system_id: int = SystemId) -> dict[str, Any]:  # fmt: skip
    """Forced disarm + HOLD now, by anyone signed in. Answers when the vehicle acknowledged the disarm (or after
    3.5 s without); the HEARTBEAT-confirmed disarm follows in the live view and ``GET .../estop``."""
    return await _stop_one(ctx.fleet.boat(system_id), who, body.press_id if body else None)


@router.post("/estop")
async def emergency_stop_all(ctx: Ctx, who: StopAnyone, body: StopBody | None = None) -> list[dict[str, Any]]:
    """EMERGENCY STOP of every vehicle at once (the page's big button), by anyone signed in."""
    boats = [boat for _sid, boat in sorted(ctx.fleet.boats.items())]
    press_id = body.press_id if body else None
    return list(await asyncio.gather(*(_stop_one(boat, who, press_id) for boat in boats)))


@router.get("/vehicles/{system_id}/estop", responses={404: {"description": "no vehicle, or never stopped"}})
def estop_status(ctx: Ctx, _who: Viewer, system_id: int = SystemId) -> dict[str, Any]:
    boat = ctx.fleet.boat(system_id)
    if boat.stop.last is None:
        raise HTTPException(404, f"system_id: vehicle {system_id} has not been stopped since the app started")
    return boat.stop.last.to_dict()
