"""Vehicle endpoints of the app (in-process) against the simulator process over real UDP: live state, upload with
progress, download, compare, commands with the command log, the emergency stop (also mid-upload), the companion
absent / refused / engaged through its MAVLink contract (a scripted companion peer on the simulator's companion
link), and "Start MPC" (start_mpc: the back-end's mode, arm, engage; a refusal at any step stops it)."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError
from pymavlink.dialects.v20 import ardupilotmega as M

from sim.process import free_udp_port, start_sim
from tests.web.companion_peer import STEERING, YAW_RATE, CompanionPeer
from tests.web.conftest import add_user, app_state, log_in, make_client, same_json
from tests.web.shore import wait_for
from usvcore.rover_modes import mode_from_name
from web.api.live_messages import LIVE_MESSAGE, HelloMessage, StateMessage
from web.api.schemas import HeldSummaryPublic, StopAttemptPublic, UploadJobPublic, VehiclePublic
from web.live import HISTORY_COLUMNS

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
    assert v["link"]["state"] == "connected" and v["alarms"] == []
    assert v["signed"] is False, "this rig's simulator and app run unsigned (tests/stack/test_signing.py: signed)"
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


def test_a_mission_leaving_its_own_fence_is_refused_naming_the_waypoint_and_nothing_is_sent(rig):
    client, csrf, _peer = rig
    held_before = client.get("/api/vehicles/1/mission/held").json()
    wps = [{"lat": HOME[0] + 2e-4, "lon": HOME[1]}, {"lat": HOME[0] + 2e-4, "lon": HOME[1] + 0.01}]  # ~780 m east
    fence = {"circles": [{"center": {"lat": HOME[0], "lon": HOME[1]}, "radius_m": 300.0, "inclusion": True}]}
    r = client.post("/api/missions", json={"name": "fenced", "document": {"home": None, "waypoints": wps,
                                                                          "fence": fence}}, headers=csrf)  # fmt: skip
    assert r.status_code == 201, r.text
    assert r.json()["document"]["fence"]["circles"][0]["radius_m"] == 300.0
    r = client.post("/api/vehicles/1/upload", json={"mission_id": r.json()["id"]}, headers=csrf)
    assert r.status_code == 422
    assert "fence: waypoint 2 (item 2) is outside the mission's fence" in r.json()["detail"], r.json()
    assert "inclusion circle 1" in r.json()["detail"] and "nothing was sent" in r.json()["detail"]
    log = client.get("/api/commands?limit=1").json()[0]
    assert log["command"] == "upload" and log["ok"] is False and "refused before sending: fence" in log["answer"]
    assert client.get("/api/vehicles/1/mission/held").json()["items"] == held_before["items"]


def test_a_mission_inside_its_fence_goes_up_with_its_fence_and_rally_points_and_comes_back(rig):
    client, csrf, _peer = rig
    wps = [{"lat": HOME[0] + 2e-4, "lon": HOME[1]}, {"lat": HOME[0] + 2e-4, "lon": HOME[1] + 5e-4}]
    square = [{"lat": HOME[0] + dn, "lon": HOME[1] + de} for dn, de in ((-2e-3, -2e-3), (-2e-3, 2e-3),
                                                                         (2e-3, 2e-3), (2e-3, -2e-3))]  # fmt: skip
    fence = {"polygons": [{"inclusion": True, "polygon": square}],
             "circles": [{"center": {"lat": HOME[0] - 1e-3, "lon": HOME[1]}, "radius_m": 20.0, "inclusion": False}]}
    rally = [{"lat": HOME[0] + 1e-3, "lon": HOME[1] + 1e-3}]
    doc = {"home": None, "waypoints": wps, "fence": fence, "rally": rally}
    m = client.post("/api/missions", json={"name": "fenced ok", "document": doc}, headers=csrf).json()
    r = client.post("/api/vehicles/1/upload", json={"mission_id": m["id"]}, headers=csrf)
    assert r.status_code == 202, r.text
    job = wait_upload(client)
    assert job["state"] == "done" and job["verified"], job
    back = client.get("/api/vehicles/1/mission").json()["document"]
    assert len(back["waypoints"]) == 2 and len(back["fence"]["polygons"][0]["polygon"]) == 4
    assert back["fence"]["polygons"][0]["polygon"][2]["lat"] == pytest.approx(square[2]["lat"], abs=2e-7)
    (circle,) = back["fence"]["circles"]
    assert circle["radius_m"] == pytest.approx(20.0) and not circle["inclusion"]
    assert back["rally"][0]["lon"] == pytest.approx(rally[0]["lon"], abs=2e-7)


def test_second_upload_while_one_runs_is_409_and_estop_mid_upload_is_acknowledged(rig):
    client, csrf, _peer = rig
    big = mission(client, csrf, 1500)
    assert client.post("/api/vehicles/1/upload", json={"mission_id": big["id"]}, headers=csrf).status_code == 202
    wait_for(lambda: client.get("/api/vehicles/1/upload").json()["sent"] >= 20, 30.0, "the upload to be under way")
    r = client.post("/api/vehicles/1/upload", json={"mission_id": big["id"]}, headers=csrf)
    assert r.status_code == 409 and "already running" in r.json()["detail"]
    r = client.post("/api/vehicles/1/estop", headers=csrf)
    assert r.status_code == 200 and r.json()["acked"] is True
    acked_at = r.json()["requested_at"] + r.json()["ack_latency_ms"] / 1000.0
    job = wait_upload(client)
    assert job["state"] == "done"
    assert acked_at < job["finished_at"]  # acknowledged while the upload was still running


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
    # the estimate's 1-sigma beside it, checked where it enters: a value that is no standard deviation is refused
    # by name (no band drawn from it), the contract's "none" is no value
    wait_for(lambda: vehicle(client)["companion"]["values"]["xte_sd_m"]["value"] == pytest.approx(0.10), 10.0, "sd")
    assert comp["value_errors"] == {}
    try:
        peer.xte_sd = 5000.0
        wait_for(lambda: "xte_sd_m" in vehicle(client)["companion"]["value_errors"], 10.0, "the refusal")
        comp = vehicle(client)["companion"]
        assert comp["values"]["xte_sd_m"]["value"] is None and "xte_sd_m 5000.0 is no standard deviation" in \
            comp["value_errors"]["xte_sd_m"]  # fmt: skip
        peer.xte_sd = -1.0
        wait_for(lambda: vehicle(client)["companion"]["value_errors"] == {}, 10.0, "none, no longer refused")
        assert vehicle(client)["companion"]["values"]["xte_sd_m"]["value"] is None
    finally:
        peer.xte_sd = 0.10
    assert client.post("/api/vehicles/1/commands/companion_stop", headers=csrf).status_code == 200
    wait_for(lambda: not vehicle(client)["companion"]["engaged"], 10.0, "standby")
    client.post("/api/vehicles/1/estop", headers=csrf)


def test_the_companions_hold_here_and_continue_are_operators_logged_commands(rig):
    client, csrf, peer = rig
    wait_for(lambda: vehicle(client)["companion"]["present"], 20.0, "the companion")
    add_user(client, csrf, "bosun", "viewer")
    viewer = TestClient(client.app)
    assert viewer.post("/api/vehicles/1/commands/companion_hold", headers=log_in(viewer, "bosun")).status_code == 403
    client.post("/api/vehicles/1/commands/set_mode", json={"mode": "MANUAL"}, headers=csrf)
    assert client.post("/api/vehicles/1/commands/arm", headers=csrf).status_code == 200
    wait_for(lambda: peer.fc_armed, 10.0, "the companion to see the arm")
    r = client.post("/api/vehicles/1/commands/companion_continue", headers=csrf)
    assert r.status_code == 409 and "no hold to continue" in r.json()["detail"], "standing by: continue would engage"
    assert client.post("/api/vehicles/1/commands/companion_start", headers=csrf).status_code == 200
    r = client.post("/api/vehicles/1/commands/companion_hold", headers=csrf)
    assert r.status_code == 200 and r.json()["ok"], r.text
    command, params = peer.commands[-1], peer.params[-1]
    assert command == M.MAV_CMD_NAV_LOITER_UNLIM and math.isnan(params[3]) and params[4:6] == (0.0, 0.0)
    logged = client.get("/api/commands?limit=1").json()[0]
    assert (logged["command"], logged["ok"], logged["username"]) == ("companion_hold", True, "admin")
    wait_for(lambda: vehicle(client)["companion"]["values"].get("hold_m", {}).get("value") == 1.5, 10.0, "holding")
    wait_for(lambda: vehicle(client)["companion"]["engaged"], 10.0, "engaged in the companion's HEARTBEAT")
    assert client.post("/api/vehicles/1/commands/companion_continue", headers=csrf).status_code == 200
    assert peer.commands[-1] == M.MAV_CMD_DO_PAUSE_CONTINUE and peer.params[-1][0] == 1.0
    wait_for(lambda: vehicle(client)["companion"]["values"]["hold_m"]["value"] == -1.0, 10.0, "not holding")
    assert client.post("/api/vehicles/1/commands/companion_stop", headers=csrf).status_code == 200
    client.post("/api/vehicles/1/estop", headers=csrf)


def disarmed_in_hold(client: TestClient, csrf, peer: CompanionPeer) -> None:
    """The boat disarmed in HOLD, the companion standing by (and having seen both): a start from scratch."""
    client.post("/api/vehicles/1/commands/disarm", headers=csrf)
    assert client.post("/api/vehicles/1/commands/hold", headers=csrf).status_code == 200
    wait_for(lambda: not vehicle(client)["armed"] and vehicle(client)["mode"] == "HOLD", 10.0, "disarmed in HOLD")
    wait_for(lambda: not peer.fc_armed and not peer.engaged, 10.0, "the companion to see it")


def start_mpc_rows(client: TestClient) -> list[dict]:
    rows = client.get("/api/commands?limit=10").json()
    return [r for r in rows if r["command"] == "start_mpc"]


@pytest.mark.parametrize(("backend", "name", "mode"), [(YAW_RATE, "yaw-rate", "GUIDED"), (STEERING, "steering",
                                                                                          "MANUAL")])  # fmt: skip
def test_start_mpc_sets_the_backends_mode_arms_and_engages(rig, backend, name, mode):
    client, csrf, peer = rig
    disarmed_in_hold(client, csrf, peer)
    first_row = client.get("/api/commands?limit=1").json()[0]["id"]
    peer.backend = backend
    wait_for(lambda: vehicle(client)["companion"]["backend"] == name, 10.0, f"the companion's {name} HEARTBEAT")
    r = client.post("/api/vehicles/1/commands/start_mpc", headers=csrf)
    assert r.status_code == 200, r.text
    assert r.json()["ok"] and f"needs {mode}" in r.json()["answer"]
    assert peer.engaged and peer.fc_mode == mode_from_name(mode) and peer.fc_armed
    v = vehicle(client)
    assert v["mode"] == mode and v["armed"] is True
    wait_for(lambda: vehicle(client)["companion"]["engaged"], 10.0, "engaged in the companion's HEARTBEAT")
    rows = [row for row in start_mpc_rows(client) if row["id"] > first_row][::-1]
    assert [row["detail"] for row in rows] == [
        "step 1/4: companion back-end (component 191's HEARTBEAT)", f"step 2/4: mode {mode}", "step 3/4: arm",
        "step 4/4: MISSION_START to component 191"]  # fmt: skip
    assert all(row["ok"] is True for row in rows) and rows[0]["answer"] == f"{name}, needs {mode}"
    assert rows[3]["answer"].startswith("MAV_RESULT_ACCEPTED")
    # already armed and in that mode: a second start does not arm again, and is still one tap
    again = client.post("/api/vehicles/1/commands/start_mpc", headers=csrf)
    assert again.status_code == 200 and "arm: not sent: already armed" in again.json()["answer"]
    client.post("/api/vehicles/1/estop", headers=csrf)
    wait_for(lambda: not peer.engaged, 10.0, "the companion to disengage on the disarm")
    peer.backend = STEERING
    wait_for(lambda: vehicle(client)["companion"]["backend"] == "steering", 10.0, "the steering HEARTBEAT again")


def test_start_mpc_companion_absent_is_409_and_nothing_is_armed(rig):
    client, csrf, peer = rig
    disarmed_in_hold(client, csrf, peer)
    sent_before = len(peer.commands)
    peer.silent = True
    try:
        wait_for(lambda: not vehicle(client)["companion"]["present"], 15.0, "the companion to be seen gone")
        r = client.post("/api/vehicles/1/commands/start_mpc", headers=csrf)
        assert r.status_code == 409
        assert "companion absent" in r.json()["detail"] and "component 191" in r.json()["detail"]
        v = vehicle(client)
        assert v["armed"] is False and v["mode"] == "HOLD"
        (row,) = start_mpc_rows(client)[:1]
        assert row["ok"] is False and "companion absent" in row["answer"]
        assert row["detail"] == "companion back-end (component 191's HEARTBEAT)"
    finally:
        peer.silent = False
    wait_for(lambda: vehicle(client)["companion"]["present"], 15.0, "the companion back")
    assert len(peer.commands) == sent_before  # nothing reached it
    assert vehicle(client)["armed"] is False


def test_start_mpc_unknown_backend_is_409_naming_the_field(rig):
    client, csrf, peer = rig
    disarmed_in_hold(client, csrf, peer)
    peer.backend = 7
    try:
        wait_for(lambda: vehicle(client)["companion"]["backend"] is None, 10.0, "the unknown back-end's HEARTBEAT")
        r = client.post("/api/vehicles/1/commands/start_mpc", headers=csrf)
        assert r.status_code == 409 and "custom_mode is 7" in r.json()["detail"]
        assert vehicle(client)["armed"] is False
    finally:
        peer.backend = STEERING
    wait_for(lambda: vehicle(client)["companion"]["backend"] == "steering", 10.0, "the steering HEARTBEAT again")


def test_start_mpc_companion_refusal_stops_there_with_its_reason(rig):
    client, csrf, peer = rig
    disarmed_in_hold(client, csrf, peer)
    peer.refuse = "no mission"
    try:
        r = client.post("/api/vehicles/1/commands/start_mpc", headers=csrf)
        assert r.status_code == 409 and "companion: not engaged: no mission" in r.json()["detail"]
        assert r.json()["detail"].endswith("; disarmed and set HOLD")
    finally:
        peer.refuse = None
    hold, disarm, last, *earlier = start_mpc_rows(client)
    assert last["detail"] == "step 4/4: MISSION_START to component 191" and last["ok"] is False
    assert "no mission" in last["answer"]
    assert [row["ok"] for row in earlier[:3]] == [True, True, True]
    assert (disarm["detail"], disarm["ok"], hold["detail"], hold["ok"]) == (
        "undo: disarm (forced)", True, "undo: mode HOLD", True)  # fmt: skip
    assert not peer.engaged and not vehicle(client)["companion"]["engaged"]
    v = vehicle(client)
    assert v["armed"] is False and v["mode"] == "HOLD"  # the arm undone: never left armed in GUIDED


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


def test_a_viewers_stop_stops_the_boat_and_the_log_says_who(rig):
    client, csrf, _peer = rig
    assert client.post("/api/vehicles/1/estop").status_code == 403  # a cookie still needs its CSRF token
    add_user(client, csrf, "deckhand", "viewer")
    viewer = TestClient(client.app)
    vcsrf = log_in(viewer, "deckhand")
    assert viewer.post("/api/vehicles/1/commands/arm", headers=vcsrf).status_code == 403  # arming is not a viewer's
    client.post("/api/vehicles/1/commands/set_mode", json={"mode": "MANUAL"}, headers=csrf)
    assert client.post("/api/vehicles/1/commands/arm", headers=csrf).status_code == 200
    wait_for(lambda: vehicle(client)["armed"] is True, 10.0, "armed")
    r = viewer.post("/api/vehicles/1/estop", json={"press_id": "viewer-press-0001"}, headers=vcsrf)
    assert r.status_code == 200, r.text
    attempt = r.json()
    assert attempt["acked"] and (attempt["username"], attempt["role"]) == ("deckhand", "viewer")
    assert attempt["press_id"] == "viewer-press-0001"
    wait_for(lambda: vehicle(client)["armed"] is False, 10.0, "the viewer's stop to disarm the boat")
    wait_for(lambda: client.get("/api/vehicles/1/estop").json()["done"], 10.0, "the stop to finish")
    assert client.get("/api/vehicles/1/estop").json()["disarm_confirmed"] is True

    def row() -> dict | None:
        return next((r for r in client.get("/api/commands?limit=20").json() if "viewer-p" in r["detail"]), None)

    wait_for(lambda: row() is not None, 10.0, "the stop's log row")
    logged = row()
    assert logged is not None and logged["username"] == "deckhand" and "by a viewer" in logged["detail"]


def test_a_press_id_that_is_not_one_is_refused_by_name(rig):
    client, csrf, _peer = rig
    r = client.post("/api/vehicles/1/estop", json={"press_id": "x"}, headers=csrf)
    assert r.status_code == 422 and "press_id" in r.text


def test_the_answers_models_keep_every_field_the_app_makes(rig):
    """The response models describe the answers, never trim them: a live boat's view (its upload and stop done by
    the tests above, the companion heard), upload job, stop attempt and held mission, through their Public models,
    are the very JSON they were (tests/web/test_api_schemas.py: the parts this rig does not fill)."""
    client, csrf, _peer = rig
    boat = app_state(client).ctx.fleet.boat(1)
    wait_for(lambda: boat.upload is not None and boat.stop.last is not None and boat.held.items is not None, 30.0,
             "an upload, a stop and a held mission")  # fmt: skip
    view = boat.view(3.0)
    assert view["upload"] and view["estop"] and view["companion"]["present"] and view["messages"], view
    for model, value in ((VehiclePublic, view), (UploadJobPublic, boat.upload.to_dict()),
                         (StopAttemptPublic, boat.stop.last.to_dict()), (HeldSummaryPublic, boat.held.summary())):
        same_json(model, value)
    assert client.get("/api/vehicles/1").json().keys() == view.keys()
    held = client.get("/api/vehicles/1/mission/held").json()
    assert held["items"] and held["document"]["waypoints"] and held["checks"]["waypoints"] >= 1, held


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


def test_the_live_messages_are_the_declared_models(rig):
    """Each message a client receives reads as its ``web.api.live_messages`` model (told apart by ``type``) and,
    through it, is the very JSON it was: the hello's history rows as wide as its columns, each boat's state with
    the keys of its view (``BoatEntry.view``), a state message with the row the boat added."""
    client, _csrf, _peer = rig
    view_keys = app_state(client).ctx.fleet.boat(1).view(3.0).keys()
    with client.websocket_connect("/api/live") as ws:
        hello_text = ws.receive_text()
        hello = LIVE_MESSAGE.validate_json(hello_text)
        assert isinstance(hello, HelloMessage) and hello.history["1"], hello
        assert {len(row) for row in hello.history["1"]} == {len(hello.columns)}
        assert hello.columns == HISTORY_COLUMNS and "xte_sd_m" in hello.columns  # the XTE plot's band
        texts = [ws.receive_text() for _ in range(15)]  # 1.5 s at the least rate: the boat added rows
    states = [LIVE_MESSAGE.validate_json(text) for text in texts]
    assert all(isinstance(m, StateMessage) for m in states)
    assert any("1" in m.rows for m in states if isinstance(m, StateMessage)), "no history row in 15 messages"
    for text in texts:
        message = json.loads(text)
        assert LIVE_MESSAGE.dump_python(LIVE_MESSAGE.validate_python(message), mode="json") == message
        assert [v.keys() for v in message["vehicles"]] == [view_keys]
        assert len(message["rows"].get("1", hello.columns)) == len(hello.columns)
    with pytest.raises(ValidationError, match="rows"):  # a hello is no state message: the models tell them apart
        LIVE_MESSAGE.validate_python({**json.loads(hello_text), "type": "state"})


def test_live_websocket_refuses_without_login(rig):
    client, _csrf, _peer = rig
    anonymous = TestClient(client.app)
    from starlette.websockets import WebSocketDisconnect

    with pytest.raises(WebSocketDisconnect) as info, anonymous.websocket_connect("/api/live") as ws:
        ws.receive_json()
    assert info.value.code == 4401
