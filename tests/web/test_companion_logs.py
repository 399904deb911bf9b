"""The companion's engagement logs reach the shore: logs written by the companion's own ``EngagementLog`` are sent
by ``python -m stack boat logs push`` (a real process) with an API token to a real ``python -m web`` recording the
real simulator's link; listed with the trip (.tlog) they overlap, their series served; a second push sends nothing;
a grown log is sent again and kept whole; a bad file is refused naming its line (by the push, and by the app);
no shore app, a refused token and a bad command line are clear errors with their exit codes."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from contextlib import closing
from pathlib import Path
from typing import Any

import httpx
import pytest

from autopilot.companion.log import EngagementLog, StepRecord
from sim.process import free_tcp_port, free_udp_port, start_sim
from tests.web.shore import login, start_shore, wait_for
from usvcore.geo import LocalFrame

HOME = (45.7745, 126.678)
ROOT = Path(__file__).resolve().parents[2]
MAX_BYTES = 20_000  # the shore's limit of an upload in the push test: its small logs fit, a 400-step one not
PATH: list[list[Any]] = [[0.0, 0.0, [1]], [60.0, 0.0, [2]], [60.0, 40.0, [3]]]  # 100 m of path


def write_log(log_dir: Path, wall0: float, steps: int, system_backend: str = "yaw-rate") -> EngagementLog:
    """An engagement log as the companion writes it: ``steps`` steps at 5 Hz from ``wall0`` along PATH's first leg,
    left open (the caller closes it or writes more)."""
    log = EngagementLog(log_dir, {"backend": system_backend, "controller": "mpc", "command_unit": "deg/s",
                                  "frame": list(HOME), "path": PATH})  # fmt: skip
    add_steps(log, wall0, 0, steps)
    return log


def add_steps(log: EngagementLog, wall0: float, first: int, steps: int) -> None:
    for k in range(first, first + steps):
        log.write(StepRecord(wall0 + 0.2 * k, 1000.0 + 0.2 * k, 0.5 * k, 1.0 + 0.01 * k, 0.0, 0.5, 1.5, 1, 2,
                             1.0 + 0.01 * k, 2.0, 0.05, 0.1, 3.0 - 0.1 * k, "optimal", False, 0.5))  # fmt: skip
    assert log.flush(), "the log's rows did not reach its file"  # the companion writes them from a thread of its own


def push(state_dir: Path, shore: str | None, token: str | None, *extra: str) -> subprocess.CompletedProcess[str]:
    argv = [sys.executable, "-m", "stack", "boat", "logs", "push", "--set", f"stack.state_dir={state_dir}",
            "--set", "vehicle.system_id=1", *extra]  # fmt: skip
    if shore is not None:
        argv += ["--shore", shore]
    if token is not None:
        argv += ["--token", token]
    env = {k: v for k, v in os.environ.items() if k != "USV_SHORE_TOKEN"}
    return subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)


def make_token(api: httpx.Client, name: str = "boat") -> str:
    r = api.post("/api/auth/tokens", json={"name": name})
    assert r.status_code == 201, r.text
    return r.json()["token"]


def test_push_lists_with_the_trip_serves_the_series_and_sends_only_what_is_new(tmp_path: Path):
    state = tmp_path / "boat"
    log_dir = state / "companion"
    port = free_udp_port()
    settings = tmp_path / "shore.toml"
    settings.write_text(f"max_companion_log_bytes = {MAX_BYTES}\n")
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=3.0, home=HOME) as _sim, \
            start_shore(tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{port}"],
                        extra=["--config", str(settings)]) as shore, closing(login(shore.url)) as api:  # fmt: skip
        wait_for(lambda: [t for t in api.get("/api/logs").json()["logs"] if t["start"]], 60.0, "the trip's .tlog")
        (trip,) = api.get("/api/logs").json()["logs"]
        token = make_token(api)
        now = time.time()
        during = write_log(log_dir, now - 4.0, 20)  # 4 s of steps ending now: within the trip
        before = write_log(log_dir, now - 86_400.0, 10)  # yesterday's: no trip of this app
        before.close()

        first = push(state, shore.url, token)
        assert first.returncode == 0, first.stdout + first.stderr
        assert "2 log(s) sent, 0 the shore had already, 0 not sent" in first.stdout

        listing = api.get("/api/companion-logs").json()
        assert listing["directory"] == str(tmp_path / "companion-logs")
        by_name = {log["name"]: log for log in listing["logs"]}
        now_log, old_log = by_name[during.path.stem], by_name[before.path.stem]
        assert now_log["id"] == f"sys001-{during.path.stem}" and now_log["system_id"] == 1
        assert now_log["rows"] == 20 and old_log["rows"] == 10 and now_log["backend"] == "yaw-rate"
        assert now_log["path_length_m"] == pytest.approx(100.0)
        assert now_log["tlog"] == trip["id"] and old_log["tlog"] is None
        assert [log["id"] for log in listing["logs"]] == [now_log["id"], old_log["id"]]  # newest first
        assert (tmp_path / "companion-logs" / f"{now_log['id']}.csv").read_bytes() == during.path.read_bytes()

        data = api.get(f"/api/companion-logs/{now_log['id']}").json()
        series = data["series"]
        assert series["wall_time_s"] == pytest.approx([now - 4.0 + 0.2 * k for k in range(20)], abs=1e-5)
        assert series["cross_track_m"] == pytest.approx([1.0 + 0.01 * k for k in range(20)], abs=1e-6)
        assert series["command"] == pytest.approx([3.0 - 0.1 * k for k in range(20)], abs=1e-6)
        assert series["disturbance"] == pytest.approx([0.05] * 20) and series["drift_m_s"] == pytest.approx([0.1] * 20)
        assert series["north_m"][-1] == pytest.approx(9.5) and data["command_unit"] == "deg/s"
        assert series["route_distance_m"] == pytest.approx([0.5 * k for k in range(20)])  # along the first leg
        frame = LocalFrame(*HOME)
        assert data["track"][-1] == pytest.approx(list(frame.to_wgs84(9.5, 1.19)), abs=1e-7)
        route = [v for n, e, _ in PATH for v in frame.to_wgs84(n, e)]
        assert [v for point in data["route"] for v in point] == pytest.approx(route, abs=1e-9)
        assert data["tlog"] == trip["id"]

        again = push(state, shore.url, token)
        assert again.returncode == 0 and "0 log(s) sent" in again.stdout and "sent engagement" not in again.stdout

        add_steps(during, now - 4.0, 20, 5)  # the companion went on writing it after the first push
        during.close()
        grown = push(state, shore.url, token)
        assert grown.returncode == 0 and "1 log(s) sent" in grown.stdout, grown.stdout + grown.stderr
        assert api.get(f"/api/companion-logs/{now_log['id']}").json()["rows"] == 25

        bad = log_dir / "engagement-20260101-000000-0.csv"
        lines = during.path.read_text().splitlines()
        lines[3] = lines[3].replace(",1,2,", ",x,2,", 1)  # line 4: target_index not a number
        bad.write_text("\n".join(lines) + "\n")
        refused = push(state, shore.url, token)
        assert refused.returncode == 1 and "0 log(s) sent, 0 the shore had already, 1 not sent" in refused.stdout
        assert f"{bad}: line 4: target_index 'x' is not a number: not sent" in refused.stderr
        assert len(api.get("/api/companion-logs").json()["logs"]) == 2
        bad_bytes = bad.read_bytes()
        bad.unlink()
        big = write_log(log_dir, now - 3600.0, 400)
        big.close()
        assert big.path.stat().st_size > MAX_BYTES
        too_big = push(state, shore.url, token)
        assert too_big.returncode == 1 and "0 log(s) sent, 0 the shore had already, 1 not sent" in too_big.stdout
        assert f"error: {big.path}: the shore app refused it (" in too_big.stderr, too_big.stderr
        assert "413" in too_big.stderr or "max_companion_log_bytes" in too_big.stderr, too_big.stderr
        big.path.unlink()
        big.meta_path.unlink()

        # the app checks too, naming the file and line; a reader may not upload; an id never names a path
        r = httpx.post(f"{shore.url}/api/companion-logs", params={"system_id": 1},
                       files={"csv": (bad.name, bad_bytes, "text/csv")},
                       headers={"Authorization": f"Bearer {token}"})  # fmt: skip
        assert r.status_code == 422 and r.json()["detail"] == (f"{bad.stem}.csv: line 4: target_index 'x' is not "
                                                               "a number")  # fmt: skip
        r = httpx.post(f"{shore.url}/api/companion-logs", params={"system_id": 1},
                       files={"csv": ("../../shore.sqlite3.csv", during.path.read_bytes(), "text/csv")},
                       headers={"Authorization": f"Bearer {token}"})  # fmt: skip
        assert r.status_code == 422 and "not a companion log's name" in r.json()["detail"]
        assert api.get("/api/companion-logs/sys001-engagement-20990101-000000-0").status_code == 404
        assert api.get("/api/companion-logs/..%2Fshore.sqlite3").status_code in (404, 422)
        api.post("/api/auth/users", json={"username": "watcher", "password": "harbour-pilot-2026",
                                          "role": "viewer"}).raise_for_status()  # fmt: skip
        with closing(login(shore.url, "watcher", "harbour-pilot-2026")) as viewer:
            viewer_token = make_token(viewer, "viewer's")
            assert len(viewer.get("/api/companion-logs").json()["logs"]) == 2
        (log_dir / ".shore-uploads.json").unlink()  # forgotten: everything goes again, the shore keeps one copy
        denied = push(state, shore.url, viewer_token)
        assert denied.returncode == 1 and "refused the token (403" in denied.stderr
        resent = push(state, shore.url, token)
        assert resent.returncode == 0 and "0 log(s) sent, 2 the shore had already" in resent.stdout
        wrong = push(state, shore.url, "not-a-token")
        assert wrong.returncode == 0 and "0 log(s) sent" in wrong.stdout  # nothing new: nothing asked of the app
        (log_dir / ".shore-uploads.json").unlink()
        wrong = push(state, shore.url, "not-a-token")
        assert wrong.returncode == 1 and "refused the token (401" in wrong.stderr

    nobody = push(state, f"http://127.0.0.1:{free_tcp_port()}", token, "--timeout", "5")
    assert nobody.returncode == 1 and "no shore app answering at http://127.0.0.1:" in nobody.stderr
    usage = push(state, None, None)
    assert usage.returncode == 2 and "no API token: pass --token TOKEN or set USV_SHORE_TOKEN" in usage.stderr
    usage = subprocess.run([sys.executable, "-m", "stack", "boat", "logs", "pull"], cwd=ROOT, capture_output=True,
                           text=True, timeout=60)  # fmt: skip
    assert usage.returncode == 2 and "expected `boat logs push`" in usage.stderr
