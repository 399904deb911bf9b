"""The mission a vehicle holds: read from it now (download), its held copy (as last read, without asking the boat),
and whether it matches a saved mission version (compare). Both documents carry the boat's own geofence and rally
points (read with the mission: on connect, after an upload, on a download)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Query

from gcs.mission_compare import compare_missions
from usvcore.mission import MissionItem
from web import mission_checks, mission_store
from web.api.common import SystemId, in_fleet_pool, item_dict, refuse_if_busy
from web.api.missions import MAX_ID, VersionQuery
from web.api.schemas import (
    ChecksPublic,
    HeldMissionPublic,
    MissionComparePublic,
    MissionItemPublic,
    VehicleMissionPublic,
)
from web.deps import Ctx, Db, Viewer
from web.fleet import HeldMission
from web.missions import MissionDocument, Position, fence_doc, from_items, to_items

router = APIRouter(prefix="/api", tags=["vehicles"])


@router.get("/vehicles/{system_id}/mission", responses={404: {}, 409: {}, 502: {}})
async def download_mission(ctx: Ctx, _who: Viewer, system_id: int = SystemId) -> VehicleMissionPublic:
    """What the vehicle holds (item 0 is its home), read from it now, as items and as an editor document (kept as
    the held copy too, ``GET .../mission/held``)."""
    boat = ctx.fleet.boat(system_id)
    refuse_if_busy(boat)
    items = await in_fleet_pool(ctx, lambda: boat.read_mission("download"))  # its fence and rally points too
    doc, warnings = held_document(items, boat.held)
    return VehicleMissionPublic(items=[MissionItemPublic.model_validate(item_dict(i)) for i in items], document=doc,
                                warnings=warnings)  # fmt: skip


def held_document(items: list[MissionItem] | tuple[MissionItem, ...],
                  held: HeldMission) -> tuple[MissionDocument, list[str]]:
    """``items`` as an editor document with the boat's geofence and rally points as last read (``held``), and the
    warnings: items not kept, fence and rally points that could not be read. The document is built as it is (a
    model already: not checked again, a boat's odd fence is shown, not refused)."""
    doc, warnings = from_items(items, has_home=bool(items))
    if held.fence_error:
        warnings.append(f"the boat's geofence and rally points could not be read: {held.fence_error}")
    update: dict[str, Any] = {}
    if held.fence is not None:
        update["fence"] = fence_doc(held.fence)
    if held.rally is not None:
        update["rally"] = [Position(lat=r.lat_deg, lon=r.lon_deg) for r in held.rally]
    return doc.model_copy(update=update), warnings


@router.get("/vehicles/{system_id}/mission/held", responses={404: {}})
def held_mission(ctx: Ctx, _who: Viewer, system_id: int = SystemId) -> HeldMissionPublic:
    """The mission the boat holds as last read from it (on connect, after every verified upload, on a download),
    without asking the boat: its items, as an editor document, when it was read (``read_at``, wall time) and why,
    and ``error`` if the latest read failed. ``items`` is None when it could never be read."""
    boat = ctx.fleet.boat(system_id)
    held = boat.held
    out = HeldMissionPublic.model_validate({**held.summary(), "items": None, "document": None, "warnings": [],
                                            "checks": None})  # fmt: skip
    if held.items is None:
        return out
    doc, warnings = held_document(held.items, held)
    state = boat.vehicle.state
    position = None if state.lat_deg is None or state.lon_deg is None else (state.lat_deg, state.lon_deg)
    checks = mission_checks.measure(held.items, position).to_dict() if len(held.items) > 1 else None
    return out.model_copy(update={
        "items": [MissionItemPublic.model_validate(item_dict(i)) for i in held.items], "document": doc,
        "warnings": warnings, "checks": None if checks is None else ChecksPublic.model_validate(checks)})  # fmt: skip


@router.get("/vehicles/{system_id}/mission/compare", responses={404: {}, 409: {}, 502: {}})
async def compare_mission(ctx: Ctx, db: Db, _who: Viewer, mission_id: int = Query(ge=1, le=MAX_ID),
                          version: int | None = VersionQuery,
                          system_id: int = SystemId) -> MissionComparePublic:  # fmt: skip
    """Does the vehicle hold this saved mission version? (allowing for what the wire does to it)"""
    boat = ctx.fleet.boat(system_id)
    row = mission_store.get_version(db, mission_id, version)
    sent = to_items(MissionDocument.model_validate(row.document))
    refuse_if_busy(boat)
    held = await in_fleet_pool(ctx, boat.vehicle.missions.download)
    mismatches = compare_missions(sent, held)
    return MissionComparePublic(match=not mismatches, mission_id=mission_id, version=row.version,
                                vehicle_items=len(held), mission_items=len(sent),
                                differences=[str(m) for m in mismatches[:20]])  # fmt: skip
