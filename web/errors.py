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
ValueError, OverflowError (bad value)   422  the field
SQLAlchemy OperationalError             503  the database cannot be written (disk full...): nothing changed
RequestValidationError                  422  each error's loc, msg and type (never the input: it is not echoed)
=====================================  ====  =================================================================

Answers never echo what was sent: validation errors lose pydantic's ``input`` and ``ctx``, at most
``MAX_ERRORS`` are listed, and every message is cut at ``MAX_MESSAGE_CHARS``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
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
from web.mission_store import MissionNotFound
from web.stop import NoStopTarget

_STATUS: tuple[tuple[type[Exception], int], ...] = (
    (VehicleNotFound, 404),
    (NoStopTarget, 404),
    (MissionNotFound, 404),
    (Busy, 409),
    (CommandDenied, 409),
    (CommandUnsupported, 409),
    (CommandTimeout, 504),
    (CommandError, 502),
    (LinkError, 503),
    (MissionFileError, 422),
    (MissionError, 502),
    (ValueError, 422),
    (OverflowError, 422),
)


MAX_ERRORS = 20
MAX_MESSAGE_CHARS = 500
MAX_LOC_CHARS = 80  # a loc can name a key the client sent (an unknown field)


def status_for(exc: Exception) -> int:
    for kind, status in _STATUS:
        if isinstance(exc, kind):
            return status
    return 500


def _short(text: str, most: int = MAX_MESSAGE_CHARS) -> str:
    return text if len(text) <= most else text[: most - 3] + "..."


def validation_detail(errors: Sequence[Any]) -> list[dict[str, Any]]:
    """pydantic's errors as loc, msg and type only (no ``input``, no ``ctx``), the first ``MAX_ERRORS`` of them."""
    shown = [{"loc": [_short(p, MAX_LOC_CHARS) if isinstance(p, str) else p for p in list(e.get("loc", ()))[:10]],
              "msg": _short(str(e.get("msg", ""))), "type": str(e.get("type", ""))}
             for e in list(errors)[:MAX_ERRORS]]  # fmt: skip
    if len(errors) > MAX_ERRORS:
        shown.append({"loc": [], "msg": f"and {len(errors) - MAX_ERRORS} more errors", "type": "too_many_errors"})
    return shown


def install(app: FastAPI) -> None:
    async def known(_request: Request, exc: Exception) -> JSONResponse:
        return JSONResponse({"detail": _short(str(exc) or type(exc).__name__)}, status_code=status_for(exc))

    async def invalid(_request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, RequestValidationError)
        return JSONResponse({"detail": validation_detail(exc.errors())}, status_code=422)

    async def database(_request: Request, exc: Exception) -> JSONResponse:
        reason = str(getattr(exc, "orig", exc))
        return JSONResponse({"detail": f"database: cannot write ({reason}); nothing was changed"}, status_code=503)

    for kind, _status in _STATUS:
        app.add_exception_handler(kind, known)
    app.add_exception_handler(OperationalError, database)
    app.add_exception_handler(RequestValidationError, invalid)
