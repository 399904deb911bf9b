"""sim.environment: current, wind, gusts and wave drift, their directions and their seeding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.config import CALM_SEA, EnvironmentConfig, SimConfig, VesselConfig, with_overrides
from sim.environment import Environment, GaussMarkov
from sim.vessel import ActuatorCommand, VesselState
from sim.world import World


def env(seed: int = 1, **kw) -> Environment:
    """An environment with only the given loads (calm water otherwise: the defaults are a light sea)."""
    return Environment(EnvironmentConfig(**{**CALM_SEA, **kw}), VesselConfig(), np.random.default_rng(seed))


def series(e: Environment, seconds: float, dt: float = 0.1) -> list:
    out = []
    for _ in range(int(seconds / dt)):
        e.advance(dt)
        out.append(e.loads(VesselState()))
    return out


def test_current_set_drift_and_slow_variation():
    e = env(current_speed_m_s=0.5, current_to_deg=90.0)
    assert e.current_ne() == pytest.approx((0.0, 0.5))
    e = env(current_speed_m_s=0.5, current_to_deg=0.0, current_variation_m_s=0.2, current_period_s=100.0)
    series(e, 25.0)
    assert e.current_ne()[0] == pytest.approx(0.7)


def test_head_wind_pushes_back_and_beam_wind_pushes_to_lee():
    head = env(wind_speed_m_s=8.0, wind_from_deg=0.0).loads(VesselState(heading_rad=0.0))
    assert head.force_surge_n < 0.0 and abs(head.force_sway_n) < 1e-9 and abs(head.moment_yaw_n_m) < 1e-9
    beam = env(wind_speed_m_s=8.0, wind_from_deg=90.0).loads(VesselState(heading_rad=0.0))  # from starboard
    assert beam.force_sway_n < 0.0 and abs(beam.force_surge_n) < 1e-9
    q = 0.5 * 1.225 * 64.0
    assert beam.force_sway_n == pytest.approx(-q * 0.45 * 0.9)
    bow_quarter = env(wind_speed_m_s=8.0, wind_from_deg=45.0).loads(VesselState())
    assert bow_quarter.moment_yaw_n_m < 0.0  # bow turned away from the wind


def test_apparent_wind_includes_the_boats_own_motion():
    calm_air = env(wind_speed_m_s=0.0).loads(VesselState(u_m_s=2.0))
    assert calm_air.force_surge_n == 0.0  # wind loads off when there is no wind
    tail = env(wind_speed_m_s=2.0, wind_from_deg=180.0).loads(VesselState(u_m_s=2.0))
    assert abs(tail.force_surge_n) < 1e-9  # moving with the wind: no apparent wind


def test_gusts_have_the_configured_std_and_correlation_time():
    g = GaussMarkov(1.5, 5.0, np.random.default_rng(3))
    values = np.array([g.step(0.5) for _ in range(40000)])
    assert values.std() == pytest.approx(1.5, rel=0.1)
    lag = 10  # 5 s = one correlation time
    assert np.corrcoef(values[:-lag], values[lag:])[0, 1] == pytest.approx(math.exp(-1.0), abs=0.07)


def test_wave_drift_pushes_downwave_and_grows_with_height():
    small = series(env(seed=2, wave_height_m=0.2, wave_from_deg=90.0), 300.0)
    large = series(env(seed=2, wave_height_m=0.4, wave_from_deg=90.0), 300.0)
    mean_small = np.mean([d.force_sway_n for d in small])
    mean_large = np.mean([d.force_sway_n for d in large])
    assert mean_small < 0.0  # waves from starboard push to port
    assert mean_large == pytest.approx(4.0 * mean_small, rel=1e-9)  # Hs^2, same seed
    assert abs(mean_small) < 20.0  # a few newtons on a 2.2 m hull in short waves, not the thrust


def test_same_seed_same_sea_other_seed_other_sea():
    kw = {"wind_speed_m_s": 6.0, "gust_std_m_s": 2.0, "wave_height_m": 0.3, "wave_from_deg": 30.0}
    a = series(env(seed=11, **kw), 60.0)
    b = series(env(seed=11, **kw), 60.0)
    c = series(env(seed=12, **kw), 60.0)
    assert a == b
    assert a != c


def test_the_papers_sinusoidal_yaw_disturbance_enters_as_a_yaw_acceleration():
    sine = {"yaw_sine_amplitude_rad_s2": 0.2, "yaw_sine_frequency_rad_s": 0.1}
    cfg = with_overrides(SimConfig(), environment={**CALM_SEA, **sine})
    world = World(cfg)
    world.step(ActuatorCommand(), 5.0)
    assert world.yaw_disturbance_rad_s2() == pytest.approx(0.2 * math.sin(0.5))
    world.step(ActuatorCommand(), 3.0)
    assert world.state.r_rad_s > 0.1  # it turns a boat left alone


def test_wave_drift_pushes_head_seas_back_and_turns_the_hull_beam_on():
    head = series(env(seed=2, wave_height_m=0.3, wave_from_deg=0.0), 60.0)
    assert np.mean([d.force_surge_n for d in head]) < 0.0  # waves from ahead push astern
    assert max(abs(d.force_sway_n) for d in head) < 1e-9
    bow = series(env(seed=2, wave_height_m=0.3, wave_from_deg=45.0), 60.0)
    quarter = series(env(seed=2, wave_height_m=0.3, wave_from_deg=135.0), 60.0)
    assert all(d.moment_yaw_n_m < 0.0 for d in bow)  # turn to port, bringing the waves abeam
    assert all(d.moment_yaw_n_m > 0.0 for d in quarter)  # turn to starboard, the same


def test_wave_drift_varies_slowly_around_its_mean_and_gusts_vary_the_wind():
    waves = env(seed=4, wave_height_m=0.3, wave_from_deg=90.0, wave_drift_time_constant_s=30.0)
    gusty = env(seed=4, wind_speed_m_s=6.0, gust_std_m_s=1.5, gust_time_constant_s=5.0)
    drift, wind = [], []
    for _ in range(20000):  # 2000 s
        waves.advance(0.1)
        gusty.advance(0.1)
        drift.append(waves.loads(VesselState(heading_rad=math.radians(30.0))).force_sway_n)
        wind.append(gusty.wind_speed_m_s())
    assert np.std(drift) / abs(np.mean(drift)) == pytest.approx(0.5, abs=0.2)  # the drift factor's std
    assert np.mean(wind) == pytest.approx(6.0, abs=0.3) and np.std(wind) == pytest.approx(1.5, rel=0.2)


def test_apparent_wind_is_relative_to_the_moving_water_too():
    """A boat carried by a 2 m/s current in a 2 m/s wind blowing the same way feels no wind."""
    e = env(wind_speed_m_s=2.0, wind_from_deg=180.0, current_speed_m_s=2.0, current_to_deg=0.0)
    d = e.loads(VesselState())
    assert abs(d.force_surge_n) < 1e-9 and abs(d.force_sway_n) < 1e-9
