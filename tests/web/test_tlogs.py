"""Telemetry logs end to end: a flight on the real simulator (``python -m sim`` over UDP) through the app records a
.tlog that pymavlink reads back (HEARTBEATs, positions in time order), listed with its mission, downloadable, with
a GPX 1.1 track that passes the schema, a CSV of the same points and a replay at those positions; readers can
read, nobody else; ids cannot name paths; and a real ``python -m web`` killed with SIGKILL leaves its log readable
up to the last flush, the next session writing a new file."""

from __future__ import annotations

import math
from contextlib import closing
from pathlib import Path

import pytest
from lxml import etree

from sim.process import free_udp_port, start_sim
from tests.web.conftest import PASSWORD, add_user, app_state, log_in, make_client
from tests.web.shore import login, start_shore, wait_for
from tests.web.test_tlog_recorder import gpx_schema, read_back

HOME = (45.7745, 126.678)
GPX = {"g": "http://www.topografix.com/GPX/1/1"}


def metres(a: tuple[float, float], b: tuple[float, float]) -> float:
    north = (a[0] - b[0]) * 111_320.0
    east = (a[1] - b[1]) * 111_320.0 * math.cos(math.radians(a[0]))
    return math.hypot(north, east)


def test_a_flight_through_the_app_is_recorded_listed_downloaded_and_exported(tmp_path: Path):
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0, home=HOME) as _sim, \
            make_client(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{port}"]) as client:  # fmt: skip
        csrf = log_in(client)
        wait_for(lambda: client.get("/api/vehicles/1").status_code == 200
                 and client.get("/api/vehicles/1").json()["lat_deg"] is not None, 30.0, "the simulator's position")
        wps = [{"lat": HOME[0] + 3e-4, "lon": HOME[1], "speed_m_s": None},
               {"lat": HOME[0] + 3e-4, "lon": HOME[1] + 4e-4, "speed_m_s": None}]  # fmt: skip
        m = client.post("/api/missions", json={"name": "log run", "document": {"home": None, "waypoints": wps}},
                        headers=csrf).json()  # fmt: skip
        assert client.post("/api/vehicles/1/upload", json={"mission_id": m["id"]}, headers=csrf).status_code == 202
        wait_for(lambda: client.get("/api/vehicles/1/upload").json()["state"] != "running", 60.0, "the upload")
        assert client.get("/api/vehicles/1/upload").json()["state"] == "done"
        start = client.get("/api/vehicles/1").json()
        assert client.post("/api/vehicles/1/commands/start_auto", headers=csrf).json()["ok"] is True

        def moved() -> float:
            v = client.get("/api/vehicles/1").json()
            return metres((v["lat_deg"], v["lon_deg"]), (start["lat_deg"], start["lon_deg"]))

        wait_for(lambda: moved() > 15.0, 120.0, "the boat to move 15 m")
        assert client.post("/api/vehicles/1/commands/hold", headers=csrf).json()["ok"] is True
        assert app_state(client).tlogs.flush_now()

        listing = client.get("/api/logs").json()
        assert listing["error"] is None and listing["dropped"] == 0
        assert listing["directory"] == str(tmp_path / "tlogs")
        (log,) = listing["logs"]
        assert log["system_id"] == 1 and log["recording"] is True and log["part"] == 0 and log["size"] > 1000
        assert log["mission"]["id"] == m["id"] and log["mission"]["version"] == 1
        assert log["mission"]["name"] == "log run" and log["start"] < log["end"]

        r = client.get(f"/api/logs/{log['id']}")
        assert r.status_code == 200 and r.headers["content-type"] == "application/octet-stream"
        assert len(r.content) == log["size"] and f'{log["id"]}.tlog' in r.headers["content-disposition"]
        copy = tmp_path / "download.tlog"
        copy.write_bytes(r.content)
        msgs = read_back(copy)
        assert msgs and not [x for x in msgs if x.get_type() == "BAD_DATA"]
        assert {x.get_srcSystem() for x in msgs} == {1}
        stamps = [x._timestamp for x in msgs]
        assert stamps == sorted(stamps)  # in the order received, stamped at reception
        beats = [x for x in msgs if x.get_type() == "HEARTBEAT" and x.get_srcComponent() == 1]
        fixes = [x for x in msgs if x.get_type() == "GLOBAL_POSITION_INT" and (x.lat, x.lon) != (0, 0)]
        assert len(beats) >= 5 and len(fixes) >= 20
        assert [f.time_boot_ms for f in fixes] == sorted(f.time_boot_ms for f in fixes)
        assert any(b.base_mode & 128 for b in beats)  # armed for the flight: the log saw it
        first, last = fixes[0], fixes[-1]
        assert metres((last.lat / 1e7, last.lon / 1e7), (first.lat / 1e7, first.lon / 1e7)) > 15.0

        gpx = client.get(f"/api/logs/{log['id']}/track.gpx")
        assert gpx.status_code == 200 and gpx.headers["content-type"].startswith("application/gpx+xml")
        doc = etree.fromstring(gpx.content)
        schema = gpx_schema()
        assert schema.validate(doc), schema.error_log
        points = doc.findall(".//g:trkpt", GPX)
        assert len(points) >= len(fixes)  # the log goes on growing while the boat is heard
        assert [float(p.get("lat")) for p in points[: len(fixes)]] == pytest.approx([f.lat / 1e7 for f in fixes],
                                                                                    abs=1e-7)  # fmt: skip
        csv = client.get(f"/api/logs/{log['id']}/track.csv")
        assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
        rows = csv.text.splitlines()
        assert rows[0].startswith("time_utc,unix_s,lat_deg,lon_deg") and len(rows) >= len(fixes) + 1
        assert [float(row.split(",")[3]) for row in rows[1: len(fixes) + 1]] == pytest.approx(
            [f.lon / 1e7 for f in fixes], abs=1e-7)

        # the replay's rows: at the live view's 5 Hz, each at the latest position pymavlink reads before it
        replay = client.get(f"/api/logs/{log['id']}/replay.json")
        assert replay.status_code == 200, replay.text
        data = replay.json()
        assert data["id"] == log["id"] and data["interval_s"] == pytest.approx(0.2) and data["undecodable"] == 0
        lat, lon = data["columns"].index("lat"), data["columns"].index("lon")
        rows = [r for r in data["rows"] if fixes[0]._timestamp <= r[0] <= fixes[-1]._timestamp]
        span = fixes[-1]._timestamp - fixes[0]._timestamp
        assert len(rows) >= 0.8 * 5.0 * span and [r[0] for r in rows] == sorted(r[0] for r in rows)
        for row in rows:
            latest = [f for f in fixes if f._timestamp <= row[0] + 1e-6][-1]
            assert (row[lat], row[lon]) == pytest.approx((latest.lat / 1e7, latest.lon / 1e7), abs=1e-7), row
        assert [m["text"] for m in data["messages"]][:1] and all(m["severity"] for m in data["messages"])

        # who may read, and ids that are not ids
        assert client.get("/api/logs/20260101T000000Z-abcdef-sys001-000").status_code == 404
        assert client.get("/api/logs/20260101T000000Z-abcdef-sys001-000/replay.json").status_code == 404
        assert client.get("/api/logs/..%2Fshore.sqlite3/replay.json").status_code in (404, 422)
        for bad in ("..%2F..%2Fshore.sqlite3", "..%2Fshore.sqlite3", "shore.sqlite3", f"{log['id']}.tlog",
                    f"{log['id']}%00"):  # fmt: skip
            r = client.get(f"/api/logs/{bad}")
            assert r.status_code in (404, 422) and r.json()["detail"], bad
            assert b"SQLite format" not in r.content
        add_user(client, csrf, "watcher", "viewer")
        client.post("/api/auth/logout", headers=csrf)
        client.cookies.clear()
        assert client.get("/api/logs").status_code == 401
        assert client.get(f"/api/logs/{log['id']}/track.gpx").status_code == 401
        assert client.get(f"/api/logs/{log['id']}/replay.json").status_code == 401
        log_in(client, "watcher", PASSWORD)
        assert [x["id"] for x in client.get("/api/logs").json()["logs"]] == [log["id"]]
        assert client.get(f"/api/logs/{log['id']}").status_code == 200


def test_a_killed_app_leaves_its_log_readable_and_the_next_session_starts_a_new_file(tmp_path: Path):
    db = tmp_path / "shore.sqlite3"
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0, home=HOME) as _sim:
        with start_shore(db, [f"udpout:127.0.0.1:{port}"]) as shore, closing(login(shore.url)) as api:

            def logs() -> list[dict]:
                return api.get("/api/logs").json()["logs"]

            wait_for(lambda: logs() != [] and logs()[0]["size"] > 20_000, 60.0, "20 kB of log flushed")
            (before,) = logs()
            shore.kill()  # SIGKILL: no close, no last flush
        path = tmp_path / "tlogs" / f"{before['id']}.tlog"
        data = path.read_bytes()
        assert len(data) >= before["size"]  # everything up to the flush the app reported is on disk
        flushed = tmp_path / "flushed.tlog"
        flushed.write_bytes(data[: before["size"]])
        msgs = read_back(flushed)
        assert len(msgs) > 100 and not [x for x in msgs if x.get_type() == "BAD_DATA"]
        assert "HEARTBEAT" in {x.get_type() for x in msgs} and "GLOBAL_POSITION_INT" in {x.get_type() for x in msgs}
        whole = read_back(path)  # the file as the kill left it (a record may be cut at its very end)
        assert len(whole) >= len(msgs) and not [x for x in whole[: len(msgs)] if x.get_type() == "BAD_DATA"]

        with start_shore(db, [f"udpout:127.0.0.1:{port}"]) as again, closing(login(again.url)) as api:

            def listed() -> list[dict]:
                return api.get("/api/logs").json()["logs"]

            wait_for(lambda: len(listed()) == 2 and listed()[0]["size"] > 0, 60.0, "the new session's log")
            new, old = listed()  # newest first
            assert old["id"] == before["id"] and old["recording"] is False and old["size"] == len(data)
            assert new["recording"] is True and new["session"] != old["session"] and new["system_id"] == 1
            assert read_back(tmp_path / "tlogs" / f"{old['id']}.tlog")  # untouched by the new session
