"""autopilot.follower: the companion's control step (estimator + tracker + MPC) on a Nomoto boat in North-East
coordinates, with noisy, partial, irregular samples as a flight controller reports them."""

import math

import numpy as np
import pytest

from autopilot.config import HEU3
from autopilot.controller_config import RECOMMENDED
from autopilot.follower import FollowerStep, NavSample, PathFollower, turning_radius_m
from autopilot.mpc import MpcStatus
from autopilot.path import WaypointPath
from experiments.closed_loop import YawDisturbance, plant_step
from usvcore.sensors import GNSS, IDEAL, SensorModel

SQUARE = [(0.0, 0.0), (60.0, 0.0), (60.0, 60.0), (0.0, 60.0)]


def path_distance(path: WaypointPath, north: float, east: float) -> float:
    """Distance from a point to the polyline."""
    best = math.inf
    for seg in path.segments:
        dn, de = north - seg.start_n, east - seg.start_e
        s = min(max(dn * seg.cos_t + de * seg.sin_t, 0.0), seg.length_m)
        best = min(best, math.hypot(dn - s * seg.cos_t, de - s * seg.sin_t))
    return best


def fly(
    follower: PathFollower,
    sensors: SensorModel,
    *,
    seed: int = 1,
    start=(0.0, 0.3, 4.0, -5.0),
    cross_current_east_m_s: float = 0.0,
    gyro_bias_rad_s: float = 0.0,
    max_steps: int = 4000,
    drop_probability: float = 0.0,
) -> tuple[list[FollowerStep], np.ndarray]:
    """Fly the follower on the physical HEU-3 (Nomoto, plant_step's (r, psi, east, north) layout) until it finishes.
    Samples every 0.05-0.15 s; position and velocity only at the sensor's GNSS rate; each field dropped with
    ``drop_probability``. Returns the steps and rows (t, north, east, command, distance to the path)."""
    rng = np.random.default_rng(seed)
    state = np.array(start, dtype=float)
    t, previous, next_fix = 0.0, 0.0, 0.0
    steps, rows = [], []
    for _ in range(max_steps):
        r, psi, east, north = state.tolist()
        fix = t >= next_fix
        if fix:
            next_fix = t + 1.0 / sensors.gnss_rate_hz

        def keep(value):
            return None if rng.random() < drop_probability else value

        vn = HEU3.U * math.cos(psi)
        ve = HEU3.U * math.sin(psi) + cross_current_east_m_s
        pos = (north + rng.normal() * sensors.position_white_m, east + rng.normal() * sensors.position_white_m)
        fixed = keep(pos) if fix else None
        velocity = (
            keep((vn + rng.normal() * sensors.velocity_std_m_s, ve + rng.normal() * sensors.velocity_std_m_s))
            if fix
            else None
        )
        sample = NavSample(
            t,
            north_m=fixed[0] if fixed else None,
            east_m=fixed[1] if fixed else None,
            velocity_north_m_s=velocity[0] if velocity else None,
            velocity_east_m_s=velocity[1] if velocity else None,
            heading_rad=keep(math.remainder(psi + rng.normal() * sensors.heading_std_rad, 2 * math.pi)),
            yaw_rate_rad_s=keep(r + gyro_bias_rad_s + rng.normal() * sensors.gyro_std_rad_s),
        )
        step = follower.step(sample, previous)
        steps.append(step)
        rows.append((t, north, east, step.command, path_distance(follower.path, north, east)))
        if step.finished:
            break
        dt = float(rng.uniform(0.05, 0.15))
        state = plant_step(HEU3, state, step.command, YawDisturbance(), 0.0, t, dt, 2)
        state[2] += cross_current_east_m_s * dt
        t, previous = t + dt, step.command
    return steps, np.array(rows)


def test_follower_flies_a_square_with_gnss_noise_and_partial_samples():
    path = WaypointPath.from_ne(SQUARE)
    follower = PathFollower(path, HEU3, RECOMMENDED, GNSS, start_index=1, acceptance_radius_m=3.0)
    steps, rows = fly(follower, GNSS, drop_probability=0.2)
    assert follower.finished
    assert all(s.status in (MpcStatus.OPTIMAL, MpcStatus.INACCURATE) for s in steps[5:])
    commands = rows[:, 3]
    assert np.max(np.abs(commands)) <= RECOMMENDED.rudder_limit_rad + 1e-12
    dts = np.diff(rows[:, 0])
    assert np.all(np.abs(np.diff(commands)) <= RECOMMENDED.rudder_rate_limit_rad_s * dts + 1e-9)
    late = rows[rows[:, 0] > 20.0, 4]
    assert np.sqrt(np.mean(late**2)) < 1.0, np.sqrt(np.mean(late**2))
    reached = [ev.index for s in steps for ev in s.events]
    assert reached == [1, 2, 3]


def test_waits_for_a_position_and_a_heading_before_steering():
    follower = PathFollower(WaypointPath.from_ne(SQUARE), HEU3, RECOMMENDED, start_index=1)
    first = follower.step(NavSample(1.0, heading_rad=0.1, yaw_rate_rad_s=0.0), 0.0)
    assert first.fallback and first.command == 0.0 and not first.estimate.initialised
    second = follower.step(NavSample(1.1, north_m=1.0, east_m=2.0, heading_rad=0.1), 0.0)
    assert second.estimate.initialised and not second.fallback
    assert second.estimate.cross_track_m == pytest.approx(2.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"time_s": math.nan}, "NavSample.time_s must be a finite number, got nan"),
        ({"time_s": 1.0, "north_m": math.inf, "east_m": 0.0}, "NavSample.north_m must be a finite number, got inf"),
        ({"time_s": 1.0, "heading_rad": math.nan}, "NavSample.heading_rad must be a finite number"),
        ({"time_s": 1.0, "yaw_rate_rad_s": "fast"}, "NavSample.yaw_rate_rad_s must be a finite number"),
        ({"time_s": 1.0, "north_m": 1.0}, "north_m and NavSample.east_m must come together"),
        ({"time_s": 1.0, "velocity_east_m_s": 1.0}, "velocity_north_m_s and NavSample.velocity_east_m_s"),
    ],
)
def test_bad_samples_are_refused_naming_the_field(kwargs, message):
    with pytest.raises(ValueError, match=message):
        NavSample(**kwargs)


def test_a_sample_not_newer_than_the_previous_is_refused():
    follower = PathFollower(WaypointPath.from_ne(SQUARE), HEU3, RECOMMENDED, start_index=1)
    follower.step(NavSample(2.0, north_m=0.0, east_m=0.0, heading_rad=0.0), 0.0)
    with pytest.raises(ValueError, match="NavSample.time_s 2.0 s is not newer than the previous sample's 2.0 s"):
        follower.step(NavSample(2.0, heading_rad=0.0), 0.0)
    with pytest.raises(ValueError, match="applied_command must be a finite number, got nan"):
        follower.step(NavSample(3.0, heading_rad=0.0), math.nan)
    follower.step(NavSample(2.1, heading_rad=0.0), 0.0)  # still usable


def test_set_target_set_speed_and_reset():
    path = WaypointPath.from_ne(SQUARE)
    follower = PathFollower(path, HEU3, RECOMMENDED, IDEAL, start_index=1)
    follower.step(NavSample(0.0, north_m=10.0, east_m=1.0, heading_rad=0.0), 0.0)
    follower.set_target(3)  # DO_JUMP: from here to the last waypoint
    step = follower.step(NavSample(0.1, north_m=10.0, east_m=1.0, heading_rad=0.0), 0.0)
    assert step.target_index == 3 and follower.target_index == 3
    assert abs(step.estimate.cross_track_m) < 0.05  # the new leg starts where the boat is
    follower.set_speed(2.5)
    assert follower.speed_m_s == 2.5 and follower.mpc.model.U == 2.5
    with pytest.raises(ValueError, match="speed must be a finite speed > 0 m/s"):
        follower.set_speed(-1.0)
    follower.reset()
    assert not follower.step(NavSample(0.05, heading_rad=0.0), 0.0).estimate.initialised


def test_default_turning_radius_is_the_models_below_full_rudder():
    radius = turning_radius_m(HEU3, RECOMMENDED)
    assert radius == pytest.approx(HEU3.U / (HEU3.K * 0.6 * RECOMMENDED.rudder_limit_rad))
    follower = PathFollower(WaypointPath.from_ne(SQUARE), HEU3, RECOMMENDED)
    assert follower.turn_radius_m == pytest.approx(radius)
    assert PathFollower(WaypointPath.from_ne(SQUARE), HEU3, RECOMMENDED, "rtk").sensors.name == "rtk"
    with pytest.raises(ValueError, match="unknown sensor preset 'lidar'"):
        PathFollower(WaypointPath.from_ne(SQUARE), HEU3, RECOMMENDED, "lidar")
    with pytest.raises(ValueError, match="turn_radius_m must be a finite distance >= 0"):
        PathFollower(WaypointPath.from_ne(SQUARE), HEU3, RECOMMENDED, turn_radius_m=-1.0)


def test_from_the_first_item_the_boat_goes_to_waypoint_0_first_and_flies_on():
    path = WaypointPath.from_ne(SQUARE)
    follower = PathFollower(path, HEU3, RECOMMENDED, GNSS, acceptance_radius_m=3.0)  # start_index 0: go there first
    steps, rows = fly(follower, GNSS, start=(0.0, 2.0, 10.0, -20.0), seed=4)
    assert follower.finished
    assert [ev.index for s in steps for ev in s.events] == [0, 1, 2, 3]
    reached_0 = next(i for i, s in enumerate(steps) if s.events)
    after = rows[reached_0 + 150 :, 4]  # 15 s after waypoint 0, on the square
    assert np.sqrt(np.mean(after**2)) < 1.0


def test_yaw_rate_back_end_commands_a_turn_rate_within_its_limits():
    # the flight controller's closed rate loop r' = (K u - r) / T with u a yaw-rate command: K = 1, T its lag
    from autopilot.nomoto import NomotoModel

    rate_loop = NomotoModel(K=1.0, T=0.6, U=HEU3.U)
    config = RECOMMENDED.with_(rudder_limit_rad=math.radians(20.0), rudder_rate_limit_rad_s=math.radians(40.0))
    follower = PathFollower(WaypointPath.from_ne(SQUARE), rate_loop, config, GNSS, start_index=1)
    step = follower.step(NavSample(0.0, -5.0, 3.0, 1.5, 0.0, 0.0, 0.0), 0.0)
    assert step.command < 0.0  # right of the first leg: turn to port
    assert abs(step.command) <= config.rudder_rate_limit_rad_s * config.sample_time_s + 1e-12
    assert follower.turn_radius_m == pytest.approx(HEU3.U / (0.6 * math.radians(20.0)))


def test_the_estimate_is_carried_across_corners_not_reset():
    # with turn anticipation the reference passes leg -> fillet -> leg tangentially: the estimate stays continuous
    path = WaypointPath.from_ne(SQUARE)
    follower = PathFollower(path, HEU3, RECOMMENDED, GNSS, start_index=1, acceptance_radius_m=3.0)
    bias = math.radians(0.5)
    steps, _ = fly(follower, GNSS, start=(0.0, 0.0, 0.0, 0.0), gyro_bias_rad_s=bias, seed=6)
    switches = [i for i, s in enumerate(steps) if s.events]
    assert len(switches) == 3
    for i in switches[:2]:  # the two anticipated corners
        before, after = steps[i - 1].estimate, steps[i].estimate
        assert abs(after.cross_track_m - before.cross_track_m) < 0.5
        assert abs(after.heading_error_rad - before.heading_error_rad) < math.radians(10.0)
        assert abs(after.gyro_bias_rad_s - before.gyro_bias_rad_s) < math.radians(0.05)
        assert abs(after.disturbance - before.disturbance) < 0.02
    assert steps[-1].estimate.gyro_bias_rad_s == pytest.approx(bias, abs=math.radians(0.15))


def test_after_a_long_telemetry_gap_the_estimate_starts_again():
    follower = PathFollower(WaypointPath.from_ne(SQUARE), HEU3, RECOMMENDED, GNSS, start_index=1)
    follower.step(NavSample(0.0, 0.0, 1.0, 1.5, 0.0, 0.0, 0.0), 0.0)
    follower.step(NavSample(0.1, 0.15, 1.0, 1.5, 0.0, 0.0, 0.0), 0.0)
    late = follower.step(NavSample(3600.0, 10.0, -2.0, 1.5, 0.0, 0.1, 0.0), 0.0)  # an hour later, elsewhere
    assert late.estimate.initialised and late.estimate.cross_track_m == pytest.approx(-2.0)
    assert late.estimate.heading_error_rad == pytest.approx(0.1)
