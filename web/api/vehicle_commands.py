"""A vehicle's commands: ``POST /api/vehicles/{id}/commands/{command}`` runs one (or a one-tap sequence) as logged
steps (``web.command_plans``) in the fleet's own thread pool and answers with each step's answer; a refusal is 409
with the vehicle's (or the companion's) reason, no answer 504. The command log itself is ``web.api.commands``."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException
from pydantic import BaseModel, ConfigDict, Field

from web.api.common import SystemId, in_fleet_pool
from web.api.schemas import CommandAnswerPublic
from web.command_plans import Command, SequenceFailed, plan, run_logged
from web.deps import Ctx, Operator

router = APIRouter(prefix="/api", tags=["vehicles"])


class CommandBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    mode: str | None = Field(None, max_length=20, description="for set_mode: a Rover mode name, e.g. MANUAL")


@router.post("/vehicles/{system_id}/commands/{command}",
             responses={404: {}, 409: {"description": "refused by the vehicle (reason)"}, 504: {}})  # fmt: skip
async def send_command(ctx: Ctx, who: Operator, command: Command, body: CommandBody | None = None,
                       system_id: int = SystemId) -> CommandAnswerPublic:  # fmt: skip
    boat = ctx.fleet.boat(system_id)
    # a refusal before anything is sent (bad mode name, companion absent) raises here
    steps = plan(boat, command, body.mode if body is not None else None)
    recorder = ctx.recorder
    try:
        answer, latency_ms = await in_fleet_pool(ctx, lambda: run_logged(recorder, who.username, boat,
                                                                         command.value, steps))  # fmt: skip
    except SequenceFailed as failed:
        raise HTTPException(failed.status, str(failed)) from None
    return CommandAnswerPublic(command=command.value, ok=True, answer=answer, latency_ms=latency_ms)
