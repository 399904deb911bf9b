"""The emergency stop: of one vehicle, of every vehicle at once (the page's big button), and the last stop's state.

It does not use the fleet's thread pool, the database or anything else that could be busy: the endpoint pokes the
boat's stop thread (``web.stop``), which sends at once, then waits for the forced disarm's COMMAND_ACK in a thread
of its own without holding anything. The press and the wait are ``web.stop.press`` and ``web.stop.answers``, the
very code the stop process's listener (``web.stop_server``) answers with, so both answer alike.
"""

from __future__ import annotations

from fastapi import APIRouter, HTTPException
from pydantic import BaseModel, ConfigDict, Field

from web import auth
from web.api.common import SystemId
from web.api.schemas import StopAttemptPublic
from web.deps import AppContext, Ctx, StopAnyone, Viewer
from web.stop import PRESS_ID_PATTERN, STOP_ANSWER_WAIT_S, StopWorker, answers, press
from web.threads import in_own_thread

router = APIRouter(prefix="/api", tags=["vehicles"])


class StopBody(BaseModel):
    """One press of EMERGENCY STOP: the page sends the same ``press_id`` to this app and to the stop listener, and
    both get the one attempt it started (without one, every request is a press of its own)."""

    model_config = ConfigDict(extra="forbid")
    press_id: str | None = Field(None, pattern=PRESS_ID_PATTERN, description="made by the page: a random UUID")


def _workers(ctx: AppContext) -> dict[int, StopWorker]:
    return {sid: boat.stop for sid, boat in ctx.fleet.boats.items() if boat.stop is not None}


async def _stop(ctx: AppContext, who: auth.Principal, body: StopBody | None, system_id: int | None) -> list[dict]:
    attempts = press(_workers(ctx), system_id, who.username, who.role, body.press_id if body else None)
    return await in_own_thread(lambda: answers(attempts), "estop answer")


@router.post("/vehicles/{system_id}/estop", responses={404: {}},
             description=f"Forced disarm + HOLD now, by anyone signed in. Answers when the vehicle acknowledged the "
             f"disarm (or after {STOP_ANSWER_WAIT_S:g} s without); the HEARTBEAT-confirmed disarm follows in the live "
             "view and ``GET .../estop``.")  # fmt: skip
async def emergency_stop(ctx: Ctx, who: StopAnyone, body: StopBody | None = None,
                         system_id: int = SystemId) -> StopAttemptPublic:  # fmt: skip
    return StopAttemptPublic.model_validate((await _stop(ctx, who, body, system_id))[0])


@router.post("/estop")
async def emergency_stop_all(ctx: Ctx, who: StopAnyone, body: StopBody | None = None) -> list[StopAttemptPublic]:
    """EMERGENCY STOP of every vehicle at once (the page's big button), by anyone signed in."""
    return [StopAttemptPublic.model_validate(answer) for answer in await _stop(ctx, who, body, None)]


@router.get("/vehicles/{system_id}/estop", responses={404: {"description": "no vehicle, or never stopped"}})
def estop_status(ctx: Ctx, _who: Viewer, system_id: int = SystemId) -> StopAttemptPublic:
    boat = ctx.fleet.boat(system_id)
    if boat.stop.last is None:
        raise HTTPException(404, f"system_id: vehicle {system_id} has not been stopped since the app started")
    return StopAttemptPublic.model_validate(boat.stop.last.to_dict())
