"""The companion's engagement logs fetched over the boat's MAVLink link: the real simulator, the real companion
(``python -m autopilot run``, its logs written by its own ``EngagementLog``) and the real shore app (``python -m web``)
over UDP, the shore's link through a lossy relay (10 % of the datagrams lost, some duplicated and reordered). The
companion answers LOG_REQUEST_LIST / LOG_REQUEST_DATA for its logs (``autopilot.companion.log_server``), routed by the
simulated flight controller as ArduPilot routes; the app (``POST /api/companion-logs/fetch``) stores them byte for
byte as the companion wrote them, asking again for what the loss took; a second fetch fetches nothing; a link cut
mid-log stores nothing of that log and the next fetch goes on from where it stopped; a log that is not a companion log
is refused whole; without a companion, a clear 409. The page's "Fetch from boat" button (Debian's Chromium) says what
a fetch did, and the trip's plot (every engagement flown in the trip, in one figure set) is served as a PNG."""

from __future__ import annotations

import math
import os
import time
from contextlib import closing
from pathlib import Path

import httpx

from autopilot.companion.process import start_companion
from gcs.log_download import CHUNK, LogTimeouts
from sim.process import free_udp_port, start_sim
from tests.lossy_proxy import LinkImpairment, LossyProxy
from tests.web.shore import CHROMIUM, chromium, login, sign_in, start_shore, wait_for
from tests.web.test_companion_logs import HOME, write_log

PNG = b"\x89PNG\r\n\x1a\n"
LOSSY = LinkImpairment(drop=0.1, duplicate=0.02, reorder=0.02)


def fetch(api: httpx.Client, timeout_s: float = 240.0) -> dict:
    """One fetch from boat 1, to its end."""
    r = api.post("/api/companion-logs/fetch?system_id=1")
    assert r.status_code == 202, r.text
    job = r.json()
    assert job["state"] == "running"

    def ended() -> dict | None:
        state = api.get("/api/companion-logs/fetch?system_id=1").json()
        return None if state["state"] == "running" else state

    wait_for(ended, timeout_s, "the fetch to end")
    out = ended()
    assert out is not None and out["id"] == job["id"]
    return out


def stored(store: Path, name: str) -> tuple[bytes, bytes] | None:
    csv, meta = store / f"sys001-{name}.csv", store / f"sys001-{name}.json"
    return (csv.read_bytes(), meta.read_bytes()) if csv.exists() else None


def windows(size: int) -> int:
    return math.ceil(size / LogTimeouts().window_bytes)


def fetch_in_the_page(shore_url: str) -> str:
    """The Tlogs tab's "Fetch from boat", clicked in Chromium: what it says once the fetch ended."""
    with chromium() as browser:
        page = browser.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        sign_in(page, shore_url)
        page.click("[data-tab=logs]")
        page.click("#clogs-fetch")
        status = page.locator("#clogs-fetch-status")
        wait_for(lambda: status.inner_text().startswith(("fetched", "FETCH FAILED")), 120.0, "the page's fetch")
        wait_for(lambda: page.locator("#clogs-table a.clogs-trip-plot").count() == 2, 30.0, "the trip plot links")
        assert not errors, errors
        return status.inner_text()


def test_logs_are_fetched_over_a_lossy_link_whole_once_and_resumed_after_a_cut(tmp_path: Path):
    mpc = tmp_path / "mpc"
    shore_port, companion_port, relay_port = free_udp_port(), free_udp_port(), free_udp_port()
    store = tmp_path / "companion-logs"  # the app's default: next to its database
    with start_sim([f"udpin:127.0.0.1:{shore_port}", f"udpin:127.0.0.1:{companion_port}"], home=HOME) as _sim, \
            LossyProxy(relay_port, shore_port, LOSSY, seed=7, lifetime_s=600.0) as relay, \
            start_shore(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{relay_port}"]) as shore, \
            closing(login(shore.url)) as api:  # fmt: skip
        wait_for(lambda: api.get("/api/vehicles/1").status_code == 200, 30.0, "the boat heard")
        wait_for(lambda: [t for t in api.get("/api/logs").json()["logs"] if t["start"]], 60.0, "the trip's .tlog")
        (trip,) = api.get("/api/logs").json()["logs"]
        now = time.time()  # two engagements in this trip (their times overlap its .tlog's)
        small, big = write_log(mpc, now - 5.0, 40), write_log(mpc, now - 200.0, 1500)
        small.close()
        big.close()
        r = api.post("/api/companion-logs/fetch?system_id=1")  # the companion not started yet
        assert r.status_code == 409 and "absent" in r.json()["detail"], r.text
        assert api.post("/api/companion-logs/fetch?system_id=9").status_code == 404
        with start_companion(f"udpout:127.0.0.1:{companion_port}", backend="yaw-rate", log_dir=mpc):
            wait_for(lambda: api.get("/api/vehicles/1").json()["companion"]["present"], 30.0, "the companion")

            # both logs, byte for byte, through the loss (asking again for what it took)
            job = fetch(api)
            assert job["state"] == "done" and job["error"] is None and not job["failed"], (job["failed"], job["error"])
            names = [small.path.stem, big.path.stem]
            assert job["listed"] == 2 and job["fetched"] == names and job["already"] == []
            for log in (small, big):
                assert stored(store, log.path.stem) == (log.path.read_bytes(), log.meta_path.read_bytes())
            bundle = big.path.stat().st_size + big.meta_path.stat().st_size + 200
            assert job["requests"] > 1 + 2 + windows(bundle), job  # the list, two headers, the windows: and retries
            listed = api.get("/api/companion-logs").json()["logs"]
            assert {log["name"] for log in listed} == set(names) and {log["tlog"] for log in listed} == {trip["id"]}
            plot = api.get(f"/api/companion-logs/trips/{trip['id']}/plot.png")  # the trip's engagements, one figure set
            assert plot.status_code == 200 and plot.content.startswith(PNG) and plot.headers["x-engagements"] == "2"
            other = trip["id"][:-3] + "999"
            assert api.get(f"/api/companion-logs/trips/{other}/plot.png").status_code == 404
            assert api.get("/api/companion-logs/trips/..%2Fshore/plot.png").status_code in (404, 422)

            # again, from the page's button: nothing fetched, nothing written
            mtimes = [p.stat().st_mtime_ns for p in sorted(store.iterdir())]
            if os.path.exists(CHROMIUM):
                said = fetch_in_the_page(shore.url)
                assert said.startswith("fetched from boat 1 (2 on the boat): 0 fetched, 2 already here, 0 failed"), said
            again = fetch(api)
            assert again["state"] == "done" and again["fetched"] == [] and again["already"] == names, again
            assert [p.stat().st_mtime_ns for p in sorted(store.iterdir())] == mtimes

            # a new log, the link cut while it comes: nothing of it stored; the next fetch goes on from there
            relay.set_drop(0.0)
            third = write_log(mpc, now + 1000.0, 1500)
            third.close()
            r = api.post("/api/companion-logs/fetch?system_id=1")
            assert r.status_code == 202

            def halfway() -> bool:
                state = api.get("/api/companion-logs/fetch?system_id=1").json()
                return state["current"] == third.path.stem and state["bytes_done"] > 20 * CHUNK

            wait_for(halfway, 120.0, "the third log halfway")
            relay.set_drop(1.0)
            assert api.post("/api/companion-logs/fetch?system_id=1").status_code == 409  # one fetch at a time
            wait_for(lambda: api.get("/api/companion-logs/fetch?system_id=1").json()["state"] != "running", 120.0,
                     "the cut fetch to give up")  # fmt: skip
            cut = api.get("/api/companion-logs/fetch?system_id=1").json()
            assert cut["state"] == "failed" and cut["failed"] and third.path.stem in cut["failed"][0], cut
            assert stored(store, third.path.stem) is None and not list(store.glob(".*.part"))
            relay.set_drop(0.0)
            wait_for(lambda: api.get("/api/vehicles/1").json()["companion"]["present"], 30.0, "the link back")
            resumed = fetch(api)
            assert resumed["state"] == "done" and resumed["fetched"] == [third.path.stem], resumed
            assert stored(store, third.path.stem) == (third.path.read_bytes(), third.meta_path.read_bytes())
            size = third.path.stat().st_size + third.meta_path.stat().st_size + 200
            # three headers (270 bytes each) and less than the third log: it went on from where it stopped
            assert resumed["bytes_requested"] < size - 10 * CHUNK, (resumed["bytes_requested"], size)

            # a file that is not a companion log: refused whole, nothing stored; the others already here
            bad = mpc / "engagement-20260101-000000-0.csv"
            bad.write_text("not,a,companion,log\n1,2,3,4\n", encoding="utf-8")
            refused = fetch(api)
            assert refused["state"] == "failed" and len(refused["failed"]) == 1, refused
            assert refused["failed"][0].startswith(bad.stem) and "not stored" in refused["failed"][0]
            assert sorted(refused["already"]) == sorted([*names, third.path.stem])
            assert stored(store, bad.stem) is None
        assert relay.stats.to_forward.dropped > 0 and relay.stats.to_listen.dropped > 0
