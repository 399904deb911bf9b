"""The emergency stop's own listener (``web.stop_server`` in the stop process, ``web.stop_process``): it answers with
the vehicle's ACK while the app's event loop is blocked, and it checks credentials, CSRF, role and origin like the
app does."""

from __future__ import annotations

import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

from sim.process import free_udp_port, start_sim
from tests.web.conftest import add_user, app_state, log_in, make_client, same_json
from tests.web.shore import wait_for
from web.api.schemas import StopAttemptPublic

HOME = (45.7745, 126.678)


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> Iterator[tuple[TestClient, dict, str, str]]:
    port = free_udp_port()
    db = Path(tmp_path_factory.mktemp("stop")) / "shore.sqlite3"
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0, home=HOME) as _sim, \
            make_client(db, [f"udpout:127.0.0.1:{port}"], port=8123) as client:  # fmt: skip
        csrf = log_in(client)
        wait_for(lambda: client.get("/api/vehicles").json() != [], 30.0, "the simulator")
        token = client.post("/api/auth/tokens", json={"name": "t"}, headers=csrf).json()["token"]
        yield client, csrf, f"http://127.0.0.1:{app_state(client).stop_port}", token


def test_stop_answers_while_the_event_loop_is_blocked(rig):
    client, csrf, stop_url, token = rig
    client.post("/api/vehicles/1/commands/set_mode", json={"mode": "MANUAL"}, headers=csrf)
    assert client.post("/api/vehicles/1/commands/arm", headers=csrf).status_code == 200
    blocked_until: list[float] = []

    async def hog() -> None:  # runs on the app's event loop and holds it, as a runaway handler would
        blocked_until.append(time.time() + 4.0)
        time.sleep(4.0)

    hogger = threading.Thread(target=lambda: client.portal.call(hog))
    hogger.start()
    wait_for(lambda: bool(blocked_until), 10.0, "the loop to be blocked")
    r = httpx.post(f"{stop_url}/api/vehicles/1/estop", headers={"Authorization": f"Bearer {token}"}, timeout=10)
    answered_at = time.time()
    hogger.join(20)
    assert r.status_code == 200, r.text
    assert r.json()["acked"] is True
    assert answered_at < blocked_until[0]  # the app's loop was still blocked when the stop was acknowledged
    wait_for(lambda: client.get("/api/vehicles/1").json()["armed"] is False, 10.0, "disarmed")


def test_one_press_sent_to_both_listeners_is_one_stop_per_process_and_one_log_row(rig):
    """The page sends each press to the app and to the stop listener; each process stops the boat for it once
    (however late the second request comes, or repeated, a process answers with the attempt it started for the
    press), and the log has one row for the press."""
    client, csrf, stop_url, _token = rig
    cookie = {"usv_session": client.cookies.get("usv_session")}
    client.post("/api/vehicles/1/commands/set_mode", json={"mode": "MANUAL"}, headers=csrf)
    assert client.post("/api/vehicles/1/commands/arm", headers=csrf).status_code == 200
    press = uuid.uuid4().hex
    first = client.post("/api/estop", json={"press_id": press}, headers=csrf)
    wait_for(lambda: client.get("/api/vehicles/1/estop").json()["done"], 10.0, "the first stop to finish")
    second = httpx.post(f"{stop_url}/api/estop", json={"press_id": press}, cookies=cookie, headers=csrf, timeout=10)
    assert first.status_code == second.status_code == 200, (first.text, second.text)
    (a,), (b,) = first.json(), second.json()
    assert a["press_id"] == b["press_id"] == press and a["acked"] and b["acked"]
    again = httpx.post(f"{stop_url}/api/estop", json={"press_id": press}, cookies=cookie, headers=csrf, timeout=10)
    assert again.json()[0]["id"] == b["id"]  # the stop process's one attempt for the press
    assert client.get("/api/vehicles/1/estop").json()["id"] == a["id"]  # no second attempt behind it in the app

    def rows() -> list[dict]:
        return [r for r in client.get("/api/commands?limit=50").json() if press[:8] in r["detail"]]

    wait_for(lambda: len(rows()) >= 1, 10.0, "the press's log row")
    assert len(rows()) == 1  # written when its one attempt ended (there is no other attempt to log)
    assert client.get("/api/vehicles/1/estop").json()["rearmed_at"] is None

    # at the same instant, from two threads: one attempt in each process, for the same press
    client.post("/api/vehicles/1/commands/set_mode", json={"mode": "MANUAL"}, headers=csrf)
    assert client.post("/api/vehicles/1/commands/arm", headers=csrf).status_code == 200
    wait_for(lambda: client.get("/api/vehicles/1/estop").json()["rearmed_at"] is not None, 10.0,
             "the first stop to be marked past by the armed HEARTBEAT")  # fmt: skip
    press = uuid.uuid4().hex
    answers: list[dict] = []
    senders = [
        threading.Thread(target=lambda: answers.append(client.post(
            "/api/estop", json={"press_id": press}, headers=csrf).json()[0])),
        threading.Thread(target=lambda: answers.append(httpx.post(
            f"{stop_url}/api/estop", json={"press_id": press}, cookies=cookie, headers=csrf, timeout=10).json()[0])),
    ]  # fmt: skip
    for t in senders:
        t.start()
    for t in senders:
        t.join(20)
    assert len(answers) == 2 and answers[0]["press_id"] == answers[1]["press_id"] == press, answers
    # the first stop was past once the boat was armed again after it; this one is not (yet)
    ours = client.get("/api/vehicles/1/estop").json()
    assert ours["press_id"] == press and ours["id"] > a["id"] and ours["rearmed_at"] is None


def test_stop_all_and_the_answer_shape(rig):
    _client, _csrf, stop_url, token = rig
    r = httpx.post(f"{stop_url}/api/estop", headers={"Authorization": f"Bearer {token}"}, timeout=10)
    assert r.status_code == 200
    (attempt,) = r.json()
    assert attempt["system_id"] == 1 and attempt["acked"] is True and "ack_latency_ms" in attempt
    same_json(StopAttemptPublic, attempt)  # the listener answers what the app's endpoint declares (/openapi.json)


def test_credentials_csrf_role_and_paths(rig):
    client, csrf, stop_url, _token = rig
    r = httpx.post(f"{stop_url}/api/estop", timeout=10)
    assert r.status_code == 401 and "not logged in" in r.json()["detail"]
    r = httpx.post(f"{stop_url}/api/estop", headers={"Authorization": "Bearer usv_nope"}, timeout=10)
    assert r.status_code == 401
    cookie = {"usv_session": client.cookies.get("usv_session")}
    r = httpx.post(f"{stop_url}/api/estop", cookies=cookie, timeout=10)
    assert r.status_code == 403 and "X-CSRF-Token" in r.json()["detail"]
    r = httpx.post(f"{stop_url}/api/estop", cookies=cookie, headers=csrf, timeout=10)
    assert r.status_code == 200
    add_user(client, csrf, "watch", "viewer")
    viewer = TestClient(client.app)
    vcsrf = log_in(viewer, "watch")
    r = httpx.post(f"{stop_url}/api/estop", cookies={"usv_session": viewer.cookies.get("usv_session")},
                   headers=vcsrf, timeout=10)  # fmt: skip
    assert r.status_code == 200 and r.json()[0]["username"] == "watch"  # anyone signed in may stop a boat
    for body, status, text in [("{", 400, "not JSON"), ('{"press_id": "no"}', 422, "press_id"),
                               ('{"other": 1}', 422, "only press_id"), ("x" * 5000, 413, "4096 bytes")]:  # fmt: skip
        r = httpx.post(f"{stop_url}/api/estop", cookies=cookie, headers=csrf, content=body, timeout=10)
        assert r.status_code == status and text in r.json()["detail"], (body[:20], r.status_code, r.text)
    r = httpx.post(f"{stop_url}/api/vehicles/9/estop", cookies=cookie, headers=csrf, timeout=10)
    assert r.status_code == 404 and "no vehicle 9" in r.json()["detail"]
    r = httpx.post(f"{stop_url}/api/missions", cookies=cookie, headers=csrf, timeout=10)
    assert r.status_code == 404 and "path" in r.json()["detail"]
    assert httpx.get(f"{stop_url}/api/estop", timeout=10).status_code == 405


def test_cross_origin_only_from_the_apps_own_page(rig):
    _client, _csrf, stop_url, _token = rig
    ask = {"Access-Control-Request-Method": "POST", "Access-Control-Request-Headers": "x-csrf-token"}
    r = httpx.options(f"{stop_url}/api/estop", headers={**ask, "Origin": "http://127.0.0.1:8123"}, timeout=10)
    assert r.status_code == 204
    assert r.headers["access-control-allow-origin"] == "http://127.0.0.1:8123"
    assert r.headers["access-control-allow-credentials"] == "true"
    r = httpx.options(f"{stop_url}/api/estop", headers={**ask, "Origin": "http://evil.example:8124"}, timeout=10)
    assert r.status_code == 403 and "access-control-allow-origin" not in r.headers
    # the whole origin counts, not the port alone: another host, scheme or name of this one on the app's port
    for origin in ["http://evil.example:8123", "https://127.0.0.1:8123", "http://localhost:8123",
                   "http://127.0.0.1:8123/x", "http://127.0.0.1", "null"]:  # fmt: skip
        r = httpx.options(f"{stop_url}/api/estop", headers={**ask, "Origin": origin}, timeout=10)
        assert r.status_code == 403 and "access-control-allow-origin" not in r.headers, origin
        r = httpx.post(f"{stop_url}/api/estop", headers={"Origin": origin}, timeout=10)
        assert "access-control-allow-origin" not in r.headers, origin
