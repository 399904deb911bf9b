"""``python -m sim`` as a real process, with pymavlink peers over real UDP on 127.0.0.1."""

from __future__ import annotations

import itertools
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.modes import Mode
from tests.harness import REPO_ROOT, free_tcp_port, free_udp_port, start_sim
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

        ack = _command(gcs, M.MAV_CMD_DO_FENCE_ENABLE, 1)  # no fence uploaded: refused, naming why
        assert ack.result == M.MAV_RESULT_FAILED
        ack = _command(gcs, M.MAV_CMD_DO_DIGICAM_CONTROL, 1)  # not a command the simulated boat knows
        assert ack.result == M.MAV_RESULT_UNSUPPORTED
        assert sim.process.poll() is None


def test_bad_arguments_give_one_line_and_exit_2(tmp_path):
    """The real process; every flag's own check is in test_runner (in-process, the same ``main``)."""
    result = subprocess.run(
        [sys.executable, "-m", "sim", "--params", str(tmp_path / "p.json"), "--speedup", "0"],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("usv-sim: error:") and "--speedup" in lines[0], result.stderr


def _param_value(peer: Peer, name: str, value: float | None = None) -> mavlink.MAVLink_message:
    if value is None:
        request = M.MAVLink_param_request_read_message(1, 1, name.encode(), -1)
    else:
        request = M.MAVLink_param_set_message(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
    return peer.request(request, "PARAM_VALUE", lambda p: p.param_id == name, timeout_s=3.0)


def test_parameters_persist_across_restarts_and_sysid_applies_at_start(tmp_path):
    params = tmp_path / "params.json"
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0, params=params), Peer(port) as gcs:
        gcs.heartbeats(True)
        assert _param_value(gcs, "WP_RADIUS", 4.5).param_value == 4.5
        assert _param_value(gcs, "SYSID_THISMAV", 7).param_value == 7
        refused = _param_value(gcs, "FS_TIMEOUT", -3)
        assert refused.param_value == 5.0, "out of range: the unchanged value comes back"
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0, params=params) as sim, Peer(port) as gcs:
        assert "sysid=7" in sim.stdout
        gcs.heartbeats(True)
        hb = gcs.wait("HEARTBEAT", lambda h: h.get_srcComponent() == 1, timeout_s=5.0).msg
        assert hb.get_srcSystem() == 7
        request = M.MAVLink_param_request_read_message(7, 1, b"WP_RADIUS", -1)
        assert gcs.request(request, "PARAM_VALUE", timeout_s=3.0).param_value == 4.5


def test_corrupt_params_file_warns_and_starts_with_defaults(tmp_path):
    params = tmp_path / "params.json"
    params.write_text("{ this is not json")
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0, params=params) as sim, Peer(port) as gcs:
        gcs.heartbeats(True)
        assert _param_value(gcs, "WP_RADIUS").param_value == 2.0
        assert "params.json.bad" in sim.stderr and "warning" in sim.stderr
    assert (tmp_path / "params.json.bad").read_text() == "{ this is not json"


def _signed(frame: bytes) -> bool:
    return frame[0] == 0xFD and bool(frame[2] & M.MAVLINK_IFLAG_SIGNED)


def test_signing_refuses_unsigned_commands_while_telemetry_flows_signed(tmp_path):
    from sim.links import signing_timestamp
    from usvcore.signing import key_from_passphrase

    key_file = tmp_path / "key.txt"
    key_file.write_text("correct horse battery staple\n")
    key = key_from_passphrase("correct horse battery staple")
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0, extra_args=["--signing-key", str(key_file)]) as sim:
        assert "signed" in sim.stdout
        with Peer(port) as gcs:
            gcs.heartbeats(True)  # unsigned: refused, but the link learns our address and telemetry flows
            hb = gcs.wait("HEARTBEAT", lambda h: h.get_srcComponent() == 1, timeout_s=5.0).msg
            assert _signed(bytes(hb.get_msgbuf()))
            verifier = mavlink.MAVLink(None)
            verifier.signing.secret_key = key
            (checked,) = verifier.parse_buffer(bytes(hb.get_msgbuf()))
            assert checked.get_type() == "HEARTBEAT", "the signature verifies with the passphrase's key"

            arm = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            mark = gcs.mark()
            gcs.send(arm)
            with pytest.raises(AssertionError, match="no matching COMMAND_ACK"):
                gcs.wait("COMMAND_ACK", timeout_s=1.5, since=mark)
            assert not _heartbeat(gcs, lambda h: True).base_mode & ARMED

            gcs.mav.signing.secret_key = key
            gcs.mav.signing.sign_outgoing = True
            gcs.mav.signing.timestamp = signing_timestamp(time.time())
            ack = gcs.request(arm, "COMMAND_ACK", timeout_s=3.0)
            assert ack.result == M.MAV_RESULT_ACCEPTED


def test_routing_between_shore_and_companion_links_and_garbage_is_survived():
    shore_port, companion_port = free_udp_port(), free_udp_port()
    links = [f"udpin:127.0.0.1:{shore_port}", f"udpin:127.0.0.1:{companion_port}"]
    with (
        start_sim(links, speedup=5.0) as sim,
        Peer(shore_port) as shore,
        Peer(companion_port, system=1, component=M.MAV_COMP_ID_ONBOARD_COMPUTER) as companion,
    ):
        shore.heartbeats(True)
        companion.heartbeats(True)
        # broadcasts from one side reach the other, never echoed back
        assert shore.wait("HEARTBEAT", lambda h: h.get_srcComponent() == 191, timeout_s=5.0)
        assert companion.wait("HEARTBEAT", lambda h: h.get_srcSystem() == 255, timeout_s=5.0)
        companion.send(M.MAVLink_named_value_float_message(1234, b"xtrack", 0.75))
        assert shore.wait("NAMED_VALUE_FLOAT", lambda m: m.name == "xtrack", timeout_s=3.0).msg.value == 0.75

        # a command for the companion goes to the companion; the flight controller does not answer it
        mark = shore.mark()
        start = M.MAVLink_command_long_message(1, 191, M.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
        shore.send(start)
        got = companion.wait("COMMAND_LONG", lambda c: c.command == M.MAV_CMD_MISSION_START, timeout_s=3.0).msg
        assert got.get_srcSystem() == 255
        companion.send(M.MAVLink_command_ack_message(M.MAV_CMD_MISSION_START, M.MAV_RESULT_ACCEPTED, 0, 0, 255, 190))
        ack = shore.wait("COMMAND_ACK", timeout_s=3.0, since=mark).msg
        assert ack.get_srcComponent() == 191
        assert not [
            r for r in shore.received[mark:] if r.msg.get_type() == "COMMAND_ACK" and r.msg.get_srcComponent() == 1
        ]
        assert not [r for r in companion.received if r.msg.get_srcComponent() == 191], "no echo"

        # garbage, a bad CRC and a truncated frame: the simulator keeps running and answering
        good = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0).pack(shore.mav)
        bad_crc = bytearray(good)
        bad_crc[-2] ^= 0x55
        for junk in (b"\xfd\xff\x00garbage" * 20, bytes(bad_crc), good[:9], bytes(range(256))):
            shore.send_bytes(junk)
        assert _command(shore, M.MAV_CMD_REQUEST_MESSAGE, 148).result == M.MAV_RESULT_ACCEPTED
        assert sim.poll() is None


def test_a_companion_gets_every_requested_sample_at_20x_over_udp():
    """The next issue's companion runs its MPC on each fresh ATTITUDE / GLOBAL_POSITION_INT, every 0.08 s of
    simulated time, at 20x: 250 messages a wall second per stream, above the 50 Hz wall cap of group streams."""
    shore_port, companion_port = free_udp_port(), free_udp_port()
    links = [f"udpin:127.0.0.1:{shore_port}", f"udpin:127.0.0.1:{companion_port}"]
    with (
        start_sim(links, speedup=20.0) as sim,
        Peer(shore_port) as shore,
        Peer(companion_port, system=1, component=M.MAV_COMP_ID_ONBOARD_COMPUTER) as companion,
    ):
        shore.heartbeats(True)
        for msg_id in (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT):
            assert _command(companion, M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 80_000).result == M.MAV_RESULT_ACCEPTED
        mark, shore_mark = companion.mark(), shore.mark()
        time.sleep(2.0)
        for msg_type in ("ATTITUDE", "GLOBAL_POSITION_INT"):
            stamps = [r.msg.time_boot_ms for r in companion.received[mark:] if r.msg.get_type() == msg_type]
            gaps = [b - a for a, b in itertools.pairwise(stamps)]
            off = [gap for gap in gaps if gap != 80]
            # every sample on the control grid, nearly all exactly 80 ms apart; on a machine whose cores are busy
            # the loop can stall, and after a stall the simulator sends the next sample at once rather than a burst
            # of stale ones (sim.telemetry), so a rare gap is a few control steps (20 ms each) long
            assert len(stamps) > 100 and all(gap % 20 == 0 and gap >= 20 for gap in off), (msg_type, off)
            assert len(off) <= 0.1 * len(gaps), (msg_type, off)
            span = stamps[-1] - stamps[0]
            assert len(stamps) - 1 >= 0.9 * span / 80, (msg_type, len(stamps), span)  # at most a tenth skipped
        shore_att = [r for r in shore.received[shore_mark:] if r.msg.get_type() == "ATTITUDE"]
        assert len(shore_att) <= 2.0 * 50 * 1.2, "the shore's group stream stays under its 50 Hz wall cap"
        assert sim.poll() is None


def test_tcpin_and_udpout_links_and_clean_shutdown_on_sigint():
    tcp_port, out_port = free_tcp_port(), free_udp_port()
    links = [f"tcpin:127.0.0.1:{tcp_port}", f"udpout:127.0.0.1:{out_port}"]
    with Peer(bind_port=out_port) as listener, start_sim(links, speedup=5.0) as sim:  # listener: udpout's far end
        assert sim.links == links
        assert listener.wait("HEARTBEAT", timeout_s=5.0).msg.type == M.MAV_TYPE_SURFACE_BOAT
        assert _command(listener, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED

        codec, parser = mavlink.MAVLink(None, 255, 190), mavlink.MAVLink(None)
        with socket.create_connection(("127.0.0.1", tcp_port), timeout=5.0) as tcp:
            tcp.sendall(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(codec))
            deadline, heartbeat = time.monotonic() + 5.0, None
            while heartbeat is None and time.monotonic() < deadline:
                for msg in parser.parse_buffer(tcp.recv(4096)) or ():
                    if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
                        heartbeat = msg
            assert heartbeat is not None and heartbeat.base_mode & ARMED

        sim.process.send_signal(signal.SIGINT)
        assert sim.process.wait(10.0) == 0
        assert sim.wait_for_output("usv-sim: stopped after", 2.0)


def test_usv_sim_entry_point_prints_help():
    script = Path(sys.executable).with_name("usv-sim")
    result = subprocess.run([str(script), "--help"], capture_output=True, text=True, timeout=30)
    assert result.returncode == 0 and "--link" in result.stdout and "--signing-key" in result.stdout


def test_picked_ports_are_outside_the_ephemeral_range_distinct_and_per_worker():
    from sim.process import PICK_RANGE, free_tcp_port, free_udp_port, pick_range

    ports = [free_udp_port() for _ in range(50)] + [free_tcp_port() for _ in range(50)]
    assert len(set(ports)) == len(ports)  # never the same port twice in one process, whatever the protocol
    assert all(PICK_RANGE[0] <= p < PICK_RANGE[1] for p in ports)
    slices = [pick_range({"PYTEST_XDIST_WORKER": f"gw{k}", "PYTEST_XDIST_WORKER_COUNT": "3"}) for k in range(3)]
    assert all(not set(a) & set(b) for a in slices for b in slices if a is not b)  # workers never collide
    assert slices[0].start == PICK_RANGE[0] and slices[-1].stop <= PICK_RANGE[1]
    assert pick_range({"PYTEST_XDIST_WORKER": "gw0", "PYTEST_XDIST_WORKER_COUNT": "1"}) == range(*PICK_RANGE)
