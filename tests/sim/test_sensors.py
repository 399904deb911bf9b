"""sim.sensors: the presets' noise as a flight controller reports it (Gauss-Markov wander plus white part held
between GNSS fixes, heading noise, gyro noise and bias), seeded."""

import math

import numpy as np
import pytest

from sim.config import ConfigError, SimConfig, load_config, with_overrides
from sim.vessel import ActuatorCommand, VesselState
from sim.world import World
from usvcore.sensors import SENSOR_PRESETS

STILL = VesselState(north_m=10.0, east_m=-5.0, heading_rad=0.5, u_m_s=1.0, r_rad_s=0.02)


def readings(preset: str, seconds: float, period_s: float = 0.1, seed: int = 1, **extra) -> list:
    world = World(with_overrides(SimConfig(), sensors={"preset": preset, **extra}, seed=seed))
    world.set_state(STILL)
    return [world.sensors.measure(k * period_s, STILL, ActuatorCommand(), (0.0, 0.0))
            for k in range(int(round(seconds / period_s)))]  # fmt: skip


def test_default_sensors_are_the_ordinary_gnss_preset_and_the_file_says_so():
    assert SimConfig().sensors.preset == "gnss"
    assert load_config().sensors.preset == "gnss"
    assert World(SimConfig()).sensors.model is SENSOR_PRESETS["gnss"]  # the companion's preset, not a copy


def test_ideal_preset_is_the_truth():
    m = readings("ideal", 1.0)[-1]
    assert (m.north_m, m.east_m, m.heading_rad, m.yaw_rate_rad_s) == pytest.approx((10.0, -5.0, 0.5, 0.02))


def test_position_error_is_gauss_markov_wander_plus_white_held_between_fixes():
    preset = SENSOR_PRESETS["gnss"]
    samples = readings("gnss", 3000.0, seed=4)
    north = np.array([m.north_m for m in samples]) - STILL.north_m
    # stationary spread of wander and white part together
    assert np.std(north) == pytest.approx(preset.position_std_m, rel=0.25)
    # the white part (0.3 m) changes only at the GNSS rate (5 Hz): readings 0.1 s apart within one fix differ only by
    # the wander's few centimetres
    same = np.mean(np.abs(np.diff(north[:2000])) < 0.1)
    new_fix = preset.gnss_rate_hz * 0.1  # share of readings that follow a new fix
    small_jump = math.erf(0.1 / (2.0 * preset.position_white_m))  # |difference of two white errors| < 0.1 m
    assert same == pytest.approx(1.0 - new_fix + new_fix * small_jump, abs=0.05)
    # the wander is slow: errors a second apart are strongly correlated, a few correlation times apart not
    fix = north[::2]  # one reading per fix
    lag_1s = np.corrcoef(fix[:-5], fix[5:])[0, 1]
    lag_far = np.corrcoef(fix[:-1500], fix[1500:])[0, 1]  # 300 s = 5 tau
    wander_share = preset.position_wander_m**2 / preset.position_std_m**2
    assert lag_1s == pytest.approx(wander_share * math.exp(-1.0 / preset.position_wander_time_s), abs=0.15)
    assert abs(lag_far) < 0.25


def test_gyro_has_a_turn_on_bias_and_white_noise_heading_white_noise():
    preset = SENSOR_PRESETS["phone"]
    biases, noise = [], []
    for seed in range(40):
        rates = np.array([m.yaw_rate_rad_s for m in readings("phone", 5.0, seed=seed)]) - STILL.r_rad_s
        biases.append(np.mean(rates))
        noise.append(np.std(rates))
    assert np.std(biases) == pytest.approx(preset.gyro_bias_rad_s, rel=0.3)
    assert np.mean(noise) == pytest.approx(preset.gyro_std_rad_s, rel=0.15)
    headings = np.array([m.heading_rad for m in readings("phone", 300.0)])
    assert np.std(headings - STILL.heading_rad) == pytest.approx(preset.heading_std_rad, rel=0.1)


def test_extra_white_noise_adds_to_the_preset():
    plain = np.std([m.heading_rad for m in readings("rtk", 300.0)])
    extra = np.std([m.heading_rad for m in readings("rtk", 300.0, heading_noise_deg=2.0)])
    assert extra == pytest.approx(math.hypot(plain, math.radians(2.0)), rel=0.1)


def test_seeded_and_independent_of_the_sea():
    a = [m.north_m for m in readings("gnss", 20.0, seed=7)]
    assert a == [m.north_m for m in readings("gnss", 20.0, seed=7)]
    assert a != [m.north_m for m in readings("gnss", 20.0, seed=8)]


def test_bad_preset_is_refused_naming_the_choices():
    with pytest.raises(ConfigError, match="sensors.preset = 'survey' is not one of 'ideal', 'rtk', 'gnss', 'phone'"):
        with_overrides(SimConfig(), sensors={"preset": "survey"})
    with pytest.raises(ConfigError, match="sensors.preset"):
        load_config(overrides=["sensors.preset=lidar"])


# -- the receiver's report and grade changes ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("preset", "report"),
    [("rtk", (6, 40, 28, 30000)), ("gnss", (3, 1208, 71, 0)), ("phone", (3, 4123, 424, 0)), ("ideal", (6, 1, 1, 1))],
)
def test_the_receiver_reports_its_grades_true_accuracies(preset, report):
    m = readings(preset, 0.2)[-1]
    assert (m.fix_type, m.h_acc_mm, m.vel_acc_mm_s, m.hdg_acc_deg_e5) == report


def test_extra_noise_is_in_the_reported_accuracy():
    m = readings("gnss", 0.2, gps_noise_m=2.0)[-1]
    expected = math.sqrt(2.0) * math.hypot(0.3, 2.0, 0.8) * 1000.0
    assert m.h_acc_mm == round(expected)


def test_a_schedule_changes_the_grade_mid_run_and_back():
    samples = readings("rtk", 300.0, seed=3, schedule="100:gnss, 200:rtk")
    error = np.array([math.hypot(m.north_m - STILL.north_m, m.east_m - STILL.east_m) for m in samples])
    fix = np.array([m.fix_type for m in samples])
    t = np.arange(len(samples)) * 0.1
    rtk = (t < 100.0) | (t >= 200.0)
    assert set(fix[rtk]) == {6} and set(fix[~rtk]) == {3}
    assert error[rtk].max() < 0.2  # 2 cm + 2 cm per axis
    assert 0.3 < np.sqrt(np.mean(error[~rtk] ** 2)) < 3.0  # 0.85 m per axis
    assert samples[-1].hdg_acc_deg_e5 == 30000 and samples[1500].hdg_acc_deg_e5 == 0


def test_a_schedule_leaves_the_noise_as_it_was_until_its_first_change():
    plain = readings("gnss", 20.0, seed=5)
    scheduled_later = readings("gnss", 20.0, seed=5, schedule="500:rtk")
    # a schedule draws the turn-on values the same way: the same seed gives the same noise until it changes grade
    assert [m.north_m for m in plain] == [m.north_m for m in scheduled_later]


@pytest.mark.parametrize(
    ("schedule", "message"),
    [("60gnss", "time:preset"), ("-1:gnss", "time:preset"), ("60:bogus", "'bogus' is not one of"),
     ("60:gnss, 30:rtk", "times must increase"), (5, "must be text")],
)  # fmt: skip
def test_a_bad_schedule_is_refused_naming_it(schedule, message):
    with pytest.raises(ConfigError, match="sensors.schedule") as info:
        with_overrides(SimConfig(), sensors={"schedule": schedule})
    assert message in str(info.value)


def test_the_wander_is_the_slow_part_of_the_reported_error():
    preset = SENSOR_PRESETS["gnss"]
    world = World(with_overrides(SimConfig(), sensors={"preset": "gnss"}, seed=4))
    wander, white = [], []
    for k in range(30000):  # 3000 s at 10 Hz
        m = world.sensors.measure(k * 0.1, STILL, ActuatorCommand(), (0.0, 0.0))
        n, _e = world.sensors.position_wander_ne_m
        wander.append(n)
        white.append(m.north_m - STILL.north_m - n)
    assert np.std(wander) == pytest.approx(preset.position_wander_m, rel=0.3)
    # what is left is the white part, held between fixes: its spread, and no slow part in it
    assert np.std(white) == pytest.approx(preset.position_white_m, rel=0.1)
    assert abs(np.mean(white)) < 0.05
    ideal = World(with_overrides(SimConfig(), sensors={"preset": "ideal"}))
    ideal.sensors.measure(1.0, STILL, ActuatorCommand(), (0.0, 0.0))
    assert ideal.sensors.position_wander_ne_m == (0.0, 0.0)
