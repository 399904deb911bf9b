"""The simulator under bad input, over real UDP on 127.0.0.1: garbage bytes, bad CRCs, truncated frames, unknown
message ids, out-of-range parameters and mission items with invalid frames or coordinates. After each it must
still be running, still heartbeating and still answering, with the right error code: PARAM_VALUE with the
unchanged value, COMMAND_ACK UNSUPPORTED, MISSION_ACK with the item's MAV_MISSION_RESULT (and the old mission
kept). One simulator process serves the whole module (each test leaves it as it found it)."""

from __future__ import annotations

import math
import random

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.harness import free_udp_port, start_sim
from tests.sim.peer import Peer
from usvcore.mission import MissionItem

HOME = (45.7745, 126.678)
pytestmark = pytest.mark.timeout(60)


@pytest.fixture(scope="module")
def sim_port():
    port = free_udp_port()
    with start_sim(links=[f"udpin:127.0.0.1:{port}"], home=HOME, speedup=10.0) as sim:
        yield port
        assert sim.poll() is None, "the simulator exited"


@pytest.fixture(scope="module")
def peer(sim_port):
    with Peer(sim_port) as p:
        p.heartbeats(True)
        p.wait("HEARTBEAT", timeout_s=10)
        yield p


def assert_alive(peer: Peer) -> None:
    """Still heartbeating, and the very next request (one datagram, asked once) is answered."""
    since = peer.mark()
    peer.wait("HEARTBEAT", timeout_s=5, since=since)
    value = peer.request(param_read("FS_TIMEOUT"), "PARAM_VALUE", lambda m: m.param_id == "FS_TIMEOUT", timeout_s=3)
    assert value.param_value == pytest.approx(5.0)


def param_read(name: str):
    return mavlink.MAVLink_param_request_read_message(1, 1, name.encode(), -1)


def param_set(name: str, value: float):
    return mavlink.MAVLink_param_set_message(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)


# --- bytes that are not MAVLink ---------------------------------------------------------------------------------
GARBAGE_KINDS = ["random", "bad-crc", "truncated", "unknown-id-v2", "unknown-id-v1", "empty", "start-markers"]


def garbage(peer: Peer) -> dict[str, bytes]:
    rng = random.Random(3)
    good = param_read("WP_RADIUS").pack(peer.mav)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    return {
        "random": bytes(rng.getrandbits(8) for _ in range(300)),
        "bad-crc": bytes(bad_crc),
        "truncated": good[: len(good) // 2],
        "unknown-id-v2": bytes([0xFD, 4, 0, 0, 7, 255, 190, 0xDE, 0xBC, 0x0A, 1, 2, 3, 4, 0x55, 0xAA]),
        "unknown-id-v1": bytes([0xFE, 3, 9, 255, 190, 0xF1, 0xAA, 0xBB, 0xCC, 0x55, 0xAA]),
        "empty": b"",
        # 64 start markers, each announcing a 253-byte signed frame: a parser that treated UDP as one byte stream
        # would swallow the next datagrams waiting for them; a frame cannot span datagrams, so it must not
        "start-markers": b"\xfd" * 64,
    }


@pytest.mark.parametrize("kind", GARBAGE_KINDS)
def test_garbage_is_dropped_and_the_simulator_keeps_answering(peer, kind):
    peer.send_bytes(garbage(peer)[kind])
    assert_alive(peer)


def test_valid_frame_behind_noise_in_one_datagram_is_still_found(peer):
    # noise without MAVLink start markers: the parser must skip it and find the frame behind it at once
    rng = random.Random(4)
    noise = bytes(b for b in (rng.getrandbits(8) for _ in range(60)) if b not in (0xFD, 0xFE))
    since = peer.mark()
    peer.send_bytes(noise + param_read("WP_RADIUS").pack(peer.mav))
    reply = peer.wait("PARAM_VALUE", lambda m: m.param_id == "WP_RADIUS", timeout_s=5, since=since)
    assert reply.msg.param_value > 0


def test_unknown_command_is_answered_unsupported(peer):
    ack = peer.request(
        mavlink.MAVLink_command_long_message(1, 1, 42424, 0, 0, 0, 0, 0, 0, 0, 0),
        "COMMAND_ACK",
        lambda m: m.command == 42424,
    )
    assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED
    assert_alive(peer)


# --- parameters -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("value", [1000.0, -3.0, math.inf, math.nan], ids=["above", "below", "inf", "nan"])
def test_out_of_range_parameter_is_refused_and_reported_unchanged(peer, value):
    before = peer.request(param_read("FS_TIMEOUT"), "PARAM_VALUE", lambda m: m.param_id == "FS_TIMEOUT")
    reply = peer.request(param_set("FS_TIMEOUT", value), "PARAM_VALUE", lambda m: m.param_id == "FS_TIMEOUT")
    assert reply.param_value == before.param_value
    again = peer.request(param_read("FS_TIMEOUT"), "PARAM_VALUE", lambda m: m.param_id == "FS_TIMEOUT")
    assert again.param_value == before.param_value


# --- missions ---------------------------------------------------------------------------------------------------
def waypoint(seq: int, lat: float, lon: float, frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) -> MissionItem:
    return MissionItem(seq=seq, command=mavlink.MAV_CMD_NAV_WAYPOINT, frame=frame, x=lat, y=lon)


GOOD = [waypoint(0, *HOME), waypoint(1, HOME[0] + 0.001, HOME[1]), waypoint(2, HOME[0] + 0.001, HOME[1] + 0.001)]


@pytest.mark.parametrize(
    ("bad", "use_int", "result"),
    [
        (waypoint(1, HOME[0], HOME[1], frame=77), True, mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
        (waypoint(1, 95.0, HOME[1]), True, mavlink.MAV_MISSION_INVALID_PARAM5_X),
        (waypoint(1, HOME[0], 200.0), True, mavlink.MAV_MISSION_INVALID_PARAM6_Y),
        (waypoint(1, math.nan, HOME[1], frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT), False,
         mavlink.MAV_MISSION_INVALID_PARAM5_X),
        (MissionItem(seq=1, command=31337, frame=mavlink.MAV_FRAME_MISSION), True, mavlink.MAV_MISSION_UNSUPPORTED),
    ],
    ids=["frame", "lat", "lon", "nan-lat-float-item", "unknown-command"],
)  # fmt: skip
def test_bad_mission_item_gets_its_error_ack_and_the_old_mission_stays(peer, bad, use_int, result):
    assert peer.upload_mission(GOOD).type == mavlink.MAV_MISSION_ACCEPTED
    before = peer.download_mission()
    ack = peer.upload_mission([GOOD[0], bad, GOOD[2]], use_int=use_int)
    assert (ack.type, ack.mission_type) == (result, mavlink.MAV_MISSION_TYPE_MISSION)
    assert (ack.target_system, ack.target_component) == (peer.system, peer.component)
    assert peer.download_mission() == before
    assert_alive(peer)


def test_too_many_items_is_no_space_and_an_item_past_the_count_is_invalid_sequence(peer):
    ack = peer.request(mavlink.MAVLink_mission_count_message(1, 1, 60000, 0), "MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_NO_SPACE
    peer.request(mavlink.MAVLink_mission_count_message(1, 1, 2, 0), "MISSION_REQUEST_INT")
    ack = peer.request(waypoint(5, *HOME).to_int_message(1, 1), "MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    assert_alive(peer)


def test_set_current_out_of_range_is_refused_and_clear_all_leaves_only_home(peer):
    assert peer.upload_mission(GOOD).type == mavlink.MAV_MISSION_ACCEPTED
    current = peer.request(
        mavlink.MAVLink_mission_set_current_message(1, 1, 2), "MISSION_CURRENT", lambda m: m.seq == 2
    )
    assert current.total == len(GOOD)
    since = peer.mark()
    peer.send(mavlink.MAVLink_mission_set_current_message(1, 1, 9))
    text = peer.wait("STATUSTEXT", lambda m: "out of range" in m.text, timeout_s=5, since=since)
    assert text.msg.severity == mavlink.MAV_SEVERITY_WARNING
    assert peer.wait("MISSION_CURRENT", timeout_s=5, since=text.index).msg.seq == 2
    ack = peer.request(mavlink.MAVLink_mission_clear_all_message(1, 1, mavlink.MAV_MISSION_TYPE_ALL), "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_TYPE_ALL)
    (home,) = peer.download_mission()
    assert (home.x, home.y) == pytest.approx(HOME, abs=1e-7)
    assert_alive(peer)
