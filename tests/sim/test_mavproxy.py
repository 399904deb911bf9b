"""MAVProxy 1.8 (a real process, scripted through its stdin: see ``tests/sim/mavproxy_driver.py``) against the
simulator over UDP on 127.0.0.1: for each QGC WPL 110 file written by another ground station it loads the file
with ``wp load``, reads it back with ``wp list`` / ``wp save``, edits one item in place (``wp changealt``, a
partial write), arms, switches to AUTO, and the boat flies the
mission to its last item.

What "the same file" means, as ArduPilot does it (docs/design/ardupilot.md#missions): row 0 comes back as the
vehicle's home, so its lat/lon must equal the file's (the simulator is started at the file's home) but its altitude
is the vehicle's own and its ``current`` flag says which item is current; *_INT frames come back as their plain
twins. Everything else equals the original item for item, coordinates within 1e-6 deg (MAVProxy writes 6 decimals).

"Flies to the end" is seen by a second, independent listener: MAVProxy forwards (``--out``) everything it receives
to a pymavlink socket, which must see MISSION_ITEM_REACHED for the last item; MAVProxy must print that MISSION_CURRENT
reached it ("waypoint N") and the vehicle's "Mission complete".
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.modes import Mode
from tests.harness import free_udp_port, start_sim
from tests.sim.mavproxy_driver import MavProxy, WplRow, read_wpl
from tests.sim.peer import Peer
from usvcore.geo import LocalFrame
from usvcore.mission import PLAIN_FRAME

MISSIONS = Path(__file__).resolve().parents[1] / "fixtures" / "missions"
WPL_FILES = sorted(p for p in MISSIONS.iterdir() if p.suffix in {".txt", ".waypoints"})
#: wall seconds a mission should take: the speed-up is chosen from the path length to hit this
TARGET_WALL_S = 12.0
MAX_SPEEDUP = 60.0
CRUISE_M_S = 1.55
#: bound on each wait for a MAVProxy line or a vehicle message: every wait is a condition (it returns as soon as the
#: line comes, a second or so on an idle machine), and the bound is sized for a machine whose cores are all busy,
#: where MAVProxy and the simulator (both Python) each get a fraction of a core
STEP_S = 60.0


def test_fixture_files_are_there():
    # the shared missions are copied into the repo (tests/fixtures/missions); an empty glob must fail, not pass
    assert {p.name for p in WPL_FILES} >= {"ardurover-drive-mission.txt", "missionplanner-square.waypoints"}


def path_length_m(rows: list[WplRow]) -> float:
    """Length of the polyline home -> every NAV item with a position, in metres."""
    frame = LocalFrame(rows[0].x, rows[0].y)
    points = [frame.to_ne(r.x, r.y) for r in rows if r.command < mavlink.MAV_CMD_NAV_LAST and (r.x or r.y)]
    return sum(math.dist(a, b) for a, b in zip(points, points[1:], strict=False))


def assert_same_mission(original: list[WplRow], saved: list[WplRow], params_abs: float = 1e-6) -> None:
    assert len(saved) == len(original), f"got {len(saved)} rows, the file has {len(original)}"
    for want, got in zip(original, saved, strict=True):
        where = f"row {want.index}"
        assert got.index == want.index, where
        assert got.command == want.command, where
        assert got.frame == PLAIN_FRAME.get(want.frame, want.frame), where
        assert got.autocontinue == want.autocontinue, where
        assert got.params == pytest.approx(want.params, abs=params_abs), where
        assert got.x == pytest.approx(want.x, abs=1e-6), where
        assert got.y == pytest.approx(want.y, abs=1e-6), where
        if want.index != 0:  # row 0 is the vehicle's home: its altitude is the vehicle's
            assert got.z == pytest.approx(want.z, rel=1e-6, abs=1e-3), where
            assert got.current == want.current, where


@pytest.mark.timeout(600)
@pytest.mark.parametrize("path", WPL_FILES, ids=lambda p: p.name)
def test_mavproxy_loads_lists_and_flies_the_mission(path: Path, tmp_path: Path):
    rows = read_wpl(path)
    last_seq = rows[-1].index
    sim_seconds = path_length_m(rows) / CRUISE_M_S * 1.5 + 20.0
    speedup = min(MAX_SPEEDUP, max(5.0, sim_seconds / TARGET_WALL_S))
    sim_port, watch_port = free_udp_port(), free_udp_port()
    with (
        start_sim(links=[f"udpin:127.0.0.1:{sim_port}"], home=(rows[0].x, rows[0].y), speedup=speedup) as sim,
        Peer(bind_port=watch_port) as watch,
    ):
        mp = MavProxy(f"udpout:127.0.0.1:{sim_port}", tmp_path, out=f"udpout:127.0.0.1:{watch_port}")
        try:
            mp.expect(r"online system 1", timeout_s=STEP_S)
            mp.run(f"wp load {path}", r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", timeout_s=STEP_S)
            listed = mp.list_mission(len(rows), timeout_s=STEP_S)
            assert_same_mission(rows, listed, params_abs=0.05)  # printed with 1 decimal
            saved = tmp_path / "saved.txt"
            mp.run(f"wp save {saved}", rf"Saved {len(rows)} waypoints to ", timeout_s=STEP_S)
            assert_same_mission(rows, read_wpl(saved))

            # one item edited in place: MAVProxy sends MISSION_WRITE_PARTIAL_LIST (items 2..3) and re-sends them
            mp.run("wp changealt 2 33.5", r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", timeout_s=STEP_S)
            edited = [replace(r, z=33.5) if r.index == 2 else r for r in rows]
            assert_same_mission(edited, mp.list_mission(len(rows), timeout_s=STEP_S), params_abs=0.05)

            mp.run("arm throttle", r"COMPONENT_ARM_DISARM: ACCEPTED|ARMED", timeout_s=STEP_S)
            mp.run("mode AUTO", r"AUTO>|Mode AUTO", timeout_s=STEP_S)
            watch.wait("HEARTBEAT", lambda m: m.custom_mode == Mode.AUTO, timeout_s=STEP_S)
            wall_budget_s = sim_seconds / speedup * 6 + STEP_S  # a loaded machine cannot keep the speed-up
            watch.wait("MISSION_ITEM_REACHED", lambda m: m.seq == last_seq, timeout_s=wall_budget_s)
            # and MAVProxy itself saw MISSION_CURRENT reach the last item and the vehicle's STATUSTEXT
            mp.expect(rf"\bwaypoint {last_seq}\b", timeout_s=STEP_S)
            mp.expect(r"(?i)AP: mission complete", timeout_s=STEP_S)
            assert sim.poll() is None, "the simulator exited during the mission"
        finally:
            mp.close()


#: MISSION_ITEM carries lat/lon as float32: one rounding, at most half a float32 step (3.8e-6 deg at |lon| > 64)
FLOAT32_DEG = 4e-6


@pytest.mark.timeout(600)
def test_mavproxy_with_the_deprecated_mission_item_wire_form(tmp_path: Path):
    """``set wp_use_mission_int 0``: MAVProxy uploads MISSION_ITEM and downloads with MISSION_REQUEST, so the
    simulator must switch to MISSION_REQUEST and answer with MISSION_ITEM (float32 coordinates). Then ``wp set``
    and ``wp clear`` from the MAVProxy prompt."""
    path = MISSIONS / "ardurover-drive-mission.txt"
    rows = read_wpl(path)
    sim_port, watch_port = free_udp_port(), free_udp_port()
    with (
        start_sim(links=[f"udpin:127.0.0.1:{sim_port}"], home=(rows[0].x, rows[0].y), speedup=5.0),
        Peer(bind_port=watch_port) as watch,
    ):
        mp = MavProxy(f"udpout:127.0.0.1:{sim_port}", tmp_path, out=f"udpout:127.0.0.1:{watch_port}")
        try:
            mp.expect(r"online system 1", timeout_s=STEP_S)
            mp.command("set wp_use_mission_int 0")
            mp.run(f"wp load {path}", r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", timeout_s=STEP_S)
            saved = tmp_path / "saved.txt"
            mp.run(f"wp save {saved}", rf"Saved {len(rows)} waypoints to ", timeout_s=STEP_S)
            got = read_wpl(saved)
            for want, back in zip(rows, got, strict=True):
                assert (back.x, back.y) == pytest.approx((want.x, want.y), abs=FLOAT32_DEG), f"row {want.index}"
            assert_same_mission([replace(r, x=0.0, y=0.0) for r in rows], [replace(r, x=0.0, y=0.0) for r in got])

            # set the current item and clear, as a user at the MAVProxy prompt would
            mp.run("wp set 5", r"\bwaypoint 5\b", timeout_s=STEP_S)
            mp.run("wp clear", r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", timeout_s=STEP_S)
            (home,) = mp.list_mission(1, timeout_s=STEP_S)
            assert home.command == rows[0].command
            assert (home.x, home.y) == pytest.approx((rows[0].x, rows[0].y), abs=FLOAT32_DEG)
        finally:
            mp.close()
        # what the vehicle sent was the deprecated form, not MISSION_ITEM_INT
        types = {r.msg.get_type() for r in watch.received}
        assert "MISSION_ITEM" in types and "MISSION_REQUEST" in types and "MISSION_ITEM_INT" not in types
