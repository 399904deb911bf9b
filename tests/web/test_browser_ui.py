"""The page's smaller promises, in Debian's Chromium against real processes (``python -m sim``, ``python -m web``, a
scripted companion): before login no stop button and no "Log out"; a plain click on the map gives a hint; the mode
selector shows the boat's mode; waypoint badges sit on their points; a refused field reads "waypoint 1: speed (m/s)"
and is highlighted; "upload started" gives way to "upload verified"; a long chunked STATUSTEXT shows whole; the
plots are laptop-sized with units, ticks and legend values; the stop's status does not move the header; and the
Users tab: an admin makes, changes, disables, enables and resets a user, a viewer has no such tab and finds the
controls the app would refuse them disabled (EMERGENCY STOP stays); a session ended
elsewhere shows "signed out".

One simulator (a link for the shore app, one for a scripted companion), one shore app and one Chromium for the module,
each test in fresh browser contexts of its own."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import closing

import httpx
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.web.companion_peer import CompanionPeer
from tests.web.shore import CHROMIUM, SCREENSHOTS, Rig, login, new_contexts, sign_in, start_rig, wait_for

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} missing (.ci/run installs it)")
HOME = (45.7745, 126.678)
LONG_TEXT = ("companion: engaged (yaw-rate, MPC horizon 40 steps, the rate recommended): items 2..7, 6 waypoints; "
             "waypoint 3 skipped: 6100 m from home")  # fmt: skip
CREW_PASSWORD = "harbour-lights-at-dusk"


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    with start_rig(tmp_path_factory.mktemp("shore") / "shore.sqlite3", home=HOME, speedup=3.0) as rig:
        yield rig


def send_long_text(peer: CompanionPeer, text: str) -> None:
    data = text.encode()
    for seq, start in enumerate(range(0, len(data), 50)):
        peer.send(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, data[start : start + 50], 77, seq))


def badge_offsets(page) -> list[float]:
    """Pixels between each waypoint badge's centre and its waypoint's point on the map."""
    return page.evaluate("""(() => {
        const map = window.shore.map, box = map.getContainer().getBoundingClientRect();
        return [...document.querySelectorAll('.wp-icon')].map((el, i) => {
            const w = window.shore.mission.waypoints[i], p = map.latLngToContainerPoint([w.lat, w.lon]);
            const r = el.getBoundingClientRect();
            return Math.hypot(r.left + r.width / 2 - box.left - p.x, r.top + r.height / 2 - box.top - p.y);
        });
    })()""")


def test_small_items_of_the_page(rig: Rig, chromium_browser):
    shore = rig.shore
    with new_contexts(chromium_browser) as browser:
        peer = CompanionPeer(rig.companion_port)
        try:
            page = browser.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda exc: errors.append(str(exc)))

            # before login: neither the stop nor "Log out"
            page.goto(shore.url)
            page.wait_for_selector("#login-form", state="visible")
            assert page.is_hidden("#estop") and page.is_hidden("#logout")
            sign_in(page, shore.url)
            assert page.is_visible("#estop") and page.is_visible("#logout")

            # the mode selector shows the boat's mode, also when another client changes it
            page.wait_for_function("document.getElementById('mode-select').value === window.shore.vehicles[1].mode")
            with closing(login(shore.url)) as api:
                r = api.post("/api/vehicles/1/commands/set_mode", json={"mode": "LOITER"})
                assert r.status_code == 200, r.text
            page.wait_for_function("document.getElementById('mode-select').value === 'LOITER'", timeout=15_000)

            # a plain click on the map: a hint, no waypoint
            box = page.locator("#map").bounding_box()
            page.mouse.click(box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.6)
            page.wait_for_selector("#map-hint", state="visible")
            assert "toggle + Add waypoints to add points" in page.inner_text("#map-hint")
            assert page.evaluate("window.shore.mission.waypoints.length") == 0

            # waypoint badges centred on their points
            page.click("[data-tab=mission]")
            page.click("#add-mode")
            for fx, fy in [(0.45, 0.45), (0.7, 0.3)]:
                page.mouse.click(box["x"] + box["width"] * fx, box["y"] + box["height"] * fy)
            page.wait_for_function("window.shore.mission.waypoints.length === 2")
            page.click("#add-mode")
            offsets = badge_offsets(page)
            assert len(offsets) == 2 and max(offsets) <= 3.0, offsets

            # a refused field, named as the table names it and highlighted
            page.fill("#wp-table tbody tr:nth-child(1) input", "0")
            page.dispatch_event("#wp-table tbody tr:nth-child(1) input", "change")
            page.fill("#mission-name", "small items")
            page.click("#mission-save")
            page.wait_for_function("document.getElementById('mission-answer').textContent.startsWith('not saved')")
            answer = page.inner_text("#mission-answer")
            assert "waypoint 1: speed (m/s): " in answer and "body." not in answer, answer
            assert page.evaluate("document.querySelector('#wp-table tbody tr:nth-child(1) input')"
                                 ".classList.contains('invalid')")  # fmt: skip

            # "upload started" gives way to "upload verified"
            page.fill("#wp-table tbody tr:nth-child(1) input", "1.5")
            page.dispatch_event("#wp-table tbody tr:nth-child(1) input", "change")
            page.click("#mission-save")
            page.wait_for_function("document.getElementById('mission-answer').textContent.startsWith('saved')")
            page.click("#mission-upload")
            page.wait_for_function("document.getElementById('mission-answer').textContent"
                                   ".startsWith('upload verified')", timeout=60_000)  # fmt: skip
            assert "upload started" not in page.inner_text("#mission-answer")

            # a long STATUSTEXT (four chunks) shows whole
            page.click("[data-tab=vehicle]")
            send_long_text(peer, LONG_TEXT)
            page.wait_for_function(f"document.getElementById('companion-texts').textContent.includes({LONG_TEXT!r})",
                                   timeout=15_000)  # fmt: skip
            page.wait_for_function(f"document.getElementById('messages').textContent.includes({LONG_TEXT!r})",
                                   timeout=15_000)  # fmt: skip

            # readable plots: laptop-sized, units on the axes, several ticks, legends with the newest values
            # at least 10 s of data, so the time axis has room for its ticks whatever the machine's load
            wait_for(lambda: page.evaluate("(d => d.length > 20 && d[d.length - 1] - d[0] >= 10)"
                                           "(window.shore.plots['plot-xte'].data[0])"), 90.0, "10 s of plot data")
            # and drawn with them: a loaded machine may not have redrawn each plot since (ticks are the last draw's)
            wait_for(lambda: page.evaluate("Object.values(window.shore.plots).every(p => (p.axes[0]._splits || [])"
                                           ".length >= 2)"), 90.0, "every plot drawn with its time ticks")  # fmt: skip
            plots = page.evaluate("""Object.entries(window.shore.plots).map(([id, p]) => ({ id, height: p.height,
                label: p.axes[1].label, ticks: (p.axes[1]._splits || []).length,
                xticks: (p.axes[0]._splits || []).length,
                legend: [...document.querySelectorAll('#' + id + ' .u-legend .u-value')].map(e => e.textContent) }))""")
            for p in plots:
                assert 220 <= p["height"] <= 260, p
                assert p["label"] and p["ticks"] >= 4 and p["xticks"] >= 2, p
                assert p["legend"][0] != "--" and all(x not in ("--", "") for x in p["legend"][:2]), p
            xte = next(p for p in plots if p["id"] == "plot-xte")
            assert xte["label"] == "metres" and xte["legend"][1].endswith(" m"), xte

            # the stop's status has its space: the header does not jump
            before = page.evaluate("[document.getElementById('top').offsetHeight, "
                                   "document.getElementById('estop').getBoundingClientRect().top]")  # fmt: skip
            page.click("#estop")  # this page's press (an earlier stop may show, as past)
            page.wait_for_function("window.shore.press && document.getElementById('estop-status').dataset.press === "
                                   "window.shore.press.id && document.getElementById('estop-status').textContent"
                                   ".includes('ACK')", timeout=15_000)  # fmt: skip
            after = page.evaluate("[document.getElementById('top').offsetHeight, "
                                  "document.getElementById('estop').getBoundingClientRect().top]")  # fmt: skip
            assert after == before, (before, after)
            SCREENSHOTS.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(SCREENSHOTS / "shore-small-items.png"))
            assert not errors, errors
        finally:
            peer.close()


def test_users_tab_for_admins_only(rig: Rig, chromium_browser):
    shore = rig.shore
    with new_contexts(chromium_browser) as browser, closing(login(shore.url)) as api:
        page = browser.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        sign_in(page, shore.url)

        def user(name: str) -> dict:
            return next(u for u in api.get("/api/auth/users").json() if u["username"] == name)

        page.wait_for_selector("#users-tab", state="visible")
        page.click("#users-tab")
        page.wait_for_selector("#users-table tr[data-user=admin]")

        # the rule is named when broken; nothing made
        page.fill("#new-user-name", "deckhand")
        page.fill("#new-user-pass", "password1234")
        page.click("#user-create button[type=submit]")
        page.wait_for_function("document.getElementById('users-answer').textContent.includes('a common password')")
        assert "deckhand" not in [u["username"] for u in api.get("/api/auth/users").json()]
        page.fill("#new-user-pass", "deckhand-on-watch")
        page.click("#user-create button[type=submit]")
        page.wait_for_function("document.getElementById('users-answer').textContent.includes('must not contain "
                               "the user name')")  # fmt: skip

        # made, then its role changed
        page.fill("#new-user-pass", CREW_PASSWORD)
        page.click("#user-create button[type=submit]")
        page.wait_for_selector("#users-table tr[data-user=deckhand]")
        assert user("deckhand")["role"] == "viewer"
        page.select_option("#users-table tr[data-user=deckhand] select", "operator")
        wait_for(lambda: user("deckhand")["role"] == "operator", 10.0, "the role change")

        # disabled: cannot log in; enabled again: can
        page.click("#users-table tr[data-user=deckhand] button:text('Disable')")
        wait_for(lambda: user("deckhand")["disabled"] is True, 10.0, "the user disabled")
        page.wait_for_selector("#users-table tr[data-user=deckhand].disabled")
        credentials = {"username": "deckhand", "password": CREW_PASSWORD}
        assert httpx.post(f"{shore.url}/api/auth/login", json=credentials).status_code == 401
        page.click("#users-table tr[data-user=deckhand] button:text('Enable')")
        wait_for(lambda: user("deckhand")["disabled"] is False, 10.0, "the user enabled")
        assert httpx.post(f"{shore.url}/api/auth/login", json=credentials).status_code == 200

        # the password reset
        page.click("#users-table tr[data-user=deckhand] button:text('Reset password')")
        page.fill("#users-table tr[data-user=deckhand] form.reset input", "fresh-tide-and-north-wind")
        page.click("#users-table tr[data-user=deckhand] form.reset button")
        page.wait_for_function("document.getElementById('users-answer').textContent.includes('password set')")
        assert httpx.post(f"{shore.url}/api/auth/login", json=credentials).status_code == 401
        credentials["password"] = "fresh-tide-and-north-wind"
        assert httpx.post(f"{shore.url}/api/auth/login", json=credentials).status_code == 200
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOTS / "shore-users.png"))

        # a viewer has no Users tab
        r = api.post("/api/auth/users", json={"username": "watcher", "password": CREW_PASSWORD, "role": "viewer"})
        assert r.status_code == 201, r.text
        page.click("#logout")  # the page reloads to its login form
        page.wait_for_function("window.shore && !window.shore.me && !document.getElementById('login').hidden",
                               timeout=15_000)  # fmt: skip
        sign_in(page, None, "watcher", CREW_PASSWORD)
        page.wait_for_timeout(500)  # users.js had its chance to show the tab
        assert page.is_hidden("#users-tab")
        # ...and what the app would refuse a viewer is disabled and says why; the stop is not
        page.wait_for_function("document.getElementById('mission-upload').disabled")
        for control in ("button[data-cmd=arm]", "button[data-cmd=start_mpc]", "button[data-cmd=fence_disable]",
                        "#mode-set", "#mode-select", "#mission-save", "#mission-upload",
                        "#mission-import"):  # fmt: skip
            assert page.is_disabled(control), control
            assert "viewer" in (page.get_attribute(control, "title") or ""), control
        assert page.is_enabled("#estop") and page.is_visible("#estop")
        assert page.is_enabled("#mission-download")  # reading the boat's mission is a viewer's
        assert not errors, errors


def test_the_page_shows_signed_out_when_its_session_ends_elsewhere(rig: Rig, chromium_browser):
    """The session ended from elsewhere (here the same session logged out by a script): the live WebSocket is closed
    with "signed out" and the page takes down what it showed and asks to log in; logging in again starts it afresh."""
    shore = rig.shore
    with new_contexts(chromium_browser) as browser:
        page = browser.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        sign_in(page, shore.url, wait_live=False)
        page.wait_for_function("window.shore.frames > 1", timeout=60_000)
        cookie = next(c["value"] for c in browser.cookies() if c["name"] == "usv_session")
        csrf = page.evaluate("window.shore.csrf")
        r = httpx.post(f"{shore.url}/api/auth/logout", cookies={"usv_session": cookie},
                       headers={"X-CSRF-Token": csrf}, timeout=30)  # fmt: skip
        assert r.status_code == 204
        page.wait_for_selector("#login-form", state="visible", timeout=30_000)
        assert page.is_hidden("#app")
        assert "Signed out" in page.inner_text("#login-error")
        assert page.inner_text("#link-status") == "signed out"
        assert page.evaluate("window.shore.me") is None
        sign_in(page, None, wait_live=False)
        page.wait_for_function("window.shore && window.shore.me !== null && window.shore.frames > 1",  # reloads first
                               timeout=60_000)
        assert page.is_visible("#app") and errors == []
