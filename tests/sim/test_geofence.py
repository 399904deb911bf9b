"""The simulator enforces the uploaded fence as ArduPilot Rover does, one real simulator process per case over real
UDP: with FENCE_ENABLE=1 a boat flying AUTO out of an inclusion circle gets a STATUSTEXT naming the breach and
FENCE_ACTION's response (report only, RTL to the nearest rally point or home, HOLD, disarm, LOITER); a fence list
that is no fence is refused on upload."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection
from gcs.errors import CommandDenied, MissionRejected
from gcs.fence_status import FenceState, fence_view
from gcs.mission_protocol import FENCE, MISSION, RALLY
from gcs.state import VehicleState
from gcs.vehicle import Vehicle
from sim.geofence import CHECK_PERIOD_S, Geofence
from sim.mission_server import MissionStore
from sim.modes import Mode
from tests.harness import free_udp_port, start_sim, wait_until
from usvcore.fence import Fence, FenceCircle, RallyPoint
from usvcore.fence_items import fence_to_items, rally_to_items
from usvcore.geo import LocalFrame
from usvcore.mission import MissionItem

HOME = (45.7745, 126.678)
FRAME = LocalFrame(*HOME)
FENCE_RADIUS_M = 40.0
RALLY_EAST = RallyPoint(*FRAME.to_wgs84(0.0, 25.0))  # nearest to where the boat breaches (east)
RALLY_SOUTH = RallyPoint(*FRAME.to_wgs84(-30.0, 0.0))
#: simulated seconds run 40x faster than the wall clock (what is checked is where the boat is and what it does, in
#: simulated time: no rate or timing figure); bounds below are wall seconds on a loaded 2-core box
SPEEDUP = 40.0


def mission_east() -> list[MissionItem]:
    """Home, then a waypoint 300 m east: well out of the fence."""
    lat, lon = FRAME.to_wgs84(0.0, 300.0)
    return [MissionItem(0, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL, x=HOME[0], y=HOME[1]),
            MissionItem(1, mavlink.MAV_CMD_NAV_WAYPOINT, x=lat, y=lon)]  # fmt: skip


def east_m(vehicle: Vehicle) -> float:
    return east_of(vehicle.state)


def east_of(s: VehicleState) -> float:
    if s.lat_deg is None or s.lon_deg is None:
        return math.nan
    return FRAME.to_ne(s.lat_deg, s.lon_deg)[1]


def texts(vehicle: Vehicle) -> list[str]:
    return [m.text for m in vehicle.state.messages]


@contextlib.contextmanager
def flying_out(action: int, rally: tuple[RallyPoint, ...] = (RALLY_EAST, RALLY_SOUTH)) -> Iterator[Vehicle]:
    """A simulator with an inclusion circle round home, ``rally`` points and FENCE_ACTION ``action``, the boat armed in
    AUTO heading out east; yields once the breach STATUSTEXT came."""
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=SPEEDUP, home=HOME) as sim:
        conn = Connection(f"udpout:127.0.0.1:{port}")
        try:
            vehicle = Vehicle.wait(conn, 1, timeout_s=15.0)
            fence = Fence(circles=(FenceCircle(*HOME, FENCE_RADIUS_M),))
            vehicle.missions.upload(fence_to_items(fence), FENCE)
            vehicle.missions.upload(rally_to_items(rally), RALLY)
            vehicle.missions.upload(mission_east(), MISSION)
            for name, value in (("FENCE_ENABLE", 1), ("FENCE_ACTION", action), ("FENCE_MARGIN", 2.0)):
                vehicle.params.set(name, value)
            # the state the shore holds as the breach text arrives, taken on the receive thread: polled from here, a
            # boat flying on (report only) would be metres further at this speed-up by the time this thread looks
            at_breach: list[VehicleState] = []

            def on_change(state: VehicleState) -> None:
                if not at_breach and any(m.text.startswith("Fence breached") for m in state.messages):
                    at_breach.append(state)

            unsubscribe = vehicle.tracker.subscribe(on_change)
            vehicle.arm()
            vehicle.set_mode("AUTO")
            assert wait_until(lambda: bool(at_breach), 60.0), texts(vehicle)
            unsubscribe()
            # at the margin (2 m), not beyond; the position the shore holds may be up to a stream period (~1.5 m
            # of travel) older than the breach
            assert FENCE_RADIUS_M - 2.0 - 3.0 < east_of(at_breach[0]) < FENCE_RADIUS_M + 5.0, at_breach[0]
            yield vehicle
            vehicle.close()
        finally:
            conn.close()
        assert sim.poll() is None


def breach_text(vehicle: Vehicle) -> str:
    return next(t for t in texts(vehicle) if t.startswith("Fence breached"))


def test_report_only_names_the_breach_and_keeps_flying():
    with flying_out(0) as vehicle:
        assert breach_text(vehicle).startswith("Fence breached: inclusion circle 1 (within the margin), report only")
        # FENCE_STATUS flows (the fence is on) while SYS_STATUS's "enabled" bit is clear (no action), as Rover
        # (FENCE_STATUS comes at once on the breach, SYS_STATUS with the next stream period)
        assert wait_until(lambda: vehicle.state.fence_breached and vehicle.state.geofence_healthy is False, 10.0)
        s = vehicle.state
        assert (s.geofence_present, s.geofence_enabled, s.geofence_healthy) == (True, False, False)
        assert fence_view(s, 3.0).state is FenceState.BREACHED
        assert wait_until(lambda: east_m(vehicle) > FENCE_RADIUS_M + 20.0, 30.0)
        assert vehicle.state.mode == "AUTO" and vehicle.state.armed
        assert sum(t.startswith("Fence breached") for t in texts(vehicle)) == 1, texts(vehicle)  # only a new one


@pytest.mark.parametrize("action", [1, 3])  # RTL; 3 (SmartRTL or RTL or Hold) falls back to RTL here
def test_rtl_goes_to_the_nearest_rally_point(action):
    with flying_out(action) as vehicle:
        assert breach_text(vehicle).endswith("RTL to rally point 1")
        assert wait_until(lambda: vehicle.state.mode == "RTL", 10.0)

        def at_rally() -> bool:
            s = vehicle.state
            north, east = FRAME.to_ne(s.lat_deg, s.lon_deg)
            return math.hypot(north, east - 25.0) < 5.0

        assert wait_until(at_rally, 60.0), vehicle.state
        assert vehicle.state.armed and vehicle.state.mode == "RTL"


def test_rtl_without_rally_points_goes_home():
    with flying_out(1, rally=()) as vehicle:
        assert breach_text(vehicle).endswith("RTL to home")

        def at_home() -> bool:
            s = vehicle.state
            return math.hypot(*FRAME.to_ne(s.lat_deg, s.lon_deg)) < 5.0

        assert wait_until(at_home, 60.0), vehicle.state


# 4 is Rover's "SmartRTL or Hold": without SmartRTL it holds (as FS_ACTION 4 does), never RTL
@pytest.mark.parametrize(("action", "mode"), [(2, "HOLD"), (4, "HOLD"), (6, "LOITER")])
def test_hold_and_loiter_stop_the_boat_inside(action, mode):
    with flying_out(action) as vehicle:
        assert breach_text(vehicle).endswith(f"switching to {mode}")
        assert wait_until(lambda: vehicle.state.mode == mode, 10.0)
        # FENCE_STATUS as Rover sends it: outside, one breach of the boundary, when (ms since boot)
        assert wait_until(lambda: vehicle.state.fence_breach_count == 1 and vehicle.state.geofence_healthy is False,
                          10.0), vehicle.state  # fmt: skip
        s = vehicle.state
        assert s.fence_breached and s.fence_breach_type == "BOUNDARY" and s.fence_breach_time_ms > 0
        assert (s.geofence_present, s.geofence_enabled, s.geofence_healthy) == (True, True, False)
        assert wait_until(lambda: (vehicle.state.speed_m_s or 9.0) < 0.3, 30.0), vehicle.state
        assert east_m(vehicle) < FENCE_RADIUS_M + 10.0 and vehicle.state.armed


def test_terminate_disarms():
    with flying_out(5) as vehicle:
        assert breach_text(vehicle).endswith("disarming")
        assert wait_until(lambda: vehicle.state.armed is False, 10.0)


def test_a_fence_list_that_is_no_fence_is_refused_and_the_old_one_kept():
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=SPEEDUP, home=HOME):
        conn = Connection(f"udpout:127.0.0.1:{port}")
        try:
            vehicle = Vehicle.wait(conn, 1, timeout_s=15.0)
            good = fence_to_items(Fence(circles=(FenceCircle(*HOME, FENCE_RADIUS_M),)))
            vehicle.missions.upload(good, FENCE)
            vertex = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
            corners = [FRAME.to_wgs84(0, 0), FRAME.to_wgs84(0, 50), FRAME.to_wgs84(50, 50)]
            bad = [MissionItem(i, vertex, mavlink.MAV_FRAME_GLOBAL, param1=4.0, x=lat, y=lon,
                               mission_type=FENCE) for i, (lat, lon) in enumerate(corners)]  # fmt: skip
            with pytest.raises(MissionRejected) as caught:
                vehicle.missions.upload(bad, FENCE)
            assert caught.value.result == "MAV_MISSION_INVALID"
            assert wait_until(lambda: any(t.startswith("Fence rejected: item 0") for t in texts(vehicle)), 10.0)
            held = vehicle.missions.download(FENCE)
            assert [i.command for i in held] == [mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION]
            vehicle.close()
        finally:
            conn.close()


# --- the decision itself (pure) ---------------------------------------------------------------------------------
def _store_with_circle() -> MissionStore:
    store = MissionStore()
    store.replace(FENCE, fence_to_items(Fence(circles=(FenceCircle(*HOME, FENCE_RADIUS_M),))))
    return store


def test_far_outside_any_action_but_report_holds_and_disabled_does_nothing():
    store, far = _store_with_circle(), FRAME.to_wgs84(0.0, FENCE_RADIUS_M + 150.0)
    assert Geofence().respond(store, 0.0, far, HOME, armed=True, enabled=False, action=1, margin_m=2.0) is None
    assert Geofence().respond(store, 0.0, far, HOME, armed=False, enabled=True, action=1, margin_m=2.0) is None
    response = Geofence().respond(store, 0.0, far, HOME, armed=True, enabled=True, action=1, margin_m=2.0)
    assert response is not None and response.mode is Mode.HOLD and "150.0 m outside" in response.text
    report = Geofence().respond(store, 0.0, far, HOME, armed=True, enabled=True, action=0, margin_m=2.0)
    assert report is not None and report.mode is None and not report.disarm


def test_a_breach_clears_only_clearly_back_inside():
    store, fence = _store_with_circle(), Geofence()
    respond = lambda t, east: fence.respond(store, t, FRAME.to_wgs84(0.0, east), HOME, armed=True,  # noqa: E731
                                            enabled=True, action=0, margin_m=2.0)  # fmt: skip
    assert respond(0.0, FENCE_RADIUS_M - 1.0) is not None  # within the 2 m margin
    assert respond(CHECK_PERIOD_S, FENCE_RADIUS_M - 2.5) is None  # inside the margin by less than the hysteresis
    assert respond(2 * CHECK_PERIOD_S, FENCE_RADIUS_M - 1.0) is None  # the same breach, not a new one
    assert respond(3 * CHECK_PERIOD_S, FENCE_RADIUS_M - 10.0) is None  # clearly back inside: cleared
    assert respond(4 * CHECK_PERIOD_S, FENCE_RADIUS_M - 1.0) is not None  # a new breach
    assert fence.breach_count == 2


def test_arming_outside_an_enabled_fence_is_refused_as_rover_does():
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=SPEEDUP, home=HOME):
        conn = Connection(f"udpout:127.0.0.1:{port}")
        try:
            vehicle = Vehicle.wait(conn, 1, timeout_s=15.0)
            away = FRAME.to_wgs84(500.0, 0.0)  # a keep-in circle the boat is 450 m outside of
            vehicle.missions.upload(fence_to_items(Fence(circles=(FenceCircle(*away, 50.0),))), FENCE)
            vehicle.arm()  # FENCE_ENABLE 0 (Rover's default): the fence is not checked
            vehicle.disarm()
            vehicle.params.set("FENCE_ENABLE", 1)
            with pytest.raises(CommandDenied, match="vehicle outside fence"):
                vehicle.arm()
            vehicle.close()
        finally:
            conn.close()


def test_do_fence_enable_switches_the_fence_as_rover_does():
    """MAV_CMD_DO_FENCE_ENABLE: refused without a fence; 1 switches it on (FENCE_STATUS flows, the boat inside) with
    FENCE_ENABLE left as it is; 0 switches it off (FENCE_STATUS stops, SYS_STATUS shows it present, not enabled); a
    change of FENCE_ENABLE itself switches it again."""
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=SPEEDUP, home=HOME) as sim:
        conn = Connection(f"udpout:127.0.0.1:{port}")
        try:
            vehicle = Vehicle.wait(conn, 1, timeout_s=15.0)
            with pytest.raises(CommandDenied, match="no fence uploaded"):
                vehicle.fence_enable(True)
            assert wait_until(lambda: fence_view(vehicle.state, 3.0).state is FenceState.NONE, 15.0), vehicle.state
            vehicle.missions.upload(fence_to_items(Fence(circles=(FenceCircle(*HOME, FENCE_RADIUS_M),))), FENCE)
            assert wait_until(lambda: fence_view(vehicle.state, 3.0).state is FenceState.DISABLED, 15.0)
            assert vehicle.state.fence_age_s is None  # FENCE_ENABLE 0: no FENCE_STATUS at all

            vehicle.fence_enable(True)
            assert wait_until(lambda: vehicle.state.fence_age_s is not None, 15.0), vehicle.state
            view = fence_view(vehicle.state, 3.0)
            assert (view.state, view.source, view.breach_count) == (FenceState.INSIDE, "FENCE_STATUS", 0)
            assert vehicle.state.geofence_enabled is True
            assert vehicle.params.get("FENCE_ENABLE") == 0  # not persisted, as Rover

            vehicle.fence_enable(False)
            assert wait_until(lambda: fence_view(vehicle.state, 1.0).state is FenceState.DISABLED, 15.0), vehicle.state
            assert vehicle.state.geofence_enabled is False

            vehicle.params.set("FENCE_ENABLE", 1)  # the parameter switches it on again
            assert wait_until(lambda: fence_view(vehicle.state, 1.0).state is FenceState.INSIDE, 15.0), vehicle.state
            vehicle.close()
        finally:
            conn.close()
        assert sim.poll() is None


def test_a_disabled_fence_neither_acts_nor_counts_and_a_disarmed_breach_is_counted_only():
    store, far = _store_with_circle(), FRAME.to_wgs84(0.0, FENCE_RADIUS_M + 20.0)
    fence = Geofence()
    assert fence.respond(store, 0.0, far, HOME, armed=True, enabled=False, action=2, margin_m=2.0) is None
    assert fence.breach_count == 0 and not fence.status(store, enabled=False, action=2).breached
    # disarmed outside: counted and reported (FENCE_STATUS), no action, as Rover's fence_check
    assert fence.respond(store, 1.0, far, HOME, armed=False, enabled=True, action=2, margin_m=2.0) is None
    status = fence.status(store, enabled=True, action=2)
    assert (status.breached, status.breach_count, status.breach_time_s, status.enforcing) == (True, 1, 1.0, True)
    assert not fence.status(store, enabled=True, action=0).enforcing  # report only: SYS_STATUS "enabled" bit clear
