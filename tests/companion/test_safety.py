"""The companion's safety with real processes: the flight controller killed mid-mission and restarted, hostile
telemetry, junk frames, a mission with items a boat cannot fly, bad commands."""

from __future__ import annotations

import contextlib
import json
import math
import random
import time

from pymavlink.dialects.v20 import ardupilotmega as M

from autopilot.companion.log import read_log
from autopilot.companion.process import start_companion
from gcs import Connection, Vehicle, load_mission
from gcs.errors import CommandDenied
from sim.params import STREAM_GROUPS
from sim.process import free_udp_port, start_sim, wait_until
from tests.companion.harness import COMPANION, MISSIONS, RecordingProxy, engage, mission_home, rig, start_side_by_side
from usvcore.mission import MissionItem

SQUARE = "missionplanner-square.waypoints"
COMMANDS = ("RC_CHANNELS_OVERRIDE", "SET_ATTITUDE_TARGET")
#: the simulator's speed-up. Not more: the companion's work per wall second grows with it (telemetry and steps
#: come 20x as fast at 20x), and at 20x beside the other tests it fell 0.5 s behind on the wall clock and disengaged
#: as stale in a CI run; what is checked are states, refusals and what is (not) sent
SPEEDUP = 10


def fly(conn: Connection, items: list[MissionItem]) -> Vehicle:
    vehicle = Vehicle.wait(conn, timeout_s=20)
    vehicle.missions.upload(items)
    vehicle.set_mode("GUIDED")
    vehicle.arm()
    return vehicle



def test_flight_controller_killed_then_restarted(tmp_path):
    """Killed: the companion stops commanding within its telemetry timeout and says so; restarted on the same
    port: it reconnects by itself, waits in STANDBY, and engages again when asked."""
    shore, sim_port, companion_port = free_udp_port(), free_udp_port(), free_udp_port()
    links = [f"udpin:127.0.0.1:{shore}", f"udpin:127.0.0.1:{sim_port}"]
    home = mission_home(SQUARE)
    items = load_mission(MISSIONS / SQUARE).items
    params = tmp_path / "params.json"

    companion_url = f"udpout:127.0.0.1:{companion_port}"
    with RecordingProxy(companion_port, sim_port) as proxy, contextlib.ExitStack() as companion_stack:
        with contextlib.ExitStack() as sim_stack:
            sim, comp = start_side_by_side(start_sim(links, speedup=SPEEDUP, home=home, params=params), sim_stack,
                                           start_companion(companion_url, backend="yaw-rate", log_dir=tmp_path),
                                           companion_stack)  # fmt: skip
            conn = sim_stack.enter_context(Connection(f"udpout:127.0.0.1:{shore}"))
            vehicle = fly(conn, items)
            engage(conn)
            assert wait_until(lambda: len(proxy.sent(COMMANDS)) > 30, 15.0), "steering"
            vehicle.close()
            sim.process.kill()  # no goodbye: as a crashed or unplugged flight controller
            killed = time.monotonic()
        assert comp.wait_for_output("disengaged: telemetry stale", 10.0), comp.output
        late = proxy.sent(COMMANDS, since_s=killed + 0.5 + 0.5)  # telemetry_stale_s 0.5, plus scheduling slack
        assert late == [], f"{len(late)} commands after the flight controller died"
        mark = len(comp.output)
        with start_sim(links, speedup=SPEEDUP, home=home, params=params) as _sim, \
                Connection(f"udpout:127.0.0.1:{shore}") as conn:  # fmt: skip
            assert comp.wait_for_output("flight controller 1", 60.0, after=mark), comp.output[mark:]
            beat = conn.wait_for(lambda m: m.get_srcComponent() == COMPANION, 30.0, {"HEARTBEAT"})
            assert beat is not None and beat.system_status == M.MAV_STATE_STANDBY
            vehicle = fly(conn, items)
            engage(conn)
            assert comp.wait_for_output("engaged:", 30.0, after=mark)
            assert wait_until(lambda: len(proxy.sent(COMMANDS, since_s=time.monotonic() - 1.0)) > 5, 15.0), \
                "steering again after the restart"  # fmt: skip
            vehicle.close()


def test_flight_controller_rebooted_quickly_without_streams(tmp_path):
    """A flight controller back before its heartbeat times out, with the companion port's SR1_* rates 0 (and, as
    ArduPilot after a reboot, no memory of SET_MESSAGE_INTERVAL): it beats but sends no telemetry, so no backstep of
    time_boot_ms can show the reboot. The companion notices the silence, says so once, asks for the streams again,
    and engages again when asked."""
    shore, sim_port, companion_port = free_udp_port(), free_udp_port(), free_udp_port()
    links = [f"udpin:127.0.0.1:{shore}", f"udpin:127.0.0.1:{sim_port}"]
    home = mission_home(SQUARE)
    items = load_mission(MISSIONS / SQUARE).items
    params = tmp_path / "params.json"
    params.write_text(json.dumps({"version": 1, "params": {f"SR1_{group}": 0 for group in STREAM_GROUPS}}))
    companion_url = f"udpout:127.0.0.1:{companion_port}"
    # a heartbeat timeout longer than the simulator's restart: the link never counts as lost, as after a quick reboot
    with RecordingProxy(companion_port, sim_port) as proxy, contextlib.ExitStack() as companion_stack:
        with contextlib.ExitStack() as sim_stack:
            sim, comp = start_side_by_side(start_sim(links, speedup=SPEEDUP, home=home, params=params), sim_stack,
                                           start_companion(companion_url, backend="yaw-rate", log_dir=tmp_path,
                                                           overrides=["timeouts.fc_heartbeat_s=30"]),
                                           companion_stack)  # fmt: skip
            conn = sim_stack.enter_context(Connection(f"udpout:127.0.0.1:{shore}"))
            vehicle = fly(conn, items)
            engage(conn)  # the streams it asked for at the start flow (SR1_* are 0)
            assert wait_until(lambda: len(proxy.sent(COMMANDS)) > 10, 15.0), "steering"
            vehicle.close()
            sim.process.kill()
        assert comp.wait_for_output("disengaged: telemetry stale", 10.0), comp.output
        mark = len(comp.output)
        with start_sim(links, speedup=SPEEDUP, home=home, params=params) as _sim, \
                Connection(f"udpout:127.0.0.1:{shore}") as conn:  # fmt: skip
            assert comp.wait_for_output("flight controller 1 heartbeat but no telemetry for ", 60.0, after=mark), \
                comp.output[mark:]  # fmt: skip
            vehicle = fly(conn, items)
            engage(conn)
            assert comp.wait_for_output("engaged:", 30.0, after=mark), comp.output[mark:]
            assert wait_until(lambda: len(proxy.sent(COMMANDS, since_s=time.monotonic() - 1.0)) > 5, 15.0), \
                "steering again after the reboot"  # fmt: skip
            vehicle.close()
        after = comp.output[mark:]
        assert "flight controller heartbeat lost" not in after, "the link stayed up: the quick-reboot case"
        assert after.count("heartbeat but no telemetry") == 1, after


def _bad_mission(home: tuple[float, float]) -> list[MissionItem]:
    """Home, then items a boat cannot fly between good waypoints, and a DO_JUMP."""
    from usvcore.geo import LocalFrame

    frame = LocalFrame(*home)

    def wp(seq: int, north: float, east: float) -> MissionItem:
        lat, lon = frame.to_wgs84(north, east)
        return MissionItem(seq, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, x=lat, y=lon)

    return [
        MissionItem(0, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, x=home[0], y=home[1]),
        MissionItem(1, M.MAV_CMD_NAV_TAKEOFF, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, z=10.0),
        wp(2, 40.0, 0.0),
        MissionItem(3, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, x=0.0, y=0.0),  # "here"
        MissionItem(4, M.MAV_CMD_DO_SET_SERVO, M.MAV_FRAME_MISSION, param1=5, param2=1500),
        wp(5, 40.0, 40.0),
        MissionItem(6, M.MAV_CMD_DO_JUMP, M.MAV_FRAME_MISSION, param1=2, param2=1),  # the loop once more
        wp(7, 0.0, 40.0),
    ]


def _forged(seq: list[int], msg: M.MAVLink_message) -> bytes:
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.seq = seq[0] % 256
    seq[0] += 1
    return msg.pack(mav)


def test_hostile_telemetry_junk_frames_and_a_mission_with_bad_items(tmp_path):
    home = mission_home(SQUARE)
    with rig(tmp_path, mission=None, backend="yaw-rate", home=home, proxy=True, speedup=SPEEDUP) as r:
        r.vehicle.missions.upload(_bad_mission(home))
        # bad commands to the companion: refused, the companion keeps running
        try:
            r.command(M.MAV_CMD_MISSION_START, math.nan, 0)
        except CommandDenied as exc:
            assert "first/last item" in str(exc)
        else:
            raise AssertionError("MISSION_START with a NaN first item was accepted")
        r.engage()
        assert r.wait_text("engaged (yaw-rate", 10.0)
        texts = "\n".join(r.companion_texts())
        assert "item 1 (NAV_TAKEOFF): a boat cannot fly it: skipped" in texts
        assert "item 3 (NAV_WAYPOINT): position 0, 0" in texts
        assert "item 4 (DO_SET_SERVO): not run by the companion" in texts
        assert r.proxy is not None
        rng = random.Random(7)
        seq = [0]
        start = time.monotonic()
        while time.monotonic() - start < 4.0:  # hostile input while it steers
            stamp = r.positions[-1][0] if r.positions else 0
            for msg in (
                M.MAVLink_attitude_message(stamp + 1, 0.0, 0.0, math.nan, 0.0, 0.0, 0.0),
                M.MAVLink_attitude_message(stamp + 1, 0.0, 0.0, 1.0, 0.0, 0.0, 1e9),
                M.MAVLink_attitude_message(stamp + 1, 0.0, 0.0, math.inf, 0.0, 0.0, 0.0),
                M.MAVLink_global_position_int_message(stamp + 1, 950_000_000, 0, 0, 0, 0, 0, 0, 0),
                M.MAVLink_global_position_int_message(stamp + 1, 0, 0, 0, 0, 32000, 32000, 0, 0),
            ):
                r.proxy.inject_down(_forged(seq, msg))
            r.proxy.inject_down(bytes(rng.getrandbits(8) for _ in range(600)))  # junk
            r.proxy.inject_down(b"\xfd\x09" + bytes(rng.getrandbits(8) for _ in range(40)))  # a broken v2 frame
            time.sleep(0.05)
        r.fly_to_end(timeout_s=240.0)
        assert r.companion.process.poll() is None, "still running"
        texts = "\n".join(r.companion_texts())
        assert "ignored: ATTITUDE.yaw nan is not a heading" in texts or "ignored: ATTITUDE.yawspeed" in texts
        (log,) = r.log_dir.glob("engagement-*.csv")
        columns, _meta = read_log(log)
        for name in ("north_m", "east_m", "heading_deg", "yaw_rate_deg_s", "command", "cross_track_m"):
            assert all(math.isfinite(v) for v in columns[name]), name
        assert max(abs(v) for v in columns["yaw_rate_deg_s"]) < 200.0, "no injected yaw rate was steered on"
        assert max(abs(v) for v in columns["north_m"]) < 200.0, "no injected position was steered on"
        # the DO_JUMP was followed: items 2 and 5 twice
        seqs = [int(s) for s in columns["target_seq"]]
        runs = [s for i, s in enumerate(seqs) if i == 0 or s != seqs[i - 1]]
        assert runs == [2, 5, 2, 5, 7], runs


def test_a_dead_shore_stays_visible_to_the_gcs_failsafe(tmp_path):
    """The shore-link trap (docs/design/ardupilot.md#the-shore-link-trap): the steering back-end's RC override comes
    from SYSID_MYGCS and would feed
    the flight controller's GCS failsafe. When the shore's own HEARTBEAT stops, the companion stops overriding and
    says so, and the flight controller's failsafe fires (FS_GCS_ENABLE 1, FS_ACTION 2: HOLD)."""
    with rig(tmp_path, mission=SQUARE, backend="steering", proxy=True, speedup=SPEEDUP) as r:
        r.vehicle.params.set("FS_GCS_ENABLE", 1)
        r.vehicle.params.set("FS_ACTION", 2)
        r.engage()
        assert r.proxy is not None
        assert wait_until(lambda: len(r.proxy.sent(COMMANDS)) > 20, 10.0), "steering"
        r.vehicle.close()
        r.conn.close()  # the shore app dies: no more HEARTBEAT from SYSID_MYGCS
        died = time.monotonic()

        def companion_said(fragment: str) -> bool:
            return any(fragment in (x.msg.text if isinstance(x.msg.text, str) else x.msg.text.decode())
                       for x in r.proxy.sent(("STATUSTEXT",), since_s=died))  # fmt: skip

        assert wait_until(lambda: companion_said("shore heartbeat lost"), 10.0), r.companion.output
        def in_hold() -> bool:
            return any(x.direction == "down" and x.at_s >= died and x.msg.get_type() == "HEARTBEAT"
                       and x.msg.get_srcComponent() == 1 and x.msg.custom_mode == 4 for x in list(r.proxy.records))

        failsafe = wait_until(in_hold, 15.0)
        assert failsafe, "the flight controller's GCS failsafe put it in HOLD"
        stopped = max(x.at_s for x in r.proxy.sent(("STATUSTEXT",), since_s=died))
        late = [x for x in r.proxy.sent(("RC_CHANNELS_OVERRIDE",), since_s=stopped + 0.05) if x.msg.chan1_raw != 0]
        assert late == [], "no override after the companion stopped"


def test_a_companion_rebooted_mid_mission_comes_back_disengaged_and_says_so(tmp_path):
    """The companion computer reboots while it steers (the process SIGKILLed, then started again): the flight
    controller's own GUIDED timeout stops the boat, and the new companion commands nothing, tells the shore through
    the FC that it is disengaged, and beats STANDBY until the crew engages it again."""
    with rig(tmp_path, mission=SQUARE, backend="yaw-rate", proxy=True, speedup=SPEEDUP) as r:
        assert r.proxy is not None
        r.engage()
        assert wait_until(lambda: len(r.proxy.sent(COMMANDS)) > 20, 15.0), "steering"
        r.companion.process.kill()  # no goodbye: power lost
        r.companion.process.wait(10)
        assert wait_until(lambda: any("target not received" in t for _, c, t in list(r.texts) if c == 1), 20.0), \
            "the FC's GUIDED timeout stops the boat"  # fmt: skip
        seen = len(r.companion_texts())
        restarted = time.monotonic()
        with start_companion(f"udpout:127.0.0.1:{r.companion_port}", backend="yaw-rate", log_dir=tmp_path / "again"):
            announcement = "companion: started: standby, not steering (yaw-rate back-end)"
            assert r.wait_text(announcement, 30.0, after=seen), r.companion_texts()
            beat = r.conn.wait_for(lambda m: m.get_srcComponent() == COMPANION and m.system_status ==
                                   M.MAV_STATE_STANDBY, 10.0, {"HEARTBEAT"})  # fmt: skip
            assert beat is not None, "the restarted companion beats STANDBY"
            announced = time.monotonic()
            assert not wait_until(lambda: len(r.proxy.sent(COMMANDS, since_s=restarted)) > 0, 3.0), \
                "the restarted companion commands nothing until it is engaged"  # fmt: skip
            assert r.vehicle.state.mode == "GUIDED" and r.vehicle.state.armed  # the FC holds; nothing else changed
            r.engage()  # and it steers again when asked
            assert wait_until(lambda: len(r.proxy.sent(COMMANDS, since_s=announced)) > 5, 15.0), "steering again"
