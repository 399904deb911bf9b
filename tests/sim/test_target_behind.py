"""Issue 14: the navigator reaches a target from every start heading relative to it, dead astern included.

In-process sweep (navigator + world in simulated time, far faster than real time): AUTO, GUIDED and RTL, both
boat models, calm water and a current pushing the boat away from the target, ideal sensors (the default), the
boat at rest heading every 15 degrees relative to the bearing to a target 50 m away. The first turn must go the
shorter way (to starboard when the target is exactly astern, every time) with the turn-rate demand at its
limit. Then one real-process regression of the reported case: a boat booting heading north, a mission whose
first waypoint is 50 m due south uploaded through ``gcs``, AUTO, arm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection
from gcs.vehicle import Vehicle
from sim.nav_params import NavParams
from sim.navigator import Navigator, NavOutput
from sim.steering import ASTERN_TIE_RAD, decide_side, l1_lateral_acceleration
from sim.vessel import VesselState
from tests.harness import free_udp_port, start_sim, wait_until
from tests.sim.test_navigator import WP, make_world, mission
from usvcore.geo import LocalFrame
from usvcore.mission import MissionItem
from usvcore.segment import Segment

HOME = (45.0, 10.0)
START_NORTH_M = 50.0  # the boat starts here, the target is home (the origin): due south, 50 m away
RELATIVE_HEADINGS_DEG = tuple(range(-180, 180, 15))  # heading minus bearing to the target; -180 = dead astern
CURRENT = {"current_speed_m_s": 0.5, "current_to_deg": 0.0}  # flowing north: away from the target
ARRIVAL = {"auto": "Mission complete", "guided": "Reached destination", "rtl": "Reached home"}
MAX_TIME_S = 150.0  # simulated; the slowest case (astern, against the current) arrives in about 55 s
NAV_DT_S = 0.1
PARAMS = NavParams()
RATE_LIMIT_RAD_S = math.radians(PARAMS.str_rat_max_deg_s)
TURNING_SPEED_M_S = 0.5  # above this ground speed the L1 demand of a full turn exceeds ATC_STR_RAT_MAX
HARD_OVER = 0.85  # share of the rudder limit that counts as hard over (the rate loop eases off at the rate limit)


def wrap(angle_rad: float) -> float:
    return math.atan2(math.sin(angle_rad), math.cos(angle_rad))


@dataclass(frozen=True)
class Run:
    """One approach: when it arrived and how the first turn (until the bow is within 10 deg of the target) went."""

    arrived_at_s: float | None
    arrival_distance_m: float
    first_turn_deg: float  # signed heading change, + = to starboard
    #: (navigator output, measured yaw rate) while the target is still more than 90 deg off the bow and the boat
    #: makes TURNING_SPEED_M_S or more: where ArduPilot's L1 demands the full turn
    full_turn: tuple[tuple[NavOutput, float], ...]


def approach(model: str, mode: str, relative_heading_deg: float, current: bool) -> Run:
    world = make_world(HOME, model=model, **(CURRENT if current else {}))
    heading = wrap(math.pi + math.radians(relative_heading_deg))  # the target is due south (bearing 180 deg)
    world.set_state(VesselState(north_m=START_NORTH_M, heading_rad=heading))
    nav = Navigator(world.frame)
    nav.update(world.measure())  # HOLD, as the flight controller runs the navigator before any mode change
    if mode == "auto":
        nav.start_mission(mission(world, (WP, 0.0, 0.0, 0, 0)), 1)
    elif mode == "guided":
        nav.goto(*HOME)
    else:
        nav.rtl()
    turn, turning, arrived_at = 0.0, True, None
    full_turn: list[tuple[NavOutput, float]] = []
    while world.time_s < MAX_TIME_S:
        meas = world.measure()
        out = nav.update(meas)
        if ARRIVAL[mode] in out.messages:
            arrived_at = world.time_s
            break
        bow_to_target = wrap(math.atan2(-meas.east_m, -meas.north_m) - meas.heading_rad)
        turning = turning and abs(bow_to_target) > math.radians(10.0)
        if turning and abs(bow_to_target) > math.pi / 2 and meas.ground_speed_m_s >= TURNING_SPEED_M_S:
            full_turn.append((out, meas.yaw_rate_rad_s))
        before = world.state.heading_rad
        world.step(out.command, NAV_DT_S)
        if turning:
            turn += wrap(world.state.heading_rad - before)
    distance = math.hypot(world.state.north_m, world.state.east_m)
    return Run(arrived_at, distance, math.degrees(turn), tuple(full_turn))


def shorter_side(relative_heading_deg: float) -> int:
    """+1 starboard, -1 port: the target is at bearing -relative off the bow; exactly astern is starboard."""
    rel = wrap(math.radians(relative_heading_deg))
    if abs(abs(rel) - math.pi) < 1e-9:
        return 1
    return -1 if rel > 0.0 else 1


@pytest.mark.parametrize("current", [False, True], ids=["calm", "current"])
@pytest.mark.parametrize("model", ["nomoto", "3dof"])
@pytest.mark.parametrize("mode", ["auto", "guided", "rtl"])
def test_reaches_a_target_from_every_heading_the_shorter_way_at_full_rate(mode: str, model: str, current: bool) -> None:
    problems: list[str] = []
    for rel in RELATIVE_HEADINGS_DEG:
        run = approach(model, mode, rel, current)
        case = f"{mode} {model} {'current' if current else 'calm'} heading {rel:+d} deg off the target"
        if run.arrived_at_s is None:
            problems.append(f"{case}: not arrived after {MAX_TIME_S:.0f} s, {run.arrival_distance_m:.0f} m away")
            continue
        if run.arrival_distance_m > PARAMS.wp_radius_m + 0.5:
            problems.append(f"{case}: arrived {run.arrival_distance_m:.1f} m from the target")
        if rel == 0:
            if abs(run.first_turn_deg) > 2.0:
                problems.append(f"{case}: turned {run.first_turn_deg:.1f} deg with the target dead ahead")
            continue
        side = shorter_side(rel)
        # the shorter way: the heading change to face the target is |rel| (less the 10 deg "facing" band), never
        # the 360 - |rel| of the long way round
        if not (side * run.first_turn_deg > 0.0 and abs(run.first_turn_deg) < abs(rel) + 10.0):
            problems.append(f"{case}: first turn {run.first_turn_deg:+.0f} deg, expected {side * abs(rel):+d}")
        if abs(rel) >= 120:  # target well behind: the turn runs at the limits for a while
            if len(run.full_turn) < 5:
                problems.append(f"{case}: only {len(run.full_turn)} steps of full turn at speed")
            for out, yaw_rate in run.full_turn:
                demand, rudder = side * out.desired_turn_rate_rad_s, side * out.command.rudder_rad
                # the demand is the full turn, and one limit binds: rudder hard over or ATC_STR_RAT_MAX reached
                if demand < RATE_LIMIT_RAD_S or not (
                    rudder >= HARD_OVER * PARAMS.rudder_limit_rad or side * yaw_rate >= 0.9 * RATE_LIMIT_RAD_S
                ):
                    problems.append(f"{case}: towards the shorter side: demand {math.degrees(demand):.1f} deg/s, "
                                    f"rudder {math.degrees(rudder):.1f} deg, turning "
                                    f"{math.degrees(side * yaw_rate):.1f} deg/s: not a full turn")  # fmt: skip
                    break
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("model", ["nomoto", "3dof"])
def test_dead_astern_turns_to_starboard_every_time_also_when_already_moving_away(model: str) -> None:
    """The reported cases: at rest heading away from the target, and driving away at cruise speed (where a 3-DOF
    hull's sway swings the course the other way for a moment when the rudder goes over, and a navigator that
    follows every sign change of eta never completes a turn)."""
    for surge_m_s in (0.0, PARAMS.cruise_speed_m_s):
        for _ in range(2):  # a fresh navigator and world each time: the same side each time
            world = make_world(HOME, model=model)
            world.set_state(VesselState(north_m=START_NORTH_M, heading_rad=0.0, u_m_s=surge_m_s))
            nav = Navigator(world.frame)
            nav.update(world.measure())
            nav.start_mission(mission(world, (WP, 0.0, 0.0, 0, 0)), 1)
            outputs = []
            while world.time_s < 8.0:
                out = nav.update(world.measure())
                outputs.append(out)
                world.step(out.command, NAV_DT_S)
            assert all(o.command.rudder_rad > 0.0 for o in outputs), f"surge {surge_m_s}: not a steady starboard turn"
            assert world.state.heading_rad > math.radians(90.0)  # well into the turn, to starboard


def test_l1_commands_a_full_turn_for_a_target_behind_even_at_rest() -> None:
    leg = Segment.between(0.0, 0.0, -50.0, 0.0)  # due south; the boat at the start, heading north
    at_rest = l1_lateral_acceleration((0.0, 0.0), (0.0, 0.0), 0.0, leg, period_s=10.0, damping=0.75)
    assert at_rest.eta_rad == pytest.approx(math.pi)
    assert at_rest.lateral_accel_m_s2 > 0.0  # starboard, with the velocity taken along the heading
    moving = l1_lateral_acceleration((0.0, 0.0), (1.5, 0.0), 0.0, leg, period_s=10.0, damping=0.75)
    l1 = 0.75 * 10.0 * 1.5 / math.pi
    assert moving.lateral_accel_m_s2 == pytest.approx(4 * 0.75**2 * 1.5**2 / l1)  # sin(90 deg): the full turn
    # heading west-north-west: the target is to port, turn to port at the same full demand
    port = l1_lateral_acceleration((0.0, 0.0), (1.5, -0.2), -0.13, leg, period_s=10.0, damping=0.75)
    assert port.lateral_accel_m_s2 == pytest.approx(-moving.lateral_accel_m_s2, rel=0.05)


@pytest.mark.parametrize(
    ("eta", "last", "nav_off_bow", "target_off_bow", "expected"),
    [
        (math.pi, 0.0, math.pi, math.pi, math.pi),  # exactly astern of course and bow: starboard
        (-math.pi, 0.0, -math.pi, -math.pi, math.pi),  # the same tie written the other way round
        (math.pi - ASTERN_TIE_RAD / 2, 0.0, math.pi, math.pi, math.pi),  # a rounding error away is still a tie
        (-math.pi + ASTERN_TIE_RAD / 2, 0.0, -2.9, -2.9, -math.pi),  # course tie, bow says port (current)
        (-3.0, 3.0, 3.0, 3.0, 3.0),  # flipped sign behind the boat: keep the turn under way
        (-3.0, 3.0, -1.5, -1.5, -3.0),  # ... unless the target is no longer behind (90 deg off the bow)
        (-2.5, 3.0, 3.0, 3.0, -2.5),  # ... or eta is no longer near 180 deg
        (-3.0, 0.0, 3.0, 3.0, -3.0),  # no decision yet: eta as it is
        (2.0, -3.0, 2.0, 2.0, 2.0),  # ordinary case
    ],
)
def test_decide_side(eta: float, last: float, nav_off_bow: float, target_off_bow: float, expected: float) -> None:
    assert decide_side(eta, last, nav_off_bow, target_off_bow) == pytest.approx(expected)


def test_mission_south_of_a_boat_heading_north_is_reached_through_gcs_and_the_simulator_process() -> None:
    """The issue's report, end to end: the simulator process boots heading north at home; a mission whose first
    waypoint lies 50 m due south is uploaded over UDP with ``gcs``, then AUTO and arm: the boat gets there."""
    home = (45.7745, 126.678)
    waypoint = LocalFrame(*home).to_wgs84(-50.0, 0.0)
    items = [
        MissionItem(0, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL, x=home[0], y=home[1]),
        MissionItem(1, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, x=waypoint[0],
                    y=waypoint[1]),
    ]  # fmt: skip
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0, home=home) as sim:
        conn = Connection(f"udpout:127.0.0.1:{port}")
        try:
            boat = Vehicle.wait(conn, 1, timeout_s=15.0)
            assert wait_until(lambda: boat.state.heading_deg is not None, 15.0)
            heading_deg = boat.state.heading_deg or 0.0
            assert min(heading_deg, 360.0 - heading_deg) < 1.0  # boots heading north
            boat.missions.upload(items)
            boat.set_mode("AUTO")
            boat.arm()
            frame = LocalFrame(*home)

            def south_of_home_m() -> float:
                s = boat.state
                if s.lat_deg is None or s.lon_deg is None:
                    return math.nan
                return -frame.to_ne(s.lat_deg, s.lon_deg)[0]

            # ~45 s simulated at 5x: allow a loaded machine ten times that
            done = wait_until(lambda: any(m.text == "Mission complete" for m in boat.state.messages), 90.0, 0.2)
            assert done, f"not complete: {south_of_home_m():.0f} m south of home; sim: {sim.stderr[-500:]}"
            assert south_of_home_m() > 45.0
            boat.close()
        finally:
            conn.close()
