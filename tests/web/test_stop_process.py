"""The stop process (``web.stop_process``) against real processes: a simulator, ``python -m web`` under
``ulimit -n 1024`` and the stop process it starts. Under issue 20's whole load (a 100 MB body streaming to the app,
1,100 idle sockets to its port, 100 concurrent logins, 50 WebSocket clients, a mission upload) every stop sent to the
stop listener is answered and confirmed by the flight controller's HEARTBEAT (disarmed, HOLD); when the stop process
dies the app says so and starts it again on the same ports; when the app dies the boat can still be stopped.
How fast the stops are answered is ``benchmarks/bench_stop_process.py``'s to measure."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from sim.process import free_tcp_port, free_udp_port, start_sim
from tests.web.shore import ADMIN_PASSWORD, ShoreProcess, login, start_shore, wait_for
from tests.web.stop_load import BODY_LIMIT_CONFIG, LoadCounts, LoadProcess, StopCycle, StopResult, describe

HOME = (45.7745, 126.678)
READY_PID = re.compile(r"usv-stop: ready pid=(\d+) ")


@dataclass
class Rig:
    shore: ShoreProcess
    api: httpx.Client
    token: str
    mission_id: int
    cycle: StopCycle


@contextlib.contextmanager
def _rig(folder: Path) -> Iterator[Rig]:
    (folder / "shore.toml").write_text(BODY_LIMIT_CONFIG)
    shore_port, arm_port = free_udp_port(), free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{shore_port}", f"udpin:127.0.0.1:{arm_port}"], speedup=2.0, home=HOME), \
            start_shore(folder / "shore.sqlite3", [f"udpout:127.0.0.1:{shore_port}"], fd_limit=(1024, 1024),
                        extra=["--config", str(folder / "shore.toml")]) as shore, \
            contextlib.closing(login(shore.url)) as api:  # fmt: skip
        wait_for(lambda: api.get("/api/vehicles").json() != [], 60.0, "the simulator through the stop process")
        token = api.post("/api/auth/tokens", json={"name": "load"}).json()["token"]
        wps = [{"lat": HOME[0] + 1e-5 * i, "lon": HOME[1], "speed_m_s": None} for i in range(300)]
        mission = api.post("/api/missions", json={"name": "load", "document": {"home": None, "waypoints": wps}})
        assert mission.status_code == 201, mission.text
        cycle = StopCycle(f"udpout:127.0.0.1:{arm_port}", shore.stop_url, token)
        try:
            yield Rig(shore, api, token, mission.json()["id"], cycle)
        finally:
            cycle.close()


@pytest.fixture
def loaded_rig(tmp_path: Path) -> Iterator[Rig]:
    with _rig(tmp_path) as rig:
        yield rig


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> Iterator[Rig]:
    with _rig(Path(tmp_path_factory.mktemp("stop-process"))) as rig:
        yield rig


def _assert_stopped(result: StopResult) -> None:
    a, f = result.answer, result.final
    assert a["acked"] is True, a  # answered at the forced disarm's ACK
    assert f["done"] and f["disarm_confirmed"] is True and f["hold_accepted"] is True, f
    assert result.heartbeat_disarmed and result.heartbeat_hold, result


def _activity(counts: LoadCounts) -> int:
    """Everything the load did so far, as one count that grows while any part of it goes on."""
    return (counts.body_bytes + counts.ws_frames + sum(counts.logins.values()) + counts.idle_reopened
            + counts.uploads_started)  # fmt: skip


def test_every_stop_is_answered_and_confirmed_under_the_whole_load(loaded_rig):
    rig = loaded_rig
    load = LoadProcess(rig.shore.url, rig.token, ADMIN_PASSWORD, rig.mission_id).start()
    try:
        wait_for(lambda: load.refresh().idle_open >= 1000 and load.counts.body_bytes > 10_000_000, 180.0,
                 "the load to build up")  # fmt: skip
        before = load.counts
        results = [rig.cycle.stop() for _ in range(6)]
        counts = load.refresh()
    finally:
        load.close()
    print(describe(results))
    print(f"load meanwhile: {counts.summary()}")
    for result in results:
        _assert_stopped(result)
    assert sum(r.armed_before for r in results) >= 1  # at least one stop stopped an armed boat
    # the load was there through the stops: it kept coming (bytes, frames, logins or reopened sockets; which of them
    # moves in a few seconds depends on what the app is busy with), the idle sockets stayed open (the app closes some
    # on its timeout and the load opens them again), and over the test it logged in, streamed to and uploaded
    assert _activity(counts) > _activity(before), f"before the stops: {before.summary()}; after: {counts.summary()}"
    assert counts.idle_open >= 800, counts.summary()
    assert sum(counts.logins.values()) >= 100 and counts.ws_connects >= 1 and counts.uploads_started >= 1, \
        counts.summary()  # fmt: skip
    assert rig.shore.output.count("Too many open files") <= 2, rig.shore.output[-3000:]


def _stop_pid(shore: ShoreProcess) -> int:
    pids = READY_PID.findall(shore.output)
    assert pids, shore.output[-3000:]
    return int(pids[-1])


def _alarms(api: httpx.Client) -> list[str] | None:
    """The boat's alarms in the app's view; None while the app is too busy to say (it may still be reading a body)."""
    try:
        return api.get("/api/vehicles/1", timeout=5).json()["alarms"]
    except httpx.HTTPError:
        return None


def test_when_the_stop_process_dies_the_app_says_so_and_starts_it_again(rig):
    wait_for(lambda: _alarms(rig.api) == [], 60.0, "the app's view without alarms")
    first = _stop_pid(rig.shore)
    os.kill(first, signal.SIGKILL)
    wait_for(lambda: any(a.startswith("STOP PROCESS DOWN") for a in _alarms(rig.api) or []), 30.0,
             "the app to say the stop process is down")  # fmt: skip
    seen: list[list[str] | None] = []
    wait_for(lambda: _stop_pid(rig.shore) != first and seen.append(_alarms(rig.api)) is None and seen[-1] == [],
             90.0, "the stop process back, on the same ports, and the link with it")  # fmt: skip
    _assert_stopped(rig.cycle.stop())  # the same stop_port answers again


def test_an_app_started_again_ends_the_stop_process_the_last_one_left(tmp_path: Path):
    """The stop process outlives a killed app (on purpose); the app started again by hand, on the same database and
    ports, ends that one first (it held the stop port and the vehicle links) and its own answers the stops."""
    sim_port = free_udp_port()
    stop_port = free_tcp_port()
    db, links = tmp_path / "shore.sqlite3", [f"udpout:127.0.0.1:{sim_port}"]
    with start_sim([f"udpin:127.0.0.1:{sim_port}"], speedup=2.0, home=HOME), \
            start_shore(db, links, stop_port=stop_port) as first:  # fmt: skip
        orphan = _stop_pid(first)
        os.kill(first.pid, signal.SIGKILL)  # the app alone: its stop process stays, holding stop_port
        first.process.wait(30)
        assert Path(f"/proc/{orphan}").exists()
        with start_shore(db, links, stop_port=stop_port) as second, contextlib.closing(login(second.url)) as api:
            assert f"ended the stop process a previous app left running (pid {orphan})" in second.output
            assert not Path(f"/proc/{orphan}").exists() or _zombie(orphan), "the old stop process is gone"
            assert _stop_pid(second) != orphan
            wait_for(lambda: _alarms(api) == [], 60.0, "the new app's view of the boat without alarms")
            token = api.post("/api/auth/tokens", json={"name": "stop"}).json()["token"]
            r = httpx.post(f"{second.stop_url}/api/vehicles/1/estop", json={"press_id": uuid.uuid4().hex},
                           headers={"Authorization": f"Bearer {token}"}, timeout=10)  # fmt: skip
            assert r.status_code == 200 and r.json()["acked"] is True, r.text


def _zombie(pid: int) -> bool:
    """Ended, and not yet reaped by the parent it outlived (``ps`` state Z)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1].startswith("Z")
    except (OSError, IndexError):
        return True


def test_when_the_app_dies_the_boat_can_still_be_stopped(rig):
    stop_pid = _stop_pid(rig.shore)
    os.kill(rig.shore.pid, signal.SIGKILL)  # the app alone: its stop process stays
    rig.shore.process.wait(30)
    assert Path(f"/proc/{stop_pid}").exists()
    result = rig.cycle.stop()
    _assert_stopped(result)
