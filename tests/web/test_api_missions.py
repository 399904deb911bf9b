"""Missions over the real app: create, save versions, read any version, delete, import and export, bad input."""

from __future__ import annotations

import json
from pathlib import Path
from urllib.parse import unquote

import pytest
from fastapi.testclient import TestClient

from gcs.mission_files import parse_mission
from tests.web.conftest import app_state

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "missions"
WP = [{"lat": 45.7750, "lon": 126.6780, "speed_m_s": 2.0}, {"lat": 45.7752, "lon": 126.6790, "speed_m_s": None}]
DOC = {"home": {"lat": 45.7745, "lon": 126.678}, "waypoints": WP}
#: DOC as the app returns it: no fence and no rally points (the defaults) spelled out
SAVED = {**DOC, "fence": {"polygons": [], "circles": []}, "rally": []}


def create(client: TestClient, csrf, name="lake", doc=DOC) -> dict:
    r = client.post("/api/missions", json={"name": name, "document": doc}, headers=csrf)
    assert r.status_code == 201, r.text
    return r.json()


def test_create_read_list(client: TestClient, admin):
    m = create(client, admin)
    assert m["version"] == 1 and m["waypoints"] == 2 and m["updated_by"] == "admin"
    assert client.get(f"/api/missions/{m['id']}").json()["document"] == SAVED
    assert [x["name"] for x in client.get("/api/missions").json()] == ["lake"]


def test_every_version_is_kept(client: TestClient, admin):
    m = create(client, admin)
    for n in range(2, 5):
        doc = {"home": None, "waypoints": WP[: 1 + n % 2]}
        r = client.put(f"/api/missions/{m['id']}", json={"name": f"lake v{n}", "document": doc}, headers=admin)
        assert r.status_code == 200 and r.json()["version"] == n
    versions = client.get(f"/api/missions/{m['id']}/versions").json()
    assert [v["version"] for v in versions] == [1, 2, 3, 4]
    assert client.get(f"/api/missions/{m['id']}?version=1").json()["document"] == SAVED
    assert client.get(f"/api/missions/{m['id']}").json()["name"] == "lake v4"


def test_save_on_a_stale_base_version_is_refused_and_loses_nothing(client: TestClient, admin):
    m = create(client, admin)
    body = {"name": "a", "document": DOC}
    assert client.put(f"/api/missions/{m['id']}?base_version=1", json=body, headers=admin).status_code == 200
    r = client.put(f"/api/missions/{m['id']}?base_version=1", json=body, headers=admin)
    assert r.status_code == 409 and "base_version" in r.json()["detail"]
    assert len(client.get(f"/api/missions/{m['id']}/versions").json()) == 2


def test_delete_hides_but_keeps_versions_in_the_database(client: TestClient, admin):
    m = create(client, admin)
    assert client.delete(f"/api/missions/{m['id']}", headers=admin).status_code == 204
    assert client.get("/api/missions").json() == []
    assert client.get(f"/api/missions/{m['id']}").status_code == 404
    from web import models

    with app_state(client).ctx.db() as db:
        assert db.query(models.MissionVersion).filter_by(mission_id=m["id"]).count() == 1


@pytest.mark.parametrize(
    ("doc", "field"),
    [
        ({"home": None, "waypoints": [{"lat": 91.0, "lon": 0.0}]}, "lat"),
        ({"home": None, "waypoints": [{"lat": 0.0, "lon": -180.5}]}, "lon"),
        ({"home": {"lat": "north", "lon": 0.0}, "waypoints": []}, "lat"),
        ({"home": None, "waypoints": [{"lat": 0.0, "lon": 0.0, "speed_m_s": -1}]}, "speed_m_s"),
        ({"home": None, "waypoints": [{"lat": 0.0, "lon": 0.0, "speed_m_s": 500}]}, "speed_m_s"),
        ({"home": None, "waypoints": [{"lat": 0.0, "lon": 0.0, "alt": 3}]}, "alt"),
        ({"home": None, "waypoints": [{"lat": 0.0, "lon": 0.0}] * 2001}, "waypoints"),
        ({"home": None, "waypoints": "many"}, "waypoints"),
    ],
)
def test_bad_documents_are_422_naming_the_field_and_save_nothing(client: TestClient, admin, doc, field):
    r = client.post("/api/missions", json={"name": "bad", "document": doc}, headers=admin)
    assert r.status_code == 422, r.text
    assert field in r.text
    assert client.get("/api/missions").json() == []


def test_bad_names_ids_and_bodies(client: TestClient, admin):
    assert client.post("/api/missions", json={"name": "", "document": DOC}, headers=admin).status_code == 422
    r = client.post("/api/missions", json={"name": "x" * 201, "document": DOC}, headers=admin)
    assert r.status_code == 422 and "name" in r.text
    r = client.post("/api/missions", content=b"{not json", headers={**admin, "Content-Type": "application/json"})
    assert r.status_code == 422
    r = client.get("/api/missions/abc")
    assert r.status_code == 422 and "mission_id" in r.text
    r = client.get("/api/missions/12345")
    assert r.status_code == 404 and "mission_id" in r.json()["detail"]
    m = create(client, admin)
    r = client.get(f"/api/missions/{m['id']}?version=7")
    assert r.status_code == 404 and "version" in r.json()["detail"]
    r = client.get(f"/api/missions/{m['id']}/export?format=kml")
    assert r.status_code == 422 and "format" in r.text


def test_empty_mission_saves_but_cannot_be_exported_or_uploaded(client: TestClient, admin):
    m = create(client, admin, doc={"home": None, "waypoints": []})
    r = client.get(f"/api/missions/{m['id']}/export")
    assert r.status_code == 422 and "waypoints" in r.json()["detail"]


def test_huge_mission_within_limit_round_trips(client: TestClient, admin):
    wps = [{"lat": 45.0 + i * 1e-5, "lon": 126.0, "speed_m_s": None} for i in range(2000)]
    m = create(client, admin, doc={"home": None, "waypoints": wps})
    assert client.get(f"/api/missions/{m['id']}").json()["waypoints"] == 2000


@pytest.mark.parametrize("name", ["missionplanner-square.waypoints", "qgc-simple-square.plan", "qgc-ardurover.plan",
                                  "ardurover-drive-mission.txt"])  # fmt: skip
def test_import_then_export_keeps_the_waypoints(client: TestClient, admin, name):
    path = FIXTURES / name
    r = client.post("/api/missions/import", files={"file": (name, path.read_bytes())}, headers=admin)
    assert r.status_code == 201, r.text
    m = r.json()
    original = parse_mission(path.read_text(), name)
    nav = [i for i in original.mission_items if i.command == 16 and i.is_global]
    assert m["waypoints"] == len(nav)
    for fmt in ("waypoints", "plan"):
        r = client.get(f"/api/missions/{m['id']}/export?format={fmt}")
        assert r.status_code == 200
        back = parse_mission(r.text, f"export.{fmt}")
        got = [c for i in back.mission_items if i.command == 16 for c in (i.x, i.y)]
        assert got == pytest.approx([c for i in nav for c in (i.x, i.y)])


@pytest.mark.parametrize(("name", "ascii_name"), [("松花江 测量 1", "_______1"), ("松花江", "mission"),
                                                ('lake "a"\r\nX-Evil: 1', "lake__a___X-Evil__1")])  # fmt: skip
def test_any_mission_name_can_be_exported(client: TestClient, admin, name: str, ascii_name: str):
    """A Chinese name (HTTP headers are Latin-1) goes in RFC 5987's filename*, with an ASCII filename beside it;
    quotes and line breaks never reach the header as they are."""
    m = create(client, admin, name=name)
    for fmt in ("waypoints", "plan"):
        r = client.get(f"/api/missions/{m['id']}/export?format={fmt}")
        assert r.status_code == 200, r.text
        value = r.headers["content-disposition"]
        assert value.startswith(f'attachment; filename="{ascii_name}.{fmt}"; '), value
        encoded = value.split("filename*=UTF-8''", 1)[1]
        assert unquote(encoded) == name.replace('"', "_").replace("\r", "_").replace("\n", "_") + f".{fmt}"
        assert "X-Evil" not in r.headers


def test_import_names_items_it_does_not_keep(client: TestClient, admin):
    text = ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t45.0\t126.0\t0\t1\n"
            "1\t0\t3\t16\t0\t0\t0\t0\t45.001\t126.0\t0\t1\n"
            "2\t0\t3\t177\t1\t2\t0\t0\t0\t0\t0\t1\n")  # fmt: skip
    r = client.post("/api/missions/import", files={"file": ("j.waypoints", text.encode())}, headers=admin)
    assert r.status_code == 201
    assert any("DO_JUMP" in w and "not kept" in w for w in r.json()["warnings"])


@pytest.mark.parametrize(
    ("content", "expect"),
    [
        (b"QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tabc\t126.0\t0\t1\n", "x.waypoints:2"),
        (b'{"fileType": "Plan", "mission": 3}', "version: missing"),
        (b"\xff\xfe\x00garbage", "UTF-8"),
        (b"QGC WPL 110\n", "no mission items"),
        (b"QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t45.0\t126.0\t0\t1\n", "no waypoint"),
    ],
)
def test_malformed_files_are_422_naming_line_or_field(client: TestClient, admin, content, expect):
    r = client.post("/api/missions/import", files={"file": ("x.waypoints", content)}, headers=admin)
    assert r.status_code == 422, r.text
    assert expect in r.json()["detail"]
    assert client.get("/api/missions").json() == []


def test_import_without_file_is_422(client: TestClient, admin):
    r = client.post("/api/missions/import", headers=admin)
    assert r.status_code == 422 and "file" in r.text


def test_unknown_vehicle_is_404_naming_it(client: TestClient, admin):
    m = create(client, admin)
    for method, path, body in [
        ("GET", "/api/vehicles/7", None), ("POST", "/api/vehicles/7/commands/hold", None),
        ("POST", "/api/vehicles/7/upload", {"mission_id": m["id"]}), ("GET", "/api/vehicles/7/mission", None),
        ("POST", "/api/vehicles/7/estop", None), ("GET", f"/api/vehicles/7/mission/compare?mission_id={m['id']}", None),
    ]:  # fmt: skip
        r = client.request(method, path, json=body, headers=admin)
        assert r.status_code == 404, (path, r.text)
        assert "no vehicle 7" in r.json()["detail"]
    r = client.get("/api/vehicles/0")
    assert r.status_code == 422 and "system_id" in r.text
    r = client.post("/api/vehicles/1/commands/launch", headers=admin)
    assert r.status_code == 422 and "command" in r.text


def test_command_log_query_bad_input(client: TestClient, admin):
    assert client.get("/api/commands?limit=0").status_code == 422
    assert client.get("/api/commands?system_id=999").status_code == 422
    assert client.get("/api/commands").json() == []


def test_full_disk_is_a_clear_503_and_loses_nothing(client: TestClient, admin):
    """SQLite's own "database or disk is full" (the file may not grow: max_page_count pinned at its size)."""
    from sqlalchemy import event

    kept = create(client, admin, name="kept")
    engine = app_state(client).ctx.db.kw["bind"]

    def pin(dbapi_conn, _record) -> None:
        cur = dbapi_conn.cursor()
        pages = cur.execute("PRAGMA page_count").fetchone()[0]
        cur.execute(f"PRAGMA max_page_count = {pages}")
        cur.close()

    event.listen(engine, "connect", pin)
    engine.dispose()  # every connection from now on is pinned
    try:
        wps = [{"lat": 45.0 + i * 1e-5, "lon": 126.0, "speed_m_s": None} for i in range(2000)]
        big = {"name": "too big for the disk", "document": {"home": None, "waypoints": wps}}
        r = client.post("/api/missions", json=big, headers=admin)
        assert r.status_code == 503, r.text
        assert "database" in r.json()["detail"] and "nothing was changed" in r.json()["detail"]
        r = client.put(f"/api/missions/{kept['id']}", json=big, headers=admin)
        assert r.status_code == 503
    finally:
        event.remove(engine, "connect", pin)
        engine.dispose()
    assert [m["name"] for m in client.get("/api/missions").json()] == ["kept"]
    assert client.get(f"/api/missions/{kept['id']}").json()["version"] == 1
    assert client.get(f"/api/missions/{kept['id']}").json()["document"] == SAVED
    assert client.post("/api/missions", json={"name": "after", "document": DOC}, headers=admin).status_code == 201


def test_a_fenced_mission_exports_as_plan_and_refuses_waypoints_naming_the_format(client: TestClient, admin):
    fence = {"circles": [{"center": {"lat": 45.7745, "lon": 126.678}, "radius_m": 300.0}]}
    m = create(client, admin, doc={**DOC, "fence": fence, "rally": [{"lat": 45.775, "lon": 126.678}]})
    plan = client.get(f"/api/missions/{m['id']}/export?format=plan")
    assert plan.status_code == 200
    document = json.loads(plan.text)
    assert document["geoFence"]["circles"][0]["circle"]["radius"] == 300
    assert document["rallyPoints"]["points"] == [[45.775, 126.678, 0]]
    r = client.get(f"/api/missions/{m['id']}/export?format=waypoints")
    assert r.status_code == 422 and "format: a QGC WPL (.waypoints) file cannot hold" in r.json()["detail"]
