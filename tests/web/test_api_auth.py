"""Auth over the real app: login, sessions that expire, CSRF, rate limiting, roles, API tokens, first run."""

from __future__ import annotations

import io
from datetime import timedelta
from pathlib import Path

from fastapi.testclient import TestClient
from sqlalchemy import update

from tests.web.conftest import PASSWORD, add_user, app_state, log_in, make_client
from tests.web.shore import wait_for
from web import models
from web.auth import now_utc

DOC = {"home": None, "waypoints": [{"lat": 45.0, "lon": 126.0, "speed_m_s": None}]}


def test_wrong_or_missing_credentials_are_401_naming_what(client: TestClient):
    r = client.post("/api/auth/login", json={"username": "admin", "password": "nope-nope"})
    assert r.status_code == 401 and "password" in r.json()["detail"]
    r = client.get("/api/missions")
    assert r.status_code == 401 and "not logged in" in r.json()["detail"]
    r = client.get("/api/missions", headers={"Authorization": "Basic abc"})
    assert r.status_code == 401 and "Bearer" in r.json()["detail"]
    r = client.get("/api/missions", headers={"Authorization": "Bearer usv_not_a_token"})
    assert r.status_code == 401 and "API token" in r.json()["detail"]
    r = client.post("/api/auth/login", json={"username": "admin"})
    assert r.status_code == 422 and "password" in r.text


def test_password_is_stored_as_argon2_hash_only(client: TestClient, admin):
    with app_state(client).ctx.db() as db:
        user = db.query(models.User).filter_by(username="admin").one()
    assert user.password_hash.startswith("$argon2id$") and PASSWORD not in user.password_hash


def test_cookie_session_needs_csrf_token_for_changes(client: TestClient, admin):
    r = client.post("/api/missions", json={"name": "m", "document": DOC})
    assert r.status_code == 403 and "X-CSRF-Token" in r.json()["detail"]
    r = client.post("/api/missions", json={"name": "m", "document": DOC}, headers={"X-CSRF-Token": "wrong"})
    assert r.status_code == 403
    assert client.get("/api/missions").json() == []  # nothing saved by the refused requests
    assert client.post("/api/missions", json={"name": "m", "document": DOC}, headers=admin).status_code == 201


def test_login_rate_limited_per_user(client: TestClient):
    for _ in range(5):
        assert client.post("/api/auth/login", json={"username": "admin", "password": "wrong-pw"}).status_code == 401
    r = client.post("/api/auth/login", json={"username": "admin", "password": PASSWORD})
    assert r.status_code == 429 and "too many failed logins" in r.json()["detail"]
    assert int(r.headers["Retry-After"]) > 0


def test_session_expires(client: TestClient, admin):
    assert client.get("/api/auth/me").status_code == 200
    with app_state(client).ctx.db() as db, db.begin():
        db.execute(update(models.Session).values(expires_at=now_utc() - timedelta(seconds=1)))
    r = client.get("/api/auth/me")
    assert r.status_code == 401 and "expired" in r.json()["detail"]


def test_logout_ends_the_session(client: TestClient, admin):
    assert client.post("/api/auth/logout", headers=admin).status_code == 204
    assert client.get("/api/auth/me").status_code == 401


def test_viewer_watches_and_may_stop_but_cannot_command_or_edit(client: TestClient, admin):
    add_user(client, admin, "watcher", "viewer")
    csrf = log_in(client, "watcher")
    assert client.get("/api/missions").status_code == 200
    for method, path, body in [
        ("POST", "/api/missions", {"name": "m", "document": DOC}),
        ("POST", "/api/vehicles/1/commands/arm", None),
        ("POST", "/api/vehicles/1/upload", {"mission_id": 1}),
        ("POST", "/api/auth/users", {"username": "x", "password": PASSWORD, "role": "admin"}),
    ]:
        r = client.request(method, path, json=body, headers=csrf)
        assert r.status_code == 403, (path, r.text)
        assert "role" in r.json()["detail"]
    # stopping is never the unsafe action: a viewer's stop is taken (no boat here: an empty list, a 404 by name)
    assert client.post("/api/estop", headers=csrf).json() == []
    r = client.post("/api/vehicles/1/estop", headers=csrf)
    assert r.status_code == 404 and "no vehicle 1" in r.json()["detail"]


def test_operator_commands_but_does_not_manage_users(client: TestClient, admin):
    add_user(client, admin, "skipper", "operator")
    csrf = log_in(client, "skipper")
    assert client.post("/api/missions", json={"name": "m", "document": DOC}, headers=csrf).status_code == 201
    r = client.post("/api/auth/users", json={"username": "x", "password": PASSWORD, "role": "viewer"}, headers=csrf)
    assert r.status_code == 403


def test_user_creation_bad_input(client: TestClient, admin):
    for body, field in [
        ({"username": "a b", "password": PASSWORD, "role": "viewer"}, "username"),
        ({"username": "ab", "password": "short", "role": "viewer"}, "password"),
        ({"username": "ab", "password": PASSWORD, "role": "captain"}, "role"),
        ({"username": "ab", "password": PASSWORD, "role": "viewer", "extra": 1}, "extra"),
    ]:
        r = client.post("/api/auth/users", json=body, headers=admin)
        assert r.status_code == 422 and field in r.text, r.text
    add_user(client, admin, "dup", "viewer")
    r = client.post("/api/auth/users", json={"username": "dup", "password": PASSWORD, "role": "viewer"}, headers=admin)
    assert r.status_code == 409 and "dup" in r.json()["detail"]


def test_api_token_acts_as_its_user_without_csrf_and_can_be_revoked(client: TestClient, admin):
    r = client.post("/api/auth/tokens", json={"name": "script"}, headers=admin)
    assert r.status_code == 201
    token, token_id = r.json()["token"], r.json()["id"]
    assert token.startswith("usv_")
    bare = TestClient(client.app)  # no cookie
    bearer = {"Authorization": f"Bearer {token}"}
    r = bare.post("/api/missions", json={"name": "by script", "document": DOC}, headers=bearer)
    assert r.status_code == 201 and r.json()["updated_by"] == "admin"
    assert all(t["token"] is None for t in client.get("/api/auth/tokens").json())  # never shown again
    assert client.delete(f"/api/auth/tokens/{token_id}", headers=admin).status_code == 204
    assert bare.get("/api/missions", headers=bearer).status_code == 401
    assert client.delete("/api/auth/tokens/999", headers=admin).status_code == 404


def test_first_run_token_printed_once_makes_the_admin(tmp_path: Path, capsys):
    with make_client(tmp_path / "first.sqlite3", admin_password=None) as c:
        printed = capsys.readouterr().err
        assert "First-run token" in printed
        token = printed.split("(shown once): ", 1)[1].split()[0]
        assert c.get("/api/auth/status").json() == {"needs_setup": True}
        r = c.post("/api/auth/setup", json={"token": "wrong", "username": "boss", "password": PASSWORD})
        assert r.status_code == 403 and "token" in r.json()["detail"]
        r = c.post("/api/auth/setup", json={"token": token, "username": "boss", "password": PASSWORD})
        assert r.status_code == 200 and r.json()["role"] == "admin"
        r = c.post("/api/auth/setup", json={"token": token, "username": "boss2", "password": PASSWORD})
        assert r.status_code == 403  # used
        assert c.get("/api/auth/status").json() == {"needs_setup": False}


def test_first_run_token_expires_and_says_to_restart(tmp_path: Path, capsys):
    with make_client(tmp_path / "first.sqlite3", admin_password=None, first_run_token_ttl_s=2.0) as c:
        printed = capsys.readouterr().err
        assert "it expires in 2 s" in printed and "restart the app for a new one" in printed
        token = printed.split("(shown once): ", 1)[1].split()[0]
        first_run = app_state(c).ctx.first_run
        wait_for(lambda: first_run.expired, 30.0, "the first-run token's expiry")
        r = c.post("/api/auth/setup", json={"token": token, "username": "boss", "password": PASSWORD})
        assert r.status_code == 403 and "expired" in r.json()["detail"] and "restart the app" in r.json()["detail"]
        assert c.get("/api/auth/status").json() == {"needs_setup": True}  # no admin was made


def test_import_needs_operator(client: TestClient):
    r = client.post("/api/missions/import", files={"file": ("a.waypoints", io.BytesIO(b"QGC WPL 110\n"))})
    assert r.status_code == 401


def test_offline_tiles_directory_is_served_and_announced(tmp_path: Path):
    tiles = tmp_path / "tiles" / "17" / "1"
    tiles.mkdir(parents=True)
    (tiles / "2.png").write_bytes(b"\x89PNG fake tile")
    with make_client(tmp_path / "t.sqlite3", tiles_dir=tmp_path / "tiles") as c:
        log_in(c)
        assert c.get("/api/config").json()["tile_url"] == "/tiles/{z}/{x}/{y}.png"
        assert c.get("/tiles/17/1/2.png").content == b"\x89PNG fake tile"
    with make_client(tmp_path / "u.sqlite3") as c:
        log_in(c)
        assert c.get("/api/config").json()["tile_url"] is None  # no tiles: the metric grid alone, nothing fetched


def test_page_and_vendored_libraries_are_served_with_no_outside_url(client: TestClient):
    page = client.get("/")
    assert page.status_code == 200 and "EMERGENCY STOP" in page.text
    for path in ("/static/app.js", "/static/vendor/leaflet/leaflet.js", "/static/vendor/uplot/uPlot.iife.min.js",
                 "/static/vendor/leaflet-geoman/leaflet-geoman.min.js", "/static/vendor/VENDORED.md"):  # fmt: skip
        assert client.get(path).status_code == 200, path
    assert "http://" not in page.text and "https://" not in page.text
    assert "://" not in client.get("/static/app.js").text.replace("${proto}://", "")
    assert client.get("/docs").status_code == 404  # FastAPI's docs page would load scripts from a CDN
    assert client.get("/openapi.json").json()["info"]["title"] == "usv-shore"
