"""MAVSDK 4.1 (its wheel embeds the C++ core; no mavsdk_server) as a ground station against the simulator over
UDP on 127.0.0.1: it connects, reads telemetry (position, armed, flight mode), uploads a mission with mission_raw,
downloads it back identical, arms and disarms; and each QGC .plan fixture, imported by MAVSDK's own importer,
round-trips the same way. asyncio, every await bounded.

"Identical" as ArduPilot does it (docs/design/ardupilot.md#missions): item 0 comes back as the vehicle's home
and *_INT frames as their plain twins (6 -> 3); every other field, and the integer coordinates, are unchanged.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from pathlib import Path

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.harness import free_udp_port, start_sim
from usvcore.mission import PLAIN_FRAME

HOME = (47.660459, -122.103167)
PLANS = sorted((Path(__file__).resolve().parents[1] / "fixtures" / "missions").glob("*.plan"))
STEP_S = 10.0  # bound for each MAVSDK call


def mission_items() -> list[MissionItem]:
    """A home slot, waypoints in both the INT and the plain relative-altitude frame, a speed change, an RTL."""
    lat0, lon0 = int(HOME[0] * 1e7), int(HOME[1] * 1e7)

    def item(seq, command, frame, x=0, y=0, z=0.0, p2=0.0):
        return MissionItem(
            seq=seq, frame=frame, command=command, current=int(seq == 0), autocontinue=1, param1=0.0, param2=p2,
            param3=0.0, param4=0.0, x=x, y=y, z=z, mission_type=mavlink.MAV_MISSION_TYPE_MISSION,
        )  # fmt: skip

    wp, rel, rel_int = mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, 6
    return [
        item(0, wp, mavlink.MAV_FRAME_GLOBAL, 0, 0, 0.0),
        item(1, wp, rel_int, lat0 + 4000, lon0 + 1234, 10.0),
        item(2, mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_FRAME_MISSION, p2=2.0),
        item(3, wp, rel, lat0 + 4000, lon0 + 9876, 12.5),
        item(4, wp, rel_int, lat0 - 1, lon0 - 7, 0.0),
        item(5, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_FRAME_MISSION),
    ]


def fields(item: MissionItem, frame: int | None = None) -> tuple:
    """What must survive the round trip (``current`` is the vehicle's to set), NaN params made comparable."""
    values = (item.seq, item.frame if frame is None else frame, item.command, item.autocontinue, item.param1,
              item.param2, item.param3, item.param4, item.x, item.y, item.z, item.mission_type)  # fmt: skip
    return tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in values)


def assert_round_trip(uploaded: list[MissionItem], downloaded: list[MissionItem]) -> None:
    """Item 0 is the vehicle's home; the others come back unchanged but for plain frames (ArduPilot)."""
    assert len(downloaded) == len(uploaded)
    home = downloaded[0]
    assert (home.frame, home.command) == (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT)
    assert (home.x, home.y) == (int(round(HOME[0] * 1e7)), int(round(HOME[1] * 1e7)))
    for sent, got in zip(uploaded[1:], downloaded[1:], strict=True):
        assert fields(got) == fields(sent, PLAIN_FRAME.get(sent.frame, sent.frame)), f"item {sent.seq}"


@contextlib.asynccontextmanager
async def connected(sim_port: int):
    """A MAVSDK ground station connected to the simulator; yields its autopilot System."""
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await asyncio.wait_for(sdk.add_any_connection(f"udpout://127.0.0.1:{sim_port}"), STEP_S)
        system = await sdk.first_autopilot(timeout_s=STEP_S)
        assert system is not None, "MAVSDK found no autopilot"
        yield system


async def first(generator, predicate=lambda _v: True, timeout_s: float = STEP_S):
    """The first value of an async telemetry stream satisfying ``predicate`` (bounded)."""

    async def scan():
        async for value in generator:
            if predicate(value):
                return value
        raise AssertionError("telemetry stream ended")

    try:
        return await asyncio.wait_for(scan(), timeout_s)
    finally:
        await generator.aclose()


async def fly(sim_port: int) -> None:
    async with connected(sim_port) as system:
        telemetry, action, mission = TelemetryAsync(system), ActionAsync(system), MissionRawAsync(system)

        position = await first(telemetry.subscribe_position(), lambda p: abs(p.latitude_deg) > 1.0)
        assert position.latitude_deg == pytest.approx(HOME[0], abs=1e-4)
        assert position.longitude_deg == pytest.approx(HOME[1], abs=1e-4)
        assert await first(telemetry.subscribe_armed()) is False
        assert await first(telemetry.subscribe_flight_mode()) == FlightMode.HOLD  # the simulator starts in HOLD

        items = mission_items()
        await asyncio.wait_for(mission.upload_mission(items), STEP_S)
        assert_round_trip(items, await asyncio.wait_for(mission.download_mission(), STEP_S))

        await asyncio.wait_for(action.arm(), STEP_S)
        assert await first(telemetry.subscribe_armed(), lambda armed: armed) is True
        await asyncio.wait_for(action.disarm(), STEP_S)
        assert await first(telemetry.subscribe_armed(), lambda armed: not armed) is False


@pytest.mark.timeout(60)
def test_mavsdk_connects_reads_telemetry_round_trips_a_mission_and_arms():
    sim_port = free_udp_port()
    with start_sim(links=[f"udpin:127.0.0.1:{sim_port}"], home=HOME, speedup=1.0) as sim:
        asyncio.run(fly(sim_port))
        assert sim.poll() is None, "the simulator exited"


async def round_trip_plans(sim_port: int) -> None:
    async with connected(sim_port) as system:
        mission = MissionRawAsync(system)
        for plan in PLANS:
            imported = await asyncio.wait_for(mission.import_qgroundcontrol_mission(str(plan)), STEP_S)
            items = list(imported.mission_items)
            assert len(items) > 2, plan.name
            await asyncio.wait_for(mission.upload_mission(items), STEP_S)
            assert_round_trip(items, await asyncio.wait_for(mission.download_mission(), STEP_S))


@pytest.mark.timeout(60)
def test_mavsdk_imports_each_qgc_plan_and_round_trips_it():
    """QGC .plan files (frames 0/2/3, LOITER_TIME, RTL, TAKEOFF, null params) through MAVSDK's own importer."""
    assert {p.name for p in PLANS} >= {"qgc-ardurover.plan", "qgc-simple-square.plan"}
    sim_port = free_udp_port()
    with start_sim(links=[f"udpin:127.0.0.1:{sim_port}"], home=HOME, speedup=1.0) as sim:
        asyncio.run(round_trip_plans(sim_port))
        assert sim.poll() is None, "the simulator exited"
