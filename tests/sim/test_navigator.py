"""The simulator's AUTO navigator flying real missions in simulated time (pure: no MAVLink, no wall clock)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mission_files import load_mission
from sim.config import CALM_SEA, SimConfig, with_overrides
from sim.nav_params import NavParams
from sim.navigator import Activity, Navigator, NavOutput
from sim.steering import TurnRateController, l1_lateral_acceleration
from sim.vessel import VesselState
from sim.world import World
from usvcore.mission import MissionItem
from usvcore.segment import Segment

MISSIONS = Path(__file__).resolve().parents[1] / "fixtures" / "missions"
NAV_DT_S = 0.1


def make_world(home: tuple[float, float], model: str = "3dof", **environment) -> World:
    """A world with ideal sensors in a calm sea plus ``environment`` (these tests measure the navigator's own geometry;
    noisy sensors and the default light sea are tested apart)."""
    cfg = with_overrides(
        SimConfig(), vessel={"model": model, "max_speed_m_s": 6.0, "max_thrust_n": 150.0},
        environment={**CALM_SEA, **environment}, sensors={"preset": "ideal"},
        home_lat_deg=home[0], home_lon_deg=home[1], physics_dt_s=0.05,
    )  # fmt: skip
    return World(cfg)


def fly(
    world: World, nav: Navigator, max_time_s: float, params: NavParams | None = None, nav_dt_s: float = NAV_DT_S
) -> list[NavOutput]:
    """Run navigator + world until the navigator reports finished or ``max_time_s`` passes; all outputs."""
    outputs = []
    while world.time_s < max_time_s:
        out = nav.update(world.measure(), params)
        outputs.append(out)
        if out.finished:
            break
        world.step(out.command, nav_dt_s)
    return outputs


def messages(outputs: list[NavOutput]) -> list[str]:
    return [m for o in outputs for m in o.messages]


def reached(outputs: list[NavOutput]) -> list[int]:
    return [s for o in outputs for s in o.reached]


def home_item(lat: float, lon: float) -> MissionItem:
    return MissionItem(seq=0, command=mavlink.MAV_CMD_NAV_WAYPOINT, frame=mavlink.MAV_FRAME_GLOBAL, x=lat, y=lon)


def mission(world: World, *items: tuple) -> list[MissionItem]:
    """Home plus items given as (command, north_m, east_m, param1, param2) relative to the world's home."""
    out = [home_item(world.frame.lat0_deg, world.frame.lon0_deg)]
    for seq, (cmd, n, e, p1, p2) in enumerate(items, start=1):
        if n is None:
            lat = lon = 0.0
            frame = mavlink.MAV_FRAME_MISSION
        else:
            lat, lon = world.frame.to_wgs84(n, e)
            frame = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
        out.append(MissionItem(seq=seq, command=cmd, frame=frame, param1=p1, param2=p2, x=lat, y=lon))
    return out


WP = mavlink.MAV_CMD_NAV_WAYPOINT


@pytest.mark.parametrize(
    ("name", "max_time_s", "nav_dt_s"),
    [
        ("missionplanner-square.waypoints", 900.0, NAV_DT_S),
        ("ardurover-drive-mission.txt", 600.0, NAV_DT_S),
        ("qgc-simple-square.plan", 900.0, NAV_DT_S),
        ("qgc-ardurover.plan", 6000.0, 0.2),  # ~20 km, mostly at 5 m/s: navigate at 5 Hz to keep the test short
    ],
)
def test_flies_each_shared_mission_to_completion(name, max_time_s, nav_dt_s):
    plan = load_mission(MISSIONS / name)
    items = list(plan.items)
    world = make_world((items[0].x, items[0].y), model="nomoto")
    nav = Navigator(world.frame)
    nav.start_mission(items, 1)
    outputs = fly(world, nav, max_time_s, nav_dt_s=nav_dt_s)
    assert outputs[-1].finished, f"{name}: not finished after {world.time_s:.0f} s; last: {messages(outputs)[-3:]}"
    nav_items = [it.seq for it in items[1:] if it.command in (WP, mavlink.MAV_CMD_NAV_LOITER_TIME)]
    if name == "qgc-simple-square.plan":
        takeoff = [it.seq for it in items if it.command == mavlink.MAV_CMD_NAV_TAKEOFF]
        assert any(f"Skipping NAV_TAKEOFF at item {takeoff[0]}" in m for m in messages(outputs))
    if name == "qgc-ardurover.plan":  # its own DO_CHANGE_SPEED to 5 m/s and a 20 s LOITER_TIME
        assert "Speed set to 5.0 m/s by item 3" in messages(outputs)
        assert max(o.target_speed_m_s for o in outputs) == pytest.approx(5.0)
        assert "Holding at item 4 for 20 s" in messages(outputs)
    assert reached(outputs)[: len(nav_items)] == nav_items
    last = messages(outputs)[-1]
    if any(it.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH for it in items):
        assert last == "Reached home"
        assert math.hypot(world.state.north_m, world.state.east_m) < 5.0
    else:
        assert last == "Mission complete"
        final = world.frame.to_ne(items[nav_items[-1]].x, items[nav_items[-1]].y)
        assert math.dist(final, (world.state.north_m, world.state.east_m)) < 10.0


def corner_then_leg(current_speed_m_s: float = 0.0, model: str = "3dof") -> tuple[list[float], list[float]]:
    """Fly 40 m north, turn, then 300 m east with a current flowing north; cross-track errors of the east leg
    (all of it, and the second half only)."""
    world = make_world((45.0, 10.0), model=model, current_speed_m_s=current_speed_m_s, current_to_deg=0.0)
    nav = Navigator(world.frame)
    nav.start_mission(mission(world, (WP, 40.0, 0.0, 0, 0), (WP, 40.0, 300.0, 0, 0)), 1)
    outputs = fly(world, nav, 600.0)
    assert outputs[-1].finished
    leg = [o for o in outputs if o.current_seq == 2 and not o.finished]
    second_half = [o.xtrack_error_m for o in leg if o.wp_dist_m < 150.0]
    assert len(second_half) > 100
    return [o.xtrack_error_m for o in leg], second_half


def rms(values: list[float]) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values))


@pytest.mark.parametrize("model", ["nomoto", "3dof"])
def test_straight_leg_in_calm_water_stays_on_the_line(model):
    whole, second_half = corner_then_leg(model=model)
    assert max(abs(e) for e in second_half) < 0.05
    assert max(abs(e) for e in whole) < 6.0  # the 90 degree corner's overshoot


def test_cross_current_pushes_the_boat_off_the_line_by_a_measured_amount():
    # A 0.3 m/s current pushing north while the boat turns from north to east at 1.55 m/s carries it past the new
    # leg: the overshoot grows from about 4.7 m to about 6.6 m (3-DOF model). L1 on the ground velocity then crabs
    # into the current and has no steady offset; the transient is what the companion's MPC has to beat.
    calm, _ = corner_then_leg(0.0)
    current, steady = corner_then_leg(0.3)
    assert min(current) < min(calm) - 1.0
    assert rms(current) > 1.2 * rms(calm)
    assert max(abs(e) for e in steady) < 0.1


def test_unsupported_and_local_frame_items_are_skipped_or_used():
    world = make_world((45.0, 10.0))
    items = mission(world, (WP, 30.0, 0.0, 0, 0))
    items.append(MissionItem(seq=2, command=mavlink.MAV_CMD_NAV_LAND, frame=mavlink.MAV_FRAME_GLOBAL, x=45.0, y=10.0))
    items.append(MissionItem(seq=3, command=mavlink.MAV_CMD_DO_FENCE_ENABLE, frame=mavlink.MAV_FRAME_MISSION))
    items.append(MissionItem(seq=4, command=WP, frame=mavlink.MAV_FRAME_LOCAL_NED, x=30.0, y=30.0))
    items.append(MissionItem(seq=5, command=mavlink.MAV_CMD_DO_FENCE_ENABLE, frame=mavlink.MAV_FRAME_MISSION))
    items.append(MissionItem(seq=6, command=WP, frame=mavlink.MAV_FRAME_MISSION))
    nav = Navigator(world.frame)
    nav.start_mission(items, 1)
    outputs = fly(world, nav, 300.0)
    said = messages(outputs)
    assert said.count("Skipping NAV_LAND at item 2: a boat cannot fly it") == 1
    assert said.count("Skipping DO_FENCE_ENABLE at item 3: not a Rover command") == 1
    assert said.count("Skipping DO_FENCE_ENABLE at item 5: not a Rover command") == 1  # a DO after a waypoint
    assert any(m.startswith("Skipping NAV_WAYPOINT at item 6: frame") for m in said)
    assert reached(outputs) == [1, 4]
    assert math.dist((world.state.north_m, world.state.east_m), (30.0, 30.0)) < 6.0
    assert said[-1] == "Mission complete"


def test_loiter_time_holds_then_goes_on():
    world = make_world((45.0, 10.0))
    nav = Navigator(world.frame)
    nav.start_mission(mission(world, (mavlink.MAV_CMD_NAV_LOITER_TIME, 30.0, 0.0, 25.0, 0), (WP, 30.0, 40.0, 0, 0)), 1)
    outputs = fly(world, nav, 300.0)
    t_arrive = next(i for i, o in enumerate(outputs) if 1 in o.reached) * NAV_DT_S
    t_leave = next(i for i, o in enumerate(outputs) if o.current_seq == 2) * NAV_DT_S
    assert t_leave - t_arrive == pytest.approx(25.0, abs=0.2)
    holding = outputs[int(t_arrive / NAV_DT_S) + 50 : int(t_leave / NAV_DT_S) - 1]
    assert all(o.wp_dist_m < 6.0 for o in holding)
    assert outputs[-1].finished


def test_do_jump_repeats_and_condition_delay_holds_back_do_items():
    world = make_world((45.0, 10.0))
    items = mission(
        world,
        (WP, 20.0, 0.0, 0, 0),  # 1
        (mavlink.MAV_CMD_CONDITION_DELAY, None, None, 8.0, 0),  # 2: delays item 3
        (mavlink.MAV_CMD_DO_CHANGE_SPEED, None, None, 1, 1.0),  # 3
        (WP, 20.0, 20.0, 0, 0),  # 4
        (mavlink.MAV_CMD_DO_JUMP, None, None, 1, 1),  # 5: once more from 1
        (WP, 0.0, 20.0, 0, 0),  # 6
    )
    nav = Navigator(world.frame)
    nav.start_mission(items, 1)
    outputs = fly(world, nav, 600.0)
    assert reached(outputs) == [1, 4, 1, 4, 6]
    assert messages(outputs).count("Speed set to 1.0 m/s by item 3") == 2  # once per pass, not again after item 1
    # as in ArduPilot, the DO items after a NAV command run while it is flown: the delay counts from the start
    t_speed = next(i for i, o in enumerate(outputs) if "Speed set to 1.0 m/s by item 3" in o.messages) * NAV_DT_S
    assert t_speed == pytest.approx(8.0, abs=0.2)
    assert outputs[-1].finished


def test_rtl_item_goes_home_and_finishes():
    world = make_world((45.0, 10.0))
    nav = Navigator(world.frame)
    nav.start_mission(mission(world, (WP, 40.0, 0.0, 0, 0), (mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, None, None, 0, 0)))
    outputs = fly(world, nav, 300.0)
    assert outputs[-1].finished and outputs[-1].activity is Activity.STATION
    assert messages(outputs)[-1] == "Reached home"
    assert math.hypot(world.state.north_m, world.state.east_m) < 3.0


def test_set_home_item_moves_where_rtl_goes():
    world = make_world((45.0, 10.0))
    new_home = world.frame.to_wgs84(0.0, 30.0)
    items = mission(world, (WP, 30.0, 0.0, 0, 0), (mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, None, None, 0, 0))
    items.insert(2, MissionItem(seq=2, command=mavlink.MAV_CMD_DO_SET_HOME, frame=mavlink.MAV_FRAME_GLOBAL,
                                x=new_home[0], y=new_home[1]))  # fmt: skip
    items = [it.with_seq(i) for i, it in enumerate(items)]
    nav = Navigator(world.frame)
    nav.start_mission(items, 1)
    outputs = fly(world, nav, 300.0)
    assert nav.home == new_home
    assert messages(outputs)[-1] == "Reached home"
    assert math.dist((world.state.north_m, world.state.east_m), (0.0, 30.0)) < 5.0


def test_guided_goto_rate_and_hold():
    world = make_world((45.0, 10.0))
    nav = Navigator(world.frame)
    nav.goto(*world.frame.to_wgs84(-30.0, 10.0))
    outputs = fly(world, nav, 120.0)
    assert "Reached destination" in messages(outputs)
    assert math.dist((world.state.north_m, world.state.east_m), (-30.0, 10.0)) < 6.0
    nav.turn_rate_command(math.radians(5.0), 0.6)
    fly(world, nav, world.time_s + 40.0)
    assert world.state.r_rad_s == pytest.approx(math.radians(5.0), abs=math.radians(0.5))
    nav.hold()
    out = nav.update(world.measure())
    assert (out.command.rudder_rad, out.command.throttle) == (0.0, 0.0)


def test_set_current_restarts_from_an_item():
    world = make_world((45.0, 10.0))
    nav = Navigator(world.frame)
    nav.start_mission(mission(world, (WP, 30.0, 0.0, 0, 0), (WP, 30.0, 30.0, 0, 0), (WP, 0.0, 30.0, 0, 0)), 1)
    nav.set_current(3)
    outputs = fly(world, nav, 200.0)
    assert reached(outputs) == [3]
    with pytest.raises(ValueError, match="mission item 9 does not exist"):
        nav.set_current(9)


@pytest.mark.parametrize(("name", "value"), [("wp_radius_m", 0.0), ("l1_period_s", -1.0), ("speed_p", math.nan)])
def test_bad_nav_params_are_named(name, value):
    with pytest.raises(ValueError, match=f"NavParams.{name}"):
        NavParams(**{name: value})


def test_hold_position_keeps_station_in_a_current():
    world = make_world((45.0, 10.0), current_speed_m_s=0.2, current_to_deg=45.0)
    nav = Navigator(world.frame)
    nav.hold_position()  # before any update: holds where the first update finds the boat
    outputs = fly(world, nav, 180.0)
    dist = [o.wp_dist_m for o in outputs]
    assert max(dist[600:]) < 6.0  # measured: about 3.8 m (drifts out of LOIT_RADIUS, backs or drives in)
    assert outputs[-1].activity is Activity.STATION
    assert any(o.command.throttle > 0.0 for o in outputs)  # it had to drive back against the current


def test_cruise_speed_comes_from_the_params_given_to_update():
    world = make_world((45.0, 10.0))
    nav = Navigator(world.frame)
    nav.start_mission(mission(world, (WP, 200.0, 0.0, 0, 0)), 1)
    outputs = fly(world, nav, 60.0, params=NavParams(cruise_speed_m_s=2.5, cruise_throttle=0.8))
    assert outputs[-1].target_speed_m_s == 2.5
    assert world.measure().ground_speed_m_s == pytest.approx(2.5, abs=0.1)


def test_loiter_unlimited_holds_for_ever_and_speed_minus_one_changes_nothing():
    world = make_world((45.0, 10.0))
    nav = Navigator(world.frame)
    items = mission(
        world,
        (mavlink.MAV_CMD_DO_CHANGE_SPEED, None, None, 1, -1.0),
        (mavlink.MAV_CMD_NAV_LOITER_UNLIM, 25.0, 0.0, 0, 0),
        (WP, 0.0, 0.0, 0, 0),
    )
    nav.start_mission(items, 1)
    outputs = fly(world, nav, 150.0)
    assert not any(o.finished for o in outputs)
    assert reached(outputs) == [2]
    assert "Loitering at item 2" in messages(outputs)
    assert not any(m.startswith("Speed set") for m in messages(outputs))
    assert outputs[-1].current_seq == 2 and outputs[-1].wp_dist_m < 6.0


def test_rough_sea_and_noisy_sensors_still_fly_the_mission():
    world = make_world(
        (45.0, 10.0), current_speed_m_s=0.2, current_to_deg=30.0, wind_speed_m_s=6.0, gust_std_m_s=1.5,
        wind_from_deg=200.0, wave_height_m=0.3, wave_from_deg=210.0,
    )  # fmt: skip
    noise = {"gps_noise_m": 0.5, "heading_noise_deg": 1.0, "yaw_rate_noise_deg_s": 0.3, "gps_speed_noise_m_s": 0.05}
    world = World(with_overrides(world.config, sensors=noise))
    nav = Navigator(world.frame)
    nav.start_mission(mission(world, (WP, 150.0, 0.0, 0, 0), (WP, 150.0, 150.0, 0, 0), (WP, 0.0, 0.0, 0, 0)), 1)
    outputs = fly(world, nav, 600.0)
    assert outputs[-1].finished and reached(outputs) == [1, 2, 3]
    turns = [i for i, o in enumerate(outputs) if o.reached]
    straight = [o.xtrack_error_m for i, o in enumerate(outputs) if o.wp_dist_m > 20.0 and o.current_seq > 1
                and not any(0 <= i - t < 300 for t in turns)]  # fmt: skip
    assert len(straight) > 300
    assert rms(straight) < 1.0  # measured 0.6 m: gusts, wave drift and GPS noise


@pytest.mark.parametrize(
    ("pos", "vel", "sign"),
    [
        ((50.0, 3.0), (1.5, 0.0), -1.0),  # right of a northbound leg, moving along it: turn left (port)
        ((50.0, -3.0), (1.5, 0.0), 1.0),  # left of it: turn right
        ((50.0, 0.0), (1.5, 0.0), 0.0),  # on it: straight on
        ((50.0, 0.0), (1.5, 0.3), -1.0),  # on it but drifting right: turn left
    ],
)
def test_l1_steers_back_to_the_leg(pos, vel, sign):
    leg = Segment.between(0.0, 0.0, 100.0, 0.0)
    result = l1_lateral_acceleration(pos, vel, 0.0, leg, period_s=10.0, damping=0.75)
    if sign == 0.0:
        assert abs(result.lateral_accel_m_s2) < 1e-12
    else:
        assert result.lateral_accel_m_s2 * sign > 0.0
    assert result.xtrack_error_m == pytest.approx(pos[1])
    assert result.remaining_m == pytest.approx(100.0 - pos[0])


def test_l1_heads_for_the_leg_start_when_far_behind_it():
    leg = Segment.between(0.0, 0.0, 100.0, 0.0)
    result = l1_lateral_acceleration((-50.0, 20.0), (0.0, 1.5), 0.0, leg, period_s=10.0, damping=0.75)
    assert result.nav_bearing_rad == pytest.approx(math.atan2(-20.0, 50.0))
    assert result.lateral_accel_m_s2 < 0.0  # moving east with the start behind to the north-west: turn to port


def test_turn_rate_controller_integrator_is_clamped_and_does_not_wind_up():
    ctrl = TurnRateController()
    params = NavParams()
    for _ in range(1000):  # the boat never turns: the demand saturates
        out = ctrl.update(0.3, 0.0, 1.55, 1.55, params, 0.1)
    assert out == 1.0
    assert abs(ctrl.integrator) <= params.str_rat_imax
    ctrl.reset()
    assert ctrl.update(0.0, 0.0, 1.55, 1.55, params, 0.1) == 0.0


def test_home_has_one_source_of_truth_that_set_home_items_and_rtl_share():
    world = make_world((45.0, 10.0))
    nav = Navigator(world.frame)
    new_home = world.frame.to_wgs84(20.0, 0.0)
    items = mission(world, (WP, 10.0, 0.0, 0, 0))
    items.append(MissionItem(seq=2, command=mavlink.MAV_CMD_DO_SET_HOME, frame=mavlink.MAV_FRAME_GLOBAL, x=95.0, y=1.0))
    items.append(MissionItem(seq=3, command=mavlink.MAV_CMD_DO_SET_HOME, frame=mavlink.MAV_FRAME_GLOBAL,
                             x=new_home[0], y=new_home[1]))  # fmt: skip
    items.append(MissionItem(seq=4, command=WP, frame=mavlink.MAV_FRAME_LOCAL_NED, x=0.0, y=15.0))  # from home
    nav.start_mission(items, 1)
    outputs = fly(world, nav, 200.0)
    said = messages(outputs)
    assert "Skipping item 2 DO_SET_HOME: x (latitude) 95 is outside -90 .. 90 deg" in said
    assert nav.home == new_home
    assert [o.home_changed for o in outputs].count(True) == 1  # the flight controller announces HOME_POSITION once
    assert reached(outputs) == [1, 4]
    assert math.dist((world.state.north_m, world.state.east_m), (20.0, 15.0)) < 5.0  # local item relative to new home
    nav.rtl()  # no argument: the navigator's home
    fly(world, nav, world.time_s + 120.0)
    assert math.dist((world.state.north_m, world.state.east_m), (20.0, 0.0)) < 4.0
    other = world.frame.to_wgs84(0.0, -10.0)
    nav.rtl(other)  # the flight controller's form: moves the one home, then goes there
    assert nav.home == other and nav.update(world.measure()).home_changed
    with pytest.raises(ValueError, match="latitude 91"):
        nav.set_home(91.0, 0.0)
    with pytest.raises(ValueError, match="longitude nan"):
        nav.home = (0.0, math.nan)
    assert nav.home == other


def test_nav_controller_output_sign_follows_ardupilot():
    """NavOutput.xtrack_error_m is autopilot.path's + = right; NAV_CONTROLLER_OUTPUT carries ArduPilot's + = left."""
    world = make_world((45.0, 10.0))
    nav = Navigator(world.frame)
    nav.start_mission(mission(world, (WP, 100.0, 0.0, 0, 0)), 1)
    nav.update(world.measure())  # the leg runs north from where the boat is, (0, 0)
    world.set_state(VesselState(east_m=5.0, u_m_s=1.5))  # 5 m east of it: right of the track
    out = nav.update(world.measure())
    assert out.xtrack_error_m == pytest.approx(5.0)
    assert out.mavlink_xtrack_error_m == pytest.approx(-5.0)
    assert out.command.rudder_rad < 0.0  # steers back to port


def test_l1_uses_the_course_over_ground_not_the_heading():
    """Crabbing (heading east, moving north) with the leg start to the north-north-east: turn to starboard."""
    leg = Segment.between(0.0, 0.0, 100.0, 0.0)
    result = l1_lateral_acceleration((-50.0, -20.0), (1.5, 0.0), math.pi / 2, leg, period_s=10.0, damping=0.75)
    assert result.lateral_accel_m_s2 > 0.0


def test_turn_rate_feed_forward_scales_with_speed_and_the_demand_is_limited():
    params = NavParams()
    ctrl = TurnRateController()
    at_cruise = ctrl.update(0.1, 0.1, 1.55, 1.55, params, 0.0)  # no error: feed-forward alone
    assert at_cruise == pytest.approx(params.str_rat_ff * 0.1)
    assert ctrl.update(0.1, 0.1, 3.1, 1.55, params, 0.0) == pytest.approx(at_cruise / 2.0)  # rudder bites harder
    soft = NavParams(str_rat_ff=1.0)  # so that the output does not saturate at the limit
    limit = math.radians(soft.str_rat_max_deg_s)
    assert ctrl.update(5.0, limit, 1.55, 1.55, soft, 0.0) == pytest.approx(soft.str_rat_ff * limit)


def test_waypoint_hold_time_and_condition_distance():
    world = make_world((45.0, 10.0))
    nav = Navigator(world.frame)
    items = mission(
        world,
        (WP, 30.0, 0.0, 10.0, 0),  # 1: hold 10 s
        (WP, 30.0, 60.0, 0, 0),  # 2
        (mavlink.MAV_CMD_CONDITION_DISTANCE, None, None, 20.0, 0),  # 3: item 4 waits until within 20 m of item 2
        (mavlink.MAV_CMD_DO_CHANGE_SPEED, None, None, 1, 1.0),  # 4
    )
    nav.start_mission(items, 1)
    outputs = fly(world, nav, 300.0)
    t_arrive = next(i for i, o in enumerate(outputs) if 1 in o.reached) * NAV_DT_S
    t_leave = next(i for i, o in enumerate(outputs) if o.current_seq == 2) * NAV_DT_S
    assert t_leave - t_arrive == pytest.approx(10.0, abs=0.2)
    assert "Holding at item 1 for 10 s" in messages(outputs)
    at_speed = next(o for o in outputs if "Speed set to 1.0 m/s by item 4" in o.messages)
    assert 17.0 < at_speed.wp_dist_m <= 20.0
    assert outputs[-1].finished


def test_positions_here_local_enu_and_offset_items():
    world = make_world((45.0, 10.0))
    nav = Navigator(world.frame)
    items = mission(world, (WP, 20.0, 0.0, 0, 0))
    here = MissionItem(seq=2, command=WP, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, x=0.0, y=0.0)  # "here"
    enu = MissionItem(seq=3, command=WP, frame=mavlink.MAV_FRAME_LOCAL_ENU, x=10.0, y=40.0)  # 10 m E, 40 m N of home
    offset = MissionItem(seq=4, command=WP, frame=mavlink.MAV_FRAME_LOCAL_OFFSET_NED, x=0.0, y=-25.0)  # 25 m W of boat
    nav.start_mission([*items, here, enu, offset], 1)
    outputs = fly(world, nav, 300.0)
    assert reached(outputs) == [1, 2, 3, 4]
    t1, t2 = (next(i for i, o in enumerate(outputs) if s in o.reached) for s in (1, 2))
    assert t2 - t1 <= 1  # "here" is reached at the next step
    at_3 = next(i for i, o in enumerate(outputs) if 3 in o.reached)
    end = (world.state.north_m, world.state.east_m)
    assert at_3 > t2
    assert end[0] == pytest.approx(40.0, abs=5.0) and end[1] == pytest.approx(10.0 - 25.0, abs=5.0)


def test_do_change_speed_is_capped_and_set_home_here_uses_the_boats_position():
    world = make_world((45.0, 10.0))
    nav = Navigator(world.frame)
    items = mission(
        world, (mavlink.MAV_CMD_DO_CHANGE_SPEED, None, None, 1, 5.0), (WP, 30.0, 0.0, 0, 0), (WP, 30.0, 30.0, 0, 0)
    )
    # DO items run while the NAV command before them is flown: this one from the arrival at item 2 on
    items.append(MissionItem(seq=4, command=mavlink.MAV_CMD_DO_SET_HOME, frame=mavlink.MAV_FRAME_MISSION, param1=1.0))
    nav.set_speed(2.5)
    nav.start_mission(items, 1)
    assert nav.target_speed_m_s == NavParams().cruise_speed_m_s  # AUTO starts at WP_SPEED
    outputs = fly(world, nav, 200.0, params=NavParams(speed_max_m_s=2.0))
    assert "Speed set to 2.0 m/s by item 1" in messages(outputs)
    assert math.dist(world.frame.to_ne(*nav.home), (30.0, 0.0)) < 3.0  # home moved to where the boat was


def test_jump_loop_without_a_waypoint_stops_the_mission():
    world = make_world((45.0, 10.0))
    nav = Navigator(world.frame)
    nav.start_mission(mission(world, (WP, 20.0, 0.0, 0, 0), (mavlink.MAV_CMD_DO_JUMP, None, None, 2, -1)), 1)
    outputs = fly(world, nav, 120.0)
    said = messages(outputs)
    assert said[-2:] == ["Mission stopped: DO_JUMP loop without a waypoint at item 2", "Mission complete"]
    assert outputs[-1].finished


def test_the_boat_slows_to_stop_at_the_last_waypoint_and_lateral_acceleration_is_limited():
    world = make_world((45.0, 10.0))
    nav = Navigator(world.frame)
    params = NavParams(turn_max_g=0.02)
    nav.start_mission(mission(world, (WP, 0.0, 60.0, 0, 0)), 1)  # due east, the boat heads north: a hard turn
    limit, out = params.turn_max_g * 9.81, None
    while world.time_s < 200.0 and not (out and out.finished):
        meas = world.measure()
        out = nav.update(meas, params)
        if out.activity is Activity.MISSION:  # on the leg (station keeping at the end steers by heading)
            assert abs(out.desired_turn_rate_rad_s) * max(0.3, meas.ground_speed_m_s) <= limit + 1e-9
        world.step(out.command, NAV_DT_S)
    assert out.finished
    assert world.measure().ground_speed_m_s < 1.3  # braked: it does not run past at 1.55 m/s
