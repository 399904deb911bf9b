"""What the shore app does to a real boat when something goes wrong, against real processes over UDP: the simulator
(``python -m sim``) and the real MPC companion (``python -m autopilot run``, yaw-rate back-end), the app in-process.

* A mission far from the boat is refused at upload with the distance and the limit named; nothing is sent, and the
  boat keeps the mission it held (read back from it, and in the app's held copy).
* A Start MPC that fails after arming (the companion refuses a mission 150 km from home, uploaded by another ground
  station) ends with the boat disarmed in HOLD; the answer carries the companion's own reason, the items it skipped,
  and says what was undone; the command log has the undo rows.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from autopilot.companion.process import start_companion
from gcs import Connection, Vehicle
from sim.process import free_udp_port, start_sim
from tests.web.conftest import log_in, make_client
from tests.web.shore import wait_for
from usvcore.geo import LocalFrame
from web.missions import MissionDocument, to_items

HOME = (45.7745, 126.678)
FRAME = LocalFrame(*HOME)
#: the companion's stale-telemetry guard is 0.5 s of wall time; two loaded cores can hold a process up that long
COMPANION_OVERRIDES = ["timeouts.telemetry_stale_s=2.0"]


def document(*north_east: tuple[float, float]) -> dict:
    waypoints = [dict(zip(("lat", "lon"), FRAME.to_wgs84(n, e), strict=True)) for n, e in north_east]
    return {"home": {"lat": HOME[0], "lon": HOME[1]}, "waypoints": waypoints}


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> Iterator[tuple[TestClient, dict, Vehicle]]:
    """(app client, its CSRF header, another ground station's Vehicle on its own link)."""
    shore_port, companion_port, other_port = free_udp_port(), free_udp_port(), free_udp_port()
    tmp = Path(tmp_path_factory.mktemp("txn"))
    links = [f"udpin:127.0.0.1:{p}" for p in (shore_port, companion_port, other_port)]
    with start_sim(links, speedup=5.0, home=HOME) as _sim, \
            start_companion(f"udpout:127.0.0.1:{companion_port}", backend="yaw-rate", log_dir=tmp,
                            overrides=COMPANION_OVERRIDES) as _companion, \
            Connection(f"udpout:127.0.0.1:{other_port}") as other_conn, \
            make_client(tmp / "shore.sqlite3", [f"udpout:127.0.0.1:{shore_port}"]) as client:  # fmt: skip
        other = Vehicle.wait(other_conn, timeout_s=30)
        try:
            csrf = log_in(client)
            wait_for(lambda: client.get("/api/vehicles").json() != [], 30.0, "the simulator's HEARTBEAT")
            wait_for(lambda: vehicle(client)["lat_deg"] is not None, 30.0, "a position")
            wait_for(lambda: vehicle(client)["companion"]["present"], 30.0, "the companion's HEARTBEAT")
            yield client, csrf, other
        finally:
            other.close()


def vehicle(client: TestClient) -> dict:
    return client.get("/api/vehicles/1").json()


def save(client: TestClient, csrf: dict, name: str, doc: dict) -> dict:
    r = client.post("/api/missions", json={"name": name, "document": doc}, headers=csrf)
    assert r.status_code == 201, r.text
    return r.json()


def test_a_far_mission_is_refused_at_upload_naming_the_distance_and_the_boat_keeps_its_mission(rig):
    client, csrf, other = rig
    near = save(client, csrf, "near", document((40, 0), (40, 40), (0, 40)))
    assert client.post("/api/vehicles/1/upload", json={"mission_id": near["id"]}, headers=csrf).status_code == 202
    wait_for(lambda: client.get("/api/vehicles/1/upload").json()["state"] != "running", 60.0, "the upload")
    assert client.get("/api/vehicles/1/upload").json()["state"] == "done"
    held_before = client.get("/api/vehicles/1/mission/held").json()
    assert held_before["why"].endswith("verified") and len(held_before["document"]["waypoints"]) == 3

    far_away = [{"lat": 0.0, "lon": 95.0}, {"lat": 0.0, "lon": 95.01}]  # about 5,940 km from the boat
    far = save(client, csrf, "far", {"home": None, "waypoints": far_away})
    r = client.post("/api/vehicles/1/upload", json={"mission_id": far["id"]}, headers=csrf)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert "waypoint 1 is 5,9" in detail and "km from the boat (limit 5,000 m, max_distance_from_vehicle_m)" in detail
    assert "nothing was sent" in detail
    row = client.get("/api/commands?limit=1").json()[0]
    assert row["command"] == "upload" and row["ok"] is False and "km from the boat" in row["answer"]
    # the boat still holds the near mission: read from it by another ground station, and the app's held copy
    held = other.missions.download()
    assert len(held) == 4 and held[1].x == pytest.approx(near["document"]["waypoints"][0]["lat"], abs=1e-6)
    assert client.get("/api/vehicles/1/mission/held").json()["revision"] == held_before["revision"]


def test_a_start_mpc_refused_after_arming_ends_disarmed_in_hold_with_the_companions_reason(rig):
    client, csrf, other = rig
    # another ground station loads a mission 150 km north of home: the companion skips every waypoint as too far
    far = MissionDocument.model_validate(document((150_000, 0), (150_000, 200), (150_200, 200)))
    other.missions.upload(to_items(far))
    client.post("/api/vehicles/1/commands/hold", headers=csrf)
    wait_for(lambda: vehicle(client)["mode"] == "HOLD" and vehicle(client)["armed"] is False, 15.0, "disarmed in HOLD")
    first_row = client.get("/api/commands?limit=1").json()[0]["id"]

    answers: list[str] = []

    def refused_for_the_mission() -> bool:
        # the companion may first refuse for a position not yet fresh: any refusal must end disarmed in HOLD
        r = client.post("/api/vehicles/1/commands/start_mpc", headers=csrf)
        assert r.status_code == 409, r.text
        answers.append(r.json()["detail"])
        wait_for(lambda: vehicle(client)["armed"] is False and vehicle(client)["mode"] == "HOLD", 15.0,
                 f"disarmed in HOLD after {answers[-1]!r}")  # fmt: skip
        return "km from home" in answers[-1]

    wait_for(refused_for_the_mission, 90.0, "the companion's refusal of the far mission", interval_s=1.0)
    detail = answers[-1]
    assert "MISSION_START" in detail and "companion: not engaged: mission: no waypoint with a position" in detail
    assert "item 1 (NAV_WAYPOINT): 150 km from home: skipped" in detail
    assert detail.endswith("; disarmed and set HOLD")
    v = vehicle(client)
    assert v["armed"] is False and v["mode"] == "HOLD"
    rows = [r for r in client.get("/api/commands?limit=50").json() if r["id"] > first_row][::-1][-6:]
    assert [(r["detail"], r["ok"]) for r in rows] == [
        ("step 1/4: companion back-end (component 191's HEARTBEAT)", True), ("step 2/4: mode GUIDED", True),
        ("step 3/4: arm", True), ("step 4/4: MISSION_START to component 191", False),
        ("undo: disarm (forced)", True), ("undo: mode HOLD", True)]  # fmt: skip
    assert "150 km from home" in rows[3]["answer"]
    texts = [t["text"] for t in vehicle(client)["companion"]["texts"]]
    assert any("150 km from home: skipped" in t for t in texts), texts
