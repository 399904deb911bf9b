"""The page in Debian's Chromium (Playwright, no browser download) against real processes: ``python -m sim`` and
``python -m web``. The main flow: log in, build a mission by clicking on the map, save, upload, start in AUTO (the
flight controller's own follower), see the boat move and the plots grow, EMERGENCY STOP, see it disarmed; the main
page's screenshot is kept in out/screenshots/shore.png. Then two browsers at once, and a browser that reconnects;
and the mode selector and "Start MPC" with a scripted companion (yaw-rate back-end: GUIDED, armed, engaged; its
cross-track estimate with the 1-sigma band, stale when its values stop). The stop
status belongs to one press: a viewer's stop stops the boat (one attempt, one log row across both listeners), the
status gives way when the boat is armed again, a new page shows an old stop as past, a failed stop stays; the stop
confirmation's screenshot is kept in out/screenshots/stop-confirmed.png.

One Chromium for the module (each test its own fresh contexts), and one simulator and shore app for the tests that
neither fly, silence the boat nor need a signing key of their own: each leaves the boat disarmed, and each test's
stop is told from an earlier one by its press id."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterator
from contextlib import closing
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from sim.process import free_udp_port, start_sim
from tests.web.companion_peer import YAW_RATE, CompanionPeer
from tests.web.shore import (
    CHROMIUM,
    LIVE,
    SCREENSHOTS,
    Rig,
    login,
    new_contexts,
    sign_in,
    start_rig,
    start_shore,
    wait_for,
)

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} missing (.ci/run installs it)")
HOME = (45.7745, 126.678)
SPEEDUP = 3.0


@pytest.fixture(scope="module")
def shared_rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    with start_rig(tmp_path_factory.mktemp("shore") / "shore.sqlite3", home=HOME, speedup=SPEEDUP) as rig:
        yield rig


@pytest.fixture
def rig(shared_rig: Rig) -> Iterator[Rig]:
    """The module's rig, its boat disarmed again after the test (a failed test may have left it armed)."""
    yield shared_rig
    with closing(login(shared_rig.shore.url)) as api:
        if api.get("/api/vehicles/1").json().get("armed") is not False:
            api.post("/api/estop")
            wait_for(lambda: api.get("/api/vehicles/1").json().get("armed") is False, 30.0, "the boat disarmed")


#: the stop status shows this page's own press (an earlier test's stop may still show, as past)
OWN_PRESS = ("window.shore.press && document.getElementById('estop-status').dataset.press === window.shore.press.id "
             "&& document.getElementById('estop-status').dataset.state === 'current'")  # fmt: skip


def boat(page) -> dict:
    return page.evaluate("window.shore.vehicles[1]")


def distance_m(a: dict, b: dict) -> float:
    dn = (a["lat_deg"] - b["lat_deg"]) * 111_320.0
    de = (a["lon_deg"] - b["lon_deg"]) * 111_320.0 * math.cos(math.radians(a["lat_deg"]))
    return math.hypot(dn, de)


def test_plan_upload_start_watch_and_emergency_stop(tmp_path: Path, chromium_browser):
    port = free_udp_port()  # a simulator of its own: the flight moves the boat and scales the plots
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=SPEEDUP, home=HOME) as _sim, \
            start_shore(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{port}"]) as shore, \
            new_contexts(chromium_browser) as browser:  # fmt: skip
        page = browser.new_page()
        errors: list[str] = []
        requested: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        page.on("request", lambda request: requested.append(request.url))
        sign_in(page, shore.url)
        assert page.is_visible("#estop")
        page.wait_for_function("document.querySelector('[data-field=MAVLink]')?.textContent === 'UNSIGNED'",
                               timeout=15_000)  # this rig runs unsigned, and the page says so  # fmt: skip

        # build a mission by clicking on the map
        page.click("[data-tab=mission]")
        page.click("#add-mode")
        box = page.locator("#map").bounding_box()
        for fx, fy in [(0.55, 0.35), (0.7, 0.2), (0.85, 0.35), (0.9, 0.9)]:
            page.mouse.click(box["x"] + box["width"] * fx, box["y"] + box["height"] * fy)
        page.wait_for_function("window.shore.mission.waypoints.length === 4")
        page.click("#wp-table tbody tr:nth-child(4) button.wp-delete")  # delete the last one (a finger's way)
        page.wait_for_function("window.shore.mission.waypoints.length === 3")
        page.click("#add-mode")  # editing mode off: drag waypoint 2 by its vertex handle (Leaflet-Geoman)
        before = page.evaluate("window.shore.mission.waypoints[1]")
        handle = page.locator(".leaflet-marker-icon.marker-icon:not(.marker-icon-middle)").nth(1).bounding_box()
        x, y = handle["x"] + handle["width"] / 2, handle["y"] + handle["height"] / 2
        page.mouse.move(x, y)
        page.mouse.down()
        page.mouse.move(x + 30, y + 40, steps=5)
        page.mouse.up()
        page.wait_for_function(f"window.shore.mission.waypoints[1].lat < {before['lat']}")
        assert page.evaluate("window.shore.mission.waypoints[1].lon") > before["lon"]
        page.fill("#wp-table tbody tr:nth-child(1) input", "2")
        page.dispatch_event("#wp-table tbody tr:nth-child(1) input", "change")
        page.fill("#mission-name", "clicked mission")
        page.click("#mission-save")
        page.wait_for_function("document.getElementById('mission-answer').textContent.startsWith('saved')")
        with closing(login(shore.url)) as api:
            (saved,) = api.get("/api/missions").json()
            assert saved["name"] == "clicked mission" and saved["waypoints"] == 3
            doc = api.get(f"/api/missions/{saved['id']}").json()["document"]
            assert doc["waypoints"][0]["speed_m_s"] == 2.0

        # upload with progress, then compare with what the boat holds
        page.click("#mission-upload")
        page.wait_for_function("document.getElementById('upload-text').textContent.includes('verified')",
                               timeout=60_000)  # fmt: skip
        page.click("#mission-compare")
        page.wait_for_function("document.getElementById('mission-answer').textContent.startsWith('MATCH')",
                               timeout=30_000)  # fmt: skip

        # start with the flight controller's own follower; the boat moves, the plots grow
        page.click("[data-tab=vehicle]")
        start = boat(page)
        rows_before = page.evaluate("(window.shore.history['1'] || []).length")
        page.click("button[data-cmd=start_auto]")
        page.wait_for_function("window.shore.vehicles[1].mode === 'AUTO' && window.shore.vehicles[1].armed === true",
                               timeout=30_000)  # fmt: skip
        wait_for(lambda: distance_m(boat(page), start) > 8.0, 90.0, "the boat to move 8 m")
        wait_for(lambda: page.evaluate("window.shore.plots['plot-xte'].data[0].length") > rows_before + 25, 60.0,
                 "the plots to grow by 25 points")  # fmt: skip
        xte = page.evaluate("window.shore.plots['plot-xte'].data[1].filter(x => x !== null).length")
        rudder = page.evaluate("window.shore.plots['plot-rudder'].data[1].filter(x => x !== null && x !== 0).length")
        assert xte > 10 and rudder > 0
        assert page.evaluate("window.shore.track.getLatLngs().length") > 10
        marker = page.evaluate("(() => { const m = window.shore.boatMarkers[1].getLatLng(); "
                               "return [m.lat, m.lng]; })()")
        assert marker == pytest.approx([boat(page)["lat_deg"], boat(page)["lon_deg"]], abs=2e-4)
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOTS / "shore.png"))
        assert (SCREENSHOTS / "shore.png").stat().st_size > 10_000

        # one tap: EMERGENCY STOP, no dialog; the page shows the ACK and the HEARTBEAT-confirmed disarm
        page.on("dialog", lambda d: errors.append(f"unexpected dialog {d.message}"))
        page.click("#estop")
        page.wait_for_function("document.getElementById('estop-status').textContent.includes('ACK')", timeout=10_000)
        page.wait_for_function("document.getElementById('estop-status').textContent.includes('HEARTBEAT: DISARMED')",
                               timeout=15_000)  # fmt: skip
        assert boat(page)["armed"] is False
        page.wait_for_function("window.shore.vehicles[1].mode === 'HOLD'", timeout=10_000)
        page.click("[data-tab=log]")
        page.wait_for_function("document.getElementById('log-table').textContent.includes('estop')", timeout=10_000)
        log_text = page.inner_text("#log-table")
        assert "upload" in log_text and "start_auto" in log_text
        assert not errors, errors
        assert any(u.startswith(shore.stop_url) for u in requested)  # the stop also went to its own listener
        ours = (shore.url, shore.url.replace("http", "ws"), shore.stop_url)
        foreign = [u for u in requested if not u.startswith(ours)]
        assert not foreign, foreign  # nothing fetched from anywhere but the app (no CDN, no tiles by default)


def test_two_browsers_same_state_keyboard_stop_reconnect_and_lost_link_alarm(tmp_path: Path, chromium_browser):
    port = free_udp_port()  # a simulator of its own: the test silences it
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=SPEEDUP, home=HOME) as sim, \
            start_shore(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{port}"]) as shore, \
            new_contexts(chromium_browser, 2) as (first, second):  # fmt: skip
        a, b = first.new_page(), second.new_page()
        sign_in(a, shore.url)
        sign_in(b, shore.url)

        # a command from A shows in B: the mode, and the command log row
        a.click("button[data-cmd=arm]")
        a.wait_for_function("document.getElementById('cmd-answer').textContent.startsWith('arm: MAV_RESULT_ACCEPTED')",
                            timeout=30_000)  # fmt: skip
        b.wait_for_function("window.shore.vehicles[1].armed === true", timeout=15_000)
        b.click("[data-tab=log]")
        b.wait_for_function("document.getElementById('log-table').textContent.includes('arm')", timeout=15_000)

        # a mission saved in A is listed in B
        with closing(login(shore.url)) as api:
            r = api.post("/api/missions", json={"name": "shared", "document": {"home": None, "waypoints": [
                {"lat": HOME[0] + 5e-4, "lon": HOME[1], "speed_m_s": None}]}})  # fmt: skip
            assert r.status_code == 201
        b.click("[data-tab=mission]")
        b.click("#mission-new")
        b.evaluate("refreshMissionList()")
        b.wait_for_function("document.getElementById('mission-list').textContent.includes('shared')")

        # both see the same live state
        for page in (a, b):
            page.wait_for_function("window.shore.frames > 20")
        sa, sb = boat(a), boat(b)
        assert (sa["mode"], sa["armed"], sa["system_id"]) == (sb["mode"], sb["armed"], sb["system_id"])

        # B drops its WebSocket for 3 s; on reconnect its history covers the gap (catch-up from the server)
        b.evaluate("window.shore.ws.onclose = null; window.shore.ws.close()")
        gap_start = time.time()
        time.sleep(3.0)
        gap_end = time.time()
        b.evaluate("connect()")
        b.wait_for_function(f"(window.shore.history['1'] || []).some(r => r[0] > {gap_start + 0.5} && r[0] < "
                            f"{gap_end - 0.5})", timeout=15_000)  # fmt: skip
        rows_a = a.evaluate("window.shore.history['1'].length")
        rows_b = b.evaluate("window.shore.history['1'].length")
        assert abs(rows_a - rows_b) <= 10

        # the keyboard shortcut stops the boat (no click, no dialog)
        a.keyboard.press("Escape")
        a.wait_for_function("document.getElementById('estop-status').textContent.includes('HEARTBEAT: DISARMED')",
                            timeout=15_000)  # fmt: skip
        b.wait_for_function("window.shore.vehicles[1].armed === false", timeout=15_000)

        # the boat goes silent: both pages raise the alarm (banner; a tone where audio is allowed)
        assert a.is_hidden("#alarm")
        sim.process.kill()
        for page in (a, b):
            page.wait_for_function("!document.getElementById('alarm').hidden && "
                                   "document.getElementById('alarm').textContent.includes('LINK LOST')",
                                   timeout=30_000)  # fmt: skip
        # ...and the stop status, no longer backed by live telemetry, looks stale
        a.wait_for_function("document.getElementById('estop-status').classList.contains('stale') && "
                            "document.getElementById('estop-status').textContent.includes('(stale')",
                            timeout=15_000)  # fmt: skip


def test_mode_selector_and_start_mpc_with_the_companion(rig: Rig, chromium_browser):
    shore = rig.shore
    with new_contexts(chromium_browser) as browser:
        peer = CompanionPeer(rig.companion_port, backend=YAW_RATE)
        try:
            page = browser.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            sign_in(page, shore.url)

            # the operator's mode selector, through the set-mode API
            page.select_option("#mode-select", "LOITER")
            page.click("#mode-set")
            page.wait_for_function("window.shore.vehicles[1].mode === 'LOITER'", timeout=30_000)
            page.wait_for_function("document.getElementById('cmd-answer').textContent.startsWith('set_mode: "
                                   "MAV_RESULT_ACCEPTED')", timeout=10_000)  # fmt: skip

            # one tap: the yaw-rate back-end's GUIDED, armed, engaged
            page.wait_for_function("window.shore.vehicles[1].companion.backend === 'yaw-rate'", timeout=30_000)
            assert "standby" in page.inner_text("#companion")
            page.click("button[data-cmd=start_mpc]")
            page.wait_for_function("!document.getElementById('cmd-answer').textContent.endsWith('sent…')",
                                   timeout=30_000)  # fmt: skip
            answer = page.inner_text("#cmd-answer")
            assert answer.startswith("start_mpc: ") and "yaw-rate, needs GUIDED" in answer, answer
            assert "arm: MAV_RESULT_ACCEPTED" in answer and "(companion acknowledged)" in answer, answer
            page.wait_for_function("window.shore.vehicles[1].companion.engaged === true", timeout=15_000)
            page.wait_for_function("document.getElementById('companion').textContent.includes('ENGAGED')",
                                   timeout=10_000)  # fmt: skip
            v = boat(page)
            assert (v["mode"], v["armed"]) == ("GUIDED", True) and peer.engaged
            check_the_cross_track_band(page, peer)

            # the companion's station hold: "Hold here", the hold state on the page, "Continue"
            page.click("button[data-cmd=companion_hold]")
            page.wait_for_function("document.getElementById('companion').textContent.includes('HOLDING STATION')",
                                   timeout=10_000)  # fmt: skip
            assert "1.5 m from the point · until continued" in page.inner_text("#companion")
            page.click("button[data-cmd=companion_continue]")
            page.wait_for_function("!document.getElementById('companion').textContent.includes('HOLDING STATION')",
                                   timeout=10_000)  # fmt: skip
            assert peer.commands[-2:] == [M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_DO_PAUSE_CONTINUE]
            page.click("[data-tab=log]")
            page.wait_for_function("document.getElementById('log-table').textContent.includes('MISSION_START')",
                                   timeout=10_000)  # fmt: skip
            log_text = page.inner_text("#log-table")
            assert "step 2/4: mode GUIDED" in log_text and "step 3/4: arm" in log_text

            # a refusal shows its reason: the companion gone
            page.click("[data-tab=vehicle]")
            page.click("#estop")
            page.wait_for_function("window.shore.vehicles[1].armed === false", timeout=15_000)
            peer.silent = True
            page.wait_for_function("window.shore.vehicles[1].companion.present === false", timeout=15_000)
            page.click("button[data-cmd=start_mpc]")
            page.wait_for_function("document.getElementById('cmd-answer').textContent.includes('companion absent')",
                                   timeout=10_000)  # fmt: skip
            assert boat(page)["armed"] is False
            assert not errors, errors
        finally:
            peer.close()


#: the XTE plot's newest companion point: (t, xte, +1 sigma, -1 sigma), null before any
NEWEST_BAND = """(() => { const d = window.shore.plots['plot-xte'].data; const n = d[0].length - 1;
  return n < 0 ? null : [d[0][n], d[2][n], d[3][n], d[4][n]]; })()"""
#: the RGBA of the XTE plot's canvas inside the band: halfway between the estimate and its +1 sigma, 4 px before
#: the newest point
BAND_PIXEL = """(() => { const u = window.shore.plots['plot-xte'], d = u.data, n = d[0].length - 1;
  const x = Math.round(u.valToPos(d[0][n], 'x', true)) - 4;
  const y = Math.round(u.valToPos((d[2][n] + d[3][n]) / 2, 'y', true));
  return Array.from(u.ctx.getImageData(x, y, 1, 1).data); })()"""


def check_the_cross_track_band(page, peer: CompanionPeer) -> None:
    """The companion's cross-track estimate with its 1-sigma (the peer's 0.42 and 0.10 m): "XTE 0.42 ± 0.10 m" in the
    companion's box and the grid, the XTE plot's shaded band from 0.32 to 0.52 m; a value that is no standard
    deviation said refused, with no band; when the values stop coming (its HEARTBEAT still beating) the text says
    stale and the band ends."""
    xte_text = "document.querySelector('#companion [data-field=xte]')?.textContent"
    page.wait_for_function(f"{xte_text} === 'XTE 0.42 ± 0.10 m'", timeout=10_000)
    assert page.inner_text("#telemetry [data-field='cross-track (MPC)']") == "0.42 ± 0.10 m"
    wait_for(lambda: (b := page.evaluate(NEWEST_BAND)) is not None and b[2] is not None, 10.0, "the band plotted")
    _t, xte, upper, lower = page.evaluate(NEWEST_BAND)
    assert (xte, upper, lower) == pytest.approx((0.42, 0.52, 0.32), abs=1e-6)
    wait_for(lambda: page.evaluate("window.shore.plots['plot-xte'].data[0].length") > 5, 10.0, "a few rows")
    # the band's fill, rgba(224, 0, 0, 0.15) on the transparent canvas (nothing drawn there: 0, 0, 0, 0); waited
    # for: the plot paints its newest rows at the next animation frame, a busy browser's later than the data
    def band_fill() -> bool:
        r, g, b, a = page.evaluate(BAND_PIXEL)
        return r > 180 and g < 40 and b < 40 and 20 <= a <= 60

    wait_for(band_fill, 10.0, "the band's fill, rgba(224, 0, 0, 0.15), at the newest rows")
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.locator("#plot-xte").screenshot(path=str(SCREENSHOTS / "xte-band.png"))
    peer.xte_sd = 5000.0  # no standard deviation: refused by the shore app, the page says so and draws no band
    try:
        page.wait_for_function(f"{xte_text}.startsWith('XTE 0.42 m (± refused: xte_sd_m 5000.0 is no standard')",
                               timeout=10_000)  # fmt: skip
        wait_for(lambda: page.evaluate(NEWEST_BAND)[2] is None, 10.0, "no band from a refused value")
    finally:
        peer.xte_sd = 0.10
    page.wait_for_function(f"{xte_text} === 'XTE 0.42 ± 0.10 m'", timeout=10_000)
    peer.values_paused = True
    try:
        page.wait_for_function(f"{xte_text}.includes('(stale, ')", timeout=10_000)
        assert "0.42 ± 0.10 m" in page.inner_text("#companion"), "the last values, marked stale"
        wait_for(lambda: page.evaluate(NEWEST_BAND)[2] is None, 15.0, "the band to end (values stale)")
    finally:
        peer.values_paused = False
    page.wait_for_function(f"{xte_text} === 'XTE 0.42 ± 0.10 m'", timeout=10_000)


def test_the_page_shows_a_signed_link(tmp_path: Path, chromium_browser):
    """The simulator and the app with one signing key (a rig of its own): the boat's MAVLink badge says signed."""
    from usvcore.signing import write_new_key

    key = tmp_path / "signing.key"
    write_new_key(key)
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=SPEEDUP, home=HOME, extra_args=["--signing-key", str(key)]), \
            start_shore(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{port}"],
                        extra=["--signing-key", str(key)]) as shore, \
            new_contexts(chromium_browser) as browser:  # fmt: skip
        page = browser.new_page()
        sign_in(page, shore.url)
        page.wait_for_function("document.querySelector('[data-field=MAVLink] .pill.ok')?.textContent === 'signed'",
                               timeout=30_000)  # fmt: skip
        assert boat(page)["signed"] is True


def test_the_page_works_under_its_content_security_policy(rig: Rig, chromium_browser):
    shore = rig.shore
    with new_contexts(chromium_browser, bypass_csp=False) as browser:
        page = browser.new_page()
        # waited for here: wait_for_function compiles its predicate with eval, which the policy forbids
        sign_in(page, shore.url, watch_csp=True, wait_live=False)
        wait_for(lambda: page.evaluate(LIVE), 60.0, "boat 1's position over the WebSocket")
        page.click("#estop")
        wait_for(lambda: page.evaluate(OWN_PRESS) and "ACK" in page.inner_text("#estop-status"), 30.0,
                 "the stop's answer on the page")  # fmt: skip
        assert page.evaluate("window.__violations") == []


STOP_STATUS = "document.getElementById('estop-status')"
#: records every moment the stop status says DISARMED while the page shows the boat ARMED (must never happen)
WATCH_DISARMED_UNDER_ARMED = f"""(() => {{
  window.violations = [];
  const el = {STOP_STATUS};
  new MutationObserver(() => {{
    const v = window.shore.vehicles[1];
    if (v && v.armed === true && el.textContent.includes('DISARMED')) window.violations.push(el.textContent);
  }}).observe(el, {{ childList: true, characterData: true, subtree: true }});
}})()"""


def status(page) -> dict:
    return page.evaluate(f"(() => {{ const el = {STOP_STATUS}; return {{ text: el.textContent, "
                         "state: el.dataset.state, press: el.dataset.press }; })()")  # fmt: skip


def test_stop_status_belongs_to_one_press_a_viewers_stop_stops_the_boat_and_a_failure_stays(rig: Rig, chromium_browser):
    shore = rig.shore
    viewer_password = "tide-3141-deck-harbour"  # not containing the user name (the password rule)
    with new_contexts(chromium_browser, 2) as (watch_browser, admin_browser), closing(login(shore.url)) as api:
        r = api.post("/api/auth/users", json={"username": "watch", "password": viewer_password, "role": "viewer"})
        assert r.status_code == 201, r.text
        api.post("/api/vehicles/1/commands/set_mode", json={"mode": "MANUAL"})
        assert api.post("/api/vehicles/1/commands/arm").status_code == 200
        page = watch_browser.new_page()
        errors: list[str] = []
        requested: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        page.on("request", lambda request: requested.append(request.url))
        sign_in(page, shore.url, "watch", viewer_password)
        page.evaluate(WATCH_DISARMED_UNDER_ARMED)
        page.wait_for_function("window.shore.vehicles[1].armed === true", timeout=15_000)

        # a viewer's press stops the boat; the status is that press's: who, ACK, the HEARTBEAT-confirmed disarm
        page.click("#estop")
        page.wait_for_function(f"{STOP_STATUS}.textContent.includes('HEARTBEAT: DISARMED')", timeout=15_000)
        shown = status(page)
        assert shown["state"] == "current" and "by watch" in shown["text"] and "ACK" in shown["text"], shown
        v = boat(page)
        assert v["armed"] is False
        assert v["estop"]["press_id"] == shown["press"] == page.evaluate("window.shore.press.id")
        assert v["estop"]["heartbeat_requests"] >= 1 and v["estop"]["confirm_latency_ms"] is not None
        print(f"stop: ACK {v['estop']['ack_latency_ms']:.0f} ms, HEARTBEAT-confirmed "
              f"{v['estop']['confirm_latency_ms']:.0f} ms after it")  # fmt: skip
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOTS / "stop-confirmed.png"))
        assert (SCREENSHOTS / "stop-confirmed.png").stat().st_size > 10_000
        assert any(u.startswith(shore.stop_url) for u in requested)  # the press went to both listeners...

        def press_rows() -> list[dict]:
            return [row for row in api.get("/api/commands?limit=50").json()
                    if row["command"] == "estop" and shown["press"][:8] in row["detail"]]  # fmt: skip

        wait_for(lambda: bool(press_rows()), 10.0, "the press's log row")
        (row,) = press_rows()  # ...and is one stop: one log row
        assert row["username"] == "watch" and "by a viewer" in row["detail"] and row["ok"] is True

        # a new page shows that stop as past, with its age, never as the current state
        other = admin_browser.new_page()
        other.on("pageerror", lambda exc: errors.append(str(exc)))
        sign_in(other, shore.url)
        other.evaluate(WATCH_DISARMED_UNDER_ARMED)
        other.wait_for_function(f"{STOP_STATUS}.textContent !== ''", timeout=15_000)
        old = status(other)
        assert old["state"] == "past" and old["text"].startswith("last stop") and " ago" in old["text"], old

        # armed again: the stop status gives way on both pages
        api.post("/api/vehicles/1/commands/set_mode", json={"mode": "MANUAL"})
        assert api.post("/api/vehicles/1/commands/arm").status_code == 200
        for p in (page, other):
            p.wait_for_function(f"window.shore.vehicles[1].armed === true && {STOP_STATUS}.textContent === ''",
                                timeout=15_000)  # fmt: skip
            frames = p.evaluate("window.shore.frames")
            p.wait_for_function(f"window.shore.frames > {frames + 10}", timeout=15_000)
            assert status(p)["text"] == "", status(p)

        # a stop that fails (the session is gone: both listeners refuse) stays on the page, frame after frame
        watch_browser.clear_cookies()
        page.click("#estop")
        page.wait_for_function(f"{STOP_STATUS}.textContent.startsWith('STOP FAILED')", timeout=15_000)
        frames = page.evaluate("window.shore.frames")
        page.wait_for_function(f"window.shore.frames > {frames + 10}", timeout=15_000)
        failed = status(page)
        assert failed["state"] == "failed" and "401" in failed["text"], failed
        assert boat(page)["armed"] is True  # true: nothing stopped the boat
        for p in (page, other):
            assert p.evaluate("window.violations") == [], p.evaluate("window.violations")
        assert not errors, errors
        api.post("/api/estop")
