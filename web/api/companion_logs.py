"""The companion's engagement logs on the shore: upload one (``stack boat logs push``), list them with the trip
(.tlog) each was flown in, and read one's series for plotting (``web.companion_logs`` keeps them).

Or fetched over the boat's MAVLink link (``POST /api/companion-logs/fetch?system_id=N``: a job in the background,
``GET`` the same path for its progress; ``web.companion_fetch``), refused while the companion is absent or engaged.

The upload is multipart: ``csv`` (the log, its file name the companion's) and optionally ``sidecar`` (its JSON); the
body limit is ``max_companion_log_bytes`` (``web.limits``). A bad log is a 422 naming the file and line.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime
from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Path, Query, Request, Response, UploadFile
from pydantic import BaseModel

from usvcore.engagement_log import route_distance_m
from usvcore.geo import LocalFrame
from usvcore.trip_plot import trip_of, trip_png
from web.companion_fetch import CompanionLogFetcher, FetchBusy
from web.companion_logs import LOG_ID, CompanionLog, CompanionLogStore, LogConflict, overlapping
from web.deps import FleetDep, Operator, Viewer
from web.fleet import VehicleNotFound
from web.tlog_recorder import LOG_ID as TLOG_ID

router = APIRouter(prefix="/api/companion-logs", tags=["companion logs"])
LogId = Path(pattern=f"^(?:{LOG_ID.pattern})$", max_length=60,
             description="a companion log's id, as listed: sys<NNN>-engagement-<date>-<time>-<n>")  # fmt: skip
#: the series a plot needs, by the name the answer gives them
SERIES = ("wall_time_s", "cross_track_m", "command", "disturbance", "drift_m_s", "north_m", "east_m")


class CompanionLogPublic(BaseModel):
    id: str
    system_id: int
    name: str
    start: datetime | None
    end: datetime | None
    rows: int
    backend: str | None
    path_length_m: float
    size: int
    tlog: str | None  # the trip's .tlog (GET /api/logs) that overlaps this log longest, same boat


class CompanionLogUploadedPublic(CompanionLogPublic):
    stored: bool  # False: the same log was already here


class CompanionLogListPublic(BaseModel):
    directory: str
    logs: list[CompanionLogPublic]


class CompanionLogSeriesPublic(CompanionLogPublic):
    command_unit: str | None
    series: dict[str, list[float | None]]  # SERIES, one value per step (None: not a finite number), and
    # route_distance_m: each step's distance along the route (usvcore.engagement_log.route_distance_m; None without)
    track: list[tuple[float, float]]  # [lat, lon] of every step (empty without the sidecar's frame)
    route: list[tuple[float, float]]  # [lat, lon] of the path's waypoints


def get_store(request: Request) -> CompanionLogStore:
    store = getattr(request.app.state, "companion_logs", None)
    if store is None:
        raise HTTPException(503, "companion logs: the store is not open")
    return store


Store = Annotated[CompanionLogStore, Depends(get_store)]


def _trips(request: Request) -> list[tuple[str, int, float | None, float]]:
    recorder = getattr(request.app.state, "tlogs", None)
    if recorder is None:
        return []
    return [(t.id, t.system_id, t.start, t.end) for t in recorder.list_logs()]


def _utc(time_s: float | None) -> datetime | None:
    return None if time_s is None else datetime.fromtimestamp(time_s, UTC)


def _info(log: CompanionLog, trips: list[tuple[str, int, float | None, float]]) -> dict[str, Any]:
    return {"id": log.id, "system_id": log.system_id, "name": log.name, "start": _utc(log.start),
            "end": _utc(log.end), "rows": log.rows, "backend": log.backend, "path_length_m": log.path_length_m,
            "size": log.size, "tlog": overlapping(log, trips)}  # fmt: skip


def _text(file: UploadFile, what: str) -> str:
    try:
        return file.file.read().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise HTTPException(422, f"{what}: {file.filename}: not UTF-8 text (byte {exc.start})") from None


@router.post("", status_code=201, responses={200: {"model": CompanionLogUploadedPublic,
                                                  "description": "the same log was already here (stored false)"},
                                             409: {"description": "another log under that id"},
                                             413: {}, 422: {"description": "the file's line and field"}})  # fmt: skip
def upload(request: Request, response: Response, store: Store, csv: UploadFile, _who: Operator,
           sidecar: UploadFile | None = None,
           system_id: int = Query(ge=1, le=255, description="the boat (its FC's system id)"),
           ) -> CompanionLogUploadedPublic:  # fmt: skip
    """Keep a companion log (checked with the companion's rules first); uploading it again changes nothing."""
    name = (csv.filename or "").rsplit("/", 1)[-1]
    if not name.endswith(".csv"):
        raise HTTPException(422, f"csv: {name!r}: expected the companion's engagement-....csv file")
    csv_text = _text(csv, "csv")
    meta_text = None if sidecar is None else _text(sidecar, "sidecar")
    try:
        log, stored = store.save(system_id, name.removesuffix(".csv"), csv_text, meta_text)
    except LogConflict as exc:
        raise HTTPException(409, str(exc)) from None
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from None
    if not stored:
        response.status_code = 200
    return CompanionLogUploadedPublic(**_info(log, _trips(request)), stored=stored)


@router.get("")
def list_logs(request: Request, store: Store, _who: Viewer) -> CompanionLogListPublic:
    """Every companion log kept, newest first, each with its trip."""
    trips = _trips(request)
    return CompanionLogListPublic(directory=str(store.directory),
                            logs=[CompanionLogPublic(**_info(log, trips)) for log in reversed(store.list_logs())])


def _finite(values: list[float | str]) -> list[float | None]:
    return [v if isinstance(v, float) and math.isfinite(v) else None for v in values]


class FetchJobPublic(BaseModel):
    id: int
    system_id: int
    state: str  # running, done, failed
    listed: int  # logs the companion listed
    fetched: list[str]  # stored by this job
    already: list[str]  # held already with the same CSV: not fetched again
    failed: list[str]  # each with why (nothing of it stored)
    current: str | None
    bytes_done: int
    bytes_total: int
    error: str | None
    started_at: float
    ended_at: float | None
    requests: int  # LOG_REQUEST_* sent
    bytes_requested: int  # by LOG_REQUEST_DATA (less than the logs' sizes: a fetch went on from a cut one)


def get_fetcher(request: Request) -> CompanionLogFetcher:
    fetcher = getattr(request.app.state, "companion_fetch", None)
    if fetcher is None:
        raise HTTPException(503, "companion logs: the fetcher is not running")
    return fetcher


Fetcher = Annotated[CompanionLogFetcher, Depends(get_fetcher)]
TripId = Path(pattern=f"^(?:{TLOG_ID.pattern})$", max_length=40,
              description="the trip's .tlog id, as GET /api/logs lists it")  # fmt: skip
BoatId = Query(ge=1, le=255, description="the boat (its FC's system id)")


@router.post("/fetch", status_code=202, responses={404: {"description": "no such boat heard"},
                                                   409: {"description": "companion absent or engaged, or a fetch "
                                                                        "from this boat running"}})  # fmt: skip
def fetch(fetcher: Fetcher, fleet: FleetDep, _who: Operator, system_id: int = BoatId) -> FetchJobPublic:
    """Fetch the companion's new engagement logs over the boat's link (LOG_REQUEST_* to component 191)."""
    try:
        boat = fleet.boat(system_id)
    except VehicleNotFound as exc:
        raise HTTPException(404, str(exc)) from None
    companion = boat.companion_view()
    if not companion["present"]:
        raise HTTPException(409, f"system_id: boat {system_id}'s companion is absent (no HEARTBEAT from component "
                                 "191): nothing to fetch from")  # fmt: skip
    if companion["engaged"]:
        raise HTTPException(409, f"system_id: boat {system_id}'s companion is engaged: fetch its logs after the run "
                                 "(the link is the control loop's meanwhile)")  # fmt: skip
    try:
        job = fetcher.start(boat.conn, system_id)
    except FetchBusy as exc:
        raise HTTPException(409, str(exc)) from None
    return FetchJobPublic(**job.to_dict())


@router.get("/fetch", responses={404: {"description": "no fetch from this boat since the app started"}})
def fetch_state(fetcher: Fetcher, _who: Viewer, system_id: int = BoatId) -> FetchJobPublic:
    """The last fetch from this boat: its progress, what was stored, what was already here, what failed and why."""
    job = fetcher.job(system_id)
    if job is None:
        raise HTTPException(404, f"system_id: no fetch from boat {system_id} since the app started")
    return FetchJobPublic(**job.to_dict())


@router.get("/trips/{tlog_id}/plot.png", response_class=Response, responses={
    200: {"content": {"image/png": {}}, "description": "the figure set; X-Engagements: how many logs it draws"},
    404: {"description": "no such trip, or no companion log flown in it"}})  # fmt: skip
def trip_plot(request: Request, store: Store, _who: Viewer, tlog_id: str = TripId) -> Response:
    """The companion's ``plot`` of a whole trip: every engagement log flown in it (the logs whose trip this .tlog
    is) in one figure set (``usvcore.trip_plot``): track on the path, cross-track, command, estimates."""
    trips = _trips(request)
    if all(trip[0] != tlog_id for trip in trips):
        raise HTTPException(404, f"tlog_id: no trip {tlog_id} (see GET /api/logs)")
    logs = []
    for log in store.list_logs():
        found = store.find(log.id) if overlapping(log, trips) == tlog_id else None
        if found is not None:
            logs.append((f"{log.id}.csv", found[1].columns, found[1].meta))
    if not logs:
        raise HTTPException(404, f"tlog_id: no companion log was flown in trip {tlog_id}")
    try:
        trip = trip_of(logs, f"trip {tlog_id}")
    except ValueError as exc:  # no step in any of them, a sidecar's frame out of range
        raise HTTPException(404, str(exc)) from None
    return Response(trip_png(trip), media_type="image/png",
                    headers={"x-engagements": str(len(trip.engagements)), "cache-control": "no-store"})  # fmt: skip


@router.get("/{log_id}", responses={404: {"description": "no companion log with that id"}})
def series(request: Request, store: Store, _who: Viewer, log_id: str = LogId) -> CompanionLogSeriesPublic:
    """One log's series for plotting (time as wall seconds since the epoch), its track and route as lat/lon."""
    found = store.find(log_id)
    if found is None:
        raise HTTPException(404, f"log_id: no companion log {log_id} (see GET /api/companion-logs)")
    log, parsed = found
    track: list[tuple[float, float]] = []
    route: list[tuple[float, float]] = []
    if parsed.frame is not None:
        try:
            frame = LocalFrame(*parsed.frame)
            track = [frame.to_wgs84(float(n), float(e)) for n, e in
                     zip(parsed.columns["north_m"], parsed.columns["east_m"], strict=True)]  # fmt: skip
            route = [frame.to_wgs84(n, e) for n, e in parsed.route]
        except ValueError:  # a point too far out for the frame (not a real boat's): no map, the plot stays
            track, route = [], []
    unit = parsed.meta.get("command_unit")
    return CompanionLogSeriesPublic(**_info(log, _trips(request)), command_unit=unit if isinstance(unit, str) else None,
                              series={**{name: _finite(parsed.columns[name]) for name in SERIES},
                                      "route_distance_m": route_distance_m(parsed.route, parsed.columns)},
                              track=track, route=route)  # fmt: skip
