"""Telemetry logs: list the .tlog files the app recorded (``web.tlog_recorder``), download one, export its track,
replay it through the live view (``web.tlog_replay``).

A log id is checked against the recorder's strict pattern where it enters (422 otherwise) and then looked up among
the files listed (404 if none has it): no id can name a path. The file being written is served up to its last
flush (whole records), so a download is always a readable .tlog. ``mission`` is the last mission verified on the
boat while the log ran, from the command log, when there was one.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path as FilePath
from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Path, Request
from fastapi.responses import Response, StreamingResponse
from pydantic import BaseModel
from sqlalchemy import select

from web import models
from web.deps import Ctx, Db, Viewer
from web.tlog_export import to_csv, to_gpx, track
from web.tlog_recorder import LOG_ID, LogFile, TlogRecorder
from web.tlog_replay import REPLAY_COLUMNS, replay

router = APIRouter(prefix="/api/logs", tags=["logs"])
LogId = Path(pattern=f"^(?:{LOG_ID.pattern})$", max_length=40,
             description="a log's id, as listed: <session>-sys<NNN>-<part>, e.g. 20260115T093000Z-3fa9c1-sys001-000")
NOT_FOUND: dict[int | str, dict[str, Any]] = {
    404: {"description": "no log with that id (removed by the retention limit, or never recorded)"}}
#: the command log's detail of an upload (web.api.uploads.start_upload): "mission 3 v2 (name), 6 items"
_UPLOAD_DETAIL = re.compile(r"mission (?P<id>\d+) v(?P<version>\d+) \((?P<name>.*)\), \d+ items")
_CHUNK = 256 * 1024


class LogMissionPublic(BaseModel):
    id: int
    version: int
    name: str
    uploaded_at: datetime


class LogPublic(BaseModel):
    id: str
    system_id: int
    session: str
    part: int
    start: datetime | None  # first message (None: nothing written yet)
    end: datetime  # last flushed write
    size: int
    recording: bool
    mission: LogMissionPublic | None


class ReplayMessagePublic(BaseModel):
    t: float  # reception time, s since the epoch
    severity: str
    text: str
    component: int


class ReplayGridStatePublic(BaseModel):
    t: float  # from this row's time on
    mode: str | None
    armed: bool | None
    gps_fix: str | None
    companion_present: bool
    companion_engaged: bool
    companion_backend: str | None


class LogReplayPublic(BaseModel):
    id: str
    system_id: int
    columns: tuple[str, ...]  # of each row: web.live.PLOT_COLUMNS (as the live view's history), speed, heading,
    # battery voltage, satellites
    interval_s: float  # between rows: the live view's 1 / 5 Hz, longer for a long log (decimated)
    rows: list[list[float | None]]
    messages: list[ReplayMessagePublic]  # the boat's STATUSTEXTs in order
    states: list[ReplayGridStatePublic]  # the telemetry grid's words (mode, arming, GPS fix, companion), one per change
    messages_left_out: int  # past the answer's limit
    undecodable: int  # records pymavlink would not decode (skipped)


class LogListPublic(BaseModel):
    directory: str
    error: str | None  # the recorder's last problem (disk full, folder not writable), None while all is well
    dropped: int  # messages a full queue turned away since the app started
    logs: list[LogPublic]


def get_recorder(request: Request) -> TlogRecorder:
    recorder = getattr(request.app.state, "tlogs", None)
    if recorder is None:
        raise HTTPException(503, "telemetry logs: the recorder is not running")
    return recorder


Recorder = Annotated[TlogRecorder, Depends(get_recorder)]


def _utc(time_s: float) -> datetime:
    return datetime.fromtimestamp(time_s, UTC)


def _missions(db: Db, logs: list[LogFile]) -> dict[str, LogMissionPublic]:
    """Each log's last verified upload between its start and end (the command log's times are naive UTC)."""
    if not logs:
        return {}
    earliest = min((log.start for log in logs if log.start is not None), default=None)
    if earliest is None:
        return {}
    query = (select(models.CommandLog).where(models.CommandLog.command == "upload", models.CommandLog.ok.is_(True),
                                             models.CommandLog.at >= _utc(earliest).replace(tzinfo=None))
             .order_by(models.CommandLog.at))  # fmt: skip
    uploads = []
    for row in db.scalars(query):
        match = _UPLOAD_DETAIL.fullmatch(row.detail)
        if match is not None:
            at = row.at.replace(tzinfo=UTC)
            uploads.append((row.system_id, at.timestamp(), LogMissionPublic(
                id=int(match["id"]), version=int(match["version"]), name=match["name"], uploaded_at=at)))
    out = {}
    for log in logs:
        during = [m for sid, at, m in uploads if sid == log.system_id and log.start is not None
                  and log.start <= at <= log.end + 1.0]  # fmt: skip
        if during:
            out[log.id] = during[-1]
    return out


def _info(log: LogFile, mission: LogMissionPublic | None) -> LogPublic:
    return LogPublic(id=log.id, system_id=log.system_id, session=log.session, part=log.part,
                   start=None if log.start is None else _utc(log.start), end=_utc(log.end), size=log.size,
                   recording=log.recording, mission=mission)  # fmt: skip


@router.get("")
def list_logs(recorder: Recorder, db: Db, _who: Viewer) -> LogListPublic:
    """Every log kept, newest first."""
    logs = recorder.list_logs()
    missions = _missions(db, logs)
    return LogListPublic(directory=str(recorder.directory), error=recorder.error, dropped=recorder.dropped,
                   logs=[_info(log, missions.get(log.id)) for log in reversed(logs)])  # fmt: skip


def _find(recorder: TlogRecorder, log_id: str) -> LogFile:
    log = recorder.find(log_id)
    if log is None:
        raise HTTPException(404, f"log_id: no log {log_id} (see GET /api/logs)")
    return log


def _read(path: FilePath, size: int) -> Iterator[bytes]:
    with path.open("rb") as f:
        left = size
        while left > 0:
            chunk = f.read(min(_CHUNK, left))
            if not chunk:
                return
            left -= len(chunk)
            yield chunk


@router.get("/{log_id}", response_class=Response, responses={
    200: {"content": {"application/octet-stream": {}}, "description": "the .tlog"}, **NOT_FOUND})  # fmt: skip
def download(recorder: Recorder, _who: Viewer, log_id: str = LogId) -> Response:
    """The .tlog file (the one being written: up to its last flush)."""
    log = _find(recorder, log_id)
    try:
        f = log.path.open("rb")  # opened here: a file removed since the listing is a 404, not a broken answer
    except OSError:
        raise HTTPException(404, f"log_id: log {log_id} was removed") from None
    f.close()
    return StreamingResponse(_read(log.path, log.size), media_type="application/octet-stream", headers={
        "content-length": str(log.size), "content-disposition": f'attachment; filename="{log.id}.tlog"'})


def _points(log: LogFile) -> list:
    try:
        return list(track(log.path, log.system_id))
    except OSError:
        raise HTTPException(404, f"log_id: log {log.id} was removed") from None


@router.get("/{log_id}/track.gpx", response_class=Response, responses={
    200: {"content": {"application/gpx+xml": {}}, "description": "GPX 1.1"}, **NOT_FOUND})  # fmt: skip
def track_gpx(recorder: Recorder, _who: Viewer, log_id: str = LogId) -> Response:
    """The boat's track (GLOBAL_POSITION_INT) as GPX 1.1: one trk, one trkseg, trkpt with lat, lon, ele, time."""
    log = _find(recorder, log_id)
    body = "".join(to_gpx(_points(log), f"vehicle {log.system_id} {log.id}"))
    return Response(body, media_type="application/gpx+xml",
                    headers={"content-disposition": f'attachment; filename="{log.id}.gpx"'})  # fmt: skip


@router.get("/{log_id}/track.csv", response_class=Response, responses={
    200: {"content": {"text/csv": {}}, "description": "a row per position"}, **NOT_FOUND})  # fmt: skip
def track_csv(recorder: Recorder, _who: Viewer, log_id: str = LogId) -> Response:
    """The boat's track as CSV: time_utc, unix_s, lat_deg, lon_deg, alt_m, speed_m_s, heading_deg."""
    log = _find(recorder, log_id)
    body = "".join(to_csv(_points(log)))
    return Response(body, media_type="text/csv; charset=utf-8",
                    headers={"content-disposition": f'attachment; filename="{log.id}.csv"'})  # fmt: skip


@router.get("/{log_id}/replay.json", responses=NOT_FOUND)
def replay_json(recorder: Recorder, ctx: Ctx, _who: Viewer, log_id: str = LogId) -> LogReplayPublic:
    """What the live view shows, replayed from the log: its plots' and track's rows (at most ``web.tlog_replay
    .MAX_ROWS``, sampled sparser for a long log) and the boat's STATUSTEXTs (``web.tlog_replay``)."""
    log = _find(recorder, log_id)
    duration = 0.0 if log.start is None else log.end - log.start
    try:
        got = replay(log.path, log.system_id, duration_s=duration, stale_after_s=ctx.settings.stale_after_s)
    except OSError:
        raise HTTPException(404, f"log_id: log {log.id} was removed") from None
    return LogReplayPublic(id=log.id, system_id=log.system_id, columns=REPLAY_COLUMNS, interval_s=got.interval_s,
                           rows=got.rows, messages=[ReplayMessagePublic(t=m.time_s, severity=m.severity, text=m.text,
                                                                  component=m.component) for m in got.texts],
                           states=[ReplayGridStatePublic(t=s.time_s, mode=s.mode, armed=s.armed, gps_fix=s.gps_fix,
                                                         companion_present=s.companion_present,
                                                         companion_engaged=s.companion_engaged,
                                                         companion_backend=s.companion_backend) for s in got.states],
                           messages_left_out=got.texts_left_out, undecodable=got.undecodable)  # fmt: skip
