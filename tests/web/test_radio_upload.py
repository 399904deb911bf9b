"""A 300-item mission uploaded and verified through the shore app over the simulator's SiK radio model at the
issue's settings (57.6 kbit/s serial, 120 ms more each way, 10 % packet loss in bursts of 3, the telemetry on the
same radio at the rates the app's stream governor asks for): the app's upload ends verified, and what the flight
controller holds -- read over a second, direct link -- is the mission sent, every item in place. The time it
takes is measured by ``python -m benchmarks radio``, not asserted here."""

from __future__ import annotations

import re
from pathlib import Path

from gcs.connection import Connection
from gcs.mission_transfer import MissionClient
from sim.process import free_udp_port, start_sim
from tests.web.conftest import app_state, log_in, make_client
from tests.web.shore import wait_for

HOME = (45.7745, 126.678)
RADIO = "radio=sik:latency_ms=120,loss=0.1,burst=3,seed=21"
WAYPOINTS = 299  # with the home item: 300 items


def test_a_300_item_mission_uploads_and_verifies_through_the_app_over_a_lossy_radio(tmp_path: Path):
    radio_port, direct_port = free_udp_port(), free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{radio_port},{RADIO}", f"udpin:127.0.0.1:{direct_port}"], home=HOME) as sim, \
            make_client(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{radio_port}"]) as client:  # fmt: skip
        csrf = log_in(client)

        def v() -> dict:
            r = client.get("/api/vehicles/1")
            return r.json() if r.status_code == 200 else {}

        # the radio heard and the mission read on connect done: an upload would wait for that read (409)
        wait_for(lambda: v().get("link", {}).get("txbuf") is not None and not v().get("mission_busy")
                 and (v().get("mission_held") or {}).get("read_at") is not None, 120.0,
                 "RADIO_STATUS and the mission read on connect")  # fmt: skip
        points = [(HOME[0] + 1e-5 * (i + 1), HOME[1] + (2e-5 if i % 2 else -2e-5) * (1 + i % 7))
                  for i in range(WAYPOINTS)]  # fmt: skip
        wps = [{"lat": lat, "lon": lon, "speed_m_s": None} for lat, lon in points]
        m = client.post("/api/missions", json={"name": "radio 300", "document": {"home": None, "waypoints": wps}},
                        headers=csrf)  # fmt: skip
        assert m.status_code in (200, 201), m.text
        r = client.post("/api/vehicles/1/upload", json={"mission_id": m.json()["id"]}, headers=csrf)
        assert r.status_code == 202, r.text
        wait_for(lambda: client.get("/api/vehicles/1/upload").json()["state"] != "running", 300.0, "the upload")
        job = client.get("/api/vehicles/1/upload").json()
        assert job["state"] == "done" and job["verified"] is True, job
        assert job["total"] == WAYPOINTS + 1 and job["sent"] == job["total"]
        report = app_state(client).ctx.fleet.boat(1).upload.report
        assert report.sent_ahead > 0  # the app sent ArduPilot items ahead of its requests

        with Connection(f"udpout:127.0.0.1:{direct_port}") as direct:
            direct.wait_vehicle(1, 30.0)
            held = MissionClient(direct, 1).download()
    assert len(held) == WAYPOINTS + 1
    for (lat, lon), item in zip(points, held[1:], strict=True):  # item 0 is the vehicle's home
        assert abs(item.x - lat) < 1e-7 and abs(item.y - lon) < 1e-7, (item, lat, lon)
    # the loss was real both ways (the simulator prints what its radio did on exit)
    found = re.search(r"radio on link 0: up frames=(\d+) lost=(\d+).*down frames=(\d+) lost=(\d+)", sim.stdout)
    assert found, f"no radio line in the simulator's output:\n{sim.stdout[-2000:]}"
    assert int(found[2]) > 0.05 * int(found[1]) and int(found[4]) > 0.05 * int(found[3]), found[0]
