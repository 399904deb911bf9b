"""Engaging and disengaging the companion (real processes): refusals with their reasons, the MAVLink contract
(HEARTBEAT state, NAMED_VALUE_FLOAT names), a mode change by the operator disengaging at once with nothing more sent,
a stop request, and engaging from MAVProxy."""

from __future__ import annotations

import contextlib
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from autopilot.companion.process import start_companion
from gcs import Connection, Vehicle, load_mission
from gcs.errors import CommandDenied
from sim.process import free_udp_port, start_sim, wait_until
from tests.companion.harness import COMPANION, MISSIONS, mission_home, rig, start_side_by_side
from tests.sim.mavproxy_driver import MavProxy

SQUARE = "missionplanner-square.waypoints"
COMMANDS = ("RC_CHANNELS_OVERRIDE", "SET_ATTITUDE_TARGET")


def _is_release(msg) -> bool:
    return msg.get_type() == "RC_CHANNELS_OVERRIDE" and msg.chan1_raw == 0 and msg.chan3_raw == 0


def _refused(r, reason: str, *, until_not: str | None = None) -> None:
    """Engaging is refused for ``reason``. ``until_not``: the reason of the refusal before the test changed the boat;
    retried (bounded) while the companion still says it, as it may not yet have the FC's HEARTBEAT that the test's
    own link already saw."""
    deadline = time.monotonic() + 15.0
    while True:
        with pytest.raises(CommandDenied) as info:
            r.engage(timeout_s=15.0)
        if until_not is None or until_not not in str(info.value) or time.monotonic() > deadline:
            break
        time.sleep(0.3)
    assert reason in str(info.value)
    assert r.wait_text(f"companion: not engaged: {reason}", 5.0), r.companion_texts()


def test_refusals_then_a_mode_change_disengages_and_nothing_more_is_sent(tmp_path):
    with rig(tmp_path, mission=None, backend="steering", home=mission_home(SQUARE), proxy=True, arm=False) as r:
        heartbeat = r.companion_heartbeat()
        assert (heartbeat.get_srcSystem(), heartbeat.type, heartbeat.autopilot) == (
            1, M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID)  # fmt: skip
        assert (heartbeat.system_status, heartbeat.custom_mode) == (M.MAV_STATE_STANDBY, 1)

        _refused(r, "vehicle not armed")
        r.vehicle.arm()  # in HOLD
        _refused(r, "mode HOLD, needs MANUAL", until_not="vehicle not armed")
        r.vehicle.set_mode("MANUAL")
        _refused(r, "no mission", until_not="mode HOLD")
        assert r.proxy is not None
        assert not [x for x in r.proxy.sent(COMMANDS) if not _is_release(x.msg)], "refused: nothing was commanded"

        r.vehicle.missions.upload(load_mission(MISSIONS / SQUARE).items)
        r.engage()
        assert r.wait_text("engaged (steering", 15.0), r.companion_texts()
        # beaten at 1 Hz and at once on engaging; 15 s for two busy cores (one CI run in 30 saw none within 5 s)
        active = r.conn.wait_for(lambda m: m.get_srcComponent() == COMPANION and m.system_status == M.MAV_STATE_ACTIVE,
                                 15.0, {"HEARTBEAT"})  # fmt: skip
        assert active is not None and active.custom_mode == 1, r.companion_texts()
        names = set()
        wait_until(lambda: names.update(v.name for v in r.vehicle.state.named_values if v.component == COMPANION)
                   or names >= {"xte_m", "xte_sd_m", "hdg_err_d", "yaw_dist", "drift_m_s", "cmd_d"}, 10.0)  # fmt: skip
        assert names >= {"xte_m", "xte_sd_m", "hdg_err_d", "yaw_dist", "drift_m_s", "cmd_d"}
        assert wait_until(lambda: len(r.proxy.sent(COMMANDS)) > 20, 10.0), "the companion steers"

        asked = time.monotonic()
        r.vehicle.set_mode("HOLD")  # the operator takes over
        assert r.wait_text("disengaged: mode changed to HOLD", 5.0), r.companion_texts()
        hold_seen = [x.at_s for x in r.proxy.records if x.direction == "down" and x.msg.get_type() == "HEARTBEAT"
                     and x.msg.get_srcComponent() == 1 and x.msg.custom_mode == 4 and x.at_s >= asked]  # fmt: skip
        assert hold_seen
        time.sleep(2.0)  # would an in-flight loop still send?
        late = [x for x in r.proxy.sent(COMMANDS, since_s=hold_seen[0] + 0.05) if not _is_release(x.msg)]
        assert late == [], f"{len(late)} commands after the mode change"
        standby = r.companion_heartbeat()
        assert standby is not None and standby.system_status == M.MAV_STATE_STANDBY

        # engaged again, then stopped on request (DO_PAUSE_CONTINUE 0 to the companion)
        r.vehicle.set_mode("MANUAL")
        r.engage()
        assert r.wait_text("engaged (steering", 5.0)
        r.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 0)
        assert r.wait_text("disengaged: stopped by request", 5.0), r.companion_texts()
        assert len(list(r.log_dir.glob("engagement-*.csv"))) == 2, "one log per engagement"


def test_engaging_from_mavproxy(tmp_path):
    """MAVProxy (its stdin, ``long MISSION_START 0 0`` to component 191) refused with the reason, then engaged; the
    operator's arming and mode change go through a second ground-station link (the gcs library)."""
    mavproxy_port, shore, companion_port = free_udp_port(), free_udp_port(), free_udp_port()
    mission = MISSIONS / "ardurover-drive-mission.txt"
    links = [f"udpin:127.0.0.1:{p}" for p in (mavproxy_port, companion_port, shore)]
    with contextlib.ExitStack() as stack:
        # MAVProxy takes seconds to start (17 s was seen on a loaded machine): started first, it waits for the vehicle
        mp = MavProxy(f"udpout:127.0.0.1:{mavproxy_port}", tmp_path)
        stack.callback(mp.close)
        _sim, comp = start_side_by_side(start_sim(links, speedup=20, home=mission_home(mission.name)), stack,
                                        start_companion(f"udpout:127.0.0.1:{companion_port}", backend="yaw-rate",
                                                        log_dir=tmp_path), stack)  # fmt: skip
        conn = stack.enter_context(Connection(f"udpout:127.0.0.1:{shore}"))
        vehicle = Vehicle.wait(conn, timeout_s=20)
        try:
            mp.expect(r"online system 1", timeout_s=20)
            mp.run(f"wp load {mission}", r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", timeout_s=20)
            mp.command("set target_component 191")
            mp.run("long MISSION_START 0 0", r"Got COMMAND_ACK: MISSION_START: DENIED", timeout_s=15)
            mp.expect(r"companion: not engaged: vehicle not armed", timeout_s=10)
            vehicle.set_mode("GUIDED")
            vehicle.arm()
            deadline = time.monotonic() + 30
            while True:  # the first time the companion may lack a fresh position: retried as an operator would
                mp.command("long MISSION_START 0 0")
                line = mp.expect(r"Got COMMAND_ACK: MISSION_START: (\w+)", timeout_s=10)
                if line.group(1) == "IN_PROGRESS":  # reading the mission from the flight controller: the final one
                    line = mp.expect(r"Got COMMAND_ACK: MISSION_START: (\w+)", timeout_s=10)
                if line.group(1) == "ACCEPTED" or time.monotonic() > deadline:
                    break
                time.sleep(0.5)
            assert line.group(1) == "ACCEPTED", mp.tail()
            mp.expect(r"companion: disengaged: mission complete", timeout_s=240)
            assert any("companion: engaged (yaw-rate" in line for line in mp.lines), mp.tail()
        finally:
            vehicle.close()
        assert "engaged: 16 waypoints" in comp.output
