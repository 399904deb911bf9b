"""The companion logs in the Tlogs tab, in Debian's Chromium under the page's Content-Security-Policy: a log the
companion's ``EngagementLog`` wrote, sent with an API token, is listed with its trip; its plot (cross-track,
command, disturbance against time, and cross-track against the distance along its route) appears and its track is
drawn along its route on the map."""

from __future__ import annotations

import os
import time
from contextlib import closing
from pathlib import Path

import httpx
import pytest

from sim.process import free_udp_port, start_sim
from tests.web.shore import CHROMIUM, SCREENSHOTS, chromium, login, sign_in, start_shore, wait_for
from tests.web.test_companion_logs import HOME, make_token, write_log

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} missing (.ci/run installs it)")


def test_a_companion_log_is_listed_with_its_trip_plotted_and_drawn(tmp_path: Path):
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=3.0, home=HOME) as _sim, \
            start_shore(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{port}"]) as shore, \
            closing(login(shore.url)) as api, chromium(bypass_csp=False) as browser:  # fmt: skip
        wait_for(lambda: [t for t in api.get("/api/logs").json()["logs"] if t["start"]], 60.0, "the trip's .tlog")
        (trip,) = api.get("/api/logs").json()["logs"]
        log = write_log(tmp_path / "companion", time.time() - 4.0, 20)
        log.close()
        r = httpx.post(f"{shore.url}/api/companion-logs", params={"system_id": 1},
                       files={"csv": (log.path.name, log.path.read_bytes(), "text/csv"),
                              "sidecar": (log.meta_path.name, log.meta_path.read_bytes(), "application/json")},
                       headers={"Authorization": f"Bearer {make_token(api)}"}, timeout=30.0)  # fmt: skip
        assert r.status_code == 201, r.text
        log_id = r.json()["id"]

        page = browser.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        sign_in(page, shore.url, watch_csp=True)
        page.click("[data-tab=logs]")
        row = page.locator(f'#clogs-table tbody tr[data-id="{log_id}"]')
        wait_for(lambda: row.count() == 1, 30.0, "the companion log listed")
        assert row.locator("button.clogs-trip").get_attribute("data-id") == trip["id"]
        assert "yaw-rate, 100 m" in row.inner_text() and "20 steps" in row.inner_text()
        row.locator("button.clogs-plot-button").click()
        page.wait_for_selector("#clogs-view:not([hidden]) #clogs-xte canvas")
        for plot in ("clogs-xte", "clogs-cmd", "clogs-dist"):
            assert page.locator(f"#{plot} canvas").count() == 1
            assert page.evaluate(f"window.shoreCompanionLogs.plots['{plot}'].data[1].length") == 20
        assert "cross-track error" in page.inner_text("#clogs-xte")
        # and along the route: the log's steps by their distance along its first leg (0.5 m a step), x in metres
        along = page.evaluate("window.shoreCompanionLogs.plots['clogs-along'].data")
        assert along[0] == pytest.approx([0.5 * k for k in range(20)])
        assert along[1] == pytest.approx([1.0 + 0.01 * k for k in range(20)])
        assert "along the route" in page.inner_text("#clogs-along")
        assert page.evaluate("window.shoreCompanionLogs.track.getLatLngs().length") == 20
        assert page.evaluate("window.shoreCompanionLogs.route.getLatLngs().length") == 3
        assert page.evaluate("window.shore.map.hasLayer(window.shoreCompanionLogs.track)")
        assert page.locator("#clogs-xte canvas").bounding_box()["height"] > 50
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOTS / "companion-logs.png"))
        row.locator("button.clogs-trip").click()  # the trip replays on the map
        page.wait_for_selector("#tlogs-replay:not([hidden])")
        page.click("#clogs-close")
        assert page.evaluate("window.shoreCompanionLogs.track") is None
        assert page.evaluate("window.__violations") == [] and not errors, (errors, page.evaluate("window.__violations"))
