"""``python -m sim`` as a real process, with pymavlink peers over real UDP on 127.0.0.1."""

from __future__ import annotations

import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.modes import Mode
from tests.harness import REPO_ROOT, free_udp_port, start_sim
from tests.sim.peer import Peer

M = mavlink
ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED
CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def _command(peer: Peer, command: int, *params: float, target_component: int = 1) -> mavlink.MAVLink_message:
    p = list(params) + [0.0] * (7 - len(params))
    msg = M.MAVLink_command_long_message(1, target_component, command, 0, *p)
    return peer.request(msg, "COMMAND_ACK", lambda a: a.command == command, timeout_s=3.0)


def _heartbeat(peer: Peer, predicate, timeout_s: float = 5.0) -> mavlink.MAVLink_message:
    return peer.wait("HEARTBEAT", lambda h: h.get_srcComponent() == 1 and predicate(h), timeout_s, peer.mark()).msg


def test_heartbeat_position_arm_and_modes():
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0) as sim, Peer(port) as gcs:
        assert sim.links == [f"udpin:127.0.0.1:{port}"]
        gcs.heartbeats(True)
        hb = _heartbeat(gcs, lambda h: True)
        assert (hb.type, hb.autopilot) == (M.MAV_TYPE_SURFACE_BOAT, M.MAV_AUTOPILOT_ARDUPILOTMEGA)
        assert hb.base_mode & CUSTOM and not hb.base_mode & ARMED
        assert hb.custom_mode == Mode.HOLD
        pos = gcs.wait("GLOBAL_POSITION_INT", timeout_s=3.0).msg
        assert abs(pos.lat / 1e7 - 45.7745) < 1e-3 and abs(pos.lon / 1e7 - 126.678) < 1e-3

        ack = _command(gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert (ack.target_system, ack.target_component) == (255, M.MAV_COMP_ID_MISSIONPLANNER)
        assert _heartbeat(gcs, lambda h: h.base_mode & ARMED)

        ack = _command(gcs, M.MAV_CMD_DO_SET_MODE, CUSTOM, Mode.MANUAL)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert _heartbeat(gcs, lambda h: h.custom_mode == Mode.MANUAL)

        # the legacy SET_MODE message, ACKed with SET_MODE's message id as ArduPilot does
        ack = gcs.request(M.MAVLink_set_mode_message(1, CUSTOM, Mode.RTL), "COMMAND_ACK",
                          lambda a: a.command == M.MAVLINK_MSG_ID_SET_MODE)  # fmt: skip
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert _heartbeat(gcs, lambda h: h.custom_mode == Mode.RTL)

        ack = _command(gcs, M.MAV_CMD_DO_SET_MODE, CUSTOM, 2)  # 2 is not a Rover mode
        assert ack.result == M.MAV_RESULT_FAILED
        ack = _command(gcs, M.MAV_CMD_DO_SET_MODE, 0, Mode.AUTO)  # no CUSTOM_MODE_ENABLED flag
        assert ack.result == M.MAV_RESULT_DENIED

        # MAVProxy sends disarm with target_component 0
        ack = _command(gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, target_component=0)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert _heartbeat(gcs, lambda h: not h.base_mode & ARMED)

        ack = _command(gcs, M.MAV_CMD_DO_FENCE_ENABLE, 1)
        assert ack.result == M.MAV_RESULT_UNSUPPORTED
        assert sim.process.poll() is None


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--speedup", "0"], "--speedup"),
        (["--link", "udpin:127.0.0.1:notaport"], "notaport"),
        (["--link", "carrier-pigeon:1"], "unknown kind"),
        (["--home", "95,10"], "--home"),
        (["--set", "vessel.no_such_key=1"], "no_such_key"),
        (["--frobnicate"], "--frobnicate"),
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(args, needle, tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "sim", "--params", str(tmp_path / "p.json"), *args],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("usv-sim: error:") and needle in lines[0], result.stderr
