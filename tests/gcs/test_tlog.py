"""TlogWriter output replays with pymavlink's own reader: same types, order, fields and timestamps."""

from __future__ import annotations

import io
import threading

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Message
from gcs.tlog import TlogWriter, read_tlog, tlog_record
from tests.harness import free_udp_port, wait_until


class FakeClock:
    def __init__(self, start: float = 1_765_500_000.0) -> None:
        self.now = start

    def __call__(self) -> float:
        return self.now


def received(*messages) -> list:
    """Encode with one MAVLink instance and decode with another, as a link delivers them (raw bytes kept)."""
    sender = mavlink.MAVLink(io.BytesIO(), srcSystem=1, srcComponent=1)
    parser = mavlink.MAVLink(io.BytesIO())
    out: list[Message] = []
    for msg in messages:
        out.extend(parser.parse_buffer(msg.pack(sender)) or [])
    return out


def sample_messages() -> list:
    return received(
        mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 81, 10, 4, 3
        ),
        mavlink.MAVLink_global_position_int_message(1000, 473977420, 85455940, 488000, 1000, 120, -30, 0, 9000),
        mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, b"Mission: 1 WP", 0, 0),
        mavlink.MAVLink_mission_item_int_message(255, 190, 3, 3, 16, 0, 1, 0, 0, 0, float("nan"), 1, 2, 3.5, 0),
    )


def test_replay_gives_types_order_fields_and_timestamps(tmp_path):
    path = tmp_path / "flight.tlog"
    clock = FakeClock()
    messages = sample_messages()
    stamps = []
    with TlogWriter(path, clock=clock) as log:
        for i, msg in enumerate(messages):
            clock.now += 0.0371 * (i + 1)
            stamps.append(clock.now)
            log.write(msg)
    assert log.closed and log.messages_written == len(messages)

    replay = mavutil.mavlink_connection(str(path))
    got = []
    while (msg := replay.recv_msg()) is not None:
        got.append(msg)
    replay.close()
    assert [m.get_type() for m in got] == [m.get_type() for m in messages]
    for original, back, stamp in zip(messages, got, stamps, strict=True):
        assert back.get_msgbuf() == original.get_msgbuf()
        assert back._timestamp == pytest.approx(stamp, abs=4e-6)  # 4 us: low two bits hold the link id
    assert got[1].lat == 473977420 and got[2].text == "Mission: 1 WP"


def test_read_tlog_gives_link_id_and_skips_nothing(tmp_path):
    path = tmp_path / "two-links.tlog"
    messages = sample_messages()
    with TlogWriter(path) as log:
        for i, msg in enumerate(messages):
            log.write(msg, time_s=1_700_000_000.0 + i, link_id=i % 4)
    entries = list(read_tlog(path))
    assert [e.message.get_type() for e in entries] == [m.get_type() for m in messages]
    assert [e.link_id for e in entries] == [0, 1, 2, 3]
    assert [e.time_s for e in entries] == pytest.approx([1_700_000_000.0 + i for i in range(4)], abs=4e-6)


def test_record_layout_is_big_endian_microseconds_then_packet():
    raw = sample_messages()[0].get_msgbuf()
    record = tlog_record(raw, 1.000_005, link_id=2)
    assert record[:8] == (1_000_004 | 2).to_bytes(8, "big")
    assert record[8:] == bytes(raw)
    with pytest.raises(ValueError, match="link_id must be 0..3"):
        tlog_record(raw, 0.0, link_id=4)


def test_unpacked_message_is_refused_with_its_type(tmp_path):
    with TlogWriter(tmp_path / "x.tlog") as log, pytest.raises(ValueError, match="HEARTBEAT message has no raw bytes"):
        log.write(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))


def test_flushes_within_the_interval_and_refuses_writes_after_close(tmp_path):
    path = tmp_path / "live.tlog"
    clock = FakeClock()
    msg = sample_messages()[0]
    record_size = 8 + len(msg.get_msgbuf())
    log = TlogWriter(path, clock=clock, flush_interval_s=0.5)
    log.write(msg)
    clock.now += 0.6
    log.write(msg)  # the interval has passed: both records reach the file without close()
    assert path.stat().st_size == 2 * record_size
    log.close()
    with pytest.raises(ValueError, match="is closed"):
        log.write(msg)


def test_concurrent_writers_never_interleave_records(tmp_path):
    path = tmp_path / "threads.tlog"
    messages = sample_messages()
    per_thread = 200
    with TlogWriter(path, flush_interval_s=0.0) as log:

        def worker(msg):
            for _ in range(per_thread):
                log.write(msg)

        threads = [threading.Thread(target=worker, args=(m,)) for m in messages]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=30)
    entries = list(read_tlog(path))
    assert len(entries) == per_thread * len(messages)
    counts = {m.get_type(): 0 for m in messages}
    for e in entries:
        counts[e.message.get_type()] += 1
    assert set(counts.values()) == {per_thread}


def test_logs_real_udp_traffic_including_signed_packets(tmp_path):
    """Messages from a real MAVLink 2 sender over UDP on loopback, signed, logged by the receiver and replayed."""
    port = free_udp_port()
    receiver = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    sender = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    try:
        sender.setup_signing(bytes(range(32)), sign_outgoing=True)
        path = tmp_path / "udp.tlog"
        seen = []
        with TlogWriter(path) as log:

            def pump() -> bool:
                sender.mav.named_value_float_send(len(seen), b"xte_m", 0.25 * len(seen))
                msg = receiver.recv_match(type="NAMED_VALUE_FLOAT", blocking=True, timeout=0.2)
                if msg is not None:
                    log.write(msg)
                    seen.append(msg)
                return len(seen) >= 5

            assert wait_until(pump, timeout_s=10.0, interval_s=0.0)
        entries = list(read_tlog(path))
        assert [e.message.get_msgbuf() for e in entries] == [m.get_msgbuf() for m in seen]
        # MAVLink 2 header byte 2 is incompat_flags: the signed bit and the 13-byte signature survive in the log
        assert all(e.message.get_msgbuf()[2] & mavlink.MAVLINK_IFLAG_SIGNED for e in entries)
        assert [e.message.value for e in entries] == [m.value for m in seen]
    finally:
        sender.close()
        receiver.close()


def test_iter_records_walks_v1_v2_and_signed_packets_as_pymavlink_does_and_stops_at_a_cut_record(tmp_path):
    from pymavlink.dialects.v10 import ardupilotmega as mavlink1

    from gcs.tlog import iter_records

    v2 = sample_messages()
    signer = mavlink.MAVLink(io.BytesIO(), srcSystem=7, srcComponent=1)
    signer.signing.secret_key, signer.signing.sign_outgoing = bytes(range(32)), True
    signed = bytes(mavlink.MAVLink_heartbeat_message(10, 3, 0, 0, 4, 3).pack(signer))
    v1 = bytes(mavlink1.MAVLink_heartbeat_message(10, 3, 0, 0, 4, 3).pack(mavlink1.MAVLink(io.BytesIO(), 9, 1)))
    raws = [bytes(m.get_msgbuf()) for m in v2] + [signed, v1]
    path = tmp_path / "mixed.tlog"
    with TlogWriter(path) as log:
        for i, raw in enumerate(raws):
            log.write_raw(raw, time_s=1_700_000_000.0 + i)
    records = list(iter_records(path))
    assert [r.raw for r in records] == raws
    assert [r.time_s for r in records] == [e.time_s for e in read_tlog(path)]
    assert [r.msg_id for r in records] == [0, 33, 253, 73, 0, 0] and [r.system_id for r in records][-2:] == [7, 9]
    assert records[1].payload.ljust(28, b"\0")[4:8] == (473977420).to_bytes(4, "little")
    data = path.read_bytes()
    path.write_bytes(data[:-5])  # killed mid-write: the cut record is left out, the rest read
    assert [r.raw for r in iter_records(path)] == raws[:-1]
