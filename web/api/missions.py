"""Missions: list, create, read, save a new version, every earlier version, delete (marked), import and export.
The database work is ``web.mission_store``."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from fastapi import APIRouter, HTTPException, Path, Query, UploadFile
from fastapi.responses import PlainTextResponse
from pydantic import BaseModel, ConfigDict, Field

from gcs.files.model import MissionFormat
from gcs.mission_files import MAX_MISSION_FILE_BYTES
from web import mission_store, models
from web.deps import AppContext, Ctx, Db, Operator, Viewer
from web.downloads import attachment
from web.missions import MissionDocument, export_text, import_text

router = APIRouter(prefix="/api/missions", tags=["missions"])
Name = Field(min_length=1, max_length=200)
MAX_ID = 2**31 - 1  # SQLite integers are 64-bit; ids and versions never come near this
MissionId = Path(ge=1, le=MAX_ID, description="a saved mission's id")
VersionQuery = Query(None, ge=1, le=MAX_ID, description="a version of the mission (default: the latest)")


class MissionIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Name
    document: MissionDocument
    note: str = Field("", max_length=2000)


class MissionSummaryPublic(BaseModel):
    id: int
    name: str
    version: int
    waypoints: int
    updated_at: datetime
    updated_by: str


class MissionPublic(MissionSummaryPublic):
    document: MissionDocument
    note: str
    warnings: list[str] = []


class MissionVersionPublic(BaseModel):
    version: int
    name: str
    created_at: datetime
    created_by: str
    note: str
    waypoints: int


def _out(row: models.MissionVersion, warnings: list[str] | None = None) -> MissionPublic:
    doc = MissionDocument.model_validate(row.document)
    return MissionPublic(id=row.mission_id, name=row.name, version=row.version, waypoints=len(doc.waypoints),
                      updated_at=row.created_at, updated_by=row.created_by, document=doc, note=row.note,
                      warnings=warnings or [])  # fmt: skip


def check_size(ctx: AppContext, doc: MissionDocument) -> None:
    """422 when ``doc`` holds more waypoints than the settings' ``max_mission_waypoints``."""
    most = ctx.settings.max_mission_waypoints
    if len(doc.waypoints) > most:
        raise HTTPException(422, f"document.waypoints: {len(doc.waypoints)} waypoints, over the limit of {most} "
                                 "(max_mission_waypoints)")  # fmt: skip


@router.get("")
def list_missions(db: Db, _who: Viewer) -> list[MissionSummaryPublic]:
    rows = mission_store.latest_of_each(db)
    return [MissionSummaryPublic(**_out(r).model_dump(include=set(MissionSummaryPublic.model_fields))) for r in rows]


@router.post("", status_code=201)
def create_mission(body: MissionIn, ctx: Ctx, db: Db, who: Operator) -> MissionPublic:
    check_size(ctx, body.document)
    return _out(mission_store.create(db, body.name, body.document, body.note, who.username))


@router.get("/{mission_id}", responses={404: {}})
def read_mission(db: Db, _who: Viewer, mission_id: int = MissionId,
                 version: int | None = VersionQuery) -> MissionPublic:  # fmt: skip
    return _out(mission_store.get_version(db, mission_id, version))


@router.put("/{mission_id}", responses={404: {}, 409: {"description": "base_version is not the latest"}})
def save_mission(
    body: MissionIn, ctx: Ctx, db: Db, who: Operator, mission_id: int = MissionId,
    base_version: int | None = Query(None, ge=1, le=MAX_ID, description="refuse (409) unless this is the latest"),
) -> MissionPublic:
    """Save a new version (the earlier ones stay). ``base_version``: refuse if someone saved since (409)."""
    check_size(ctx, body.document)
    latest = mission_store.latest_version(db, mission_id)
    if base_version is not None and base_version != latest.version:
        raise HTTPException(409, f"base_version: mission {mission_id} is at version {latest.version} now, not "
                                 f"{base_version}: someone saved since; reload it")  # fmt: skip
    return _out(mission_store.save(db, mission_id, body.name, body.document, body.note, who.username))


@router.delete("/{mission_id}", status_code=204, responses={404: {}})
def delete_mission(db: Db, _who: Operator, mission_id: int = MissionId) -> None:
    """Hide the mission from the list (its versions stay in the database)."""
    mission_store.mark_deleted(db, mission_id)


@router.get("/{mission_id}/versions", responses={404: {}})
def list_versions(db: Db, _who: Viewer, mission_id: int = MissionId) -> list[MissionVersionPublic]:
    rows = mission_store.versions(db, mission_id)
    return [MissionVersionPublic(version=r.version, name=r.name, created_at=r.created_at, created_by=r.created_by,
                           note=r.note, waypoints=len(r.document.get("waypoints", []))) for r in rows]  # fmt: skip


@router.post("/import", status_code=201, responses={413: {}, 422: {"description": "the file's line and field"}})
def import_mission(file: UploadFile, ctx: Ctx, db: Db, who: Operator,
                   name: str | None = Query(None, min_length=1, max_length=200)) -> MissionPublic:
    """A QGC WPL 110 (.waypoints/.txt) or QGroundControl .plan file becomes a new mission; ``warnings`` name any
    item the editor does not keep."""
    data = file.file.read(MAX_MISSION_FILE_BYTES + 1)
    source = file.filename or "upload"
    if len(data) > MAX_MISSION_FILE_BYTES:
        raise HTTPException(413, f"file: {source} is over the {MAX_MISSION_FILE_BYTES // 1_000_000} MB limit")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise HTTPException(422, f"file: {source}: not UTF-8 text (byte {exc.start})") from None
    doc, warnings = import_text(text, source)
    if not doc.waypoints:
        raise HTTPException(422, f"file: {source}: no waypoint the editor can keep; {'; '.join(warnings)}")
    check_size(ctx, doc)
    title = (name or source.rsplit("/", 1)[-1].rsplit(".", 1)[0] or "imported")[:200]
    body = MissionIn(name=title, document=doc, note=f"imported from {source}")
    return _out(mission_store.create(db, body.name, body.document, body.note, who.username), warnings)


@router.get("/{mission_id}/export", response_class=PlainTextResponse, responses={404: {}, 422: {}})
def export_mission(db: Db, _who: Viewer, mission_id: int = MissionId,
                   format: Literal["waypoints", "plan"] = "waypoints",
                   version: int | None = VersionQuery) -> PlainTextResponse:  # fmt: skip
    row = mission_store.get_version(db, mission_id, version)
    fmt = MissionFormat.PLAN if format == "plan" else MissionFormat.WAYPOINTS
    text = export_text(MissionDocument.model_validate(row.document), fmt)
    suffix = "plan" if format == "plan" else "waypoints"
    return PlainTextResponse(text, headers={"Content-Disposition": attachment(row.name, suffix, "mission")})
