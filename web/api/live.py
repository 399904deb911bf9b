"""The live WebSocket (``/api/live``) and the page's settings (``/api/config``)."""

from __future__ import annotations

import asyncio
import contextlib

from fastapi import APIRouter, Request, WebSocket, WebSocketDisconnect
from starlette.websockets import WebSocketState

from web import auth
from web.deps import Ctx, Viewer
from web.live import Client

router = APIRouter(prefix="/api", tags=["live"])


@router.get("/config")
def client_config(request: Request, ctx: Ctx, _who: Viewer) -> dict[str, object]:
    """What the page needs: tiles, rates, and the emergency stop's own listener (``web.stop_server``)."""
    s = ctx.settings
    reader = getattr(request.app.state, "tiles", None)
    tile_url = s.tile_url or (reader.url if reader is not None else None)
    return {"tile_url": tile_url, "stream_hz": s.stream_hz, "stale_after_s": s.stale_after_s,
            "history_s": s.history_s, "stop_port": getattr(request.app.state, "stop_port", None)}  # fmt: skip


@router.websocket("/live")
async def live(websocket: WebSocket) -> None:
    """Frames as JSON text: first ``{"type": "hello", "history": ...}``, then ``{"type": "state", ...}`` at
    ``stream_hz`` or faster. Authenticated by the session cookie (same origin only) or ``?token=API_TOKEN``."""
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
    try:
        await websocket.send_text(hub.hello())
        while not receiver.done():
            frame_task = asyncio.create_task(client.next())
            done, _ = await asyncio.wait({frame_task, receiver}, return_when=asyncio.FIRST_COMPLETED)
            if frame_task not in done:
                frame_task.cancel()
                break
            await websocket.send_text(frame_task.result())
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        hub.clients.discard(client)
        receiver.cancel()
        if websocket.client_state is WebSocketState.CONNECTED:
            with contextlib.suppress(Exception):
                await websocket.close()


async def _drain(websocket: WebSocket) -> None:
    """Read (and ignore) what the client sends, so a close is noticed."""
    with contextlib.suppress(WebSocketDisconnect, RuntimeError):
        while True:
            await websocket.receive_text()
