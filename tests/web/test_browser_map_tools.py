"""The map's tools in Debian's Chromium (Playwright), under the page's own Content-Security-Policy, against a real
``python -m web``: the offline base map from an MBTiles file shows the right tile in each place (TMS rows flipped),
the measuring tool gives distance and bearing between two clicks, and waypoints take typed coordinates (a bad one is
refused in the dialog naming the field; nothing changes)."""

from __future__ import annotations

import math
import os
from contextlib import closing
from pathlib import Path

import pytest

from tests.web.shore import CHROMIUM, chromium, login, sign_in, start_shore, wait_for
from tests.web.tile_files import png, row_colour, write_mbtiles
from usvcore.geo import distance_m

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} missing (.ci/run installs it)")
LAKE = (45.7745, 126.678)

# every loaded tile's z/x/y and its top-left pixel, read back through a canvas (same origin: not tainted)
TILE_PIXELS = """() => [...document.querySelectorAll('img.leaflet-tile-loaded')].map((img) => {
  const c = document.createElement('canvas'); c.width = img.naturalWidth; c.height = img.naturalHeight;
  const g = c.getContext('2d'); g.drawImage(img, 0, 0);
  return [img.src.split('/tiles/')[1], Array.from(g.getImageData(0, 0, 1, 1).data.slice(0, 3))];
})"""


def haversine(a: dict, b: dict) -> tuple[float, float]:
    p1, p2, dl = math.radians(a["lat"]), math.radians(b["lat"]), math.radians(b["lon"] - a["lon"])
    h = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    bearing = math.degrees(math.atan2(math.sin(dl) * math.cos(p2),
                                      math.cos(p1) * math.sin(p2) - math.sin(p1) * math.cos(p2) * math.cos(dl)))
    return 2 * 6371008.8 * math.asin(math.sqrt(h)), bearing % 360.0


def test_base_map_measuring_tool_and_typed_coordinates(tmp_path: Path):
    tiles = tmp_path / "lake.mbtiles"
    write_mbtiles(tiles, {(z, x, r): png(row_colour(z, r), 256) for z in range(4) for x in range(2**z)
                          for r in range(2**z)})  # fmt: skip
    config = tmp_path / "shore.toml"
    config.write_text(f'tiles = "{tiles}"\n')
    with start_shore(tmp_path / "shore.sqlite3", [], extra=["--config", str(config)]) as shore, \
            chromium(bypass_csp=False) as browser, closing(login(shore.url)) as api:  # fmt: skip
        page = browser.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        sign_in(page, shore.url, watch_csp=True, wait_live=False)
        wait_for(lambda: page.evaluate("!!(window.shore.map && window.shore.measure)"), 60.0, "the map and its tools")

        # the base map: zoom 3 tiles from the MBTiles file, each the colour of its own TMS row
        wait_for(lambda: len(page.evaluate(TILE_PIXELS)) >= 8, 30.0, "the base map's tiles")
        for name, rgb in page.evaluate(TILE_PIXELS):
            z, x, y = (int(v) for v in name.removesuffix(".png").split("/"))
            assert tuple(rgb) == row_colour(z, 2**z - 1 - y), name

        # the measuring tool: two clicks, east of each other; "add waypoints" on too, yet no waypoint is added
        page.evaluate(f"window.shore.map.setView([{LAKE[0]}, {LAKE[1]}], 16)")
        page.click("#add-mode")
        page.click("#measure-mode")
        box = page.locator("#map").bounding_box()
        assert box is not None
        page.mouse.click(box["x"] + box["width"] * 0.3, box["y"] + box["height"] * 0.5)
        wait_for(lambda: "second point" in page.inner_text("#measure-out"), 10.0, "the first point")
        page.mouse.click(box["x"] + box["width"] * 0.7, box["y"] + box["height"] * 0.4)
        wait_for(lambda: page.evaluate("window.shore.measure.distance_m") is not None, 10.0, "the measurement")
        m = page.evaluate("window.shore.measure")
        expected_m, expected_bearing = haversine(m["a"], m["b"])
        assert m["distance_m"] == pytest.approx(expected_m, rel=1e-9)
        assert m["distance_m"] == pytest.approx(distance_m(m["a"]["lat"], m["a"]["lon"], m["b"]["lat"],
                                                           m["b"]["lon"]), rel=5e-3)  # fmt: skip
        assert m["bearing_deg"] == pytest.approx(expected_bearing, abs=1e-9)
        assert 45.0 < m["bearing_deg"] < 90.0 and 100.0 < m["distance_m"] < 2000.0  # east-north-east, on screen
        shown = page.inner_text("#measure-out")
        assert f"{m['distance_m']:.1f} m" in shown and f"bearing {m['bearing_deg']:05.1f}° true" in shown, shown
        assert page.locator(".measure-label").count() == 1
        assert page.evaluate("window.shore.mission.waypoints.length") == 0
        page.mouse.click(box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.6)  # a third: starts again
        m = page.evaluate("window.shore.measure")
        assert m["a"] is not None and m["b"] is None
        wait_for(lambda: page.locator(".measure-label").count() == 0, 10.0, "the label gone (Leaflet fades it out)")
        page.mouse.click(box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.3, button="right")  # clears
        assert page.evaluate("window.shore.measure.a") is None
        page.click("#measure-mode")
        assert page.is_hidden("#measure-out")
        page.click("#add-mode")

        # typed coordinates: a new waypoint in degrees and minutes / degrees, minutes and seconds
        page.click("[data-tab=mission]")
        page.click("#wp-add-typed")
        page.fill("#coord-lat", "45 46.47 N")
        page.fill("#coord-lon", "126°40'40.8\"E")
        page.click("#coord-form button[type=submit]")
        wait_for(lambda: page.evaluate("window.shore.mission.waypoints.length") == 1, 10.0, "the typed waypoint")
        wp = page.evaluate("window.shore.mission.waypoints[0]")
        assert (wp["lat"], wp["lon"]) == (pytest.approx(45.7745, abs=1e-9), pytest.approx(126.678, abs=1e-9))
        assert page.is_hidden("#coord-dialog")

        # a bad value is refused in the dialog, naming the field; the waypoint keeps its place
        page.click("button.coord[data-index='0']")
        for lat, lon, why in [("95", "10", "latitude 95: must be between -90 and 90 degrees"),
                              ("45.5", "abc", 'longitude "abc": not a coordinate'),
                              ("45 61 N", "10", "minutes and seconds must be below 60"),
                              ("45.5 E", "10", "E is not a latitude hemisphere"), ("", "10", "latitude: empty")]:
            page.fill("#coord-lat", lat)
            page.fill("#coord-lon", lon)
            page.click("#coord-form button[type=submit]")
            assert why in page.inner_text("#coord-error"), (lat, lon, page.inner_text("#coord-error"))
            assert page.is_visible("#coord-dialog")
        assert page.evaluate("window.shore.mission.waypoints[0].lat") == pytest.approx(45.7745, abs=1e-9)
        page.fill("#coord-lat", "45.5")
        page.fill("#coord-lon", "W 10 30")
        page.click("#coord-form button[type=submit]")
        wait_for(lambda: "45.500000, -10.500000" in page.inner_text("#wp-table"), 10.0, "the edited waypoint")

        # saved as typed: the server has it
        page.fill("#mission-name", "typed")
        page.click("#mission-save")
        wait_for(lambda: "saved" in page.inner_text("#mission-answer"), 20.0, "the save")
        mission_id = page.evaluate("window.shore.mission.id")
        saved = api.get(f"/api/missions/{mission_id}").json()["document"]["waypoints"]
        assert [(w["lat"], w["lon"]) for w in saved] == [(45.5, -10.5)]
        assert page.evaluate("window.__violations") == [] and not errors, (errors, page.evaluate("window.__violations"))
