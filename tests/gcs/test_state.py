"""VehicleState from telemetry: each message folded in with units converted and ages kept (fake clock), the async
update stream, and the real thing against the simulator process."""

from __future__ import annotations

import asyncio

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection, LinkState
from gcs.state import StateTracker, VehicleState
from tests.harness import free_udp_port, start_sim, wait_until
from usvcore.rover_modes import RoverMode


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def received(msg, system: int = 1, component: int = 1):
    """``msg`` as it arrives: packed by a codec with these ids, then parsed."""
    codec = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    return codec.decode(bytearray(msg.pack(codec)))


@pytest.fixture
def conn():
    c = Connection(f"udpin:127.0.0.1:{free_udp_port()}", heartbeat=False)
    yield c
    c.close()


@pytest.fixture
def clock():
    return FakeClock()


@pytest.fixture
def tracker(conn, clock):
    t = StateTracker(conn, 1, max_messages=3, clock=clock)
    yield t
    t.close()


def heartbeat(mode: RoverMode, armed: bool, autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA):
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SURFACE_BOAT, autopilot, base, mode.value, 4, 3)


def test_empty_state_has_nothing_and_no_ages(tracker):
    s = tracker.snapshot()
    assert (s.system_id, s.mode, s.armed, s.lat_deg, s.position_age_s, s.link) == (1, None, None, None, None, None)


def test_heartbeat_gives_mode_name_and_armed_with_age(tracker, clock):
    tracker.handle(received(heartbeat(RoverMode.AUTO, armed=True)))
    clock.t += 0.7
    s = tracker.snapshot()
    assert (s.mode, s.armed) == ("AUTO", True)
    assert s.heartbeat_age_s == pytest.approx(0.7)


def test_companion_heartbeat_does_not_change_mode(tracker):
    tracker.handle(received(heartbeat(RoverMode.HOLD, armed=False)))
    tracker.handle(received(heartbeat(RoverMode.MANUAL, armed=True, autopilot=mavlink.MAV_AUTOPILOT_INVALID), 1, 191))
    assert (tracker.snapshot().mode, tracker.snapshot().armed) == ("HOLD", False)


def test_other_systems_are_ignored(tracker):
    tracker.handle(received(heartbeat(RoverMode.AUTO, armed=True), system=2))
    assert tracker.snapshot().mode is None


def test_global_position_converts_units(tracker, clock):
    msg = mavlink.MAVLink_global_position_int_message(1000, 457745000, 1266780000, 5000, 1500, 100, -100, 0, 9050)
    tracker.handle(received(msg))
    clock.t += 0.25
    s = tracker.snapshot()
    assert (s.lat_deg, s.lon_deg, s.alt_m) == pytest.approx((45.7745, 126.678, 1.5))
    assert s.heading_deg == pytest.approx(90.5)
    assert s.speed_m_s == pytest.approx(2**0.5)  # |(1, -1)| m/s from cm/s
    assert s.position_age_s == pytest.approx(0.25)


def test_unknown_heading_is_not_zero(tracker):
    tracker.handle(received(mavlink.MAVLink_global_position_int_message(0, 1, 1, 0, 0, 0, 0, 0, 65535)))
    assert tracker.snapshot().heading_deg is None


def test_vfr_hud_speed_wins_over_position_derived(tracker):
    tracker.handle(received(mavlink.MAVLink_vfr_hud_message(0.0, 1.55, 270, 40, 0.0, 0.0)))
    tracker.handle(received(mavlink.MAVLink_global_position_int_message(0, 1, 1, 0, 0, 500, 0, 0, 65535)))
    s = tracker.snapshot()
    assert (s.speed_m_s, s.heading_deg) == pytest.approx((1.55, 270.0))


def test_attitude_heading_only_when_nothing_fresher(tracker, clock):
    tracker.handle(received(mavlink.MAVLink_attitude_message(0, 0.0, 0.0, -1.5707963, 0, 0, 0)))
    assert tracker.snapshot().heading_deg == pytest.approx(270.0)  # yaw wrapped to [0, 360)
    tracker.handle(received(mavlink.MAVLink_vfr_hud_message(0.0, 1.0, 10, 40, 0.0, 0.0)))
    tracker.handle(received(mavlink.MAVLink_attitude_message(0, 0.0, 0.0, 1.0, 0, 0, 0)))
    assert tracker.snapshot().heading_deg == pytest.approx(10.0)


def test_battery_gps_mission_and_nav(tracker):
    tracker.handle(received(mavlink.MAVLink_sys_status_message(0, 0, 0, 500, 12600, -1, 87, 0, 0, 0, 0, 0, 0)))
    tracker.handle(received(mavlink.MAVLink_gps_raw_int_message(0, 3, 1, 1, 0, 80, 65535, 0, 65535, 11)))
    tracker.handle(received(mavlink.MAVLink_mission_current_message(4)))
    tracker.handle(received(mavlink.MAVLink_nav_controller_output_message(0, 0, 90, 90, 25, 0, 0, -1.25)))
    s = tracker.snapshot()
    assert (s.battery_voltage_v, s.battery_remaining_pct) == (12.6, 87)
    assert (s.gps_fix, s.satellites) == ("3D_FIX", 11)
    assert s.mission_seq == 4
    assert (s.cross_track_error_m, s.wp_dist_m) == (-1.25, 25.0)
    assert None not in (s.battery_age_s, s.gps_age_s, s.mission_age_s, s.nav_age_s)


def test_unknown_battery_values_stay_none(tracker):
    tracker.handle(received(mavlink.MAVLink_sys_status_message(0, 0, 0, 0, 65535, -1, -1, 0, 0, 0, 0, 0, 0)))
    s = tracker.snapshot()
    assert (s.battery_voltage_v, s.battery_remaining_pct) == (None, None)


def test_companion_named_values_and_statustext_with_ages(tracker, clock):
    tracker.handle(received(mavlink.MAVLink_named_value_float_message(0, b"xte", 0.42), 1, 191))
    clock.t += 1.0
    tracker.handle(received(mavlink.MAVLink_named_value_float_message(0, b"d_hat", -0.1), 1, 191))
    for i in range(5):
        tracker.handle(
            received(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_WARNING, f"w{i}".encode()), 1, 191)
        )
    clock.t += 0.5
    s = tracker.snapshot()
    assert s.named("xte").value == pytest.approx(0.42) and s.named("xte").age_s == pytest.approx(1.5)
    assert s.named("xte").component == 191
    assert s.named("d_hat").age_s == pytest.approx(0.5)
    assert s.named("missing") is None
    assert [(m.severity, m.text) for m in s.messages] == [("WARNING", "w2"), ("WARNING", "w3"), ("WARNING", "w4")]


def test_snapshot_is_frozen_and_json_ready(tracker: StateTracker) -> None:
    import dataclasses
    import json

    tracker.handle(received(heartbeat(RoverMode.HOLD, armed=False)))
    s = tracker.snapshot()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.mode = "AUTO"  # type: ignore[misc]  # assigning to the frozen snapshot is what is tested
    data = json.loads(json.dumps(s.to_dict()))
    assert data["mode"] == "HOLD" and data["system_id"] == 1


def test_callback_stream_on_every_change(tracker):
    seen: list[VehicleState] = []
    unsubscribe = tracker.subscribe(seen.append)
    tracker.handle(received(heartbeat(RoverMode.HOLD, armed=False)))
    tracker.handle(received(mavlink.MAVLink_mission_current_message(2)))
    unsubscribe()
    tracker.handle(received(mavlink.MAVLink_mission_current_message(3)))
    assert [(s.mode, s.mission_seq) for s in seen] == [("HOLD", None), ("HOLD", 2)]


def test_async_updates_yield_snapshots_as_telemetry_changes(tracker):
    async def consume() -> list[VehicleState]:
        stream = tracker.updates(min_interval_s=0.01)
        got = [await anext(stream)]
        loop = asyncio.get_running_loop()
        # telemetry arrives on another thread (the receive thread) in real use
        loop.run_in_executor(None, tracker.handle, received(heartbeat(RoverMode.RTL, armed=True)))
        got.append(await asyncio.wait_for(anext(stream), 2.0))
        await stream.aclose()
        return got

    first, second = asyncio.run(consume())
    assert first.mode is None and second.mode == "RTL"
    assert tracker._callbacks == []  # the stream unsubscribed when closed


def test_state_from_the_simulator_process():
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0, home=(45.7745, 126.678)):
        conn = Connection(f"udpout:127.0.0.1:{port}")
        try:
            conn.wait_vehicle(1, timeout_s=10)
            tracker = StateTracker(conn, 1)
            assert tracker.snapshot().mode is not None  # seeded from the HEARTBEAT heard before it existed
            assert wait_until(lambda: None not in (tracker.snapshot().lat_deg, tracker.snapshot().gps_fix), 5.0)
            s = tracker.snapshot()
            assert s.link is LinkState.CONNECTED
            assert s.armed is False
            assert (s.lat_deg, s.lon_deg) == pytest.approx((45.7745, 126.678), abs=1e-4)
            assert s.position_age_s < 2.0

            async def three_updates() -> list[VehicleState]:
                stream = tracker.updates(min_interval_s=0.05)
                try:
                    return [await asyncio.wait_for(anext(stream), 3.0) for _ in range(3)]
                finally:
                    await stream.aclose()

            streamed = asyncio.run(three_updates())
            assert [u.time_s for u in streamed] == sorted(u.time_s for u in streamed)
            assert all(u.lat_deg is not None and u.mode == "HOLD" for u in streamed)
        finally:
            conn.close()


def test_async_updates_say_when_the_link_is_lost_although_no_telemetry_comes():
    from tests.gcs.udp_peer import UdpPeer

    port = free_udp_port()
    with Connection(f"udpin:127.0.0.1:{port}", lost_after_s=0.6) as conn:
        peer = UdpPeer(port, system_id=1)  # a vehicle that only beats: silence when it stops
        try:
            conn.wait_vehicle(1, 2.0)
            tracker = StateTracker(conn, 1)

            async def until_lost() -> list[LinkState | None]:
                links = []
                stream = tracker.updates(min_interval_s=0.01)
                try:
                    links.append((await anext(stream)).link)
                    peer.beating.clear()
                    while links[-1] is not LinkState.LOST:
                        links.append((await asyncio.wait_for(anext(stream), 3.0)).link)
                finally:
                    await stream.aclose()
                return links

            links = asyncio.run(until_lost())
            tracker.close()
        finally:
            peer.close()
    assert links[0] is LinkState.CONNECTED and links[-1] is LinkState.LOST


def test_a_stream_whose_event_loop_closed_unsubscribes_itself(tracker):
    loop = asyncio.new_event_loop()
    stream = tracker.updates()
    loop.run_until_complete(anext(stream))
    loop.close()  # without closing the stream first (an app that crashed)
    tracker.handle(received(heartbeat(RoverMode.HOLD, armed=False)))  # must not raise in the receive thread
    assert tracker._callbacks == []


def test_values_that_are_not_values_are_dropped_noted_and_json_stays_strict(tracker):
    """Issue 8: inf / NaN / a latitude of 214.7 were shown and sent as JSON (NaN, Infinity)."""
    import json
    import math

    tracker.handle(received(mavlink.MAVLink_global_position_int_message(0, 2**31 - 1, 0, 0, 0, 0, 0, 0, 9000)))
    tracker.handle(received(mavlink.MAVLink_vfr_hud_message(math.inf, math.inf, 90, 50, 0.0, 0.0)))
    tracker.handle(received(mavlink.MAVLink_attitude_message(0, 0.0, 0.0, math.nan, 0.0, 0.0, 0.0)))
    tracker.handle(received(mavlink.MAVLink_named_value_float_message(0, b"\x1b[2Jxte", -math.inf)))
    tracker.handle(received(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, b"\x1b[31mred")))
    state = tracker.snapshot()
    assert state.lat_deg is None and state.lon_deg is None and state.speed_m_s is None
    assert state.named_values[0].value is None and state.named_values[0].name == "\\x1b[2Jxte"
    assert state.messages[-1].text == "\\x1b[31mred"
    assert "GLOBAL_POSITION_INT lat/lon 214.748,0" in state.invalid and "VFR_HUD groundspeed inf" in state.invalid
    json.dumps(state.to_dict(), allow_nan=False)  # strict JSON: raises on NaN / Infinity
