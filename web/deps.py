"""FastAPI dependencies as ``Annotated`` aliases: the database session, who is asking (and may they), the fleet.

``Db`` is a session whose work commits when the request succeeds and rolls back entirely when it fails (so a
request that fails half-way leaves nothing half-written). ``Viewer`` / ``Operator`` / ``Admin`` authenticate
(session cookie or ``Authorization: Bearer`` API token) and check the role; a cookie-authenticated request that
changes something must carry the session's CSRF token in ``X-CSRF-Token``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, HTTPException, Request
from sqlalchemy.orm import Session, sessionmaker

from web import auth
from web.command_log import CommandRecorder
from web.fleet import Fleet
from web.live import LiveHub
from web.settings import Settings
from web.stop import STOP_ROLE
from web.threads import in_own_thread

_SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


@dataclass
class AppContext:
    """What the app holds while it runs (``app.state.ctx``)."""

    settings: Settings
    db: sessionmaker[Session]
    fleet: Fleet
    hub: LiveHub
    limiter: auth.LoginLimiter
    first_run: auth.FirstRun
    recorder: CommandRecorder
    auth_cache: auth.PrincipalCache


async def get_ctx(request: Request) -> AppContext:
    """async: resolved on the event loop, never in the thread pool (the stop endpoint depends on it)."""
    return _ctx(request)


def _ctx(request: Request) -> AppContext:
    return request.app.state.ctx


Ctx = Annotated[AppContext, Depends(get_ctx)]


def get_db(ctx: Ctx) -> Iterator[Session]:
    with ctx.db() as session, session.begin():
        yield session


#: scope "function": committed when the endpoint returns, before the answer is sent (a client acting on the answer
#: at once finds the row)
Db = Annotated[Session, Depends(get_db, scope="function")]


def credential(request: Request) -> tuple[str, bool] | None:
    """(the credential, whether it is the session cookie), or None when the request carries none."""
    header = request.headers.get("authorization", "")
    if header:
        scheme, _, token = header.partition(" ")
        if scheme.lower() != "bearer" or not token.strip():
            raise HTTPException(401, "Authorization: expected 'Bearer <API token>'")
        return token.strip(), False
    cookie = request.cookies.get(auth.SESSION_COOKIE)
    return (cookie, True) if cookie else None


def principal_from(request: Request, db: Session) -> auth.Principal | None:
    found = credential(request)
    if found is None:
        return None
    token, is_cookie = found
    generation = _ctx(request).auth_cache.generation  # before the lookup: a clear meanwhile keeps it out
    who = auth.session_principal(db, token) if is_cookie else auth.token_principal(db, token)
    if who is None and not is_cookie:
        raise HTTPException(401, "Authorization: unknown or revoked API token")
    if who is not None:
        _ctx(request).auth_cache.put(token, who, generation)
    return who


def check(request: Request, who: auth.Principal | None, role: str) -> auth.Principal:
    if who is None:
        raise HTTPException(401, "not logged in (or the session expired): log in, or send an API token")
    if who.via_cookie and request.method not in _SAFE_METHODS:
        sent = request.headers.get(auth.CSRF_HEADER)
        if not sent or sent != who.csrf_token:
            raise HTTPException(403, f"{auth.CSRF_HEADER}: missing or wrong CSRF token for this session")
    if not auth.role_at_least(who.role, role):
        raise HTTPException(403, f"role: {who.username} is {who.role}; this needs {role}")
    return who


def _require(role: str):
    def dependency(request: Request, db: Db) -> auth.Principal:
        return check(request, principal_from(request, db), role)

    return dependency


async def stop_anyone(request: Request) -> auth.Principal:
    """Anyone signed in, whatever the role, for the emergency stop (stopping is never the unsafe action for a
    boat; the log says who): from the in-memory cache when the credential (of the kind it is sent as) was seen in
    the last minute and has not ended since (no database, no thread pool: nothing that could be busy); else checked
    against the database in a thread of its own. A cookie still needs the session's CSRF token (a stop forged by
    another site is still forged)."""
    found = credential(request)
    if found is None:
        return check(request, None, STOP_ROLE)
    who = _ctx(request).auth_cache.get(*found)
    if who is None:

        def lookup() -> auth.Principal | None:
            with _ctx(request).db() as db:
                return principal_from(request, db)

        who = await in_own_thread(lookup, "estop auth")
    return check(request, who, STOP_ROLE)


Viewer = Annotated[auth.Principal, Depends(_require("viewer"))]
Operator = Annotated[auth.Principal, Depends(_require("operator"))]
Admin = Annotated[auth.Principal, Depends(_require("admin"))]
StopAnyone = Annotated[auth.Principal, Depends(stop_anyone)]


async def get_fleet(ctx: Ctx) -> Fleet:
    return ctx.fleet


FleetDep = Annotated[Fleet, Depends(get_fleet)]
