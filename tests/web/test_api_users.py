"""User management over the real app (TestClient, real SQLite): an admin makes, changes, disables, enables and resets
users; a disabled user cannot log in and their open session and API tokens end; only admins manage users; the
password rule (length, common passwords, the user name) is named when broken, at every place a password is set."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from tests.web.conftest import PASSWORD, add_user, app_state, log_in, make_client
from web import passwords
from web.settings import SettingsError, load_settings

NEW_PASSWORD = "harbour-lights-at-dusk"


def _login(client: TestClient, username: str, password: str = PASSWORD) -> int:
    return client.post("/api/auth/login", json={"username": username, "password": password}).status_code


def test_admin_creates_changes_disables_enables_and_resets_a_user(tmp_path: Path):
    with make_client(tmp_path / "a.sqlite3") as admin_client, TestClient(admin_client.app) as crew:
        admin = log_in(admin_client)
        r = admin_client.post("/api/auth/users", json={"username": "deckhand", "password": PASSWORD, "role": "viewer"},
                              headers=admin)  # fmt: skip
        assert r.status_code == 201 and r.json()["role"] == "viewer" and r.json()["disabled"] is False

        # the role change takes effect on the user's open session at once
        crew_csrf = log_in(crew, "deckhand")
        token = crew.post("/api/auth/tokens", json={"name": "script"}, headers=crew_csrf).json()["token"]
        assert crew.post("/api/vehicles/1/commands/arm", headers=crew_csrf).status_code == 403
        r = admin_client.patch("/api/auth/users/deckhand", json={"role": "operator"}, headers=admin)
        assert r.status_code == 200 and r.json()["role"] == "operator"
        assert crew.get("/api/auth/me").json()["role"] == "operator"

        # disabled: the open session and the API token are refused, and a new login too
        r = admin_client.patch("/api/auth/users/deckhand", json={"disabled": True}, headers=admin)
        assert r.status_code == 200 and r.json()["disabled"] is True
        assert crew.get("/api/auth/me").status_code == 401
        assert crew.get("/api/missions", headers={"Authorization": f"Bearer {token}"}).status_code == 401
        assert _login(crew, "deckhand") == 401
        listed = {u["username"]: u for u in admin_client.get("/api/auth/users").json()}
        assert listed["deckhand"]["disabled"] is True and listed["admin"]["disabled"] is False

        # enabled again: the password works again, the old token stays revoked
        r = admin_client.patch("/api/auth/users/deckhand", json={"disabled": False}, headers=admin)
        assert r.status_code == 200 and r.json()["disabled"] is False
        assert _login(crew, "deckhand") == 200
        assert crew.get("/api/missions", headers={"Authorization": f"Bearer {token}"}).status_code == 401

        # reset: the old password stops working, the new one works, the user's open session ends
        assert crew.get("/api/auth/me").status_code == 200
        r = admin_client.post("/api/auth/users/deckhand/password", json={"password": NEW_PASSWORD}, headers=admin)
        assert r.status_code == 204, r.text
        assert crew.get("/api/auth/me").status_code == 401
        assert _login(crew, "deckhand") == 401
        assert _login(crew, "deckhand", NEW_PASSWORD) == 200
        assert admin_client.get("/api/auth/me").status_code == 200  # the admin's own session is untouched


def test_disabled_user_is_refused_by_the_stop_cache_too(client: TestClient, admin):
    add_user(client, admin, "mate", "operator")
    with TestClient(client.app) as mate:
        csrf = log_in(mate, "mate")
        cookie = mate.cookies.get("usv_session")
        mate.get("/api/auth/me")
        assert cookie and app_state(client).ctx.auth_cache.get(cookie, True) is not None
        assert client.patch("/api/auth/users/mate", json={"disabled": True}, headers=admin).status_code == 200
        assert app_state(client).ctx.auth_cache.get(cookie, True) is None
        assert mate.post("/api/estop", headers=csrf).status_code == 401


def test_viewer_and_operator_cannot_manage_users(client: TestClient, admin):
    add_user(client, admin, "watcher", "viewer")
    add_user(client, admin, "skipper", "operator")
    for who in ("watcher", "skipper"):
        with TestClient(client.app) as other:
            csrf = log_in(other, who)
            for method, path, body in [
                ("GET", "/api/auth/users", None),
                ("POST", "/api/auth/users", {"username": "x1", "password": NEW_PASSWORD, "role": "admin"}),
                ("PATCH", "/api/auth/users/watcher", {"role": "admin"}),
                ("PATCH", f"/api/auth/users/{who}", {"role": "admin"}),
                ("POST", "/api/auth/users/admin/password", {"password": NEW_PASSWORD}),
            ]:
                r = other.request(method, path, json=body, headers=csrf)
                assert r.status_code == 403 and "needs admin" in r.json()["detail"], (who, method, path, r.text)
    roles = {u["username"]: u["role"] for u in client.get("/api/auth/users").json()}
    assert roles == {"admin": "admin", "watcher": "viewer", "skipper": "operator"}
    assert _login(client, "admin") == 200  # the admin's password was not reset


def test_last_enabled_admin_cannot_be_disabled_or_demoted(client: TestClient, admin):
    for change in ({"disabled": True}, {"role": "operator"}):
        r = client.patch("/api/auth/users/admin", json=change, headers=admin)
        assert r.status_code == 409 and "last enabled admin" in r.json()["detail"]
    assert client.get("/api/auth/me").json()["role"] == "admin"
    add_user(client, admin, "second", "admin")
    assert client.patch("/api/auth/users/second", json={"disabled": True}, headers=admin).status_code == 200
    r = client.patch("/api/auth/users/nobody", json={"disabled": True}, headers=admin)
    assert r.status_code == 404 and "nobody" in r.json()["detail"]


@pytest.mark.parametrize(("username", "password", "rule"), [
    ("deckhand", "short-1", "too short: at least 12 characters (got 7)"),
    ("deckhand", "password1234", "a common password"),
    ("deckhand", "Sunshine2024!", "a common password"),
    ("deckhand", "123456789012", "sequence"),
    ("deckhand", "my-DeckHand-pass", "must not contain the user name 'deckhand'"),
    ("deckhand", "aaaabbbbaaaa", "at least 5 different characters"),
])  # fmt: skip
def test_password_rule_is_named_when_creating_or_resetting(client: TestClient, admin, username, password, rule):
    r = client.post("/api/auth/users", json={"username": username, "password": password, "role": "viewer"},
                    headers=admin)  # fmt: skip
    assert r.status_code == 422 and r.json()["detail"].startswith("password: ") and rule in r.json()["detail"], r.text
    assert [u["username"] for u in client.get("/api/auth/users").json()] == ["admin"]  # nothing made
    add_user(client, admin, username, "viewer")
    r = client.post(f"/api/auth/users/{username}/password", json={"password": password}, headers=admin)
    assert r.status_code == 422 and rule in r.json()["detail"], r.text
    assert _login(client, username) == 200  # the password was kept


def test_password_rule_at_first_run_and_for_the_configured_admin(tmp_path: Path):
    with make_client(tmp_path / "a.sqlite3", admin_password=None) as client:
        token = app_state(client).ctx.first_run.token
        assert token
        r = client.post("/api/auth/setup", json={"token": token, "username": "admin", "password": "qwerty123456"})
        assert r.status_code == 422 and "a common password" in r.json()["detail"]
        r = client.post("/api/auth/setup", json={"token": token, "username": "admin", "password": NEW_PASSWORD})
        assert r.status_code == 200 and r.json()["role"] == "admin"  # a refused password did not use the token up
    with pytest.raises(SettingsError, match="admin_password: must not contain the user name 'admin'"):
        load_settings(db=tmp_path / "b.sqlite3", admin_password="admin-of-the-lake")
    with pytest.raises(SettingsError, match="admin_password: a common password"):
        load_settings(db=tmp_path / "b.sqlite3", admin_password="iloveyou1234")


def test_common_password_list_ships_with_the_package():
    common = passwords.common_passwords()
    assert len(common) == 10_000 and {"123456", "password", "qwerty", "dragon", "letmein"} <= common
    assert passwords.problem("skipper", "correct horse battery") is None
