"""Fixtures: the app in-process (FastAPI TestClient) on a fresh SQLite file, logged in as each role; one Chromium for
a module's browser tests."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from pydantic import BaseModel

from tests.web.shore import launch_chromium
from web.app import create_app
from web.settings import load_settings

PASSWORD = "test-password-1"


def make_client(db: Path, vehicles: list[str] | None = None, **settings) -> TestClient:
    # the stop process routes the links (and answers stop_port) when there are any: none to start for the others
    values = {"db": db, "vehicles": vehicles or [], "admin_password": PASSWORD, "stop_port": 0,
              "stop_process": bool(vehicles), **settings}
    return TestClient(create_app(load_settings(**values)))


def app_state(client: TestClient) -> Any:
    """The app's ``state`` (TestClient types its app as a bare ASGI callable; ours is the FastAPI app)."""
    assert isinstance(client.app, FastAPI)
    return client.app.state


def log_in(client: TestClient, username: str = "admin", password: str = PASSWORD) -> dict[str, str]:
    """Log ``client`` in (cookie) and return the CSRF header for it."""
    r = client.post("/api/auth/login", json={"username": username, "password": password})
    assert r.status_code == 200, r.text
    return {"X-CSRF-Token": r.json()["csrf_token"]}


@pytest.fixture(scope="module")
def chromium_browser() -> Iterator[Any]:
    """Debian's Chromium, launched once for the module: each test takes fresh contexts of it
    (``tests.web.shore.new_contexts``: cookies, storage and WebSockets of their own)."""
    with launch_chromium() as browser:
        yield browser


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with make_client(tmp_path / "shore.sqlite3") as c:
        yield c


@pytest.fixture
def admin(client: TestClient) -> dict[str, str]:
    return log_in(client)


def add_user(client: TestClient, csrf: dict[str, str], username: str, role: str) -> None:
    r = client.post("/api/auth/users", json={"username": username, "password": PASSWORD, "role": role}, headers=csrf)
    assert r.status_code == 201, r.text


def same_json(model: type[BaseModel], value: Any) -> None:
    """``value`` (a producer's dict) through the response model ``model`` is the very JSON it was: no key dropped
    or added, no value changed (an int still an int)."""
    assert json.dumps(model.model_validate(value).model_dump(mode="json"), sort_keys=True) == json.dumps(
        value, sort_keys=True)  # fmt: skip
