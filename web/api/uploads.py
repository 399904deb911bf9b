"""A vehicle's mission upload: start one (a saved mission version, checked first, sent in the background as a job
with progress) and watch it. Every upload is a row of the command log, refused ones included."""

from __future__ import annotations

from collections.abc import Callable

from fastapi import APIRouter, HTTPException
from pydantic import BaseModel, ConfigDict, Field

from usvcore.fence import Fence
from usvcore.mission import MissionItem
from web import mission_checks, mission_store
from web.api.common import SystemId
from web.api.missions import MAX_ID
from web.api.schemas import UploadJobPublic, UploadStartedPublic
from web.deps import AppContext, Ctx, Db, Operator, Viewer
from web.fleet import BoatEntry, UploadJob
from web.missions import MissionDocument, to_fence, to_items, to_rally

router = APIRouter(prefix="/api", tags=["vehicles"])


class UploadRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    mission_id: int = Field(ge=1, le=MAX_ID)
    version: int | None = Field(None, ge=1, le=MAX_ID)


@router.post("/vehicles/{system_id}/upload", status_code=202,
             responses={404: {}, 409: {"description": "busy, or no position"},
                        422: {"description": "a sanity check over its limit"}})  # fmt: skip
def start_upload(body: UploadRequest, ctx: Ctx, db: Db, who: Operator,
                 system_id: int = SystemId) -> UploadStartedPublic:  # fmt: skip
    """Upload a saved mission version (latest if none given) in the background; watch ``GET .../upload``."""
    boat = ctx.fleet.boat(system_id)
    row = mission_store.get_version(db, body.mission_id, body.version)
    doc = MissionDocument.model_validate(row.document)
    items = to_items(doc)  # ValueError (no waypoint) -> 422
    recorder = ctx.recorder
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
    return UploadStartedPublic.model_validate({**job.to_dict(), "checks": figures.to_dict()})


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
def upload_status(ctx: Ctx, _who: Viewer, system_id: int = SystemId) -> UploadJobPublic:
    boat = ctx.fleet.boat(system_id)
    if boat.upload is None:
        raise HTTPException(404, f"system_id: no upload to vehicle {system_id} since the app started")
    return UploadJobPublic.model_validate(boat.upload.to_dict())
