"""The replay of a .tlog alone (a file of real MAVLink packets): rows sampled as the live view samples them, the
companion's values and the rudder going stale as they do live, STATUSTEXTs joined and in order, other boats and
corrupt records left out, and a long log decimated to the row limit."""

from __future__ import annotations

import io
from pathlib import Path
from typing import NamedTuple

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.tlog import tlog_record
from web.live import PLOT_COLUMNS
from web.tlog_replay import REPLAY_COLUMNS, replay, sample_interval

T0 = 1_765_500_000.0


class Row(NamedTuple):
    """A replay row by its columns (REPLAY_COLUMNS)."""

    t: float
    lat: float | None
    lon: float | None
    xte_fc_m: float | None
    xte_companion_m: float | None
    rudder_pct: float | None
    companion_cmd: float | None
    yaw_dist: float | None
    xte_sd_m: float | None
    speed_m_s: float | None
    heading_deg: float | None
    battery_v: float | None
    satellites: float | None


def as_row(values: list[float | None]) -> Row:
    t, *rest = values
    assert t is not None  # every row has its time
    return Row(t, *rest)
COMPANION = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER


def packed(msg, system_id: int = 1, component: int = 1) -> bytes:
    return bytes(msg.pack(mavlink.MAVLink(io.BytesIO(), srcSystem=system_id, srcComponent=component)))


def fix(i: int) -> object:
    return mavlink.MAVLink_global_position_int_message(i * 100, 457745000 + 10 * i, 1266780000, 12_000, 0, 300, 400,
                                                       0, 9000)  # fmt: skip


def text(severity: int, body: str, text_id: int = 0, seq: int = 0) -> object:
    return mavlink.MAVLink_statustext_message(severity, body.encode(), text_id, seq)


def write(path: Path, records: list[tuple[float, bytes]]) -> Path:
    records = sorted(records, key=lambda r: r[0])  # a .tlog is in reception order
    path.write_bytes(b"".join(tlog_record(raw, t) for t, raw in records))
    return path


def test_rows_values_staleness_and_texts(tmp_path: Path):
    records: list[tuple[float, bytes]] = []
    for i in range(100):  # 10 s at 10 Hz
        t = T0 + i * 0.1
        records.append((t, packed(fix(i))))
        records.append((t, packed(mavlink.MAVLink_nav_controller_output_message(0, 0, 90, 90, 50, 0, 0, 0.5 + i))))
        if i < 30:  # rudder and companion for the first 3 s only: stale 3 s later
            records.append((t, packed(mavlink.MAVLink_servo_output_raw_message(0, 0, 1700, *[1500] * 7))))
            # the companion's 1-sigma: refused for a while (no standard deviation), as the live view refuses it
            sd = 5000.0 if 15 <= i < 20 else 0.3
            for name, value in ((b"xte_m", -1.5), (b"cmd_d", 4.0), (b"yaw_dist", 0.25), (b"xte_sd_m", sd)):
                named = mavlink.MAVLink_named_value_float_message(0, name, value)
                records.append((t, packed(named, component=COMPANION)))
        records.append((t, packed(mavlink.MAVLink_named_value_float_message(0, b"cmd_d", 99.0))))  # not the companion
        records.append((t, packed(fix(i + 1000), system_id=2)))  # another boat
    records.insert(10, (T0 + 0.25, packed(text(mavlink.MAV_SEVERITY_WARNING, "first"))))
    long = "x" * 50 + "tail"
    records.insert(40, (T0 + 1.05, packed(text(mavlink.MAV_SEVERITY_INFO, long[:50], text_id=7, seq=0))))
    records.insert(41, (T0 + 1.06, packed(text(mavlink.MAV_SEVERITY_INFO, long[50:], text_id=7, seq=1))))
    corrupt = bytearray(packed(text(mavlink.MAV_SEVERITY_CRITICAL, "corrupt")))
    corrupt[-1] ^= 0xFF  # the CRC no longer matches
    records.insert(60, (T0 + 1.5, bytes(corrupt)))
    path = write(tmp_path / "a.tlog", records)

    got = replay(path, 1, duration_s=10.0, stale_after_s=3.0)
    assert REPLAY_COLUMNS[: len(PLOT_COLUMNS)] == PLOT_COLUMNS and Row._fields == ("t", *REPLAY_COLUMNS[1:])
    assert got.interval_s == pytest.approx(0.2) and got.undecodable == 1
    rows = [as_row(r) for r in got.rows]
    times = [r.t for r in rows]
    assert times == sorted(times) and 48 <= len(times) <= 51  # 10 s at 5 Hz
    assert all(b - a >= 0.1 - 1e-3 for a, b in zip(times, times[1:], strict=False))
    early = next(r for r in rows if r.t >= T0 + 1.0)
    assert early.lat == pytest.approx(45.7745 + 1e-6 * ((early.t - T0) / 0.1), abs=2e-6)
    assert early.rudder_pct == pytest.approx(50.0)  # (1700 - 1500) / 400
    assert early.xte_companion_m == -1.5 and early.companion_cmd == 4.0 and early.xte_sd_m == pytest.approx(0.3)
    refused = [r for r in rows if T0 + 1.6 <= r.t < T0 + 1.9]
    assert refused and all(r.xte_sd_m is None and r.xte_companion_m == -1.5 for r in refused)
    assert early.yaw_dist == 0.25 and early.speed_m_s == pytest.approx(5.0) and early.heading_deg == pytest.approx(90.0)
    late = rows[-1]
    # taken at the step's first message (its position): the latest NAV_CONTROLLER_OUTPUT is the step before's
    assert late.t > T0 + 9.5 and late.xte_fc_m == pytest.approx(0.5 + round((late.t - T0) / 0.1) - 1)
    assert late.rudder_pct is None and late.companion_cmd is None and late.yaw_dist is None and late.xte_sd_m is None
    assert [(m.severity, m.text) for m in got.texts] == [("WARNING", "first"), ("INFO", long)]
    assert got.texts[0].time_s == pytest.approx(T0 + 0.25) and got.texts[1].time_s == pytest.approx(T0 + 1.06)


def heartbeat(custom_mode: int, *, armed: bool = False, companion: bool = False, active: bool = False) -> bytes:
    if companion:  # component 191's (usvcore.companion_contract): autopilot INVALID, ACTIVE while engaged
        msg = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0,
                                                custom_mode, mavlink.MAV_STATE_ACTIVE if active else
                                                mavlink.MAV_STATE_STANDBY, 3)  # fmt: skip
        return packed(msg, component=COMPANION)
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return packed(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                    base, custom_mode, mavlink.MAV_STATE_ACTIVE, 3))  # fmt: skip


def test_the_grid_words_mode_arming_gps_battery_and_the_companion_follow_the_log(tmp_path: Path):
    """The telemetry grid's words change at the rows where the log changes them; the companion goes absent when its
    HEARTBEAT is older than stale_after_s; a GCS's heartbeat (another system) says nothing."""
    records: list[tuple[float, bytes]] = []
    for i in range(100):  # 10 s at 10 Hz
        t = T0 + i * 0.1
        records.append((t, packed(fix(i))))
        if i % 10 == 0:  # 1 Hz: HOLD disarmed for 3 s, then AUTO armed; the companion for 5 s, engaged from 2 s
            records.append((t, heartbeat(4 if i < 30 else 10, armed=i >= 30)))
            if i < 50:
                records.append((t, heartbeat(2, companion=True, active=i >= 20)))
            records.append((t, packed(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), system_id=255)))
            records.append((t, packed(mavlink.MAVLink_sys_status_message(0, 0, 0, 0, 12_600 - i, 0, 80, 0, 0, 0, 0, 0,
                                                                         0))))  # fmt: skip
            records.append((t, packed(mavlink.MAVLink_gps_raw_int_message(0, 3 if i < 60 else 6, 0, 0, 0, 0, 0, 0, 0,
                                                                          9 + i // 10))))  # fmt: skip
    got = replay(write(tmp_path / "grid.tlog", records), 1, duration_s=10.0, stale_after_s=3.0)
    rows = [as_row(r) for r in got.rows]

    def state_at(t: float):
        return [s for s in got.states if s.time_s <= t][-1]

    assert got.states[0].time_s == rows[0].t and len(got.states) <= len(rows)
    first = state_at(T0 + 1.0)
    assert (first.mode, first.armed, first.gps_fix, first.companion_present, first.companion_engaged,
            first.companion_backend) == ("HOLD", False, "3D_FIX", True, False, "yaw-rate")  # fmt: skip
    engaged, armed = state_at(T0 + 2.5), state_at(T0 + 3.5)
    assert engaged.companion_engaged and engaged.mode == "HOLD"
    assert (armed.mode, armed.armed) == ("AUTO", True)
    late = state_at(T0 + 9.9)  # the companion's last HEARTBEAT at 4 s: absent after 7 s; RTK fixed from 6 s
    assert not late.companion_present and not late.companion_engaged and late.companion_backend is None
    assert late.gps_fix == "RTK_FIXED"
    assert all(_differs(a, b) for a, b in zip(got.states, got.states[1:], strict=False))  # one per change
    between = next(r for r in rows if r.t >= T0 + 4.5)  # the SYS_STATUS and GPS_RAW_INT of 4 s
    assert between.battery_v == pytest.approx(12.56) and between.satellites == 13.0


def _differs(a, b) -> bool:
    return (a.mode, a.armed, a.gps_fix, a.companion_present, a.companion_engaged) != (
        b.mode, b.armed, b.gps_fix, b.companion_present, b.companion_engaged)  # fmt: skip


def test_a_long_log_is_decimated_to_the_row_limit_and_texts_are_bounded(tmp_path: Path):
    records = [(T0 + i * 0.1, packed(fix(i))) for i in range(3000)]  # 300 s
    records += [(T0 + 300.0 + i * 0.01, packed(text(mavlink.MAV_SEVERITY_INFO, f"t{i}"))) for i in range(30)]
    path = write(tmp_path / "long.tlog", records)
    got = replay(path, 1, duration_s=300.3, stale_after_s=3.0, max_rows=100, max_texts=20)
    assert got.interval_s == pytest.approx(3.003) and len(got.rows) == 100
    assert [m.text for m in got.texts] == [f"t{i}" for i in range(20)] and got.texts_left_out == 10
    assert sample_interval(10.0, 10_000) == pytest.approx(0.2)  # a short log: the live view's own rate
    with pytest.raises(ValueError, match="max_rows"):
        sample_interval(10.0, 0)
