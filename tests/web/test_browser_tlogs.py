"""The telemetry logs tab in Debian's Chromium, under the page's Content-Security-Policy: the app's log listed, its
.tlog downloaded through the page's link (pymavlink reads it), and its track replayed on the map at 20x."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from pymavlink import mavutil

from sim.process import free_udp_port, start_sim
from tests.web.shore import CHROMIUM, SCREENSHOTS, chromium, sign_in, start_shore, wait_for

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} missing (.ci/run installs it)")
HOME = (45.7745, 126.678)


def test_logs_tab_lists_downloads_and_replays(tmp_path: Path):
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=3.0, home=HOME) as _sim, \
            start_shore(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{port}"]) as shore, \
            chromium(bypass_csp=False) as browser:  # fmt: skip
        page = browser.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        sign_in(page, shore.url, watch_csp=True)
        page.click("[data-tab=logs]")
        rows = page.locator("#tlogs-table tbody tr")
        wait_for(lambda: rows.count() == 1 and "recording" in rows.first.inner_text(), 30.0, "the log listed")
        log_id = rows.first.get_attribute("data-id")
        assert log_id and rows.first.locator("td").nth(1).inner_text() == "1"
        assert page.locator(f'a[href="/api/logs/{log_id}/track.gpx"]').count() == 1

        with page.expect_download() as download:
            rows.first.locator("a", has_text=".tlog").click()
        saved = tmp_path / "from-page.tlog"
        download.value.save_as(saved)
        log = mavutil.mavlink_connection(str(saved))
        types = set()
        while (msg := log.recv_msg()) is not None:
            types.add(msg.get_type())
        log.close()
        assert {"HEARTBEAT", "GLOBAL_POSITION_INT"} <= types and "BAD_DATA" not in types

        wait_for(lambda: page.evaluate("window.shore.vehicles[1].lat_deg !== null"), 10.0, "a position")
        wait_for(lambda: _replay_points(page) >= 10, 60.0, "10 positions in the replayed track")
        page.select_option("#tlogs-speed", "20")
        start_t = page.evaluate("window.shoreLogs.t")
        page.click("#tlogs-play")
        wait_for(lambda: page.evaluate("window.shoreLogs.t") > start_t + 1.0, 30.0, "the replay to advance")
        assert int(page.input_value("#tlogs-slider")) > 0
        assert "UTC" in page.inner_text("#tlogs-at")
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOTS / "tlogs-tab.png"))
        assert page.evaluate("window.__violations") == [] and not errors, (errors, page.evaluate("window.__violations"))


def _replay_points(page) -> int:
    """Open the replay of the listed log (again) and count its positions: the log grows while the boat is heard."""
    page.click("#tlogs-table tbody tr:first-child button.tlogs-replay")
    page.wait_for_selector("#tlogs-replay:not([hidden])")
    return page.evaluate("window.shoreLogs.track.length")
