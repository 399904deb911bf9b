"""When a credential ends (logout, token revoked, session expired, user disabled), what was opened with it ends too:
the live WebSocket is closed within about a second, and the emergency stop's credential cache refuses it."""

from __future__ import annotations

import time
from datetime import timedelta

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import update
from starlette.websockets import WebSocketDisconnect

from tests.web.conftest import add_user, app_state, log_in
from web import models
from web.api.live import CLOSE_SIGNED_OUT
from web.auth import now_utc


def _closed_within(ws, timeout_s: float) -> WebSocketDisconnect | None:
    """Frames come at ``stream_hz`` (10 Hz), so each receive returns soon; the close, if it comes, raises."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            ws.receive_text()
        except WebSocketDisconnect as exc:
            return exc
    return None


def _end(how: str, client: TestClient, admin: dict[str, str], csrf: dict[str, str], token_id: int) -> None:
    if how == "logout":
        assert client.post("/api/auth/logout", headers=csrf).status_code == 204
    elif how == "revoke":
        assert client.delete(f"/api/auth/tokens/{token_id}", headers=csrf).status_code == 204
    elif how == "expire":
        with app_state(client).ctx.db() as db, db.begin():
            db.execute(update(models.Session).values(expires_at=now_utc() - timedelta(seconds=1)))
    else:
        r = client.patch("/api/auth/users/watch", json={"disabled": True}, headers=admin)
        assert r.status_code == 200, r.text


@pytest.mark.parametrize("how", ["logout", "revoke", "expire", "disable"])
def test_live_websocket_closes_when_its_credential_ends(client: TestClient, admin, how: str):
    add_user(client, admin, "watch", "viewer")
    watcher = TestClient(client.app)
    csrf = log_in(watcher, "watch")
    made = watcher.post("/api/auth/tokens", json={"name": "ws"}, headers=csrf).json()
    path = f"/api/live?token={made['token']}" if how == "revoke" else "/api/live"
    with watcher.websocket_connect(path) as ws:
        assert ws.receive_json()["type"] == "hello"
        assert _closed_within(ws, 2.0) is None  # still signed in: it streams
        _end(how, watcher if how != "disable" else client, admin, csrf, made["id"])
        closed = _closed_within(ws, 10.0)
    assert closed is not None, f"the WebSocket still streams after {how}"
    assert closed.code == CLOSE_SIGNED_OUT and "signed out" in closed.reason
