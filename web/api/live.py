"""The live WebSocket (``/api/live``) and the page's settings (``/api/config``)."""

from __future__ import annotations

import asyncio
import contextlib
import time

from fastapi import APIRouter, Request, WebSocket, WebSocketDisconnect
from pydantic import BaseModel, Field
from sqlalchemy.exc import SQLAlchemyError
from starlette.websockets import WebSocketState

from web import auth
from web.deps import AppContext, Ctx, Viewer
from web.live import Client

router = APIRouter(prefix="/api", tags=["live"])
#: how often an open WebSocket's credential is checked again: it is closed within this of a logout, a revoked token,
#: an expired session or a disabled user
CREDENTIAL_CHECK_S = 1.0
#: the close code and reason when the credential ended (the page shows "signed out"; 4401 is "never signed in")
CLOSE_SIGNED_OUT = 4001
SIGNED_OUT_REASON = "signed out: the session or API token ended (logout, expiry, revocation or the user disabled)"


class ClientConfigPublic(BaseModel):
    """The settings the page works with (``web.settings.Settings``, the same names)."""

    tile_url: str | None = Field(description="the base map's tiles (the tile_url setting, else the offline "
                                             "tiles' /tiles/{z}/{x}/{y}.{ext}), None: no base map")  # fmt: skip
    stream_hz: float
    stale_after_s: float
    history_s: float
    stop_port: int | None = Field(description="the emergency stop's own listener (web.stop_server) on this host")


@router.get("/config")
def client_config(request: Request, ctx: Ctx, _who: Viewer) -> ClientConfigPublic:
    """What the page needs: tiles, rates, and the emergency stop's own listener (``web.stop_server``)."""
    s = ctx.settings
    reader = getattr(request.app.state, "tiles", None)
    tile_url = s.tile_url or (reader.url if reader is not None else None)
    return ClientConfigPublic(tile_url=tile_url, stream_hz=s.stream_hz, stale_after_s=s.stale_after_s,
                              history_s=s.history_s, stop_port=getattr(request.app.state, "stop_port", None))


@router.websocket("/live")
async def live(websocket: WebSocket) -> None:
    """Frames as JSON text (``web.api.live_messages``): first a ``HelloMessage`` (``{"type": "hello", "history":
    ...}``), then ``StateMessage``s (``{"type": "state", ...}``) at ``stream_hz`` or faster. Authenticated by the
    session cookie (same origin only) or ``?token=API_TOKEN``, checked again every ``CREDENTIAL_CHECK_S``: when it
    has ended the socket is closed with ``CLOSE_SIGNED_OUT``."""
    ctx = websocket.app.state.ctx
    token = websocket.query_params.get("token")
    cookie = websocket.cookies.get(auth.SESSION_COOKIE)
    origin = websocket.headers.get("origin")
    host = websocket.headers.get("host")
    who = None
    with ctx.db() as db:
        if token:
            who = auth.token_principal(db, token)
        elif cookie and (origin is None or origin.split("://", 1)[-1] == host):
            who = auth.session_principal(db, cookie)
    if who is None:
        await websocket.close(code=4401, reason="not logged in: session cookie from this origin or ?token=")
        return
    await websocket.accept()
    client = Client()
    hub = ctx.hub
    hub.clients.add(client)
    receiver = asyncio.create_task(_drain(websocket))
    next_check = time.monotonic() + CREDENTIAL_CHECK_S
    frame_task: asyncio.Task[str] | None = None
    try:
        await websocket.send_text(hub.hello())
        while not receiver.done():
            if time.monotonic() >= next_check:
                if not await asyncio.to_thread(_still_valid, ctx, token, cookie):
                    await websocket.close(code=CLOSE_SIGNED_OUT, reason=SIGNED_OUT_REASON)
                    break
                next_check = time.monotonic() + CREDENTIAL_CHECK_S
            frame_task = frame_task or asyncio.create_task(client.next())
            done, _ = await asyncio.wait({frame_task, receiver}, return_when=asyncio.FIRST_COMPLETED,
                                         timeout=max(0.0, next_check - time.monotonic()))  # fmt: skip
            if receiver in done:
                break
            if frame_task in done:
                await websocket.send_text(frame_task.result())
                frame_task = None
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        hub.clients.discard(client)
        receiver.cancel()
        if frame_task is not None:
            frame_task.cancel()
        if websocket.client_state is WebSocketState.CONNECTED:
            with contextlib.suppress(Exception):
                await websocket.close()


def _still_valid(ctx: AppContext, token: str | None, cookie: str | None) -> bool:
    """The credential the socket was opened with still names an enabled user (session unexpired, token unrevoked).
    A database that cannot answer just now ends nothing: the next check decides (the crew keeps its view)."""
    try:
        with ctx.db() as db:
            who = auth.token_principal(db, token) if token else auth.session_principal(db, cookie or "")
    except SQLAlchemyError:
        return True
    return who is not None


async def _drain(websocket: WebSocket) -> None:
    """Read (and ignore) what the client sends, so a close is noticed."""
    with contextlib.suppress(WebSocketDisconnect, RuntimeError):
        while True:
            await websocket.receive_text()
