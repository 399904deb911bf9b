"""The telemetry logs tab in Debian's Chromium, under the page's Content-Security-Policy, after a flight on the
simulator through the app (a mission in AUTO, then Start MPC: the real companion, ``python -m autopilot run``,
engaged in GUIDED, flying the rest of it): the app's log listed, its .tlog downloaded through the page's link
(pymavlink reads it), and replayed at 20x through the live view: its track on the map, the live view's plots and
messages list showing the log's values and STATUSTEXTs (the same as pymavlink reads from the downloaded file) up to
the replay's time, the slider moving them; the telemetry grid showing the log's position and mode (as pymavlink reads
them) under a REPLAY banner, never the live boat's, the live boat off the map and the commands locked meanwhile; and
the live boat back at once when the replay closes. The flight's engagement log is fetched over the boat's link
(refused while the companion is engaged) and matched to the trip."""

from __future__ import annotations

import os
import time
from contextlib import closing
from pathlib import Path

import pytest
from pymavlink import mavutil

from autopilot.companion.process import start_companion
from gcs.state import printable
from gcs.statustext import StatusTextJoiner
from sim.process import free_udp_port, start_sim
from tests.web.shore import CHROMIUM, SCREENSHOTS, chromium, login, sign_in, start_shore, wait_for
from tests.web.test_companion_log_fetch import fetch
from tests.web.test_tlogs import metres
from usvcore.rover_modes import mode_name
from web.fleet import rudder_percent

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} missing (.ci/run installs it)")
HOME = (45.7745, 126.678)
COMPANION = 191


def fly(api, companion_logs: Path) -> None:
    """A mission in AUTO for 15 m (the flight controller's cross-track error and rudder), then Start MPC: the
    companion (its cross-track, command and disturbance values) flies the rest and sets HOLD at the end."""
    wait_for(lambda: api.get("/api/vehicles/1").json().get("lat_deg") is not None, 30.0, "the simulator's position")
    wps = [{"lat": HOME[0] + 3e-4, "lon": HOME[1], "speed_m_s": None},
           {"lat": HOME[0] + 3e-4, "lon": HOME[1] + 4e-4, "speed_m_s": None}]  # fmt: skip
    m = api.post("/api/missions", json={"name": "replay run", "document": {"home": None, "waypoints": wps}}).json()
    assert api.post("/api/vehicles/1/upload", json={"mission_id": m["id"]}).status_code == 202
    wait_for(lambda: api.get("/api/vehicles/1/upload").json()["state"] != "running", 60.0, "the upload")
    start = api.get("/api/vehicles/1").json()
    assert api.post("/api/vehicles/1/commands/start_auto").json()["ok"] is True

    def moved() -> float:
        v = api.get("/api/vehicles/1").json()
        return metres((v["lat_deg"], v["lon_deg"]), (start["lat_deg"], start["lon_deg"]))

    wait_for(lambda: moved() > 15.0, 120.0, "the boat to move 15 m")
    wait_for(lambda: api.get("/api/vehicles/1").json()["companion"]["backend"] == "yaw-rate", 30.0, "the companion")
    answer = api.post("/api/vehicles/1/commands/start_mpc", timeout=60.0).json()
    assert answer["ok"] is True, answer
    wait_for(lambda: "yaw_dist" in api.get("/api/vehicles/1").json()["companion"]["values"], 15.0, "its values")
    refused = api.post("/api/companion-logs/fetch?system_id=1")  # the link is the control loop's while engaged
    assert refused.status_code == 409 and "engaged" in refused.json()["detail"], refused.text

    def said() -> str:
        return api.get("/api/vehicles/1").json()["companion"]["last_text"] or ""

    wait_for(lambda: "mission complete" in said(), 120.0, "the companion to fly the mission to its end")
    assert "disengaged" in said() and _steps(companion_logs) >= 25


def _steps(log_dir: Path) -> int:
    """The companion's control steps logged so far (a log being written may not have its header yet)."""
    return sum(max(0, len(p.read_text().splitlines()) - 1) for p in log_dir.glob("engagement-*.csv"))


Read = tuple[dict[str, list[tuple[float, float]]], list[tuple[float, str, str]], list[tuple[float, str, bool]]]


def read_file(path: Path) -> Read:
    """What pymavlink reads from the .tlog: each plotted value's (time, value) in order (and lat, lon), the boat's
    STATUSTEXTs (chunks joined) as (time, severity, text), and the flight controller's (time, mode, armed)."""
    series: dict[str, list[tuple[float, float]]] = {"xte_fc": [], "rudder": [], "xte_m": [], "xte_sd_m": [],
                                                    "cmd_d": [], "yaw_dist": [], "lat": [], "lon": []}  # fmt: skip
    modes = []
    texts = []
    joiner = StatusTextJoiner()
    log = mavutil.mavlink_connection(str(path))
    while (msg := log.recv_msg()) is not None:
        if msg.get_srcSystem() != 1:
            continue
        kind, t = msg.get_type(), msg._timestamp
        if kind == "NAV_CONTROLLER_OUTPUT":
            series["xte_fc"].append((t, msg.xtrack_error))
        elif kind == "SERVO_OUTPUT_RAW" and (rudder := rudder_percent(msg.servo1_raw)) is not None:
            series["rudder"].append((t, rudder))
        elif kind == "NAMED_VALUE_FLOAT" and msg.get_srcComponent() == COMPANION and msg.name in series:
            series[msg.name].append((t, msg.value))
        elif kind == "STATUSTEXT" and (line := joiner.feed(msg)) is not None:
            texts.append((t, mavutil.mavlink.enums["MAV_SEVERITY"][msg.severity].name[13:], printable(line)))
        elif kind == "GLOBAL_POSITION_INT":
            series["lat"].append((t, msg.lat / 1e7))
            series["lon"].append((t, msg.lon / 1e7))
        elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            armed = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            modes.append((t, mode_name(msg.custom_mode, msg.type, msg.autopilot), armed))
    log.close()
    return series, texts, modes


def heard(samples: list[tuple[float, float]], t: float, value: float | None) -> bool:
    """``value`` is what the live view held at ``t``: the latest sample before ``t`` or one at ``t`` itself (the
    row is taken between messages of the same instant); None when there was none."""
    before = [v for at, v in samples if at < t - 1e-5]
    same = [v for at, v in samples if abs(at - t) <= 1e-5]
    if value is None:
        return True  # gone stale or not yet heard: checked by the counts of values shown
    return value in same or (bool(before) and abs(before[-1] - value) < 1e-4)


def slide(page, value: str) -> None:
    """Move the replay's slider as a hand would: its value (a JavaScript expression of the slider ``s``), then input."""
    page.evaluate(f"(() => {{ const s = document.getElementById('tlogs-slider'); s.value = {value}; "
                  "s.dispatchEvent(new Event('input')); })()")


LIVE_MARKER_SHOWN = "window.shore.map.hasLayer(window.shore.boatMarkers[1])"


def grid(page) -> dict[str, str]:
    return page.evaluate("Object.fromEntries([...document.querySelectorAll('#telemetry .v')]"
                         ".map((el) => [el.dataset.field, el.textContent]))")  # fmt: skip


def check_grid_shows_the_log(page, api, log_id: str, at: float, series, modes) -> None:
    """At the replay's time ``at`` (just after arming), the Vehicle tab's grid shows the log's position and mode as
    pymavlink reads them, under a REPLAY banner with the log's time; the live boat (metres away by now) is not shown,
    neither in the grid nor on the map, and no command can be sent to it from the replay."""
    page.click("[data-tab=vehicle]")
    banner = page.inner_text("#vehicle-replay")
    when = time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(at))
    assert page.is_visible("#vehicle-replay") and f"REPLAY of {log_id} at {when} UTC" in banner, banner
    shown = grid(page)
    assert shown["REPLAY"] == f"{when} UTC" and "replay" in shown["link"]
    lat, lon = (float(x) for x in shown["position"].split(", "))
    row_t = page.evaluate("window.shore.replay.values.t")  # the replay's row at ``at`` (5 Hz)
    assert at - 0.5 <= row_t <= at
    near = [(la, lo) for (t, la), (_t, lo) in zip(series["lat"], series["lon"], strict=True)
            if row_t - 0.5 <= t <= row_t]  # fmt: skip
    assert near and min(metres((lat, lon), p) for p in near) < 0.2, (lat, lon, near)  # 6 decimals shown
    mode, armed = next((m, a) for t, m, a in reversed(modes) if t <= row_t)  # the row's, not ``at``'s: a HEARTBEAT
    # between the two (the mode set just before arming) is not in the row yet
    assert shown["mode"] == mode and shown["armed"] == ("ARMED" if armed else "disarmed"), (shown, mode, armed)
    live = api.get("/api/vehicles/1").json()
    assert metres((lat, lon), (live["lat_deg"], live["lon_deg"])) > 10.0  # what is shown is not the live boat
    assert f"{live['lat_deg']:.6f}" not in page.inner_text("#telemetry")
    assert not page.evaluate(LIVE_MARKER_SHOWN) and page.evaluate("window.shore.track.getLatLngs().length") == 0
    assert page.is_disabled("button[data-cmd=arm]") and page.is_disabled("#mode-set")
    assert "Back to live" in page.get_attribute("button[data-cmd=start_mpc]", "title")
    assert page.is_enabled("#estop")
    frames = page.evaluate("window.shore.frames")  # live frames keep arriving: the grid still shows the log
    wait_for(lambda: page.evaluate("window.shore.frames") >= frames + 5, 15.0, "five more live frames")
    assert grid(page)["position"] == shown["position"] and page.is_visible("#vehicle-replay")
    page.click("[data-tab=logs]")


def test_a_flight_is_listed_downloaded_and_replayed_through_the_live_view(tmp_path: Path):
    shore_port, companion_port = free_udp_port(), free_udp_port()
    links = [f"udpin:127.0.0.1:{shore_port}", f"udpin:127.0.0.1:{companion_port}"]
    with start_sim(links, speedup=3.0, home=HOME) as _sim, \
            start_shore(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{shore_port}"]) as shore, \
            closing(login(shore.url)) as api, \
            start_companion(f"udpout:127.0.0.1:{companion_port}", backend="yaw-rate", log_dir=tmp_path / "mpc"), \
            chromium(bypass_csp=False) as browser:  # fmt: skip
        fly(api, tmp_path / "mpc")
        # the flight's engagement log over the boat's link, byte for byte, matched to this trip
        job = fetch(api)
        (flown,) = (tmp_path / "mpc").glob("engagement-*.csv")
        assert job["state"] == "done" and job["fetched"] == [flown.stem], job
        assert (tmp_path / "companion-logs" / f"sys001-{flown.stem}.csv").read_bytes() == flown.read_bytes()
        (stored,) = api.get("/api/companion-logs").json()["logs"]
        assert stored["tlog"] == api.get("/api/logs").json()["logs"][0]["id"]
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

        rows.first.locator("button.tlogs-replay").click()
        page.wait_for_selector("#tlogs-replay:not([hidden])")
        wait_for(lambda: page.evaluate("window.shore.replay !== null && window.shore.replay !== undefined"), 30.0,
                 "the replay loaded")  # fmt: skip
        with page.expect_download() as download:  # after the replay's answer: the file holds all it read
            rows.first.locator("a", has_text=".tlog").click()
        saved = tmp_path / "from-page.tlog"
        download.value.save_as(saved)
        series, texts, modes = read_file(saved)
        assert len(series["xte_fc"]) > 20 and len(series["yaw_dist"]) >= 20 and len(texts) >= 3

        replay = page.evaluate("({rows: window.shoreLogs.rows.length, track: window.shoreLogs.track.length, "
                               "messages: window.shoreLogs.messages, end: window.shoreLogs.end})")  # fmt: skip
        assert replay["track"] >= 50 and replay["rows"] >= replay["track"]
        # the STATUSTEXTs in order with their times, as pymavlink reads them (the file may have grown since)
        got = [(m["t"], m["severity"], m["text"]) for m in replay["messages"]]
        assert len(got) >= 3 and [x[1:] for x in got] == [x[1:] for x in texts[: len(got)]]
        assert [x[0] for x in got] == pytest.approx([x[0] for x in texts[: len(got)]], abs=1e-5)
        assert any(text.startswith("Arming motors") for _t, _s, text in got)
        assert any(text.startswith("companion: engaged") for _t, _s, text in got), got

        # at the end of the replay, the live view's plots show the log's values (the window of history_s)
        slide(page, "s.max")
        wait_for(lambda: page.evaluate("window.shore.plots['plot-xte'].data[0].length") == page.evaluate(
            "window.shore.replay.rows.length"), 10.0, "the plots fed from the replay")  # fmt: skip
        xte = page.evaluate("window.shore.plots['plot-xte'].data")
        rudder = page.evaluate("window.shore.plots['plot-rudder'].data")
        dist = page.evaluate("window.shore.plots['plot-dist'].data")
        assert xte[0] == sorted(xte[0]) and xte[0][-1] <= replay["end"] and len(xte[0]) >= 50
        # the log's times, not the live boat's: five more live frames arrive and the plots still end where the log does
        frames = page.evaluate("window.shore.frames")
        wait_for(lambda: page.evaluate("window.shore.frames") >= frames + 5, 15.0, "five more live frames")
        assert page.evaluate("window.shore.plots['plot-xte'].data[0]")[-1] == xte[0][-1]
        checks = {"xte_fc": xte[1], "xte_m": xte[2], "rudder": rudder[1], "cmd_d": rudder[2], "yaw_dist": dist[1]}
        for name, values in checks.items():
            shown = [(t, v) for t, v in zip(xte[0], values, strict=True) if v is not None]
            assert len(shown) >= 10, (name, len(shown))
            wrong = [(t, v) for t, v in shown if not heard(series[name], t, v)]
            assert not wrong, (name, wrong[:5])
        # the companion's ±1-sigma band around its estimate: the xte_sd_m the real companion sent, as in the file
        band = [(t, x, hi, lo) for t, x, hi, lo in zip(xte[0], xte[2], xte[3], xte[4], strict=True) if hi is not None]
        assert len(band) >= 10, band
        for t, x, hi, lo in band:
            sd = (hi - lo) / 2
            latest = [v for at, v in series["xte_sd_m"] if at <= t + 1e-5][-1:]
            assert x == pytest.approx((hi + lo) / 2, abs=1e-6), (t, x, hi, lo)
            assert latest and sd == pytest.approx(latest[0], abs=1e-5), (t, sd, latest)
        page.click("[data-tab=vehicle]")
        messages = page.inner_text("#messages")
        assert messages.startswith(f"REPLAY of {log_id}:") and got[-1][2] in messages
        assert page.is_visible("#plots-replay") and "REPLAY" in page.inner_text("#plots-replay")
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOTS / "tlogs-replay.png"))

        # the slider back to the first message after arming: the messages and plots stop there
        arming = next(t for t, _s, text in got if text.startswith("Arming motors"))
        start = page.evaluate("window.shoreLogs.start")
        page.click("[data-tab=logs]")
        slide(page, f"String(Math.round(({arming} - {start}) * 10) + 1)")
        at = page.evaluate("window.shoreLogs.t")
        shown = page.evaluate("window.shore.replay.messages.map((m) => m.text)")
        assert shown == [text for t, _s, text in got if t <= at] and shown[-1].startswith("Arming motors")
        wait_for(lambda: page.evaluate("window.shore.plots['plot-xte'].data[0].slice(-1)[0]") <= at, 10.0,
                 "the plots cut at the replay's time")  # fmt: skip
        check_grid_shows_the_log(page, api, log_id, at, series, modes)

        # played at 20x, it advances; closed, the live view shows the live boat again
        page.select_option("#tlogs-speed", "20")
        page.click("#tlogs-play")
        wait_for(lambda: page.evaluate("window.shoreLogs.t") > at + 1.0, 30.0, "the replay to advance")
        assert "UTC" in page.inner_text("#tlogs-at")
        assert page.evaluate("window.shore.follow") is False  # the map stays on the replay while it runs
        page.click("#tlogs-close")
        assert page.evaluate("window.shore.replay") is None and page.is_hidden("#plots-replay")
        # at once, not at the next frame: the grid, the marker and the commands are the live boat's again
        assert page.is_hidden("#vehicle-replay") and page.evaluate(LIVE_MARKER_SHOWN)
        assert not page.is_disabled("button[data-cmd=hold]")
        assert page.get_attribute("button[data-cmd=start_mpc]", "title").startswith("the mode the companion's")
        assert "replay" not in page.inner_text("#telemetry").lower()
        assert page.evaluate("window.shore.follow") is True and page.evaluate("window.shoreLogs.line") is None
        wait_for(lambda: page.evaluate("window.shore.plots['plot-xte'].data[0].slice(-1)[0]") > time.time() - 5.0,
                 10.0, "the live plots back")  # fmt: skip
        page.click("[data-tab=vehicle]")
        wait_for(lambda: "REPLAY" not in page.inner_text("#messages"), 10.0, "the live messages back")
        assert page.evaluate("window.__violations") == [] and not errors, (errors, page.evaluate("window.__violations"))
