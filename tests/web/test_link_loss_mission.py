"""Link loss and return in the middle of a mission, through the real simulator behind its SiK radio model (and a
proxy that cuts the link outright): the flight controller's GCS failsafe (FS_GCS_ENABLE 1, FS_ACTION 2) holds the
boat; when the link is back the page's gap report says what happened (AUTO before, HOLD after, the item held, the
flight controller's texts that got through); Resume continues from the held item, each step in the command log."""

from __future__ import annotations

import time
from pathlib import Path

from sim.process import free_udp_port, start_sim
from tests.lossy_proxy import LossyProxy
from tests.web.conftest import app_state, log_in, make_client
from tests.web.shore import wait_for

HOME = (45.7745, 126.678)
#: the radio's bandwidth, buffer and latency but no random loss: the one STATUSTEXT the flight controller sends on
#: the link's return ("GCS Failsafe Cleared") must reach the report this test reads (test_link_quality: lossy)
RADIO = "radio=sik:latency_ms=120,loss=0,seed=5"
OUTAGE_AFTER_LOST_S = 3.0  # the link stays cut this long after the app has called it lost
#: the boat flies its legs at 3x: the failsafe, the app's link states and the gap are timed on the wall clock, and
#: the app's stream governor brings the faster streams down to what the radio carries (test_full_stack_radio: 3x)
SPEEDUP = 3.0


def test_failsafe_holds_the_gap_is_reported_and_resume_continues_from_the_held_item(tmp_path: Path):
    sim_port, proxy_port = free_udp_port(), free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{sim_port},{RADIO}"], speedup=SPEEDUP, home=HOME) as _sim, \
            LossyProxy(proxy_port, sim_port, lifetime_s=600.0) as proxy, \
            make_client(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{proxy_port}"]) as client:  # fmt: skip
        csrf = log_in(client)

        def v() -> dict:
            r = client.get("/api/vehicles/1")
            return r.json() if r.status_code == 200 else {}

        # the mission read on connect runs first: an upload waits for it (409 "already running")
        wait_for(lambda: v().get("lat_deg") is not None and (v().get("mission_held") or {}).get("read_at") is not None
                 and not v().get("mission_busy"), 90.0, "the simulator's position and its mission read")  # fmt: skip
        boat = app_state(client).ctx.fleet.boat(1)
        assert boat.vehicle.params.set("FS_GCS_ENABLE", 1).value == 1  # Rover's GCS failsafe on; FS_ACTION 2 is HOLD
        # 15 m legs: the boat is still on its way when the link is cut and when it resumes
        wps = [{"lat": HOME[0] + 1.35e-4 * (i + 1), "lon": HOME[1] + (1.35e-4 if i % 2 else 0.0), "speed_m_s": None}
               for i in range(12)]  # fmt: skip
        m = client.post("/api/missions", json={"name": "gap run", "document": {"home": None, "waypoints": wps}},
                        headers=csrf).json()  # fmt: skip
        assert client.post("/api/vehicles/1/upload", json={"mission_id": m["id"]}, headers=csrf).status_code == 202
        wait_for(lambda: client.get("/api/vehicles/1/upload").json()["state"] != "running", 120.0, "the upload")
        assert client.get("/api/vehicles/1/upload").json()["state"] == "done"
        r = client.post("/api/vehicles/1/commands/start_auto", headers=csrf)
        assert r.status_code == 200 and r.json()["ok"] is True, r.text
        wait_for(lambda: (v().get("mission_seq") or 0) >= 3, 120.0, "the boat past its second waypoint")

        proxy.set_drop(1.0)  # the link is gone, both ways: our HEARTBEAT no longer reaches the boat
        wait_for(lambda: v()["link"]["state"] == "lost", 30.0, "the app to call the link lost")
        assert v()["link"]["gap"]["open"] is True
        started = time.monotonic()
        while time.monotonic() - started < OUTAGE_AFTER_LOST_S:  # the outage goes on (its length is the point)
            time.sleep(0.5)
        proxy.set_drop(0.0)

        wait_for(lambda: v()["link"]["state"] == "regained" and v()["mode"] == "HOLD"
                 and v()["link"]["gap"]["after"]["mode"] == "HOLD", 60.0, "the link back, in HOLD")  # fmt: skip
        wait_for(lambda: any("Failsafe Cleared" in t["text"] for t in v()["link"]["gap"]["texts"]), 30.0,
                 "the flight controller's texts after the gap")  # fmt: skip
        gap = v()["link"]["gap"]
        assert gap["open"] is False and gap["before"]["mode"] == "AUTO" and gap["before"]["armed"] is True
        assert gap["duration_s"] >= 5.0 + OUTAGE_AFTER_LOST_S
        held = gap["resume_item"]
        assert held is not None and held >= gap["before"]["mission_seq"] >= 3
        assert gap["mission_current"] and gap["mission_current"][-1]["seq"] == held
        wait_for(lambda: (v().get("speed_m_s") or 0.0) < 0.3, 60.0, "the boat to stop in HOLD")
        assert v()["mission_seq"] == held and v()["armed"] is True

        r = client.post("/api/vehicles/1/commands/resume", headers=csrf)
        assert r.status_code == 200 and r.json()["ok"] is True, r.text
        assert v()["mode"] == "AUTO"
        seqs: list[int] = []

        def past_held() -> bool:
            seqs.append(v()["mission_seq"])
            return seqs[-1] > held

        wait_for(past_held, 120.0, f"the boat past item {held}")
        assert min(seqs) >= held, f"the mission went back from item {held}: {seqs}"
        log = client.get("/api/commands?limit=2").json()  # newest first: AUTO, then the held item made current
        assert [(row["command"], row["ok"]) for row in log] == [("resume", True), ("resume", True)]
        assert log[1]["detail"] == f"step 1/2: current item {held} (where the boat holds)"
        assert log[0]["detail"] == "step 2/2: AUTO"
