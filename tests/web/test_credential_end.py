"""When a credential ends (logout, token revoked, session expired, user disabled), what was opened with it ends too:
the live WebSocket is closed within about a second, and the emergency stop's credential cache refuses it."""

from __future__ import annotations

import time
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select, update
from starlette.websockets import WebSocketDisconnect

from tests.web.conftest import add_user, app_state, log_in, make_client
from tests.web.shore import wait_for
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


@pytest.fixture
def stop_client(tmp_path: Path) -> Iterator[TestClient]:
    """An app with its stop process (which answers stop_port), though it has no boats."""
    with make_client(tmp_path / "shore.sqlite3", stop_process=True) as c:
        yield c


@pytest.fixture
def stop_url(stop_client: TestClient) -> str:
    return f"http://127.0.0.1:{app_state(stop_client).stop_port}"


def test_stop_cache_refuses_an_expired_session(tmp_path: Path):
    """Both stop paths (the app's and its own listener) fill the cache on a stop; once the session's time is up
    neither may take it from the cache (it held it up to 60 s past the expiry before)."""
    with make_client(tmp_path / "ttl.sqlite3", session_ttl_s=5.0, stop_process=True) as client:
        csrf = log_in(client)
        stop_url = f"http://127.0.0.1:{app_state(client).stop_port}"
        cookie = {"usv_session": client.cookies["usv_session"]}
        assert httpx.post(f"{stop_url}/api/estop", cookies=cookie, headers=csrf, timeout=10).status_code == 200
        assert client.post("/api/estop", headers=csrf).status_code == 200
        with app_state(client).ctx.db() as db:
            (expires_at,) = db.scalars(select(models.Session.expires_at)).all()
        wait_for(lambda: now_utc() > expires_at, 30.0, "the session's expiry")
        r = httpx.post(f"{stop_url}/api/estop", cookies=cookie, headers=csrf, timeout=10)
        assert r.status_code == 401 and "expired" in r.json()["detail"]
        r = client.post("/api/estop", headers=csrf)
        assert r.status_code == 401 and "expired" in r.json()["detail"]


def test_stop_cache_refuses_a_revoked_token_and_a_logged_out_session(stop_client: TestClient, stop_url: str):
    client, admin = stop_client, log_in(stop_client)
    made = client.post("/api/auth/tokens", json={"name": "stop"}, headers=admin).json()
    bearer = {"Authorization": f"Bearer {made['token']}"}
    assert httpx.post(f"{stop_url}/api/estop", headers=bearer, timeout=10).status_code == 200
    assert client.delete(f"/api/auth/tokens/{made['id']}", headers=admin).status_code == 204
    assert httpx.post(f"{stop_url}/api/estop", headers=bearer, timeout=10).status_code == 401
    cookie = {"usv_session": client.cookies["usv_session"]}
    assert httpx.post(f"{stop_url}/api/estop", cookies=cookie, headers=admin, timeout=10).status_code == 200
    assert client.post("/api/auth/logout", headers=admin).status_code == 204
    assert httpx.post(f"{stop_url}/api/estop", cookies=cookie, headers=admin, timeout=10).status_code == 401


def test_an_api_token_sent_as_the_session_cookie_is_no_session(stop_client: TestClient, stop_url: str):
    """A token the cache knows (from a Bearer stop) sent as the cookie is not taken: a browser would send such a
    cookie by itself, so it would be a stop without CSRF."""
    client, admin = stop_client, log_in(stop_client)
    token = client.post("/api/auth/tokens", json={"name": "t"}, headers=admin).json()["token"]
    bearer = {"Authorization": f"Bearer {token}"}
    assert httpx.post(f"{stop_url}/api/estop", headers=bearer, timeout=10).status_code == 200
    assert client.post("/api/estop", headers=bearer).status_code == 200
    as_cookie = {"usv_session": token}
    r = httpx.post(f"{stop_url}/api/estop", cookies=as_cookie, timeout=10)
    assert r.status_code == 401, r.text
    anonymous = TestClient(client.app, cookies=as_cookie)
    r = anonymous.post("/api/estop")
    assert r.status_code == 401, r.text


def test_a_lookup_racing_the_end_of_a_credential_is_not_kept(tmp_path: Path):
    """A stop's lookup that read the rows before a revocation committed cannot put its answer back in the cache:
    the cache is cleared again at the commit, and ``put`` drops what was read before a clear."""
    from web.auth import Principal, PrincipalCache
    from web.db import open_database

    who = Principal(1, "admin", "admin", via_cookie=False)
    cache = PrincipalCache()
    before = cache.generation
    cache.clear()
    cache.put("usv_x", who, before)
    assert cache.get("usv_x", False) is None
    factory = open_database(tmp_path / "race.sqlite3")
    with factory() as db, db.begin():
        cache.clear_after_commit(db)
        cache.put("usv_x", who, cache.generation)  # read the old rows between the revocation and its commit
        assert cache.get("usv_x", False) is not None
    assert cache.get("usv_x", False) is None
    cache.put("usv_x", who, cache.generation)
    assert cache.get("usv_x", False) is who and cache.get("usv_x", True) is None  # kept apart by kind
