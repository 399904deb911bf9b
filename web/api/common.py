"""What the vehicle routers share: the ``system_id`` path parameter, running a blocking call in the fleet's own
thread pool (``asyncio.wrap_future``, never on the event loop), a mission item as JSON, the busy check."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

from fastapi import Path

from usvcore.mission import MissionItem
from web.deps import AppContext
from web.fleet import BoatEntry, Busy

SystemId = Path(ge=1, le=255, description="the vehicle's MAVLink system id")


async def in_fleet_pool(ctx: AppContext, call: Callable[[], Any]) -> Any:
    return await asyncio.wrap_future(ctx.fleet.pool.submit(call))


def item_dict(item: MissionItem) -> dict[str, Any]:
    """A mission item as JSON: a NaN param (ArduPilot's "unused") as None."""
    return {k: (None if isinstance(v, float) and v != v else v) for k, v in asdict(item).items()}


def refuse_if_busy(boat: BoatEntry) -> None:
    if boat.vehicle.missions.busy:
        raise Busy(f"vehicle {boat.system_id}: a mission transfer is running; try again when it ends")
