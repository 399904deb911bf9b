"""The SiK radio model (sim.radio_model) on a fake clock: its option parser, bandwidth and packetisation, the
transmit buffer, burst loss, the fade with range and RADIO_STATUS; then RadioTransport over a real UDP socket."""

from __future__ import annotations

import contextlib
import socket
import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.link_spec import parse_link
from sim.links import RADIO_COMPONENT_ID, RADIO_SYSTEM_ID, Link, RadioTransport, UdpServer
from sim.radio_model import (
    DOWN,
    MIN_PACKET_BYTES,
    UP,
    DirectionStats,
    RadioParams,
    SikRadioPair,
    parse_radio,
    signal_dbm,
    sik_raw,
)
from tests.harness import wait_until

SERIAL_BYTES_S = 57600 / 10  # 8N1
AIR_BYTES_S = 64_000 * 0.9 / 8


def run(radio: SikRadioPair, seconds: float, feed, step: float = 0.005, start: float = 0.0) -> list:
    """Advance the fake clock in ``step``s, calling ``feed(now)`` each step; every delivery."""
    out = []
    for k in range(round(seconds / step) + 1):
        now = start + k * step
        feed(now)
        out += radio.poll(now)
    return out


# --- options ------------------------------------------------------------------------------------------------
def test_radio_options_parse_and_bad_ones_are_named():
    assert parse_radio("sik") == RadioParams()
    p = parse_radio("sik:air_kbps=128,loss=0.1,latency_ms=120,buffer_bytes=4096")
    assert (p.air_kbps, p.loss, p.latency_ms, p.buffer_bytes, p.serial_baud) == (128.0, 0.1, 120.0, 4096, 57600)
    spec = parse_link("udpin:127.0.0.1:14550,radio=sik:loss=0.1,latency_ms=120")
    assert (spec.host, spec.port, spec.radio.loss, spec.radio.latency_ms) == ("127.0.0.1", 14550, 0.1, 120.0)
    assert parse_link("udpin:127.0.0.1:14550").radio is None
    for text, message in [
        ("rfd900", "unknown radio model 'rfd900'"),
        ("sik:los=0.1", "unknown option 'los'; expected one of serial_baud, air_kbps"),
        ("sik:loss=1.5", "loss=1.5 is not in 0..0.99"),
        ("sik:loss=", "option 'loss' needs a value"),
        ("sik:buffer_bytes=2.5", "buffer_bytes='2.5' is not an integer"),
        ("sik:latency_ms=abc", "latency_ms='abc' is not a number"),
        ("sik:loss=0.1,loss=0.2", "option 'loss' is given twice"),
        ("sik:air_kbps=nan", "air_kbps=nan is not in 2..250"),
    ]:
        with pytest.raises(ValueError, match=message):
            parse_radio(text)
        with pytest.raises(ValueError, match=f"link 'udpin:127.0.0.1:1,radio={text}': radio"):
            parse_link(f"udpin:127.0.0.1:1,radio={text}")
    with pytest.raises(ValueError, match="unknown option 'radi=sik'"):
        parse_link("udpin:127.0.0.1:1,radi=sik")


# --- bandwidth and buffer -----------------------------------------------------------------------------------
def test_one_direction_never_carries_more_than_the_serial_rate():
    radio = SikRadioPair(RadioParams(), 0.0)
    out = run(radio, 20.0, lambda now: [radio.submit(DOWN, bytes(100), now) for _ in range(2)])
    delivered = [d for d in out if d.data]
    assert len(delivered) > 500 and radio.stats(DOWN).dropped > 1000  # offered 40 kB/s: the buffer overflows
    for start in range(0, 19):  # every 1 s span: at most the serial rate (plus one frame in progress)
        got = sum(len(d.data) for d in delivered if start <= d.at < start + 1)
        assert got <= SERIAL_BYTES_S + 100
    total = sum(len(d.data) for d in delivered)
    assert total > 0.9 * SERIAL_BYTES_S * 19  # and it does carry about that much


def test_both_directions_share_the_air_and_stay_within_it():
    radio = SikRadioPair(RadioParams(), 0.0)

    def feed(now: float) -> None:
        radio.submit(DOWN, bytes(100), now)
        radio.submit(UP, bytes(60), now)

    out = run(radio, 20.0, feed)
    up = sum(len(d.data) for d in out if d.direction == UP and 1 <= d.at < 19)
    down = sum(len(d.data) for d in out if d.direction == DOWN and d.data and 1 <= d.at < 19)
    assert up + down <= AIR_BYTES_S * 18 * 1.01
    assert up > 0.25 * AIR_BYTES_S * 18 and down > 0.25 * AIR_BYTES_S * 18  # windows alternate: neither starves
    assert max(len(d.data) for d in out) == 100  # frames arrive whole, whatever the packets cut them into


def test_transmit_buffer_drops_what_does_not_fit_and_frees_as_it_sends():
    radio = SikRadioPair(RadioParams(buffer_bytes=2048), 0.0)
    accepted = [radio.submit(UP, bytes(100), 0.0) for _ in range(30)]
    assert accepted == [True] * 21 + [False] * 9  # the first went on the air at once, 20 more fill the 2 KB
    assert radio.free_percent(UP) == 2 and radio.stats(UP).dropped == 9
    assert radio.submit(UP, bytes(48), 0.0) and not radio.submit(UP, bytes(1), 0.0)  # exactly full
    out = run(radio, 2.0, lambda now: None)
    assert len([d for d in out if d.direction == UP]) == 22 and radio.free_percent(UP) == 100


def test_latency_is_added_one_way_on_top_of_air_and_serial_time():
    radio = SikRadioPair(RadioParams(latency_ms=120), 0.0)
    radio.submit(UP, bytes(40), 0.0)
    (got,) = run(radio, 0.5, lambda now: None)
    air, serial = 40 / AIR_BYTES_S, 40 / SERIAL_BYTES_S
    assert got.at == pytest.approx(0.120 + air + serial)


# --- loss ---------------------------------------------------------------------------------------------------
def lost_runs(params: RadioParams, frames: int) -> tuple[float, float]:
    """Send ``frames`` numbered frames one at a time, each small enough never to be split into two packets;
    (share lost, mean length of a run of lost frames)."""
    radio = SikRadioPair(params, 0.0)
    seqs = iter(range(frames))
    got: set[int] = set()
    now = 0.0
    for _ in range(frames * 10):
        if radio.free_percent(DOWN) == 100:
            seq = next(seqs, None)
            if seq is not None:
                radio.submit(DOWN, struct.pack("<I", seq) + bytes(MIN_PACKET_BYTES - 4), now)
        got.update(struct.unpack("<I", d.data[:4])[0] for d in radio.poll(now) if d.data)
        if radio.stats(DOWN).packets >= frames and radio.next_event() is None:
            break
        now += 0.005
    lost = [seq not in got for seq in range(frames)]
    runs, length = [], 0
    for is_lost in lost + [False]:
        if is_lost:
            length += 1
        elif length:
            runs.append(length)
            length = 0
    return sum(lost) / frames, sum(runs) / max(1, len(runs))


def test_loss_comes_in_bursts_with_the_configured_mean_and_length():
    share, burst = lost_runs(RadioParams(loss=0.1, burst=4.0, seed=3), 20_000)
    assert 0.08 <= share <= 0.12
    assert 3.3 <= burst <= 4.7
    share, burst = lost_runs(RadioParams(loss=0.1, burst=1.0, seed=3), 20_000)
    assert 0.08 <= share <= 0.12 and burst < 1.3  # burst=1: independent losses (runs of two are chance)
    assert lost_runs(RadioParams(), 2000) == (0.0, 0.0)


def test_a_lost_packet_spoils_every_frame_with_bytes_in_it():
    radio = SikRadioPair(RadioParams(loss=0.5, burst=1.0, seed=5), 0.0)
    out = run(radio, 30.0, lambda now: radio.submit(DOWN, bytes(300), now) if radio.free_percent(DOWN) > 80 else 0)
    s = radio.stats(DOWN)
    assert s.corrupted > 0 and s.delivered + s.corrupted <= s.accepted
    assert all(len(d.data) == 300 for d in out if d.data)
    assert s.corrupted / (s.delivered + s.corrupted) > 0.6  # two packets a frame: 1 - 0.5^2 = 75 % spoiled


def test_the_signal_fades_with_range_and_so_does_the_link():
    distance = [100.0]
    radio = SikRadioPair(RadioParams(range_m=2000.0), 0.0, distance_m=lambda: distance[0])
    assert radio.fade_loss() < 1e-4
    statuses = {}
    for d in (100.0, 1000.0, 2000.0, 3000.0):
        distance[0] = d
        statuses[d] = [x.status for x in run(radio, 5.0, lambda now: None, start=radio._t) if x.status]
    rssi = {d: sum(s.rssi for s in got) / len(got) for d, got in statuses.items()}
    assert rssi[100.0] > rssi[1000.0] > rssi[2000.0] > rssi[3000.0]
    assert rssi[2000.0] == pytest.approx(sik_raw(signal_dbm(2000.0, 2000.0)), abs=2)
    distance[0] = 2000.0
    assert radio.fade_loss() == pytest.approx(0.5)
    distance[0] = 4000.0
    assert radio.fade_loss() > 0.95


# --- RADIO_STATUS -------------------------------------------------------------------------------------------
def test_radio_status_about_once_a_second_with_sik_fields():
    radio = SikRadioPair(RadioParams(loss=0.2, seed=2), 0.0)
    out = run(radio, 10.0, lambda now: radio.submit(DOWN, bytes(60), now))
    statuses = [d for d in out if d.status]
    assert [round(d.at, 3) for d in statuses] == [float(k) for k in range(1, 11)]
    assert all(d.direction == DOWN for d in statuses)  # the shore radio puts it in the shore's stream
    last = statuses[-1].status
    assert last.txbuf == 100 and last.fixed == 0  # nothing waiting on the shore side, no ECC
    assert 0 < last.rxerrors <= radio.stats(DOWN).lost_packets
    assert all(0 <= s.status.noise <= 40 and s.status.rssi > s.status.noise for s in statuses)
    feed = lambda now: [radio.submit(UP, bytes(100), now) for _ in range(3)]  # noqa: E731 - the shore floods it
    (filling,) = [d.status for d in run(radio, 1.0, feed, start=10.001) if d.status]
    assert filling.txbuf < 50


def test_same_seed_same_link():
    def trace(seed: int) -> list:
        radio = SikRadioPair(RadioParams(loss=0.2, seed=seed), 0.0)
        return [(d.at, d.data) for d in run(radio, 5.0, lambda now: radio.submit(UP, bytes(80), now))]

    assert trace(4) == trace(4) and trace(4) != trace(5)


# --- the transport over a real socket -----------------------------------------------------------------------
def test_radio_transport_carries_frames_and_injects_unsigned_radio_status():
    server = UdpServer("127.0.0.1", 0)
    transport = RadioTransport(server, RadioParams(latency_ms=50, status_s=0.2))
    link = Link(0, transport)
    assert link.name == f"{server.describe()},radio=sik" and transport.datagram
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.setblocking(False)
    codec = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    try:
        addr = server._sock.getsockname()
        gcs.sendto(bytes(codec.heartbeat_encode(6, 8, 0, 0, 4).pack(codec)), addr)
        heard: list = []
        assert wait_until(lambda: bool(heard.extend(link.receive()) or heard), timeout_s=10.0)
        assert heard[0].get_type() == "HEARTBEAT" and heard[0].get_srcSystem() == 255
        parser = mavlink.MAVLink(None)
        got: list = []

        def status_arrived() -> bool:
            link.send(mavlink.MAVLink_heartbeat_message(10, 3, 0, 0, 4, 3))
            link.receive()
            with contextlib.suppress(BlockingIOError):
                got.extend(parser.parse_buffer(gcs.recv(4096)) or ())
            return any(m.get_type() == "RADIO_STATUS" for m in got)

        assert wait_until(status_arrived, timeout_s=10.0, interval_s=0.02)
        status = next(m for m in got if m.get_type() == "RADIO_STATUS")
        assert (status.get_srcSystem(), status.get_srcComponent()) == (RADIO_SYSTEM_ID, RADIO_COMPONENT_ID)
        assert status.txbuf == 100 and status.fixed == 0 and status.rssi > status.noise
        assert any(m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 for m in got)
    finally:
        gcs.close()
        link.close()


def test_signed_ground_station_hears_the_simulators_radio_status_unsigned(tmp_path):
    """``python -m sim`` with signing on and its link through the radio: a signing Connection (which refuses
    unsigned frames) still takes the radio's own RADIO_STATUS, as ArduPilot and ground stations do."""
    from gcs.connection import Connection
    from tests.harness import free_udp_port, start_sim

    key_file = tmp_path / "key"
    key_file.write_text(bytes(range(32)).hex() + "\n")
    port = free_udp_port()
    statuses: list = []
    with start_sim([f"udpin:127.0.0.1:{port},radio=sik:status_s=0.5"], extra_args=["--signing-key", str(key_file)]):
        conn = Connection(f"udpout:127.0.0.1:{port}", signing_key=bytes(range(32)))
        try:
            conn.subscribe(statuses.append, types=["RADIO_STATUS"])
            conn.wait_vehicle(1, timeout_s=20.0)
            assert wait_until(lambda: len(statuses) >= 2, timeout_s=20.0)
        finally:
            conn.close()
    status = statuses[-1]
    assert (status.get_srcSystem(), status.get_srcComponent()) == (RADIO_SYSTEM_ID, RADIO_COMPONENT_ID)
    assert status.get_signed() is False and status.fixed == 0 and 0 <= status.txbuf <= 100
    assert status.rssi > status.noise  # the boat is at home: a strong signal


def test_direction_stats_summary_counts_drops_and_corruption_as_lost():
    stats = DirectionStats(accepted=90, dropped=10, delivered=80, corrupted=5)
    assert stats.summary() == "frames=100 lost=15 (15.0 %) dropped=10 corrupted=5"
    assert DirectionStats().summary() == "frames=0 lost=0 (0.0 %) dropped=0 corrupted=0"
