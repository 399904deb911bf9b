"""A LOITER_TIME item held by the companion's station keeping, then the mission continued: real simulator and
companion processes on 127.0.0.1, the 3-DOF boat in a 0.2 m/s current with RTK-grade sensors."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as M

from autopilot.companion.log import read_log
from sim.process import wait_until
from tests.companion.harness import rig
from usvcore.geo import LocalFrame
from usvcore.mission import MissionItem

HOME = (45.7745, 126.678)
SEA = ("environment.current_speed_m_s=0.2", "environment.current_to_deg=90.0", 'vessel.model="3dof"',
       'sensors.preset="rtk"')  # fmt: skip
HOLD_S = 60.0
POINT_NE = (60.0, 0.0)


def _mission() -> list[MissionItem]:
    frame = LocalFrame(*HOME)

    def at(seq: int, command: int, north: float, east: float, param1: float = 0.0) -> MissionItem:
        lat, lon = frame.to_wgs84(north, east)
        return MissionItem(seq, command, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, x=lat, y=lon, param1=param1)

    return [MissionItem(0, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, x=HOME[0], y=HOME[1]),
            at(1, M.MAV_CMD_NAV_WAYPOINT, 20.0, 0.0),
            at(2, M.MAV_CMD_NAV_LOITER_TIME, *POINT_NE, param1=HOLD_S),
            at(3, M.MAV_CMD_NAV_WAYPOINT, 100.0, 0.0)]  # fmt: skip


def test_loiter_time_is_held_against_the_current_then_the_mission_goes_on(tmp_path):
    # 5x, not the other tests' 10x: the hold's radius is a control-quality figure, and beside the other workers a
    # faster loop is starved (the figures would measure the machine, not the station keeping)
    with rig(tmp_path, mission=None, backend="steering", speedup=5.0, sea=SEA, home=HOME,
             overrides=['sensors="rtk"']) as r:  # fmt: skip
        r.vehicle.missions.upload(_mission())
        r.engage()
        assert r.wait_text("holding station at item 2 for 60 s (into the current)", 60.0), r.companion_texts()
        start = len(r.positions)
        assert wait_until(lambda: r.vehicle.state.mission_seq == 2, 5.0), "the loiter item stays current"
        assert r.wait_text("station hold at item 2 done: continuing the mission", 60.0), r.companion_texts()
        held = list(r.positions)[start:]
        r.fly_to_end(timeout_s=60.0)
        assert r.vehicle.state.mission_seq == 3
        columns, _meta = read_log(sorted(r.log_dir.glob("engagement-*.csv"))[0])
        seqs = [int(x) for x in columns["target_seq"]]
        assert seqs.count(2) > 100 and seqs[-1] == 3, "the hold's steps are in the engagement log, under item 2"
    frame = LocalFrame(*HOME)
    t0 = held[0][0]
    # scored from 20 s into the hold (the approach from HOLD_APPROACH_M and the line's turn into the current)
    distances = [math.dist(frame.to_ne(lat, lon), POINT_NE) for t, lat, lon in held if t - t0 >= 20_000]
    assert (held[-1][0] - t0) / 1000.0 >= HOLD_S - 5.0, "the hold lasted its param1 seconds (FC time)"
    assert len(distances) > 50
    rms = math.sqrt(sum(d * d for d in distances) / len(distances))
    # in-process the same sea gives 1.4 m RMS / 3.4 m max (bench_station), the simulator's Loiter 2.8 / 5.0; over
    # MAVLink on two loaded cores 1.5-2.7 m RMS was seen
    assert rms < 3.0 and max(distances) < 6.0, (rms, max(distances))


def test_the_operators_hold_here_then_continue_with_the_yaw_rate_backend(tmp_path):
    frame = LocalFrame(*HOME)
    lat, lon = frame.to_wgs84(150.0, 0.0)
    mission = [MissionItem(0, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, x=HOME[0], y=HOME[1]),
               MissionItem(1, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, x=lat, y=lon)]  # fmt: skip
    with rig(tmp_path, mission=None, backend="yaw-rate", speedup=10.0, sea=SEA, home=HOME,
             overrides=['sensors="rtk"']) as r:  # fmt: skip
        r.vehicle.missions.upload(mission)
        r.engage()
        assert wait_until(lambda: len(r.positions) > 0 and frame.to_ne(*r.positions[-1][1:])[0] > 30.0, 60.0)
        # NAV_LOITER_UNLIM to the companion: param4 NaN (into the current), param5/6 0, 0 (here)
        r.command(M.MAV_CMD_NAV_LOITER_UNLIM, 0, 0, 0, math.nan, 0, 0, 0)
        assert r.wait_text("holding station here until continued or the mission is changed (into the current)",
                           10.0), r.companion_texts()  # fmt: skip
        assert wait_until(lambda: (v := r.vehicle.state.named("hold_m")) is not None and v.value >= 0.0, 10.0)
        held_from = r.positions[-1][0]
        assert wait_until(lambda: r.positions[-1][0] - held_from > 40_000, 60.0), "40 s of FC time held"
        north = frame.to_ne(*r.positions[-1][1:])[0]
        assert north < 60.0, f"the boat held instead of flying on to the waypoint at 150 m: {north:.1f} m"
        r.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 1)
        assert r.wait_text("station hold ended by the operator: continuing the mission", 10.0), r.companion_texts()
        assert wait_until(lambda: r.vehicle.state.named("hold_m").value == -1.0, 10.0), "not holding any more"
        r.fly_to_end(timeout_s=90.0)


def test_a_loiter_at_a_corner_is_held_even_when_the_wheel_over_comes_first(tmp_path):
    # a 20 m turning radius puts the wheel-over 20 m before the corner, outside HOLD_APPROACH_M: the tracker passes
    # the loiter's waypoint there, and the hold must begin all the same (not be flown past)
    frame = LocalFrame(*HOME)

    def at(seq: int, command: int, north: float, east: float, param1: float = 0.0) -> MissionItem:
        lat, lon = frame.to_wgs84(north, east)
        return MissionItem(seq, command, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, x=lat, y=lon, param1=param1)

    mission = [MissionItem(0, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, x=HOME[0], y=HOME[1]),
               at(1, M.MAV_CMD_NAV_WAYPOINT, 20.0, 0.0), at(2, M.MAV_CMD_NAV_LOITER_TIME, 70.0, 0.0, param1=20.0),
               at(3, M.MAV_CMD_NAV_WAYPOINT, 70.0, 60.0)]  # fmt: skip
    with rig(tmp_path, mission=None, backend="steering", speedup=10.0, sea=SEA, home=HOME,
             overrides=['sensors="rtk"', "guidance.turn_radius_m=20.0"]) as r:  # fmt: skip
        r.vehicle.missions.upload(mission)
        r.engage()
        assert r.wait_text("holding station at item 2 for 20 s", 60.0), r.companion_texts()
        assert wait_until(lambda: r.vehicle.state.mission_seq == 2, 5.0), "the loiter item stays current"
        assert r.wait_text("station hold at item 2 done: continuing the mission", 60.0), r.companion_texts()
        r.fly_to_end(timeout_s=60.0)
