"""Vehicles: every boat heard, and one boat's state (what the page shows, ``web.fleet.BoatEntry.view``).

The other resources of a vehicle have routers of their own: its mission upload (``web.api.uploads``), the mission it
holds (``web.api.vehicle_mission``), its commands (``web.api.vehicle_commands``) and the emergency stop
(``web.api.stops``).
"""

from __future__ import annotations

from fastapi import APIRouter

from web.api.common import SystemId
from web.api.schemas import VehiclePublic
from web.deps import Ctx, Viewer

router = APIRouter(prefix="/api", tags=["vehicles"])


@router.get("/vehicles")
def list_vehicles(ctx: Ctx, _who: Viewer) -> list[VehiclePublic]:
    views = [boat.view(ctx.settings.stale_after_s) for _sid, boat in sorted(ctx.fleet.boats.items())]
    return [VehiclePublic.model_validate(view) for view in views]


@router.get("/vehicles/{system_id}", responses={404: {}})
def vehicle_state(ctx: Ctx, _who: Viewer, system_id: int = SystemId) -> VehiclePublic:
    return VehiclePublic.model_validate(ctx.fleet.boat(system_id).view(ctx.settings.stale_after_s))
