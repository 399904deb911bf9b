"""Vehicle endpoints of the app (in-process) against the simulator process over real UDP: live state, upload with
progress, download, compare, commands with the command log, the emergency stop (also mid-upload), the companion
absent / refused / engaged through its MAVLink contract (a scripted companion peer on the simulator's companion link)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from sim.process import free_udp_port, start_sim
from tests.web.companion_peer import CompanionPeer
from tests.web.conftest import add_user, log_in, make_client
from tests.web.shore import wait_for

HOME = (45.7745, 126.678)


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> Iterator[tuple[TestClient, dict, CompanionPeer]]:
    shore_port, companion_port = free_udp_port(), free_udp_port()
    db = Path(tmp_path_factory.mktemp("shore")) / "shore.sqlite3"
    links = [f"udpin:127.0.0.1:{shore_port}", f"udpin:127.0.0.1:{companion_port}"]
    with start_sim(links, speedup=5.0, home=HOME) as _sim, \
            make_client(db, [f"udpout:127.0.0.1:{shore_port}"]) as client:  # fmt: skip
        peer = CompanionPeer(companion_port)
        try:
            csrf = log_in(client)
            wait_for(lambda: client.get("/api/vehicles").json() != [], 30.0, "the simulator's HEARTBEAT")
            yield client, csrf, peer
        finally:
            peer.close()


def vehicle(client: TestClient) -> dict:
    return client.get("/api/vehicles/1").json()


def mission(client: TestClient, csrf, count: int) -> dict:
    wps = [{"lat": HOME[0] + 1e-4 * (i % 10 + 1), "lon": HOME[1] + 1e-4 * (i // 10 % 10), "speed_m_s": None}
           for i in range(count)]  # fmt: skip
    r = client.post("/api/missions", json={"name": f"m{count}", "document": {"home": None, "waypoints": wps}},
                    headers=csrf)  # fmt: skip
    assert r.status_code == 201
    return r.json()


def wait_upload(client: TestClient) -> dict:
    wait_for(lambda: client.get("/api/vehicles/1/upload").json()["state"] != "running", 60.0, "the upload to end")
    return client.get("/api/vehicles/1/upload").json()


def test_state_has_position_link_and_companion(rig):
    client, _csrf, _peer = rig
    wait_for(lambda: vehicle(client)["lat_deg"] is not None, 20.0, "a position")
    v = vehicle(client)
    assert v["link"] == "connected" and v["alarms"] == []
    assert v["lat_deg"] == pytest.approx(HOME[0], abs=1e-3)
    wait_for(lambda: vehicle(client)["companion"]["present"], 20.0, "the companion's HEARTBEAT")
    assert vehicle(client)["companion"]["engaged"] is False


def test_upload_download_compare_and_the_log(rig):
    client, csrf, _peer = rig
    m = mission(client, csrf, 5)
    r = client.post("/api/vehicles/1/upload", json={"mission_id": m["id"]}, headers=csrf)
    assert r.status_code == 202 and r.json()["total"] == 6
    job = wait_upload(client)
    assert job["state"] == "done" and job["verified"] and job["sent"] == 6
    held = client.get("/api/vehicles/1/mission").json()
    assert len(held["items"]) == 6 and len(held["document"]["waypoints"]) == 5
    cmp = client.get(f"/api/vehicles/1/mission/compare?mission_id={m['id']}").json()
    assert cmp["match"] is True
    other = mission(client, csrf, 3)
    cmp = client.get(f"/api/vehicles/1/mission/compare?mission_id={other['id']}").json()
    assert cmp["match"] is False and cmp["differences"]
    log = client.get("/api/commands?limit=5").json()
    assert log[0]["command"] == "upload" and log[0]["ok"] is True and "verified" in log[0]["answer"]


def test_upload_bad_input(rig):
    client, csrf, _peer = rig
    empty = client.post("/api/missions", json={"name": "e", "document": {"home": None, "waypoints": []}},
                        headers=csrf).json()  # fmt: skip
    r = client.post("/api/vehicles/1/upload", json={"mission_id": empty["id"]}, headers=csrf)
    assert r.status_code == 422 and "waypoints" in r.json()["detail"]
    r = client.post("/api/vehicles/1/upload", json={"mission_id": 9999}, headers=csrf)
    assert r.status_code == 404 and "mission_id" in r.json()["detail"]
    r = client.post("/api/vehicles/1/upload", json={"mission_id": "one"}, headers=csrf)
    assert r.status_code == 422 and "mission_id" in r.text
    r = client.post("/api/vehicles/1/upload", json={}, headers=csrf)
    assert r.status_code == 422 and "mission_id" in r.text


def test_second_upload_while_one_runs_is_409_and_estop_mid_upload_is_acknowledged(rig):
    client, csrf, _peer = rig
    big = mission(client, csrf, 600)
    assert client.post("/api/vehicles/1/upload", json={"mission_id": big["id"]}, headers=csrf).status_code == 202
    wait_for(lambda: client.get("/api/vehicles/1/upload").json()["sent"] >= 20, 30.0, "the upload to be under way")
    r = client.post("/api/vehicles/1/upload", json={"mission_id": big["id"]}, headers=csrf)
    assert r.status_code == 409 and "already running" in r.json()["detail"]
    r = client.post("/api/vehicles/1/estop", headers=csrf)
    assert r.status_code == 200 and r.json()["acked"] is True
    assert client.get("/api/vehicles/1/upload").json()["state"] == "running"  # acknowledged before the upload ended
    assert wait_upload(client)["state"] == "done"


def test_commands_are_answered_and_logged_with_who_and_answer(rig):
    client, csrf, _peer = rig
    r = client.post("/api/vehicles/1/commands/set_mode", json={"mode": "MANUAL"}, headers=csrf)
    assert r.status_code == 200 and r.json()["ok"]
    r = client.post("/api/vehicles/1/commands/set_mode", json={"mode": "WARP"}, headers=csrf)
    assert r.status_code == 422 and "WARP" in r.json()["detail"]
    r = client.post("/api/vehicles/1/commands/set_mode", headers=csrf)
    assert r.status_code == 422 and "mode" in r.json()["detail"]
    r = client.post("/api/vehicles/1/commands/hold", json={"mode": 5}, headers=csrf)
    assert r.status_code == 422
    assert client.post("/api/vehicles/1/commands/hold", headers=csrf).status_code == 200
    wait_for(lambda: vehicle(client)["mode"] == "HOLD", 10.0, "HOLD")
    (hold, setmode, *_rest) = client.get("/api/commands?limit=3").json()
    assert (hold["command"], hold["ok"], hold["username"]) == ("hold", True, "admin")
    assert setmode["detail"] == "MANUAL" and hold["latency_ms"] > 0


def test_companion_refusal_reason_then_engaged_with_its_values(rig):
    client, csrf, peer = rig
    wait_for(lambda: vehicle(client)["companion"]["present"], 20.0, "the companion")
    client.post("/api/vehicles/1/commands/disarm", headers=csrf)
    wait_for(lambda: peer.fc_armed is False, 10.0, "the companion to see the disarm")
    r = client.post("/api/vehicles/1/commands/companion_start", headers=csrf)
    assert r.status_code == 409
    assert "vehicle not armed" in r.json()["detail"]
    wait_for(lambda: "not armed" in (vehicle(client)["companion"]["last_text"] or ""), 10.0, "the refusal text")
    assert client.get("/api/commands?limit=1").json()[0]["ok"] is False
    client.post("/api/vehicles/1/commands/set_mode", json={"mode": "MANUAL"}, headers=csrf)
    assert client.post("/api/vehicles/1/commands/arm", headers=csrf).status_code == 200
    wait_for(lambda: peer.fc_armed, 10.0, "the companion to see the arm")
    r = client.post("/api/vehicles/1/commands/companion_start", headers=csrf)
    assert r.status_code == 200 and r.json()["ok"], r.text
    wait_for(lambda: vehicle(client)["companion"]["engaged"], 10.0, "engaged in the companion's HEARTBEAT")
    wait_for(lambda: "xte_m" in vehicle(client)["companion"]["values"], 10.0, "the companion's values")
    comp = vehicle(client)["companion"]
    assert comp["backend"] == "steering" and comp["values"]["xte_m"]["value"] == pytest.approx(0.42)
    assert client.post("/api/vehicles/1/commands/companion_stop", headers=csrf).status_code == 200
    wait_for(lambda: not vehicle(client)["companion"]["engaged"], 10.0, "standby")
    client.post("/api/vehicles/1/estop", headers=csrf)


def test_estop_alone_acknowledged_then_heartbeat_confirmed(rig):
    client, csrf, _peer = rig
    client.post("/api/vehicles/1/commands/set_mode", json={"mode": "MANUAL"}, headers=csrf)
    client.post("/api/vehicles/1/commands/arm", headers=csrf)
    r = client.post("/api/estop", headers=csrf)
    assert r.status_code == 200
    (attempt,) = r.json()
    assert attempt["acked"] and attempt["ack_latency_ms"] > 0
    wait_for(lambda: client.get("/api/vehicles/1/estop").json()["done"], 10.0, "the stop to finish")
    done = client.get("/api/vehicles/1/estop").json()
    assert done["disarm_confirmed"] is True and done["hold_accepted"] is True
    assert vehicle(client)["armed"] is False
    wait_for(lambda: client.get("/api/commands?limit=1").json()[0]["command"] == "estop", 10.0, "the log row")
    row = client.get("/api/commands?limit=1").json()[0]
    assert row["ok"] is True and "HEARTBEAT shows disarmed" in row["answer"]


def test_estop_without_csrf_or_as_viewer_is_refused(rig):
    client, csrf, _peer = rig
    assert client.post("/api/vehicles/1/estop").status_code == 403
    add_user(client, csrf, "deckhand", "viewer")
    viewer = TestClient(client.app)
    vcsrf = log_in(viewer, "deckhand")
    r = viewer.post("/api/vehicles/1/estop", headers=vcsrf)
    assert r.status_code == 403 and "role" in r.json()["detail"]


def test_live_websocket_hello_then_frames_at_5_hz_or_more(rig):
    client, _csrf, _peer = rig
    with client.websocket_connect("/api/live") as ws:
        hello = ws.receive_json()
        assert hello["type"] == "hello" and "1" in hello["history"] and hello["columns"][0] == "t"
        started, frames = time.monotonic(), 0
        while time.monotonic() - started < 2.0:
            assert ws.receive_json()["type"] == "state"
            frames += 1
    assert frames >= 10


def test_live_websocket_refuses_without_login(rig):
    client, _csrf, _peer = rig
    anonymous = TestClient(client.app)
    from starlette.websockets import WebSocketDisconnect

    with pytest.raises(WebSocketDisconnect) as info, anonymous.websocket_connect("/api/live") as ws:
        ws.receive_json()
    assert info.value.code == 4401
