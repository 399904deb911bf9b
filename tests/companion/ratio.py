"""The cross-track comparison of the ratio test and its benchmark: the same mission, seed and sea flown by the
simulator's own AUTO follower, by the companion's MPC + observer, and by the MPC without the observer.

The mission is a lawnmower of 150 m legs across a steady 0.2 m/s current (the current flows east, the long legs run
north and south), with waves; cross-track errors come from the flight controller's GLOBAL_POSITION_INT as the shore
receives it (10 Hz), measured the same way for every controller (``autopilot.companion.metrics``).
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as M

from autopilot.companion.metrics import TrackErrors, track_errors
from autopilot.companion.mission_plan import plan_mission
from gcs import Connection, Vehicle
from gcs.commands import CommandSender
from sim.process import free_udp_port, start_sim, wait_until
from tests.companion.harness import rig
from usvcore.geo import LocalFrame
from usvcore.mission import MissionItem

HOME = (45.7745, 126.678)
#: east current (to 90 deg) across the north-south legs, waves from the north
RATIO_SEA = ("environment.current_speed_m_s=0.2", "environment.current_to_deg=90.0", "environment.wave_height_m=0.3",
             'vessel.model="3dof"')  # fmt: skip
LEGS_NE = ((0.0, 0.0), (150.0, 0.0), (150.0, 30.0), (0.0, 30.0), (0.0, 60.0), (150.0, 60.0))
SPEEDUP = 20.0
SEED = 11


def lawnmower() -> list[MissionItem]:
    frame = LocalFrame(*HOME)
    items = [MissionItem(0, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, x=HOME[0], y=HOME[1])]
    for seq, (north, east) in enumerate(LEGS_NE[1:], start=1):
        lat, lon = frame.to_wgs84(north, east)
        items.append(MissionItem(seq, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, x=lat, y=lon))
    return items


@dataclass(frozen=True)
class Flight:
    name: str
    errors: TrackErrors
    wall_s: float


def errors_of(positions: Sequence[tuple[int, float, float]]) -> TrackErrors:
    """Errors on the mission's legs (waypoint 1 on; the approach from wherever the boat drifted to before it was
    started is not part of the mission)."""
    plan = plan_mission(lawnmower(), 1)
    ne = [plan.frame.to_ne(lat, lon) for _t, lat, lon in positions]
    first = plan.path.waypoints[0]
    reached = next((k for k, (n, e) in enumerate(ne) if math.hypot(n - first.north_m, e - first.east_m) < 15.0), None)
    assert reached is not None, "the boat never reached the mission's first waypoint"
    return track_errors(plan.path, ne[reached:], settle_m=30.0, corner_m=10.0)


def _stream_positions(conn: Connection) -> None:
    CommandSender(conn, 1, 1).send(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000)


def fly_auto(speedup: float = SPEEDUP, seed: int = SEED) -> Flight:
    """The simulator's own L1 follower (AUTO) on the mission."""
    shore, other = free_udp_port(), free_udp_port()
    extra = [a for item in RATIO_SEA for a in ("--set", item)]
    positions: list[tuple[int, float, float]] = []
    with start_sim([f"udpin:127.0.0.1:{shore}", f"udpin:127.0.0.1:{other}"], speedup=speedup, seed=seed, home=HOME,
                   extra_args=extra) as _sim, Connection(f"udpout:127.0.0.1:{shore}") as conn:  # fmt: skip
        vehicle = Vehicle.wait(conn, timeout_s=20)
        conn.subscribe(lambda m: positions.append((m.time_boot_ms, m.lat / 1e7, m.lon / 1e7))
                       if m.get_srcComponent() == 1 else None, {"GLOBAL_POSITION_INT"})  # fmt: skip
        _stream_positions(conn)
        vehicle.missions.upload(lawnmower())
        vehicle.set_mode("AUTO")
        start = time.monotonic()
        vehicle.arm()
        last = len(LEGS_NE) - 1
        done = wait_until(lambda: vehicle.state.mission_seq == last and (vehicle.state.wp_dist_m or 99) < 3.0, 400.0,
                          interval_s=0.2)  # fmt: skip
        wall = time.monotonic() - start
        vehicle.close()
    assert done, "AUTO did not finish the mission"
    return Flight("AUTO (simulator's L1)", errors_of(positions), wall)


def fly_companion(name: str, backend: str, config: Path | None, overrides: Sequence[str] = (),
                  speedup: float = SPEEDUP, seed: int = SEED) -> Flight:  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="usv-ratio-") as tmp, \
            rig(Path(tmp), mission=None, backend=backend, speedup=speedup, sea=RATIO_SEA, home=HOME, seed=seed,
                config=config, overrides=overrides) as r:  # fmt: skip
        _stream_positions(r.conn)
        r.vehicle.missions.upload(lawnmower())
        start = time.monotonic()
        r.engage()
        r.fly_to_end(timeout_s=400.0)
        wall = time.monotonic() - start
        positions = [p for p in r.positions]
    return Flight(name, errors_of(positions), wall)
