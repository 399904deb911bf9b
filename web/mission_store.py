"""Saved missions in the database: every save a new ``MissionVersion`` (the document as JSON), never an edit in
place; a deleted mission only marked so. The routers (``web.api.missions``, ``web.api.uploads``,
``web.api.vehicle_mission``) call these; a mission or version that does not exist is MissionNotFound (404)."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from web import models
from web.auth import now_utc
from web.missions import MissionDocument


class MissionNotFound(LookupError):
    """No such mission (or deleted), or no such version of it; the message names which."""


def latest_version(db: Session, mission_id: int) -> models.MissionVersion:
    mission = db.get(models.Mission, mission_id)
    if mission is None or mission.deleted:
        raise MissionNotFound(f"mission_id: no mission {mission_id}")
    row = db.scalar(select(models.MissionVersion).where(models.MissionVersion.mission_id == mission_id)
                    .order_by(models.MissionVersion.version.desc()).limit(1))  # fmt: skip
    assert row is not None  # a mission is made with its first version
    return row


def get_version(db: Session, mission_id: int, version: int | None) -> models.MissionVersion:
    """Version ``version`` of the mission (the latest when None)."""
    latest = latest_version(db, mission_id)
    if version is None or version == latest.version:
        return latest
    row = db.scalar(select(models.MissionVersion).where(models.MissionVersion.mission_id == mission_id,
                                                        models.MissionVersion.version == version))  # fmt: skip
    if row is None:
        raise MissionNotFound(f"version: mission {mission_id} has no version {version} (latest {latest.version})")
    return row


def add_version(db: Session, mission_id: int, version: int, name: str, document: MissionDocument, note: str,
                who: str) -> models.MissionVersion:  # fmt: skip
    row = models.MissionVersion(mission_id=mission_id, version=version, name=name,
                                document=document.model_dump(mode="json"), created_at=now_utc(),
                                created_by=who, note=note)  # fmt: skip
    db.add(row)
    db.flush()
    return row


def create(db: Session, name: str, document: MissionDocument, note: str, who: str) -> models.MissionVersion:
    """A new mission with its first version."""
    mission = models.Mission(name=name, created_at=now_utc(), deleted=False)
    db.add(mission)
    db.flush()
    return add_version(db, mission.id, 1, name, document, note, who)


def save(db: Session, mission_id: int, name: str, document: MissionDocument, note: str,
         who: str) -> models.MissionVersion:  # fmt: skip
    """A new version after the latest (the mission takes its name)."""
    latest = latest_version(db, mission_id)
    mission = db.get(models.Mission, mission_id)
    assert mission is not None
    mission.name = name
    return add_version(db, mission_id, latest.version + 1, name, document, note, who)


def mark_deleted(db: Session, mission_id: int) -> None:
    latest_version(db, mission_id)
    mission = db.get(models.Mission, mission_id)
    assert mission is not None
    mission.deleted = True


def latest_of_each(db: Session) -> Sequence[models.MissionVersion]:
    """The latest version of every mission not deleted, by mission id."""
    newest = (select(models.MissionVersion.mission_id, func.max(models.MissionVersion.version).label("v"))
              .group_by(models.MissionVersion.mission_id).subquery())  # fmt: skip
    return db.scalars(
        select(models.MissionVersion)
        .join(newest, (models.MissionVersion.mission_id == newest.c.mission_id)
              & (models.MissionVersion.version == newest.c.v))
        .join(models.Mission, models.Mission.id == models.MissionVersion.mission_id)
        .where(models.Mission.deleted.is_(False)).order_by(models.MissionVersion.mission_id)
    ).all()  # fmt: skip


def versions(db: Session, mission_id: int) -> Sequence[models.MissionVersion]:
    """Every version of the mission, oldest first."""
    latest_version(db, mission_id)
    return db.scalars(select(models.MissionVersion).where(models.MissionVersion.mission_id == mission_id)
                      .order_by(models.MissionVersion.version)).all()  # fmt: skip
