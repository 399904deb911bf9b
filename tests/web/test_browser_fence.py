"""The geofence tool in Debian's Chromium (Playwright), under the page's own Content-Security-Policy, against real
processes (``python -m sim``, ``python -m web``): a keep-in polygon and a rally point drawn by clicks on a loaded
mission, drawn on the map, saved with the mission version; the upload is refused naming the waypoint outside the
fence and the shape, and the boat's own mission is unchanged. The boat's own fence read on connect, its badge and
the Fence on / off commands. One Chromium for the module, each test in a fresh context of it; a simulator and
shore app each (the second boat holds its fence before its shore app starts)."""

from __future__ import annotations

import os
from contextlib import closing
from pathlib import Path

import pytest

from gcs.connection import Connection
from gcs.mission_protocol import FENCE, RALLY
from gcs.vehicle import Vehicle
from sim.process import free_udp_port, start_sim
from tests.web.shore import CHROMIUM, SCREENSHOTS, login, new_contexts, sign_in, start_shore, wait_for
from tests.web.test_browser import HOME
from usvcore.fence import Fence, FenceCircle, RallyPoint
from usvcore.fence_items import fence_to_items, rally_to_items
from usvcore.geo import LocalFrame

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} missing (.ci/run installs it)")
FRAME = LocalFrame(*HOME)


def click_at(page, north: float, east: float) -> None:
    """A click on the map at (north, east) metres from HOME."""
    lat, lon = FRAME.to_wgs84(north, east)
    point = page.evaluate(f"(() => {{ const p = window.shore.map.latLngToContainerPoint([{lat}, {lon}]); "
                          "return [p.x, p.y]; })()")  # fmt: skip
    box = page.locator("#map").bounding_box()
    assert box is not None
    page.mouse.click(box["x"] + point[0], box["y"] + point[1])


def test_draw_a_fence_and_rally_point_save_them_and_an_upload_leaving_the_fence_is_refused(tmp_path: Path,
                                                                                             chromium_browser):
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=3.0, home=HOME) as _sim, \
            start_shore(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{port}"]) as shore, \
            new_contexts(chromium_browser, bypass_csp=False) as browser, closing(login(shore.url)) as api:  # fmt: skip
        wait_for(lambda: api.get("/api/vehicles").json() != [] and api.get("/api/vehicles/1").json()["lat_deg"]
                 is not None, 60.0, "the boat's position")  # fmt: skip
        held_before = api.get("/api/vehicles/1/mission/held").json()["items"]
        waypoints = [dict(zip(("lat", "lon"), FRAME.to_wgs84(n, e), strict=True)) for n, e in ((30, 0), (30, 90))]
        m = api.post("/api/missions", json={"name": "lake", "document": {"home": None, "waypoints": waypoints}}).json()
        page = browser.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        sign_in(page, shore.url, watch_csp=True)
        wait_for(lambda: page.evaluate("!!(window.shore.map && window.shore.fenceTool)"), 60.0, "the fence tool")
        page.click("[data-tab=mission]")
        page.evaluate("refreshMissionList()")
        wait_for(lambda: page.locator(f"#mission-list option[value='{m['id']}']").count() == 1, 10.0, "the list")
        page.select_option("#mission-list", str(m["id"]))
        wait_for(lambda: page.evaluate("window.shore.mission.id") == m["id"], 10.0, "the mission loaded")
        page.evaluate(f"window.shore.map.setView([{HOME[0]}, {HOME[1]}], 18)")
        page.click("#fence-tool summary")

        page.click("#fence-draw-in")  # a keep-in square round waypoint 1 only: the leg to waypoint 2 leaves it
        for i, (north, east) in enumerate(((0, -30), (0, 50), (60, 50), (60, -30))):
            click_at(page, north, east)
            wait_for(lambda n=i + 1: page.evaluate("window.shore.fenceTool.draft.length") == n, 10.0, f"corner {i + 1}")
        page.click("#fence-finish")
        wait_for(lambda: page.evaluate("window.shore.mission.fence.polygons.length") == 1, 10.0, "the polygon")
        page.click("#fence-rally")
        click_at(page, 10, 10)
        wait_for(lambda: page.evaluate("window.shore.mission.rally.length") == 1, 10.0, "the rally point")
        assert page.evaluate("window.shore.mission.waypoints.length") == 2  # drawing the fence added no waypoint
        assert page.locator("path.fence-in").count() == 1 and page.locator(".rally-icon").count() == 1
        assert "1 polygons, 0 circles · 1 rally points" in page.inner_text("#fence-meta")

        page.click("#mission-save")
        wait_for(lambda: "saved: mission" in page.inner_text("#mission-answer"), 20.0, "the save")
        saved = api.get(f"/api/missions/{m['id']}").json()["document"]
        assert len(saved["fence"]["polygons"][0]["polygon"]) == 4 and saved["fence"]["polygons"][0]["inclusion"]
        assert len(saved["rally"]) == 1 and len(saved["waypoints"]) == 2

        page.click("#mission-upload")
        wait_for(lambda: "fence" in page.inner_text("#mission-answer"), 20.0, "the refusal")
        refusal = page.inner_text("#mission-answer")
        assert "fence: waypoint 2 (item 2) is outside the mission's fence" in refusal, refusal
        assert "inclusion polygon 1 (40.0 m outside)" in refusal and "nothing was sent" in refusal
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOTS / "fence.png"))
        assert api.get("/api/vehicles/1/mission/held").json()["items"] == held_before
        assert errors == [] and page.evaluate("window.__violations") == []


def test_the_boat_s_fence_is_read_on_connect_and_its_badge_and_switch_work(tmp_path: Path, chromium_browser):
    """A boat that already holds a fence and a rally point (uploaded on a link of its own before the shore app
    starts): the page shows them as the boat's without a Download; the fence badge says disabled (FENCE_ENABLE 0),
    "Fence on" (logged) makes it inside, a margin wider than the circle BREACHED (said on the badge of the disarmed
    boat; with the alarm once armed), "Fence off"
    disabled again, and a boat gone silent turns it stale."""
    own, shore_port = free_udp_port(), free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{own}", f"udpin:127.0.0.1:{shore_port}"], speedup=3.0, home=HOME) as sim, \
            closing(Connection(f"udpout:127.0.0.1:{own}")) as conn:  # fmt: skip
        boat = Vehicle.wait(conn, 1, timeout_s=30.0)
        boat.missions.upload(fence_to_items(Fence(circles=(FenceCircle(*HOME, 60.0),))), FENCE)
        boat.missions.upload(rally_to_items((RallyPoint(*FRAME.to_wgs84(20.0, 0.0)),)), RALLY)
        with start_shore(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{shore_port}"]) as shore, \
                new_contexts(chromium_browser) as browser, closing(login(shore.url)) as api:  # fmt: skip
            page = browser.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            sign_in(page, shore.url)
            badge = lambda: page.evaluate(  # noqa: E731
                "(() => { const b = document.getElementById('fence-badge'); "
                "return b ? [b.dataset.state, b.dataset.stale] : null; })()")  # fmt: skip
            wait_for(lambda: page.locator("path.held-fence-in").count() == 1, 60.0, "the boat's fence on the map")
            assert page.locator(".held-rally").count() == 1
            assert "fence: 1 shape · 1 rally point" in page.inner_text("#held-fence")
            assert page.locator("path.fence-in").count() == 0  # the editor's own fence: none
            wait_for(lambda: badge() == ["disabled", "false"], 30.0, "the badge: disabled")

            page.click("button[data-cmd=fence_enable]")
            wait_for(lambda: "fence_enable: MAV_RESULT_ACCEPTED" in page.inner_text("#cmd-answer"), 30.0,
                     "the ACK")  # fmt: skip
            wait_for(lambda: badge() == ["inside", "false"], 30.0, "the badge: inside")
            log = api.get("/api/commands?limit=5").json()
            assert log[0]["command"] == "fence_enable" and log[0]["ok"] is True, log
            assert boat.params.get("FENCE_ENABLE") == 0  # switched by the command, not the parameter

            boat.params.set("FENCE_MARGIN", 80.0)  # wider than the circle: the boat is within the margin
            wait_for(lambda: badge() == ["breached", "false"], 30.0, "the badge: BREACHED")
            # disarmed (at the slip): said on the badge, no alarm; the badge and the alarms come in one frame
            assert page.evaluate("window.shore.vehicles[1].armed") is False
            assert "OUTSIDE: arming refused" in page.inner_text("#fence-badge")
            assert "FENCE" not in page.inner_text("#alarm")
            boat.params.set("FENCE_MARGIN", 2.0)
            wait_for(lambda: badge() == ["inside", "false"], 30.0, "the badge: inside again")
            boat.arm()  # raises unless accepted
            boat.params.set("FENCE_MARGIN", 80.0)  # armed and outside: the alarm
            wait_for(lambda: "FENCE BREACHED" in page.inner_text("#alarm"), 30.0, "the alarm")
            assert "BREACHED" in page.inner_text("#fence-badge")
            SCREENSHOTS.mkdir(parents=True, exist_ok=True)
            page.evaluate("document.getElementById('telemetry').scrollIntoView()")  # the badge is redrawn each frame
            page.screenshot(path=str(SCREENSHOTS / "fence-breached.png"))

            page.click("button[data-cmd=fence_disable]")
            wait_for(lambda: "fence_disable: MAV_RESULT_ACCEPTED" in page.inner_text("#cmd-answer"), 30.0,
                     "the ACK")  # fmt: skip
            wait_for(lambda: badge() == ["disabled", "false"], 30.0, "the badge: disabled again")

            sim.kill()  # the boat goes silent: the last state stays, marked stale
            wait_for(lambda: badge() == ["disabled", "true"], 30.0, "the badge: stale")
            assert "stale" in page.inner_text('#telemetry [data-field="fence"]')
            assert errors == []
