"""The simulator as a real process for the gcs system tests, and a mission generator."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection
from gcs.vehicle import Vehicle
from tests.harness import free_udp_port, start_sim
from usvcore.mission import MissionItem

HOME = (45.7745, 126.678)
SPEEDUP = 5.0


@contextlib.contextmanager
def sim_vehicle(speedup: float = SPEEDUP, **sim_kwargs) -> Iterator[tuple[Vehicle, object]]:
    """A simulator on a free UDP port and a Vehicle talking to it over real UDP (shore side: udpout)."""
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=speedup, home=HOME, **sim_kwargs) as sim:
        conn = Connection(f"udpout:127.0.0.1:{port}")
        try:
            vehicle = Vehicle.wait(conn, 1, timeout_s=10.0)
            yield vehicle, sim
            vehicle.close()
        finally:
            conn.close()


def square_mission(count: int) -> list[MissionItem]:
    """Home then ``count - 1`` waypoints around it (small offsets, all valid)."""
    items = [MissionItem(0, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL, x=HOME[0], y=HOME[1])]
    for seq in range(1, count):
        items.append(
            MissionItem(
                seq, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                x=HOME[0] + 1e-4 * (seq % 10), y=HOME[1] + 1e-4 * (seq // 10 % 10),
            )
        )  # fmt: skip
    return items
