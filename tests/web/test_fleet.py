"""Several boats (two simulator processes, system ids 1 and 2, on two links) in one app: told apart by system id,
each with its own link state; a boat that goes silent raises the LINK LOST alarm while the other stays fine;
EMERGENCY STOP of all reaches both. A stuck WebSocket client and a running upload do not hold up the stop."""

from __future__ import annotations

import json
import socket
import time
from contextlib import ExitStack, closing
from pathlib import Path

from sim.params import FILE_VERSION
from sim.process import free_udp_port, start_sim
from tests.web.shore import login, start_shore, wait_for

HOME = (45.7745, 126.678)


def test_two_boats_lost_link_alarm_and_stop_all(tmp_path: Path):
    ports = [free_udp_port(), free_udp_port()]
    params = tmp_path / "boat2.json"
    params.write_text(json.dumps({"version": FILE_VERSION, "params": {"SYSID_THISMAV": 2}}))
    with ExitStack() as stack:
        stack.enter_context(start_sim([f"udpin:127.0.0.1:{ports[0]}"], speedup=2.0, home=HOME))
        second = stack.enter_context(start_sim([f"udpin:127.0.0.1:{ports[1]}"], speedup=2.0, home=HOME,
                                               params=params))  # fmt: skip
        shore = stack.enter_context(start_shore(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{p}" for p in ports]))
        api = stack.enter_context(closing(login(shore.url)))
        wait_for(lambda: [v["system_id"] for v in api.get("/api/vehicles").json()] == [1, 2], 30.0, "both boats")
        wait_for(lambda: all(v["alarms"] == [] for v in api.get("/api/vehicles").json()), 30.0, "fresh telemetry")
        for sid in (1, 2):
            api.post(f"/api/vehicles/{sid}/commands/set_mode", json={"mode": "MANUAL"})
            assert api.post(f"/api/vehicles/{sid}/commands/arm").json()["ok"]
        stops = api.post("/api/estop").json()
        assert [(s["system_id"], s["acked"]) for s in stops] == [(1, True), (2, True)]
        wait_for(lambda: not any(v["armed"] for v in api.get("/api/vehicles").json()), 10.0, "both disarmed")

        second.process.kill()  # boat 2 goes silent
        second.process.wait(10)
        wait_for(lambda: api.get("/api/vehicles/2").json()["link"]["state"] == "lost", 20.0, "boat 2's link LOST")
        assert any("LINK LOST" in a for a in api.get("/api/vehicles/2").json()["alarms"])
        assert api.get("/api/vehicles/1").json()["link"]["state"] == "connected"
        assert api.get("/api/vehicles/1").json()["alarms"] == []
        answer = api.post("/api/vehicles/2/estop").json()  # still answers, saying it was not acknowledged
        assert answer["acked"] is False and answer["system_id"] == 2


def test_stop_is_not_held_up_by_a_stuck_websocket_or_an_upload(tmp_path: Path):
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0, home=HOME) as _sim, \
            start_shore(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{port}"]) as shore, \
            closing(login(shore.url)) as api:  # fmt: skip
        wait_for(lambda: api.get("/api/vehicles").json() != [], 30.0, "the boat")
        token = api.post("/api/auth/tokens", json={"name": "t"}).json()["token"]
        host, http_port = "127.0.0.1", int(shore.url.rsplit(":", 1)[1])
        stuck = []
        for _ in range(3):  # WebSocket clients that complete the handshake, then never read a byte
            s = socket.create_connection((host, http_port))
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            s.sendall((f"GET /api/live?token={token} HTTP/1.1\r\nHost: {host}:{http_port}\r\nUpgrade: websocket\r\n"
                       "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                       "Sec-WebSocket-Version: 13\r\n\r\n").encode())  # fmt: skip
            stuck.append(s)
        time.sleep(3.0)  # their buffers fill
        wps = [{"lat": HOME[0] + 1e-5 * i, "lon": HOME[1], "speed_m_s": None} for i in range(1000)]
        mission = api.post("/api/missions", json={"name": "big", "document": {"home": None, "waypoints": wps}}).json()
        api.post("/api/vehicles/1/commands/set_mode", json={"mode": "MANUAL"})
        api.post("/api/vehicles/1/commands/arm")
        assert api.post("/api/vehicles/1/upload", json={"mission_id": mission["id"]}).status_code == 202
        wait_for(lambda: api.get("/api/vehicles/1/upload").json()["sent"] >= 30, 30.0, "the upload under way")
        answer = api.post("/api/vehicles/1/estop").json()
        assert answer["acked"] is True
        acked_at = answer["requested_at"] + answer["ack_latency_ms"] / 1000.0
        wait_for(lambda: api.get("/api/vehicles/1/upload").json()["state"] != "running", 120.0, "the upload's end")
        assert acked_at < api.get("/api/vehicles/1/upload").json()["finished_at"]
        wait_for(lambda: api.get("/api/vehicles/1/estop").json()["disarm_confirmed"] is True, 10.0, "disarmed")
        with closing(login(shore.url)) as other:  # the app still serves everyone else
            assert other.get("/api/vehicles/1").json()["armed"] is False
        for s in stuck:
            s.close()
