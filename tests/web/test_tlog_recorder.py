"""The recorder alone (its own writer thread, real files): one file per boat, rotation by size, the retention limit
removing the oldest (never the file being written), a full queue dropping rather than waiting, strict ids, and GPX
and CSV from what it wrote."""

from __future__ import annotations

import io
import math
from pathlib import Path

import pytest
from lxml import etree
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from web.tlog_export import CSV_COLUMNS, to_csv, to_gpx, track
from web.tlog_recorder import TlogRecorder, parse_id

XSD = Path(__file__).resolve().parents[1] / "fixtures" / "gpx11-subset.xsd"
T0 = 1_765_500_000.0


def packed(system_id: int, msg) -> bytes:
    return bytes(msg.pack(mavlink.MAVLink(io.BytesIO(), srcSystem=system_id, srcComponent=1)))


def heartbeat(system_id: int = 1) -> bytes:
    return packed(system_id, mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 81, 10, 4, 3))  # fmt: skip


def position(i: int, system_id: int = 1) -> bytes:
    return packed(system_id, mavlink.MAVLink_global_position_int_message(
        i * 200, 457745000 + 10 * i, 1266780000 + 5 * i, 12_000, 0, 100, 50, 0, 4500))  # fmt: skip


def gpx_schema() -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(XSD)))


def read_back(path: Path) -> list:
    """Every record pymavlink's own reader (MAVProxy's) finds, BAD_DATA included."""
    log = mavutil.mavlink_connection(str(path))
    out = []
    while (msg := log.recv_msg()) is not None:
        out.append(msg)
    log.close()
    return out


def test_one_file_per_boat_read_back_by_pymavlink_in_order(tmp_path: Path):
    rec = TlogRecorder(tmp_path / "tlogs", rotate_bytes=1 << 20, keep_bytes=1 << 24)
    try:
        for i in range(50):
            for sid in (1, 2):
                rec.put(sid, heartbeat(sid) if i % 10 == 0 else position(i, sid), T0 + i * 0.2)
        assert rec.flush_now()
        logs = rec.list_logs()
        assert [(log.system_id, log.part, log.recording) for log in logs] == [(1, 0, True), (2, 0, True)]
        for log in logs:
            assert parse_id(log.id) is not None and log.session == rec.session
            assert log.start == pytest.approx(T0, abs=1e-5) and log.end == pytest.approx(T0 + 49 * 0.2, abs=1e-5)
            assert log.size == log.path.stat().st_size > 0
            msgs = read_back(log.path)
            assert [m.get_srcSystem() for m in msgs] == [log.system_id] * 50
            assert [m.get_type() for m in msgs].count("HEARTBEAT") == 5
            stamps = [m._timestamp for m in msgs]
            assert stamps == sorted(stamps) and stamps[1] - stamps[0] == pytest.approx(0.2, abs=1e-5)
    finally:
        rec.close()
    assert not any(log.recording for log in rec.list_logs())


def test_rotation_by_size_and_retention_removes_the_oldest(tmp_path: Path):
    record = len(position(0)) + 8
    rotate = 40 * record
    rec = TlogRecorder(tmp_path, rotate_bytes=rotate, keep_bytes=3 * rotate)
    try:
        for i in range(40 * 6):  # six files' worth
            rec.put(1, position(i), T0 + i)
            if i % 40 == 39:
                assert rec.flush_now()  # the file the writer reached is on disk before the next rotation prunes
        assert rec.flush_now()
        logs = rec.list_logs()
        parts = [log.part for log in logs]
        assert parts == [3, 4, 5], parts  # 0, 1, 2 removed, oldest first
        assert all(log.size <= rotate for log in logs) and logs[-1].recording and not logs[0].recording
        assert sum(log.size for log in logs) <= 3 * rotate
        first = read_back(logs[0].path)
        assert first[0].time_boot_ms == 3 * 40 * 200  # part 3 starts where part 2 ended: nothing lost in between
        assert len(first) == 40
    finally:
        rec.close()


def test_retention_at_start_keeps_the_newest_and_leaves_other_files(tmp_path: Path):
    old = TlogRecorder(tmp_path, rotate_bytes=1 << 20, keep_bytes=1 << 24)
    for i in range(200):
        old.put(1, position(i), T0 + i)
    old.close()
    stranger = tmp_path / "notes.tlog"
    stranger.write_bytes(b"x" * 50_000)  # not a log of ours: never listed, never removed
    first = old.list_logs()[0]
    new = TlogRecorder(tmp_path, rotate_bytes=16 * 1024, keep_bytes=first.size + 100)
    try:
        new.put(1, position(0), T0 + 1000)
        assert new.flush_now()
        ids = [log.id for log in new.list_logs()]
        assert ids == [f"{new.session}-sys001-000"]  # the older session's file went to make room
        assert stranger.exists()
    finally:
        new.close()


def test_full_queue_drops_and_counts_never_waits(tmp_path: Path):
    rec = TlogRecorder(tmp_path, rotate_bytes=1 << 20, keep_bytes=1 << 24, queue_messages=10)
    try:
        for i in range(5000):
            rec.put(1, position(i), T0 + i)
        assert rec.flush_now()
        written = len(read_back(rec.list_logs()[0].path))
        assert rec.dropped > 0 and written + rec.dropped == 5000
    finally:
        rec.close()


@pytest.mark.parametrize("bad", ["../shore.sqlite3", "20260115T093000Z-3fa9c1-sys001-000/../../x", "", "x" * 40,
                                 "20260115T093000Z-3FA9C1-sys001-000", "٢0260115T093000Z-3fa9c1-sys001-000"])
def test_ids_outside_the_pattern_are_never_looked_up(tmp_path: Path, bad: str):
    rec = TlogRecorder(tmp_path, rotate_bytes=1 << 20, keep_bytes=1 << 24)
    try:
        assert parse_id(bad) is None and rec.find(bad) is None
    finally:
        rec.close()


def test_gpx_is_valid_gpx_1_1_and_csv_has_the_same_points(tmp_path: Path):
    rec = TlogRecorder(tmp_path, rotate_bytes=1 << 20, keep_bytes=1 << 24)
    rec.put(1, heartbeat(), T0)
    rec.put(1, packed(1, mavlink.MAVLink_global_position_int_message(0, 0, 0, 0, 0, 0, 0, 0, 65535)), T0)  # no fix
    for i in range(1, 21):
        rec.put(1, position(i), T0 + i * 0.2)
    rec.put(2, position(99, system_id=2), T0 + 5)  # another boat: its own log, not this track
    rec.close()
    log = next(log for log in rec.list_logs() if log.system_id == 1)
    points = list(track(log.path, 1))
    assert len(points) == 20 and points[0].lat_deg == pytest.approx(45.774501) and points[0].alt_m == 12.0
    assert points[0].speed_m_s == pytest.approx(math.hypot(1.0, 0.5)) and points[0].heading_deg == 45.0
    doc = etree.fromstring("".join(to_gpx(points, "vehicle 1 <&>")).encode())
    schema = gpx_schema()
    assert schema.validate(doc), schema.error_log
    ns = {"g": "http://www.topografix.com/GPX/1/1"}
    trkpts = doc.findall(".//g:trkpt", ns)
    assert len(trkpts) == 20 and float(trkpts[-1].get("lat")) == pytest.approx(45.7745200)
    assert trkpts[0].find("g:time", ns).text.endswith("Z")
    rows = "".join(to_csv(points)).splitlines()
    assert rows[0].split(",") == list(CSV_COLUMNS) and len(rows) == 21
    # the schema refuses what GPX 1.1 refuses: it is no rubber stamp
    bad = etree.fromstring(b'<gpx xmlns="http://www.topografix.com/GPX/1/1" version="1.0" creator="x"/>')
    assert not schema.validate(bad)
    bad = etree.fromstring(b'<gpx xmlns="http://www.topografix.com/GPX/1/1" version="1.1" creator="x"><trk><trkseg>'
                           b'<trkpt lat="91" lon="0"/></trkseg></trk></gpx>')  # fmt: skip
    assert not schema.validate(bad)

