"""The one place where errors become HTTP answers: every one a JSON ``{"detail": "..."}`` naming what was wrong.

=====================================  ====  =================================================================
gcs CommandDenied / CommandUnsupported  409  the vehicle refused (its MAV_RESULT and reason)
gcs CommandTimeout                      504  no COMMAND_ACK after every retry
gcs CommandError (other)                502  acknowledged but not confirmed, ...
gcs LinkError                           503  the link is closed / the vehicle not heard
gcs MissionFileError                    422  the file's line and field
gcs MissionError                        502  a transfer that failed (item, MAV_MISSION_RESULT, what it holds)
web VehicleNotFound                     404  no such system id
web Busy                                409  a mission transfer is running
ValueError (bad value in a body)        422  the field
SQLAlchemy OperationalError             503  the database cannot be written (disk full...): nothing changed
=====================================  ====  =================================================================
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from sqlalchemy.exc import OperationalError

from gcs.errors import (
    CommandDenied,
    CommandError,
    CommandTimeout,
    CommandUnsupported,
    LinkError,
    MissionError,
    MissionFileError,
)
from web.fleet import Busy, VehicleNotFound

_STATUS: tuple[tuple[type[Exception], int], ...] = (
    (VehicleNotFound, 404),
    (Busy, 409),
    (CommandDenied, 409),
    (CommandUnsupported, 409),
    (CommandTimeout, 504),
    (CommandError, 502),
    (LinkError, 503),
    (MissionFileError, 422),
    (MissionError, 502),
    (ValueError, 422),
)


def status_for(exc: Exception) -> int:
    for kind, status in _STATUS:
        if isinstance(exc, kind):
            return status
    return 500


def install(app: FastAPI) -> None:
    async def known(_request: Request, exc: Exception) -> JSONResponse:
        return JSONResponse({"detail": str(exc) or type(exc).__name__}, status_code=status_for(exc))

    async def database(_request: Request, exc: Exception) -> JSONResponse:
        reason = str(getattr(exc, "orig", exc))
        return JSONResponse({"detail": f"database: cannot write ({reason}); nothing was changed"}, status_code=503)

    for kind, _status in _STATUS:
        app.add_exception_handler(kind, known)
    app.add_exception_handler(OperationalError, database)
