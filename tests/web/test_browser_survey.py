"""The survey tool in Debian's Chromium (Playwright), under the page's own Content-Security-Policy, against a real
``python -m web``: an area drawn by clicks on the map, a bad spacing refused naming the field, a preview drawn with
its figures, "Use as mission" and Save: the saved mission version holds the planned waypoints; a self-intersecting
area drawn by clicks is refused naming the area."""

from __future__ import annotations

import os
from contextlib import closing
from pathlib import Path

import pytest
from shapely.geometry import Point, Polygon

from tests.web.shore import CHROMIUM, SCREENSHOTS, chromium, login, sign_in, start_shore, wait_for
from usvcore.geo import LocalFrame

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} missing (.ci/run installs it)")
LAKE = (45.7745, 126.678)
# a concave area by screen fractions of the map (x right, y down): a square with a notch from the north
CONCAVE = [(0.25, 0.2), (0.45, 0.2), (0.5, 0.5), (0.55, 0.2), (0.75, 0.2), (0.75, 0.8), (0.25, 0.8)]
BOWTIE = [(0.3, 0.3), (0.7, 0.7), (0.7, 0.3), (0.3, 0.7)]


def draw(page, corners: list[tuple[float, float]]) -> None:
    box = page.locator("#map").bounding_box()
    assert box is not None
    page.click("#survey-draw-area")
    for i, (fx, fy) in enumerate(corners):
        page.mouse.click(box["x"] + box["width"] * fx, box["y"] + box["height"] * fy)
        wait_for(lambda n=i + 1: page.evaluate("window.shore.survey.draft.length") == n, 10.0, f"corner {i + 1}")
    page.click("#survey-finish")
    wait_for(lambda: page.evaluate("window.shore.survey.area !== null && !window.shore.survey.drawing"), 10.0,
             "the area")  # fmt: skip


def test_draw_preview_use_and_save_a_survey(tmp_path: Path):
    with start_shore(tmp_path / "shore.sqlite3", []) as shore, chromium(bypass_csp=False) as browser, \
            closing(login(shore.url)) as api:  # fmt: skip
        page = browser.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        sign_in(page, shore.url, watch_csp=True, wait_live=False)
        wait_for(lambda: page.evaluate("!!(window.shore.map && window.shore.survey)"), 60.0, "the map and the survey")
        page.evaluate(f"window.shore.map.setView([{LAKE[0]}, {LAKE[1]}], 17)")
        page.click("[data-tab=mission]")
        page.click("#survey summary")
        page.click("#add-mode")  # adding waypoints is on, yet drawing the area adds none
        draw(page, CONCAVE)
        assert page.evaluate("window.shore.mission.waypoints.length") == 0
        ring = page.evaluate("window.shore.survey.area.coordinates[0]")
        assert len(ring) == len(CONCAVE) + 1 and ring[0] == ring[-1]

        # a spacing of 0: refused by the shore app, naming the field; the input is marked
        page.fill("#survey-spacing", "0")
        page.click("#survey-preview")
        wait_for(lambda: "not planned" in page.inner_text("#survey-answer"), 30.0, "the refusal")
        refusal = page.inner_text("#survey-answer")
        assert "spacing_m" in refusal and "greater than 0" in refusal, refusal
        assert "invalid" in (page.get_attribute("#survey-spacing", "class") or "")
        assert page.is_disabled("#survey-use")

        page.fill("#survey-spacing", "15")
        page.fill("#survey-turn-radius", "4")
        page.fill("#survey-speed", "1.5")
        page.click("#survey-preview")
        wait_for(lambda: page.evaluate("window.shore.survey.plan !== null"), 60.0, "the preview")
        plan = page.evaluate("window.shore.survey.plan")
        shown = page.inner_text("#survey-out")
        assert f"{plan['line_count']} lines" in shown and f"{plan['waypoints']} waypoints" in shown, shown
        assert "% of" in shown and "min at 1.5 m/s" in shown, shown
        assert plan["line_count"] >= 5 and plan["coverage"] >= 0.95
        assert page.evaluate("window.shore.survey.pathLayer.getLayers().length") == 1 + plan["waypoints"]
        # the planned waypoints lie in the area drawn (a local frame around it; millimetres apart from the planner's)
        frame = LocalFrame(ring[0][1], ring[0][0])
        area = Polygon([(e, n) for n, e in (frame.to_ne(lat, lon) for lon, lat in ring)])
        for w in plan["document"]["waypoints"]:
            n, e = frame.to_ne(w["lat"], w["lon"])
            assert area.buffer(0.05).covers(Point(e, n)), w

        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOTS / "survey.png"))

        # a setting changed: the preview is stale, and cannot be used until made again
        page.fill("#survey-spacing", "16")
        assert page.is_disabled("#survey-use") and "changed since the preview" in page.inner_text("#survey-out")
        page.fill("#survey-spacing", "15")
        page.click("#survey-preview")
        wait_for(lambda: page.evaluate("window.shore.survey.plan !== null"), 60.0, "the preview again")
        plan = page.evaluate("window.shore.survey.plan")

        page.click("#survey-use")
        wait_for(lambda: page.evaluate("window.shore.mission.waypoints.length") == plan["waypoints"], 10.0,
                 "the waypoints in the editor")  # fmt: skip
        assert page.locator("#wp-table tbody tr").count() == plan["waypoints"]
        page.fill("#mission-name", "bay survey")
        page.click("#mission-save")
        wait_for(lambda: "saved: mission" in page.inner_text("#mission-answer"), 30.0, "the save")
        [summary] = api.get("/api/missions").json()
        saved = api.get(f"/api/missions/{summary['id']}").json()
        assert saved["name"] == "bay survey" and saved["version"] == 1
        assert saved["document"]["waypoints"] == plan["document"]["waypoints"]
        assert saved["document"]["waypoints"][0]["speed_m_s"] == 1.5

        # a self-intersecting area drawn by clicks: refused naming the area, the editor's mission untouched
        page.click("#survey-clear")
        draw(page, BOWTIE)
        page.click("#survey-preview")
        wait_for(lambda: "not planned" in page.inner_text("#survey-answer"), 30.0, "the refusal")
        text = page.inner_text("#survey-answer")
        assert "area.coordinates: is not a simple polygon: self-intersection at lat" in text, text
        assert page.evaluate("window.shore.mission.waypoints.length") == plan["waypoints"]
        assert page.evaluate("window.__violations") == []
        assert not errors, errors
