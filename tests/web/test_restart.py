"""The app killed (SIGKILL, a real ``python -m web`` process) in the middle of edits and of an upload, then started
again on the same database: every mission version it answered for and the command log are intact."""

from __future__ import annotations

import sqlite3
import threading
from contextlib import closing
from pathlib import Path

import httpx

from sim.process import free_udp_port, start_sim
from tests.web.shore import login, start_shore, wait_for

HOME = (45.7745, 126.678)


def doc(n: int, count: int = 3) -> dict:
    """A mission document as the app stores it (no fence, no rally points)."""
    return {"home": None, "waypoints": [{"lat": HOME[0] + 1e-5 * (n + i), "lon": HOME[1], "speed_m_s": None}
                                        for i in range(count)],
            "fence": {"polygons": [], "circles": []}, "rally": []}  # fmt: skip


def integrity(db: Path) -> str:
    with closing(sqlite3.connect(db)) as conn:
        return conn.execute("PRAGMA integrity_check").fetchone()[0]


def test_killed_mid_edit_keeps_every_answered_version(tmp_path: Path):
    db = tmp_path / "shore.sqlite3"
    answered: dict[int, list[int]] = {}  # mission id -> versions the app said it saved
    with start_shore(db, []) as shore, closing(login(shore.url)) as api:
        ids = [api.post("/api/missions", json={"name": f"m{k}", "document": doc(0)}).json()["id"] for k in range(3)]
        for mid in ids:
            answered[mid] = [1]
        stop = threading.Event()

        def edit(mid: int) -> None:
            with closing(login(shore.url)) as mine:
                n = 1
                while not stop.is_set():
                    n += 1
                    try:
                        r = mine.put(f"/api/missions/{mid}", json={"name": f"m{mid} v{n}", "document": doc(n)})
                    except httpx.HTTPError:
                        return  # the app is gone
                    if r.status_code == 200:
                        answered[mid].append(r.json()["version"])

        editors = [threading.Thread(target=edit, args=(mid,)) for mid in ids]
        for t in editors:
            t.start()
        wait_for(lambda: sum(len(v) for v in answered.values()) > 30, 60.0, "30 saved versions")
        shore.kill()  # SIGKILL while the editors are writing
        stop.set()
        for t in editors:
            t.join(30)
    assert integrity(db) == "ok"
    with start_shore(db, []) as again, closing(login(again.url)) as api:
        for mid, versions in answered.items():
            stored = api.get(f"/api/missions/{mid}/versions").json()
            kept = [v["version"] for v in stored]
            assert set(versions) <= set(kept), (mid, versions, kept)
            assert kept == list(range(1, len(kept) + 1))  # no hole, nothing half-written
            for v in versions[-3:]:
                m = api.get(f"/api/missions/{mid}?version={v}").json()
                assert m["document"] == doc(0 if v == 1 else v) and m["name"] == (f"m{ids.index(mid)}" if v == 1
                                                                                 else f"m{mid} v{v}")  # fmt: skip


def test_killed_mid_upload_keeps_missions_and_command_log(tmp_path: Path):
    db = tmp_path / "shore.sqlite3"
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0, home=HOME) as _sim:
        with start_shore(db, [f"udpout:127.0.0.1:{port}"]) as shore, closing(login(shore.url)) as api:
            wait_for(lambda: api.get("/api/vehicles").json() != [], 30.0, "the simulator")
            assert api.post("/api/vehicles/1/commands/hold").status_code == 200
            m = api.post("/api/missions", json={"name": "long", "document": doc(0, 1500)}).json()
            assert api.post("/api/vehicles/1/upload", json={"mission_id": m["id"]}).status_code == 202
            wait_for(lambda: api.get("/api/vehicles/1/upload").json()["sent"] >= 50, 60.0, "the upload under way")
            assert api.get("/api/vehicles/1/upload").json()["state"] == "running"
            shore.kill()
        assert integrity(db) == "ok"
        with start_shore(db, [f"udpout:127.0.0.1:{port}"]) as again, closing(login(again.url)) as api:
            back = api.get(f"/api/missions/{m['id']}").json()
            assert back["document"] == doc(0, 1500) and back["version"] == 1
            log = api.get("/api/commands").json()
            upload, hold = log[0], log[1]
            assert (hold["command"], hold["ok"]) == ("hold", True)
            # the killed process never heard the end: not left "sent" for ever
            assert upload["command"] == "upload" and upload["ok"] is False
            assert upload["answer"] == "interrupted (the app stopped)"
            # the app works again: the same mission uploads to the end
            wait_for(lambda: api.get("/api/vehicles").json() != [], 30.0, "the simulator again")
            assert api.post("/api/vehicles/1/upload", json={"mission_id": m["id"]}).status_code == 202
            wait_for(lambda: api.get("/api/vehicles/1/upload").json()["state"] != "running", 120.0, "the upload")
            assert api.get("/api/vehicles/1/upload").json()["state"] == "done"
