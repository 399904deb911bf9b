"""The mission the boat holds, in Debian's Chromium (Playwright) against real processes (``python -m sim``,
``python -m web``): drawn "on the boat" in two browsers, after a reload and after a new upload, with home, target and
progress in the vehicle view; a loaded mission far from the view is panned to; a far one is refused at upload with
the distance named on the page."""

from __future__ import annotations

import os
from contextlib import closing
from pathlib import Path

import httpx
import pytest

from sim.process import free_udp_port, start_sim
from tests.web.shore import CHROMIUM, chromium, login, sign_in, start_shore, wait_for
from tests.web.test_browser import HOME
from usvcore.geo import LocalFrame

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} missing (.ci/run installs it)")
FRAME = LocalFrame(*HOME)


def save(api: httpx.Client, name: str, north_east: list[tuple[float, float]]) -> dict:
    waypoints = [dict(zip(("lat", "lon"), FRAME.to_wgs84(n, e), strict=True)) for n, e in north_east]
    r = api.post("/api/missions", json={"name": name, "document": {"home": None, "waypoints": waypoints}})
    assert r.status_code == 201, r.text
    return r.json()


def upload(api: httpx.Client, mission: dict) -> None:
    r = api.post("/api/vehicles/1/upload", json={"mission_id": mission["id"]})
    assert r.status_code == 202, r.text
    wait_for(lambda: api.get("/api/vehicles/1/upload").json()["state"] != "running", 60.0, "the upload to end")
    assert api.get("/api/vehicles/1/upload").json()["state"] == "done"


def shows_held(page, waypoints: int) -> None:
    """The page holds the boat's mission with ``waypoints`` points, draws it (line, a circle per waypoint, home)
    and says so in the vehicle view."""
    page.wait_for_function(f"window.shore.held[1] && window.shore.held[1].document && "
                           f"window.shore.held[1].document.waypoints.length === {waypoints}",
                           timeout=30_000)  # fmt: skip
    page.wait_for_function(f"window.shore.heldLayer && window.shore.heldLayer.getLayers().length === {waypoints + 2}",
                           timeout=10_000)  # fmt: skip
    page.wait_for_function(f"document.getElementById('held-mission').textContent.includes('{waypoints} waypoints')",
                           timeout=10_000)  # fmt: skip
    assert "on the boat" in page.inner_text("#held-mission").lower()


def test_two_browsers_and_a_reload_show_the_mission_on_the_boat(tmp_path: Path):
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=3.0, home=HOME) as _sim, \
            start_shore(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{port}"]) as shore, \
            chromium(2) as (first, second), closing(login(shore.url)) as api:  # fmt: skip
        wait_for(lambda: api.get("/api/vehicles").json() != [] and api.get("/api/vehicles/1").json()["lat_deg"]
                 is not None, 60.0, "the boat's position")  # fmt: skip
        upload(api, save(api, "four", [(40, 0), (40, 40), (80, 40), (80, 0)]))
        a = first.new_page()
        errors: list[str] = []
        a.on("pageerror", lambda exc: errors.append(str(exc)))
        sign_in(a, shore.url)
        shows_held(a, 4)
        telemetry = a.inner_text("#telemetry")
        assert "home" in telemetry and "progress" in telemetry and "of 4 waypoints" in telemetry, telemetry

        # a new upload (from elsewhere) is read back and redrawn without a reload; a second browser shows it too
        upload(api, save(api, "three", [(30, 10), (60, 10), (60, 50)]))
        shows_held(a, 3)
        b = second.new_page()
        sign_in(b, shore.url)
        shows_held(b, 3)
        a.reload()  # still logged in (the session cookie): the page reads the held copy again
        a.wait_for_function("window.shore.vehicles[1] && window.shore.vehicles[1].lat_deg !== null", timeout=60_000)
        shows_held(a, 3)

        # a loaded mission far from where the map looks is panned to
        away = save(api, "three km east", [(0, 3000), (100, 3000), (100, 3100)])
        a.click("[data-tab=mission]")
        a.evaluate(f"refreshMissionList({away['id']})")
        a.wait_for_function("document.getElementById('mission-list').textContent.includes('three km east')")
        a.select_option("#mission-list", str(away["id"]))
        a.wait_for_function("window.shore.mission.waypoints.length === 3")
        lat, lon = away["document"]["waypoints"][1]["lat"], away["document"]["waypoints"][1]["lon"]
        a.wait_for_function(f"window.shore.map.getBounds().contains([{lat}, {lon}])", timeout=10_000)

        # one 20 km away: the upload is refused on the page naming the distance; the boat keeps its mission
        far = save(api, "twenty km north", [(20_000, 0), (20_100, 0)])
        a.evaluate(f"refreshMissionList({far['id']})")
        a.wait_for_function("document.getElementById('mission-list').textContent.includes('twenty km north')")
        a.select_option("#mission-list", str(far["id"]))
        a.wait_for_function("window.shore.mission.waypoints.length === 2")
        a.click("#mission-upload")
        a.wait_for_function("document.getElementById('mission-answer').textContent.includes('limit')", timeout=10_000)
        answer = a.inner_text("#mission-answer")
        assert "422" in answer and "km from the boat (limit 5,000 m" in answer, answer
        held = api.get("/api/vehicles/1/mission/held").json()
        assert len(held["document"]["waypoints"]) == 3
        assert not errors, errors
