"""``create_app(settings)``: the shore app. At start it opens and migrates the database, makes sure there is a
first admin (from the settings, or a first-run token printed once), opens every ``--vehicle`` link, and starts the
live broadcaster; each boat heard gets its emergency-stop thread. The vehicle links go through the stop process
(``web.stop_process``), which also answers the stop on its own port."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import AsyncIterator
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any, TextIO

from fastapi import FastAPI
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles
from uvicorn.middleware.proxy_headers import ProxyHeadersMiddleware

from web import auth, errors
from web.api import auth as auth_api
from web.api import (
    commands,
    companion_logs,
    live,
    live_messages,
    logs,
    missions,
    plans,
    stops,
    tiles,
    uploads,
    vehicle_commands,
    vehicle_mission,
    vehicles,
)
from web.command_log import CommandRecorder
from web.companion_fetch import CompanionLogFetcher
from web.companion_logs import CompanionLogStore
from web.db import open_database, transaction
from web.deps import AppContext
from web.fleet import BoatEntry, Fleet
from web.headers import SecurityHeaders
from web.limits import BodyLimit, body_limit_for
from web.live import LiveHub
from web.settings import Settings
from web.stop import StopAttempt, StopWorker
from web.stop_supervisor import StopProcess
from web.tiles import open_tiles
from web.tlog_recorder import TlogRecorder

STATIC = Path(__file__).resolve().parent / "static"
DESCRIPTION = ("Plan, upload, watch and stop unmanned surface vessels over MAVLink.\n\nThe live view is the WebSocket "
               "`/api/live`: each text frame is a `LiveMessage` (see the component schemas: `HelloMessage` first, then "
               "`StateMessage`s; `web.api.live_messages`).")


def ensure_admin(ctx: AppContext, out: TextIO | None = None) -> None:
    """The first admin: from the settings when a password is set, else a first-run token printed once."""
    with transaction(ctx.db) as db:
        if auth.user_count(db) > 0:
            return
        if ctx.settings.admin_password is not None:
            auth.create_user(db, ctx.settings.admin_user, ctx.settings.admin_password, "admin")
            return
    token = ctx.first_run.issue()
    ttl_s = ctx.first_run.ttl_s
    until = (datetime.now(UTC) + timedelta(seconds=ttl_s)).strftime("%Y-%m-%d %H:%M UTC")
    message = (f"usv-shore: no user yet. First-run token (shown once): {token}\n"
               f"usv-shore: it expires in {_duration(ttl_s)} (at {until}; first_run_token_ttl_s): open the page and "
               "create the admin account with it before then, or restart the app for a new one.")
    print(message, file=out or sys.stderr, flush=True)


def _duration(seconds: float) -> str:
    if seconds >= 3600:
        return f"{seconds / 3600:g} h"
    return f"{seconds / 60:g} min" if seconds >= 60 else f"{seconds:g} s"


def open_fleet(settings: Settings) -> Fleet:
    """Every ``--vehicle`` link opened (LinkError naming the one that cannot be), signed when ``signing_key`` is set
    (SigningKeyError naming the file when it cannot be used). With ``stop_process`` (the default) the stop process
    opens the links and the app reaches them through it (StopProcessError with its words when it cannot start)."""
    key = None
    if settings.signing_key is not None:
        from gcs.signing import load_signing_key

        key = load_signing_key(settings.signing_key)
    stop = StopProcess(settings) if settings.stop_process else None
    try:
        return Fleet(stop.app_links if stop else settings.vehicles, telemetry_hz=settings.telemetry_hz,
                     history_s=settings.history_s, stale_after_s=settings.stale_after_s,
                     companion_lost_after_s=settings.companion_lost_after_s, signing_key=key,
                     stop_process=stop)  # fmt: skip
    except BaseException:
        if stop is not None:
            stop.close()
        raise


def _describe_live_messages(app: FastAPI) -> None:
    """Add the live WebSocket's message models to the app's OpenAPI document (which has no WebSocket operations)."""
    made = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = made()  # FastAPI's, kept in app.openapi_schema: completed once
            schemas = schema.setdefault("components", {}).setdefault("schemas", {})
            for name, model in live_messages.openapi_components().items():
                schemas.setdefault(name, model)  # the vehicle's models are there already, the same
        return app.openapi_schema or made()

    app.openapi = openapi  # type: ignore[method-assign]  # FastAPI's documented way to extend its schema


def create_app(settings: Settings, fleet: Fleet | None = None) -> FastAPI:
    """The app; ``fleet`` (its links already open, as ``python -m web`` does to report a bad link before listening)
    is made at start when not given."""
    given_fleet = fleet
    # the base map's file is opened here, before anything else: a bad one is a TilesError naming the setting
    tile_reader = tiles.TileReader(open_tiles(settings.tiles)) if settings.tiles is not None else None

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        db = open_database(settings.db)
        recorder_holder: list[CommandRecorder] = []

        def log_stop(attempt: StopAttempt) -> None:
            r = attempt.report
            ok = r is not None and r.ok
            latency = None if attempt.ack_latency_s is None else attempt.ack_latency_s * 1000.0
            detail = f"forced disarm + HOLD (press {attempt.press_id[:8]}, by a {attempt.role or 'user'})"
            recorder_holder[0].record(attempt.username, attempt.system_id, "estop", detail, ok,
                                      attempt.to_dict()["summary"], latency)  # fmt: skip

        tlogs = TlogRecorder(settings.tlog_directory, rotate_bytes=settings.tlog_rotate_bytes,
                             keep_bytes=settings.tlog_keep_bytes)  # fmt: skip
        app.state.tlogs = tlogs
        app.state.companion_logs = CompanionLogStore(settings.companion_log_directory)
        app.state.companion_fetch = CompanionLogFetcher(app.state.companion_logs)

        def new_boat(boat: BoatEntry) -> None:
            boat.stop = StopWorker(boat.conn, boat.system_id, log_stop)
            tlogs.attach(boat.conn, boat.system_id)  # every message it sends from now on, in its .tlog

        fleet = given_fleet or open_fleet(settings)
        fleet.set_new_boat_handler(new_boat)
        hub = LiveHub(fleet, stream_hz=settings.stream_hz, stale_after_s=settings.stale_after_s)
        recorder = CommandRecorder(db, hub.touch)
        recorder.close_interrupted()  # rows a killed process left "sent" would otherwise stay so for ever
        recorder_holder.append(recorder)
        ctx = AppContext(settings=settings, db=db, fleet=fleet, hub=hub,
                         limiter=auth.LoginLimiter(settings.login_attempts_per_minute),
                         first_run=auth.FirstRun(settings.first_run_token_ttl_s), recorder=recorder,
                         auth_cache=auth.PrincipalCache())  # fmt: skip
        app.state.ctx = ctx
        ensure_admin(ctx)
        # the page sends each press to the stop process's listener too (none without it)
        app.state.stop_port = None if fleet.stop_process is None else fleet.stop_process.stop_port
        hub.start()
        try:
            yield
        finally:
            await hub.stop()
            fleet.close()
            tlogs.close()  # after the links: what they received is written
            db.kw["bind"].dispose()
            if tile_reader is not None:
                tile_reader.close()

    # no /docs or /redoc: FastAPI's pages load their scripts from a CDN; the schema itself is at /openapi.json
    app = FastAPI(title="usv-shore", version="0.1.0", lifespan=lifespan, docs_url=None, redoc_url=None,
                  description=DESCRIPTION)  # fmt: skip
    _describe_live_messages(app)
    errors.install(app)
    app.add_middleware(BodyLimit, limit_for=body_limit_for(settings))
    app.add_middleware(SecurityHeaders, settings=settings)  # added last but one: outside all but the proxy's
    if settings.trusted_proxies:  # X-Forwarded-Proto/-For believed from these only (uvicorn's own is off: serve)
        app.add_middleware(ProxyHeadersMiddleware, trusted_hosts=settings.trusted_proxies)
    app.state.tiles = tile_reader
    for module in (auth_api, missions, plans, vehicles, uploads, vehicle_mission, vehicle_commands, stops, commands,
                   live, logs, companion_logs, tiles):  # fmt: skip
        app.include_router(module.router)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    return app
