"""sim.world: sub-stepping, sensors, seeded reproducibility and the true disturbance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.config import CALM_SEA, SimConfig, with_overrides
from sim.vessel import ActuatorCommand, VesselState
from sim.world import World

ROUGH = {"current_speed_m_s": 0.3, "wind_speed_m_s": 6.0, "gust_std_m_s": 1.5, "wave_height_m": 0.3}
#: white noise only: the ideal preset plus extra white noise
NOISY = {"preset": "ideal", "gps_noise_m": 1.0, "heading_noise_deg": 2.0, "yaw_rate_noise_deg_s": 0.5,
         "gps_speed_noise_m_s": 0.1}  # fmt: skip
IDEAL = {"preset": "ideal"}


def readings(world: World, n: int, period_s: float = 0.1) -> list:
    """``n`` sensor readings of the world's present state, ``period_s`` apart on the sensors' clock (each one a new
    GNSS fix: the ideal preset's rate is 50 Hz)."""
    current = world.environment.current_ne()
    return [world.sensors.measure(k * period_s, world.state, world.command, current) for k in range(n)]


def run(world: World, seconds: float, dt: float = 0.1) -> list:
    out = []
    for k in range(int(round(seconds / dt))):
        world.step(ActuatorCommand(rudder_rad=0.2 * math.sin(0.05 * k), throttle=0.6), dt)
        out.append(world.measure())
    return out


@pytest.mark.parametrize("model", ["nomoto", "3dof"])
def test_same_seed_gives_an_identical_run(model):
    cfg = with_overrides(SimConfig(), vessel={"model": model}, environment=ROUGH, sensors=NOISY, seed=42)
    a, b = World(cfg), World(cfg)
    assert run(a, 60.0) == run(b, 60.0)
    assert a.state == b.state
    other = World(with_overrides(cfg, seed=43))
    assert run(other, 60.0) != run(World(cfg), 60.0)


def test_sensor_noise_does_not_change_the_sea():
    quiet = World(with_overrides(SimConfig(), environment=ROUGH, seed=5))
    noisy = World(with_overrides(SimConfig(), environment=ROUGH, sensors=NOISY, seed=5))
    run(quiet, 30.0)
    run(noisy, 30.0)
    assert quiet.state == noisy.state


def test_step_sub_steps_at_physics_dt_and_advances_the_clock():
    cfg = SimConfig()
    coarse, fine = World(cfg), World(cfg)
    coarse.step(ActuatorCommand(0.1, 0.8), 1.0)
    for _ in range(round(1.0 / cfg.physics_dt_s)):
        fine.step(ActuatorCommand(0.1, 0.8), cfg.physics_dt_s)
    assert coarse.time_s == pytest.approx(1.0) and fine.time_s == pytest.approx(1.0)
    assert coarse.state.north_m == pytest.approx(fine.state.north_m, rel=1e-9)
    with pytest.raises(ValueError, match="dt must be a non-negative"):
        coarse.step(ActuatorCommand(), -0.1)
    with pytest.raises(ValueError, match="actuator command must be finite"):
        coarse.step(ActuatorCommand(rudder_rad=math.nan), 0.1)


def test_measurement_is_the_truth_without_noise_and_noisy_with_it():
    world = World(with_overrides(SimConfig(), sensors=IDEAL, environment=CALM_SEA))
    world.set_state(VesselState(north_m=100.0, east_m=-50.0, heading_rad=1.0, u_m_s=1.5, r_rad_s=0.05))
    m = world.measure()
    assert world.frame.to_ne(m.lat_deg, m.lon_deg) == pytest.approx((100.0, -50.0), abs=1e-6)
    assert (m.heading_rad, m.yaw_rate_rad_s, m.ground_speed_m_s) == pytest.approx((1.0, 0.05, 1.5))
    assert m.course_rad == pytest.approx(1.0)
    noisy = World(with_overrides(SimConfig(), sensors=NOISY))
    samples = readings(noisy, 3000)
    assert np.std([s.north_m for s in samples]) == pytest.approx(1.0, rel=0.1)
    assert np.std([s.heading_rad for s in samples]) == pytest.approx(math.radians(2.0), rel=0.1)
    assert np.std([s.yaw_rate_rad_s for s in samples]) == pytest.approx(math.radians(0.5), rel=0.1)


def test_current_shows_as_course_over_ground_and_disturbance_is_reported():
    current = {**CALM_SEA, "current_speed_m_s": 0.5, "current_to_deg": 90.0}
    world = World(with_overrides(SimConfig(), environment=current, sensors=IDEAL))
    world.set_state(VesselState(u_m_s=1.0))
    m = world.measure()
    assert m.course_rad == pytest.approx(math.atan2(0.5, 1.0))
    assert m.ground_speed_m_s == pytest.approx(math.hypot(1.0, 0.5))
    d = world.disturbance()
    assert (d.current_north_m_s, d.current_east_m_s) == pytest.approx((0.0, 0.5))
    windy = World(with_overrides(SimConfig(), environment={**CALM_SEA, "wind_speed_m_s": 8.0, "wind_from_deg": 45.0}))
    assert windy.yaw_disturbance_rad_s2() < 0.0


@pytest.mark.parametrize("model", ["nomoto", "3dof"])
def test_default_physics_step_is_within_centimetres_of_a_fine_reference(model):
    """The default RK4 step (0.05 s, chosen for speed: benchmarks/bench_sim_physics.py) against a 0.002 s reference.

    A full-rudder +/-30 deg zigzag with varying throttle in a rough sea for 60 s; the sea is the same realisation at
    every step size (loads sampled every ENV_LOADS_DT_S), so the difference is the integration error alone.
    """

    def final_state(physics_dt_s: float) -> VesselState:
        cfg = with_overrides(SimConfig(), vessel={"model": model}, environment=ROUGH, physics_dt_s=physics_dt_s)
        world = World(cfg)
        for k in range(600):
            rudder = math.radians(30.0) * (1.0 if (k // 60) % 2 == 0 else -1.0)
            world.step(ActuatorCommand(rudder, 0.6 + 0.4 * math.sin(0.02 * k)), 0.1)
        return world.state

    assert SimConfig().physics_dt_s == 0.05
    ref, default = final_state(0.002), final_state(SimConfig().physics_dt_s)
    assert math.hypot(ref.north_m, ref.east_m) > 30.0  # it went somewhere
    assert math.hypot(default.north_m - ref.north_m, default.east_m - ref.east_m) < 0.02
    assert abs(default.heading_rad - ref.heading_rad) < math.radians(0.01)
    assert abs(default.u_m_s - ref.u_m_s) < 1e-3


def test_the_sea_is_the_same_whatever_the_step_sizes():
    """Loads are sampled on simulated time, not per call or per physics step: same seed, same sea."""
    cfg = with_overrides(SimConfig(), environment=ROUGH, seed=9)
    a, b = World(cfg), World(with_overrides(cfg, physics_dt_s=0.01))
    for _ in range(100):
        a.step(ActuatorCommand(0.1, 0.6), 0.1)
        for _ in range(5):
            b.step(ActuatorCommand(0.1, 0.6), 0.02)
        assert b.environment.gust.value == a.environment.gust.value
        assert b.environment.time_s == pytest.approx(a.time_s)
    assert b.environment.wave_drift.value == a.environment.wave_drift.value


def test_sensor_noise_on_each_axis_is_independent_and_heading_stays_wrapped():
    world = World(with_overrides(SimConfig(), sensors=NOISY))
    world.set_state(VesselState(heading_rad=math.pi - 1e-3, u_m_s=1.0))
    samples = readings(world, 3000)
    north = np.array([s.north_m for s in samples])
    east = np.array([s.east_m for s in samples])
    assert np.std(east) == pytest.approx(1.0, rel=0.1)
    assert abs(np.corrcoef(north, east)[0, 1]) < 0.1
    assert all(-math.pi < s.heading_rad <= math.pi for s in samples)
    assert sum(s.heading_rad < 0.0 for s in samples) > 100  # noise across +/-pi wraps to the other side
    assert np.std([s.vel_north_m_s for s in samples]) == pytest.approx(0.1, rel=0.1)  # GPS speed noise


def test_the_sea_acts_on_the_boat_at_its_heading():
    """A stopped boat heading east in a north wind is blown south (beam on), not backwards."""
    world = World(with_overrides(SimConfig(), environment={**CALM_SEA, "wind_speed_m_s": 10.0, "wind_from_deg": 0.0}))
    world.set_state(VesselState(heading_rad=math.pi / 2))
    for _ in range(200):
        world.step(ActuatorCommand(), 0.1)
    assert world.state.north_m < -0.5
    assert abs(world.state.east_m) < 0.2 * abs(world.state.north_m)
