"""``create_app(settings)``: the shore app. At start it opens and migrates the database, makes sure there is a
first admin (from the settings, or a first-run token printed once), opens every ``--vehicle`` link, and starts the
live broadcaster; each boat heard gets its emergency-stop thread."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import AsyncIterator
from pathlib import Path
from typing import TextIO

from fastapi import FastAPI
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

from web import auth, errors
from web.api import auth as auth_api
from web.api import commands, live, missions, vehicles
from web.command_log import CommandRecorder
from web.db import open_database, transaction
from web.deps import AppContext
from web.fleet import BoatEntry, Fleet
from web.live import LiveHub
from web.settings import Settings
from web.stop import StopAttempt, StopWorker

STATIC = Path(__file__).resolve().parent / "static"


def ensure_admin(ctx: AppContext, out: TextIO | None = None) -> None:
    """The first admin: from the settings when a password is set, else a first-run token printed once."""
    with transaction(ctx.db) as db:
        if auth.user_count(db) > 0:
            return
        if ctx.settings.admin_password is not None:
            auth.create_user(db, ctx.settings.admin_user, ctx.settings.admin_password, "admin")
            return
    token = ctx.first_run.issue()
    print(f"usv-shore: no user yet. First-run token (shown once): {token}\n"
          "usv-shore: open the page and create the admin account with it.", file=out or sys.stderr, flush=True)  # fmt: skip


def create_app(settings: Settings) -> FastAPI:
    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        db = open_database(settings.db)
        recorder_holder: list[CommandRecorder] = []

        def log_stop(attempt: StopAttempt) -> None:
            r = attempt.report
            ok = r is not None and r.ok
            latency = None if attempt.ack_latency_s is None else attempt.ack_latency_s * 1000.0
            recorder_holder[0].record(attempt.username, attempt.system_id, "estop", "forced disarm + HOLD", ok,
                                      attempt.to_dict()["summary"], latency)  # fmt: skip

        def new_boat(boat: BoatEntry) -> None:
            boat.stop = StopWorker(boat.conn, boat.system_id, log_stop)

        fleet = Fleet(settings.vehicles, telemetry_hz=settings.telemetry_hz, history_s=settings.history_s,
                      stale_after_s=settings.stale_after_s, companion_lost_after_s=settings.companion_lost_after_s,
                      on_new_boat=new_boat)  # fmt: skip
        hub = LiveHub(fleet, stream_hz=settings.stream_hz, stale_after_s=settings.stale_after_s)
        recorder = CommandRecorder(db, hub.touch)
        recorder_holder.append(recorder)
        ctx = AppContext(settings=settings, db=db, fleet=fleet, hub=hub,
                         limiter=auth.LoginLimiter(settings.login_attempts_per_minute), first_run=auth.FirstRun(),
                         recorder=recorder, auth_cache=auth.PrincipalCache())
        app.state.ctx = ctx
        ensure_admin(ctx)
        hub.start()
        try:
            yield
        finally:
            await hub.stop()
            fleet.close()
            db.kw["bind"].dispose()

    app = FastAPI(title="usv-shore", version="0.1.0", lifespan=lifespan,
                  description="Plan, upload, watch and stop unmanned surface vessels over MAVLink.")  # fmt: skip
    errors.install(app)
    for module in (auth_api, missions, vehicles, commands, live):
        app.include_router(module.router)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    if settings.tiles_dir is not None:
        app.mount("/tiles", StaticFiles(directory=settings.tiles_dir, check_dir=False), name="tiles")

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    return app
