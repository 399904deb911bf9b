"""The command log: every command sent to a vehicle, who sent it, when, and the vehicle's answer (the commands
themselves: ``web.api.vehicle_commands``)."""

from __future__ import annotations

from datetime import datetime

from fastapi import APIRouter, Query
from pydantic import BaseModel

from web.command_log import recent
from web.deps import Db, Viewer

router = APIRouter(prefix="/api/commands", tags=["commands"])


class CommandLogEntryPublic(BaseModel):
    id: int
    at: datetime
    username: str
    system_id: int
    command: str
    detail: str
    ok: bool | None
    answer: str
    latency_ms: float | None


@router.get("")
def command_log(db: Db, _who: Viewer, limit: int = Query(100, ge=1, le=1000), system_id: int | None = Query(
        None, ge=1, le=255)) -> list[CommandLogEntryPublic]:  # fmt: skip
    """Newest first."""
    return [CommandLogEntryPublic.model_validate(row, from_attributes=True) for row in recent(db, limit, system_id)]
