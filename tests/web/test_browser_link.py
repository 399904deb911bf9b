"""The link on the page, in Debian's Chromium against ``python -m sim`` behind its SiK radio model (30 % packet loss
in bursts, 120 ms more each way) and ``python -m web``: the telemetry table shows loss, round trip and the radio's
figures, the alarm warns of the poor link while it still works (not only once it is lost), the link plot fills;
cut outright (a proxy) and restored, the page shows the link down and then what happened in the gap."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from sim.process import free_udp_port, start_sim
from tests.lossy_proxy import LossyProxy
from tests.web.shore import CHROMIUM, SCREENSHOTS, chromium, sign_in, start_shore, wait_for

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} missing (.ci/run installs it)")
HOME = (45.7745, 126.678)
RADIO = "radio=sik:latency_ms=120,loss=0.3,burst=3,seed=9"


def text(page, selector: str) -> str:
    return page.evaluate(f"document.querySelector({selector!r})?.textContent || ''")


def test_link_figures_early_alarm_plot_and_the_gap(tmp_path: Path):
    sim_port, proxy_port = free_udp_port(), free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{sim_port},{RADIO}"], home=HOME) as _sim, \
            LossyProxy(proxy_port, sim_port, lifetime_s=600.0) as proxy, \
            start_shore(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{proxy_port}"]) as shore, \
            chromium() as browser:  # fmt: skip
        page = browser.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        sign_in(page, shore.url)

        quality = "[data-field='link quality']"
        pattern = r"loss \d+ % · rtt \d+ ms · rssi \d+/\d+ · fade \d+/\d+ dB · txbuf \d+ %"
        wait_for(lambda: re.fullmatch(pattern, text(page, quality)), 60.0, "loss, round trip and radio figures")
        wait_for(lambda: "LINK POOR" in text(page, "#alarm"), 60.0, "the poor-link alarm")
        assert page.evaluate("window.shore.vehicles[1].link.state") == "connected"  # warned before it is lost
        assert page.evaluate("document.querySelector(\"[data-field='link quality']\").classList.contains('bad')")
        wait_for(lambda: page.evaluate("window.shore.plots['plot-link'].data[1].filter((x) => x !== null).length")
                 > 5, 30.0, "the link plot's loss series")  # fmt: skip
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOTS / "link-poor.png"), full_page=True)

        proxy.set_drop(1.0)
        wait_for(lambda: "LINK DOWN since" in text(page, "#link-gap"), 30.0, "the page to show the link down")
        wait_for(lambda: "LINK LOST" in text(page, "#alarm"), 10.0, "the lost-link alarm")
        proxy.set_drop(0.0)
        wait_for(lambda: "Link was down" in text(page, "#link-gap"), 60.0, "the page to show the gap")
        gap = text(page, "#link-gap")
        assert "before: " in gap and "after: " in gap
        assert errors == []
