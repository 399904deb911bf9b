"""A whole .plan (mission, geofence, rally points) up and back through the simulator process over real UDP: at 20 %
loss on the simulator's own lossy link, and undone when one of its lists is refused."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection
from gcs.errors import MissionRejected
from gcs.mission_compare import compare_missions
from gcs.mission_files import load_mission
from gcs.mission_protocol import FENCE, RALLY
from gcs.mission_transfer import MissionClient
from gcs.plan_transfer import download_plan, upload_plan
from tests.harness import free_udp_port, start_sim
from usvcore.fence import Fence, FenceCircle, RallyPoint
from usvcore.fence_items import fence_from_items
from usvcore.mission import MissionItem

HOME = (45.7745, 126.678)
PLAN = Path(__file__).resolve().parent / "fixtures" / "fence-rally.plan"


@contextlib.contextmanager
def client_for(link_options: str = "") -> Iterator[MissionClient]:
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}{link_options}"], speedup=2.0, home=HOME):
        conn = Connection(f"udpout:127.0.0.1:{port}")
        try:
            conn.wait_vehicle(1, timeout_s=15.0)
            yield MissionClient(conn, 1)
        finally:
            conn.close()


def assert_same_fence(a: Fence, b: Fence) -> None:
    assert len(a.polygons) == len(b.polygons) and len(a.circles) == len(b.circles)
    for pa, pb in zip(a.polygons, b.polygons, strict=True):
        assert pa.inclusion == pb.inclusion
        assert all(abs(x - y) < 1.5e-7 for va, vb in zip(pa.vertices, pb.vertices, strict=True)
                   for x, y in zip(va, vb, strict=True))  # fmt: skip
    for ca, cb in zip(a.circles, b.circles, strict=True):
        assert ca.inclusion == cb.inclusion and ca.radius_m == pytest.approx(cb.radius_m)
        assert abs(ca.lat_deg - cb.lat_deg) < 1.5e-7 and abs(ca.lon_deg - cb.lon_deg) < 1.5e-7


def test_plan_with_fence_and_rally_round_trips_through_20_percent_loss():
    plan = load_mission(PLAN)
    # the simulator's link drops a fifth of the packets each way (independent losses: bursts of one)
    with client_for(",radio=sik:loss=0.2,burst=1,seed=5,air_kbps=250,serial_baud=115200") as client:
        report = upload_plan(client, plan)
        assert report.fence is not None and report.rally is not None
        assert (report.mission.items, report.fence.items, report.rally.items) == (3, 5, 2)
        assert report.mission.resends + report.fence.resends + report.rally.resends > 0  # the loss was felt
        back = download_plan(client)
    assert compare_missions(plan.items, back.items) == []
    assert_same_fence(back.fence, plan.fence)
    assert [(round(r.lat_deg, 7), round(r.lon_deg, 7), r.alt_m) for r in back.rally] == [
        (r.lat_deg, r.lon_deg, r.alt_m) for r in plan.rally
    ]


def test_a_refused_mission_puts_the_previous_fence_and_rally_back():
    plan = load_mission(PLAN)
    with client_for() as client:
        upload_plan(client, plan)
        new = replace(
            plan,
            fence=Fence(circles=(FenceCircle(*HOME, 500.0),)),
            rally=(RallyPoint(HOME[0] + 0.001, HOME[1]),),
            items=(*plan.items, *(MissionItem(seq, mavlink.MAV_CMD_NAV_WAYPOINT, x=HOME[0], y=HOME[1])
                                  for seq in range(len(plan.items), 2001))),
        )  # fmt: skip  # the simulator holds 2,000 items: the mission is refused after fence and rally went up
        with pytest.raises(MissionRejected) as caught:
            upload_plan(client, new)
        assert str(caught.value).startswith("mission upload failed: vehicle refused MISSION_COUNT 2001")
        assert "its previous fence and rally points were put back" in str(caught.value)
        assert_same_fence(fence_from_items(client.download(FENCE)), plan.fence)
        assert len(client.download(RALLY)) == 2
