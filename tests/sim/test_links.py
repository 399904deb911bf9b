"""Links: connection strings, robust parsing, signing, and ArduPilot-style routing (pure parts, plus real sockets
on 127.0.0.1 for the transports)."""

from __future__ import annotations

import socket
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.link_spec import LinkKind, parse_link
from sim.links import Link, TcpServer, UdpServer, signing_timestamp
from sim.routing import Router
from tests.harness import free_tcp_port, free_udp_port, wait_until

M = mavlink
KEY = bytes(range(32))


def _wire(msg, system=255, component=190, key: bytes | None = None) -> bytes:
    codec = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    if key is not None:
        codec.signing.secret_key = key
        codec.signing.sign_outgoing = True
        codec.signing.timestamp = signing_timestamp(time.time())
    return bytes(msg.pack(codec))


def _decoded(msg, system=255, component=190):
    parser = mavlink.MAVLink(None)
    (decoded,) = parser.parse_buffer(_wire(msg, system, component))
    return decoded


class _NullTransport:
    def __init__(self) -> None:
        self.written: list[bytes] = []

    def describe(self) -> str:
        return "null"

    def write(self, data: bytes) -> None:
        self.written.append(data)

    def read(self) -> list[bytes]:
        return []

    def filenos(self) -> list[int]:
        return []

    def close(self) -> None:
        pass


HEARTBEAT = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


# --- connection strings ----------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "kind", "host", "port"),
    [
        ("udpin:127.0.0.1:14550", LinkKind.UDP_IN, "127.0.0.1", 14550),
        ("udpout:127.0.0.1:14560", LinkKind.UDP_OUT, "127.0.0.1", 14560),
        ("tcpin:127.0.0.1:5760", LinkKind.TCP_IN, "127.0.0.1", 5760),
        ("tcp:localhost:5760", LinkKind.TCP_OUT, "localhost", 5760),
    ],
)
def test_parse_link(text, kind, host, port):
    spec = parse_link(text)
    assert (spec.kind, spec.host, spec.port, str(spec)) == (kind, host, port, text)


def test_parse_serial_link():
    spec = parse_link("/dev/ttyUSB0,115200")
    assert (spec.kind, spec.device, spec.baud) == (LinkKind.SERIAL, "/dev/ttyUSB0", 115200)
    assert parse_link("/dev/ttyAMA0").baud == 57600


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "is empty"),
        ("udpin:127.0.0.1", "expected udpin:HOST:PORT"),
        ("udpin:127.0.0.1:abc", "port 'abc' is not an integer"),
        ("udpin:127.0.0.1:70000", "port 70000 is not in 1..65535"),
        ("pigeon:1.2.3.4:5", "unknown kind 'pigeon'"),
        ("/dev/ttyUSB0,fast", "baud rate 'fast' is not an integer"),
    ],
)
def test_parse_link_errors_name_the_link_and_the_problem(text, message):
    with pytest.raises(ValueError, match=message):
        parse_link(text)


# --- robust parsing ---------------------------------------------------------------------------------------------
def test_garbage_bad_crc_truncated_and_unknown_ids_are_counted_and_dropped():
    link = Link(0, _NullTransport())
    good = _wire(HEARTBEAT)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    truncated = good[:7]
    unknown = bytearray(_wire(HEARTBEAT))
    unknown[7] = 0xEE  # message id 0xEE0000-ish: not in the dialect (its CRC no longer matters)
    for datagram in (b"\x00garbage\xff", bytes(bad_crc), bytes(unknown), truncated):
        assert link.feed(datagram, datagram=True) == []
    assert link.stats.bad_frames >= 4 and link.stats.received == 0
    assert [m.get_type() for m in link.feed(good, datagram=True)] == ["HEARTBEAT"], "the next datagram is fine"
    # on a byte stream (TCP, serial) garbage between frames is skipped
    assert [m.get_type() for m in link.feed(b"\x01\x02junk" + good + b"\xff" + good)] == ["HEARTBEAT"] * 2


def test_signing_rejects_unsigned_and_wrong_key_accepts_signed_and_signs_output():
    transport = _NullTransport()
    link = Link(0, transport)
    link.enable_signing(KEY)
    assert link.feed(_wire(HEARTBEAT)) == []
    assert link.feed(_wire(HEARTBEAT, key=bytes(32))) == []
    assert link.stats.rejected_unsigned == 2
    assert [m.get_type() for m in link.feed(_wire(HEARTBEAT, key=KEY))] == ["HEARTBEAT"]
    radio = M.MAVLink_radio_status_message(100, 90, 50, 10, 10, 0, 0)
    assert [m.get_type() for m in link.feed(_wire(radio))] == ["RADIO_STATUS"], "radios cannot sign"
    link.send(HEARTBEAT)
    frame = transport.written[-1]
    assert frame[0] == 0xFD and frame[2] & M.MAVLINK_IFLAG_SIGNED
    with pytest.raises(ValueError, match="32 bytes"):
        link.enable_signing(b"short")


def test_a_frame_replayed_on_the_same_or_another_link_is_refused():
    """One replay table for all the flight controller's links (as ArduPilot): a signed arm recorded on the shore
    link is refused when sent again there or on the companion link."""
    streams: dict[tuple[int, int, int], int] = {}
    shore, companion = Link(0, _NullTransport()), Link(1, _NullTransport())
    for link in (shore, companion):
        link.enable_signing(KEY, streams=streams)
    arm = _wire(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
                system=42, key=KEY)  # fmt: skip
    assert [m.get_type() for m in shore.feed(arm)] == ["COMMAND_LONG"]
    assert shore.feed(arm) == [] and companion.feed(arm) == []
    assert shore.stats.rejected_unsigned == 1 and companion.stats.rejected_unsigned == 1
    newer = _wire(HEARTBEAT, system=42, key=KEY)  # the same stream, a later timestamp: fine
    assert [m.get_type() for m in companion.feed(newer)] == ["HEARTBEAT"]


def test_forward_keeps_the_original_frame():
    transport = _NullTransport()
    link = Link(1, transport)
    msg = _decoded(HEARTBEAT, system=1, component=191)
    link.forward(msg)
    assert transport.written == [bytes(msg.get_msgbuf())] and link.stats.forwarded == 1


# --- routing ----------------------------------------------------------------------------------------------------
def test_router_broadcasts_go_to_links_that_have_seen_someone_but_never_back():
    router = Router(system_id=1)
    router.learn(1, 1, 191)  # the companion on link 1
    decision = router.route(0, _decoded(HEARTBEAT, 255, 190))
    assert decision.local and decision.forward_to == (1,)
    decision = router.route(2, _decoded(HEARTBEAT, 200, 1))  # nobody heard on link 2's peers' side yet
    assert decision.local and set(decision.forward_to) == {0, 1}


def test_router_targeted_messages():
    router = Router(system_id=1)
    router.learn(0, 255, 190)
    router.learn(1, 1, 191)
    for_companion = _decoded(M.MAVLink_command_long_message(1, 191, M.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0))
    decision = router.route(0, for_companion)
    assert not decision.local and decision.forward_to == (1,), "the FC must not answer for the companion"
    for_us = _decoded(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    assert router.route(0, for_us) == router.route(0, for_us).__class__(True, ())
    broadcast_component = _decoded(M.MAVLink_command_long_message(1, 0, 400, 0, 0, 0, 0, 0, 0, 0, 0))
    decision = router.route(0, broadcast_component)
    assert decision.local and decision.forward_to == (1,)
    to_gcs = _decoded(M.MAVLink_command_ack_message(400, 0, 0, 0, 255, 190), system=1, component=191)
    decision = router.route(1, to_gcs)
    assert not decision.local and decision.forward_to == (0,)
    unknown_target = _decoded(M.MAVLink_command_long_message(9, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0))
    assert router.route(0, unknown_target).forward_to == () and not router.route(0, unknown_target).local


def test_router_does_not_learn_itself():
    router = Router(system_id=1)
    router.route(0, _decoded(HEARTBEAT, 1, 1))  # our own id echoed back by something
    assert router.known() == {}


# --- transports on real sockets ----------------------------------------------------------------------------------
def test_udp_server_replies_to_every_peer():
    port = free_udp_port()
    server = UdpServer("127.0.0.1", port)
    peers = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    try:
        for peer in peers:
            peer.bind(("127.0.0.1", 0))
            peer.settimeout(2.0)
            peer.sendto(b"hello", ("127.0.0.1", port))
        assert wait_until(lambda: len(server.peers) == 2 or bool(server.read()) and len(server.peers) == 2, 2.0)
        server.write(b"reply")
        assert [peer.recv(100) for peer in peers] == [b"reply", b"reply"]
    finally:
        server.close()
        for peer in peers:
            peer.close()


def test_tcp_server_accepts_clients_and_notices_them_leave():
    port = free_tcp_port()
    server = TcpServer("127.0.0.1", port)
    client = socket.create_connection(("127.0.0.1", port), timeout=2.0)
    try:
        client.sendall(b"abc")
        got: list[bytes] = []
        assert wait_until(lambda: got.extend(server.read()) or b"".join(got) == b"abc", 2.0)
        server.write(b"xyz")
        assert client.recv(10) == b"xyz"
        client.close()
        deadline = time.monotonic() + 2.0
        while len(server.filenos()) > 1 and time.monotonic() < deadline:
            server.read()
            time.sleep(0.02)
        assert len(server.filenos()) == 1, "a closed client is dropped"
    finally:
        server.close()


def test_serial_link_on_a_pseudo_terminal():
    import os
    import tty

    from sim.links import SerialTransport

    master, slave = os.openpty()
    tty.setraw(master)
    os.set_blocking(master, False)

    def read_master() -> bytes:
        try:
            return os.read(master, 4096)
        except BlockingIOError:
            return b""

    transport = SerialTransport(os.ttyname(slave), 57600)
    try:
        link = Link(0, transport)
        link.send(HEARTBEAT)
        parser = mavlink.MAVLink(None)
        assert wait_until(lambda: bool(parser.parse_buffer(read_master())), 2.0)
        os.write(master, _wire(HEARTBEAT))
        got: list = []
        assert wait_until(lambda: got.extend(link.receive()) or bool(got), 2.0)
        assert got[0].get_type() == "HEARTBEAT" and got[0].get_srcSystem() == 255
    finally:
        transport.close()
        os.close(master)
        os.close(slave)


def _read_until(transport, expected: bytes, timeout_s: float = 2.0) -> bool:
    got: list[bytes] = []

    def complete() -> bool:
        got.extend(transport.read())
        return b"".join(got) == expected

    return wait_until(complete, timeout_s)


def test_tcp_client_connects_and_reconnects_after_the_server_restarts():
    from sim.links import TcpClient

    port = free_tcp_port()
    clock = [0.0]
    client = TcpClient("127.0.0.1", port, wall=lambda: clock[0])  # nobody listening yet: no socket, no error
    try:
        client.write(b"lost")
        for _round in range(2):
            listener = socket.create_server(("127.0.0.1", port))
            listener.settimeout(2.0)
            clock[0] += TcpClient.RETRY_S + 0.1  # the retry interval has passed
            client.write(b"")  # write and read both (re)connect
            conn, _ = listener.accept()
            conn.settimeout(2.0)
            client.write(b"ping")
            assert conn.recv(10) == b"ping"
            conn.sendall(b"pong")
            assert _read_until(client, b"pong")
            conn.close()
            listener.close()
            assert wait_until(lambda: client.read() == [] and not client.filenos(), 2.0), "server gone: dropped"
    finally:
        client.close()
