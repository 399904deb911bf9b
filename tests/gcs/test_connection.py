"""Connection over real UDP on 127.0.0.1: heartbeat, link state, several vehicles, signing, tlog, concurrency."""

from __future__ import annotations

import threading
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import LINK_LOST_AFTER_S, Connection, LinkState
from gcs.errors import LinkError, LinkTimeout
from tests.gcs.udp_peer import UdpPeer
from tests.harness import free_tcp_port, free_udp_port, wait_until

KEY = bytes(range(32))


@pytest.fixture
def port():
    return free_udp_port()


@pytest.fixture
def conn(port):
    c = Connection(f"udpin:127.0.0.1:{port}", lost_after_s=0.6)
    yield c
    c.close()


@pytest.fixture
def peer(port):
    p = UdpPeer(port, system_id=1)
    yield p
    p.close()


def test_our_heartbeat_is_a_gcs_at_1hz(conn, peer):
    assert wait_until(lambda: len(peer.of_type("HEARTBEAT")) >= 1, 2.0)
    hb = peer.of_type("HEARTBEAT")[0]
    assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID)
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (255, mavlink.MAV_COMP_ID_MISSIONPLANNER)
    start = len(peer.of_type("HEARTBEAT"))
    t0 = time.monotonic()
    assert wait_until(lambda: len(peer.of_type("HEARTBEAT")) >= start + 2, 3.5)
    assert 1.0 <= time.monotonic() - t0 <= 3.0  # two more beats take about two periods (not a speed test)


def test_link_connected_lost_regained(conn, peer):
    events: list[LinkState] = []
    conn.subscribe_link(lambda link: events.append(link.state))
    link = conn.wait_vehicle(1, timeout_s=2.0)
    assert link.state is LinkState.CONNECTED
    assert (link.autopilot, link.vehicle_type) == (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_TYPE_SURFACE_BOAT)
    peer.beating.clear()
    assert wait_until(lambda: conn.link(1).state is LinkState.LOST, 2.0)
    with pytest.raises(LinkTimeout, match="no HEARTBEAT from vehicle 1"):
        conn.wait_vehicle(1, timeout_s=0.1)
    peer.beating.set()
    assert wait_until(lambda: conn.link(1).state is LinkState.REGAINED, 2.0)
    assert events == [LinkState.CONNECTED, LinkState.LOST, LinkState.REGAINED]
    assert conn.link(1).times_lost == 1


def test_default_loss_time_is_the_heartbeat_protocols_five_seconds():
    assert LINK_LOST_AFTER_S == 5.0


def test_several_vehicles_by_system_id_on_one_port(conn, port):
    boats = [UdpPeer(port, system_id=sysid) for sysid in (3, 7)]
    try:
        assert conn.wait_vehicle(7, 2.0).system_id == 7
        assert wait_until(lambda: set(conn.vehicles()) == {3, 7}, 2.0)
        # our heartbeat reaches both (udpin answers every peer it has heard)
        assert wait_until(lambda: all(b.of_type("HEARTBEAT") for b in boats), 3.0)
        boats[0].beating.clear()
        assert wait_until(lambda: conn.link(3).state is LinkState.LOST, 2.0)
        assert conn.link(7).state is LinkState.CONNECTED
    finally:
        for b in boats:
            b.close()


def test_companion_and_gcs_heartbeats_do_not_count_as_vehicles(conn, peer):
    heard: set[int] = set()
    conn.subscribe(lambda m: heard.add(m.get_srcSystem()), {"HEARTBEAT"})
    companion = mavlink.MAVLink(peer, srcSystem=1, srcComponent=mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)
    other_gcs = mavlink.MAVLink(peer, srcSystem=200, srcComponent=190)
    for _ in range(3):
        companion.send(companion.heartbeat_encode(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID,
                                                  0, 0, 0))  # fmt: skip
        other_gcs.send(other_gcs.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0))
    assert conn.wait_vehicle(1, 2.0)
    assert wait_until(lambda: 200 in heard, 2.0)
    assert set(conn.vehicles()) == {1}


def test_subscribe_filters_types_and_unsubscribes(conn, peer):
    seen: list[str] = []
    unsubscribe = conn.subscribe(lambda m: seen.append(m.get_type()), {"STATUSTEXT"})
    peer.send(peer.mav.statustext_encode(mavlink.MAV_SEVERITY_INFO, b"hello"))
    assert wait_until(lambda: seen == ["STATUSTEXT"], 2.0)
    assert conn.wait_vehicle(1, 2.0)  # heartbeats flowed but were filtered out
    unsubscribe()
    later: list[str] = []
    conn.subscribe(lambda m: later.append(m.text), {"STATUSTEXT"})  # before sending: nothing can slip past
    peer.send(peer.mav.statustext_encode(mavlink.MAV_SEVERITY_INFO, b"again"))
    assert wait_until(lambda: later == ["again"], 2.0)
    assert seen == ["STATUSTEXT"]


def test_wait_for_times_out_with_none(conn, peer):
    assert conn.wait_for(lambda m: False, 0.2) is None


def test_a_failing_subscriber_does_not_stop_dispatch(conn, peer):
    def broken(_msg):
        raise RuntimeError("subscriber bug")

    conn.subscribe(broken)
    assert conn.wait_for(None, 2.0, {"HEARTBEAT"}) is not None
    assert conn.wait_for(None, 2.0, {"HEARTBEAT"}) is not None


def test_concurrent_sends_from_many_threads_arrive_intact(conn, peer):
    assert wait_until(lambda: peer.of_type("HEARTBEAT"), 3.0)  # udpin knows the peer's address now
    per_thread, threads = 60, 4

    def spam(tid: int) -> None:
        for i in range(per_thread):
            conn.send(conn.mav.named_value_int_encode(0, f"t{tid}".encode(), i))

    workers = [threading.Thread(target=spam, args=(t,)) for t in range(threads)]
    for w in workers:
        w.start()
    for w in workers:
        w.join(10)
    assert wait_until(lambda: len(peer.of_type("NAMED_VALUE_INT")) == per_thread * threads, 5.0)
    assert peer.bad == 0
    for t in range(threads):
        values = [m.value for m in peer.of_type("NAMED_VALUE_INT") if m.name == f"t{t}"]
        assert sorted(values) == list(range(per_thread))
    seqs = [m.get_seq() for m in peer.received if m.get_srcSystem() == 255]
    assert len(set(seqs)) == min(256, len(seqs))  # one shared sequence counter, no duplicates from races


def test_signing_signs_outgoing_and_drops_unsigned_incoming(port):
    conn = Connection(f"udpin:127.0.0.1:{port}", signing_key=KEY)
    signed_boat = UdpPeer(port, system_id=1, signing_key=KEY)
    unsigned_boat = UdpPeer(port, system_id=2)
    try:
        assert conn.wait_vehicle(1, 2.0)
        # the signed peer only accepts our heartbeat if its signature verifies with the key
        assert wait_until(lambda: signed_boat.of_type("HEARTBEAT"), 3.0)
        assert signed_boat.of_type("HEARTBEAT")[0]._signed
        assert conn.link(2) is None  # unsigned heartbeats were dropped
        assert signed_boat.bad == 0
    finally:
        for c in (signed_boat, unsigned_boat, conn):
            c.close()


def test_wrong_key_is_refused_both_ways(port):
    conn = Connection(f"udpin:127.0.0.1:{port}", signing_key=KEY)
    boat = UdpPeer(port, system_id=1, signing_key=bytes(32))
    try:
        assert wait_until(lambda: boat.bad > 0, 3.0)  # our heartbeat fails its check
        assert boat.of_type("HEARTBEAT") == []
        assert conn.link(1) is None
    finally:
        boat.close()
        conn.close()


def test_tlog_records_everything_received(port, tmp_path):
    path = tmp_path / "shore.tlog"
    conn = Connection(f"udpin:127.0.0.1:{port}", tlog_path=str(path))
    boat = UdpPeer(port, system_id=1)
    try:
        for i in range(5):
            boat.send(boat.mav.named_value_float_encode(i, b"xte", i / 10))
        assert wait_until(lambda: conn.messages_received >= 8, 3.0)
    finally:
        boat.close()
        conn.close()
    log = mavutil.mavlink_connection(str(path))
    types = []
    while (m := log.recv_match()) is not None:
        types.append(m.get_type())
    assert types.count("NAMED_VALUE_FLOAT") == 5
    assert "HEARTBEAT" in types
    assert len(types) == conn.messages_received


def test_close_joins_threads_and_refuses_sends(port):
    conn = Connection(f"udpin:127.0.0.1:{port}")
    conn.close()
    assert not conn._rx.is_alive() and not conn._hb.is_alive()
    with pytest.raises(LinkError, match="is closed"):
        conn.send(conn.mav.heartbeat_encode(0, 0, 0, 0, 0))
    conn.close()  # twice is fine


@pytest.mark.parametrize(
    ("kwargs", "text"),
    [
        ({"source_system": 0}, "source_system must be 1..255, got 0"),
        ({"lost_after_s": 0}, "lost_after_s must be > 0, got 0"),
        ({"signing_key": b"short"}, "signing_key must be 32 bytes, got 5"),
    ],
)
def test_bad_arguments_are_named(kwargs, text):
    with pytest.raises(ValueError, match=text):
        Connection("udpin:127.0.0.1:0", **kwargs)


@pytest.mark.parametrize(
    ("url", "text"),
    [
        ("udpout:127.0.0.1:99999", "port 99999 is outside 1..65535"),
        ("udpin:127.0.0.1:0", "port 0 is outside 1..65535"),
        ("udpout:127.0.0.1:http", "port 'http' is not a number"),
        ("tcp:localhost", "expected tcp:HOST:PORT"),
    ],
)
def test_a_bad_port_is_a_clear_link_error_at_open(url, text):
    """Regression (issue 8): port 99999 gave a traceback from the heartbeat thread instead of an error."""
    with pytest.raises(LinkError, match=text):
        Connection(url)


def test_signing_mismatches_are_named_as_the_likely_cause(port):
    """An unsigned link hearing a signing vehicle, and a link whose key does not match, say so (issue 8)."""
    plain = Connection(f"udpin:127.0.0.1:{port}")
    boat = UdpPeer(port, system_id=1, signing_key=KEY)
    try:
        assert wait_until(lambda: plain.link(1) is not None, 3.0)  # unsigned links accept signed frames
        hint = plain.signing_hint()
        assert hint is not None and "the vehicle signs its messages" in hint and "--signing-key" in hint
    finally:
        boat.close()
        plain.close()
    wrong = Connection(f"udpin:127.0.0.1:{port}", signing_key=bytes(32))
    boat = UdpPeer(port, system_id=1, signing_key=KEY)
    try:
        with pytest.raises(LinkTimeout, match="signing is the likely cause: .* does not match our signing key"):
            wrong.wait_vehicle(1, timeout_s=1.5)
    finally:
        boat.close()
        wrong.close()
    quiet = Connection(f"udpin:127.0.0.1:{port}")
    try:
        assert quiet.signing_hint() is None
    finally:
        quiet.close()


def test_unreachable_tcp_vehicle_is_a_link_error():
    url = f"tcp:127.0.0.1:{free_tcp_port()}"
    with pytest.raises(LinkError, match=f"cannot open MAVLink connection '{url}'"):
        Connection(url)


# --- against the simulator process ----------------------------------------------------------------------------
def test_link_lost_when_the_simulator_stops_and_regained_when_it_returns():
    from tests.harness import start_sim

    port = free_udp_port()
    events: list[LinkState] = []
    with Connection(f"udpout:127.0.0.1:{port}", lost_after_s=1.0) as conn:
        conn.subscribe_link(lambda link: events.append(link.state))
        with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0):
            assert conn.wait_vehicle(1, 10.0).state is LinkState.CONNECTED
        # the process is gone (SIGTERM, waited for)
        assert wait_until(lambda: conn.link(1).state is LinkState.LOST, 3.0)
        with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0):
            # the new process hears our 1 Hz heartbeat on the same port and answers
            assert wait_until(lambda: conn.link(1).state is LinkState.REGAINED, 10.0)
    assert events == [LinkState.CONNECTED, LinkState.LOST, LinkState.REGAINED]


def test_two_simulators_with_different_system_ids_on_one_port(tmp_path):
    import json

    from gcs.vehicle import Vehicle
    from tests.harness import start_sim

    params = tmp_path / "sysid2.json"
    params.write_text(json.dumps({"version": 1, "params": {"SYSID_THISMAV": 2}}))
    port = free_udp_port()
    with Connection(f"udpin:127.0.0.1:{port}") as conn, start_sim([f"udpout:127.0.0.1:{port}"], speedup=5.0), \
            start_sim([f"udpout:127.0.0.1:{port}"], speedup=5.0, params=params):  # fmt: skip
        assert conn.wait_vehicle(1, 10.0) and conn.wait_vehicle(2, 10.0)
        one, two = Vehicle(conn, 1), Vehicle(conn, 2)
        two.set_mode("MANUAL")
        two.arm()  # addressed to system 2 only
        assert wait_until(lambda: two.state.armed is True and one.state.armed is False, 3.0)
        assert one.state.mode == "HOLD" and two.state.mode == "MANUAL"
        assert two.emergency_stop().complete
        assert wait_until(lambda: two.state.armed is False, 3.0)


@pytest.mark.parametrize(
    ("url", "text"),
    [
        ("", "empty connection string"),
        ("lake.tlog", "connection 'lake.tlog' is not a link: expected udpin:HOST:PORT"),
        ("/dev/ttyS0,fast", "connection '/dev/ttyS0,fast': baud rate 'fast' is not an integer"),
        ("/dev/tty-no-such-radio", "cannot open MAVLink connection '/dev/tty-no-such-radio'"),
    ],
)
def test_bad_connection_strings_are_named(url, text):
    with pytest.raises(LinkError, match=text):
        Connection(url)


def test_serial_link_over_a_pseudo_terminal():
    import os
    import select

    master, slave = os.openpty()
    try:
        conn = Connection(f"{os.ttyname(slave)},57600")
        try:
            boat = mavlink.MAVLink(None, srcSystem=4, srcComponent=1)
            hb = boat.heartbeat_encode(mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 4, 3)
            os.write(master, hb.pack(boat))
            assert conn.wait_vehicle(4, 3.0).system_id == 4
            parser, got = mavlink.MAVLink(None), []
            deadline = time.monotonic() + 3.0
            while not got and time.monotonic() < deadline:  # our 1 Hz heartbeat comes out of the serial port
                if select.select([master], [], [], 0.2)[0]:
                    got = [m for m in parser.parse_buffer(os.read(master, 4096)) or [] if m.get_type() == "HEARTBEAT"]
            assert got and got[0].type == mavlink.MAV_TYPE_GCS
        finally:
            conn.close()
    finally:
        os.close(master)
        os.close(slave)


def test_tcp_link_to_the_simulator_survives_a_server_restart():
    from gcs.commands import Commands
    from tests.harness import start_sim

    port = free_tcp_port()
    with start_sim([f"tcpin:127.0.0.1:{port}"], speedup=5.0):
        conn = Connection(f"tcp:127.0.0.1:{port}", lost_after_s=1.0)
        try:
            assert conn.wait_vehicle(1, 10.0).state is LinkState.CONNECTED
            assert Commands(conn, 1).set_mode("MANUAL").command == "DO_SET_MODE"
        except BaseException:
            conn.close()
            raise
    try:
        assert wait_until(lambda: conn.link(1).state is LinkState.LOST, 5.0)
        cpu_before = time.process_time()
        time.sleep(1.0)  # the server is away: reconnect attempts must not spin
        assert time.process_time() - cpu_before < 0.5
        with start_sim([f"tcpin:127.0.0.1:{port}"], speedup=5.0):
            assert wait_until(lambda: conn.link(1).state is LinkState.REGAINED, 10.0)
            assert Commands(conn, 1).set_mode("HOLD").command == "DO_SET_MODE"
    finally:
        conn.close()


def test_vehicle_facade_waits_for_its_system_id(conn, peer):
    from gcs.vehicle import Vehicle

    with Vehicle.wait(conn, timeout_s=2.0) as boat:  # the first flight controller heard
        assert boat.system_id == 1 and boat.state.mode == "HOLD" and boat.state.link is LinkState.CONNECTED
    assert boat.tracker.handle not in [s.callback for s in conn._subs]  # the block closed its state tracking
    with pytest.raises(LinkTimeout, match="no HEARTBEAT from vehicle 9 on udpin:127.0.0.1:"):
        Vehicle.wait(conn, 9, timeout_s=0.2)
    with pytest.raises(ValueError, match="system_id must be 1..255, got 0"):
        Vehicle(conn, 0)
