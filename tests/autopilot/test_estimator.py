"""autopilot.estimator: the Kalman filter between the measurements and the MPC; the issue's "must hold" claims on
the paper's scenario with noise, the filter's consistency with its own covariance, drift and gyro-bias recovery."""

import math

import numpy as np
import pytest
from scipy.stats import chi2

from autopilot.config import HEU3, HEU3_PAPER
from autopilot.controller_config import RECOMMENDED
from autopilot.estimator import PSI, B, D, E, PathEstimator, R, V, servo_mean
from autopilot.estimator_tuning import EstimatorTuning
from autopilot.follower import PathFollower
from autopilot.path import WaypointPath
from experiments.closed_loop import MpcPilot, YawDisturbance, compute_metrics, plant_step, sensor_model, simulate
from experiments.paper import NOISE, fig6_scenario
from tests.autopilot.test_follower import fly
from usvcore.angles import wrap_pi
from usvcore.sensors import GNSS, SENSOR_PRESETS, SensorModel, sensor_preset


def _paper_run(plant, noise, seed=0):
    scenario = fig6_scenario(120.0, plant, noise)
    scenario = type(scenario)(**{**scenario.__dict__, "noise": type(noise)(**{**noise.__dict__, "seed": seed})})
    pilot = MpcPilot(plant, RECOMMENDED, sensors=sensor_model(noise, RECOMMENDED.sample_time_s))
    run = simulate(scenario, pilot)
    assert run.fallbacks == 0
    return compute_metrics(run, band_m=0.5, after_s=60.0)


@pytest.mark.parametrize("plant", [HEU3_PAPER, HEU3], ids=["literal K", "physical K"])
@pytest.mark.parametrize("seed", [0, 1])
def test_noisy_paper_scenario_is_accurate_and_the_rudder_smooth(plant, seed):
    # 0.5 m on the cross-track error, 1 deg on the heading, 0.5 deg/s on the gyro, white at every 0.08 s sample;
    # before the estimator: 0.22 m (literal) and 0.38 m (physical) RMS with about 2,000 deg/min of rudder travel
    m = _paper_run(plant, NOISE, seed)
    assert m.rms_after_m <= 0.10, f"RMS after 60 s {m.rms_after_m:.3f} m"  # measured 0.06-0.07 m
    assert 60.0 * m.rudder_travel_deg_per_s <= 300.0, f"{60.0 * m.rudder_travel_deg_per_s:.0f} deg/min"  # 150-260


def test_without_noise_no_worse_than_before_the_estimator():
    from experiments.closed_loop import SensorNoise

    m = _paper_run(HEU3_PAPER, SensorNoise())
    assert m.rms_after_m <= 0.007  # measured 0.006 m (0.0067 m before)
    assert m.overshoot_m < 0.05 and m.settling_time_s < 12.0


# -- consistency: normalised estimation error squared (NEES) ----------------------------------------------------

NEES_SENSORS = SensorModel(
    "nees", position_white_m=0.5, velocity_std_m_s=0.05, heading_std_rad=math.radians(1.0),
    gyro_std_rad_s=math.radians(0.5), gyro_bias_rad_s=math.radians(0.5), gyro_bias_walk_rad_s_sqrt_s=math.radians(0.01),
    gnss_rate_hz=12.5,
)  # fmt: skip
NEES_TUNING = EstimatorTuning(sideslip_std_m_s=0.0)  # the truth below has no sideslip
CHECK_TIMES_S = (10.0, 20.0, 30.0, 40.0)


def _nees_run(seed: int) -> list[float]:
    """One Monte-Carlo run: a truth that follows the filter's own process model (random walks of the drift, the yaw
    disturbance and the gyro bias at the tuning's intensities), steered by a PD law on the estimate through a
    rate-limited servo; returns the NEES of (e, psi_bar, r, v, d, b) at ``CHECK_TIMES_S``."""
    rng = np.random.default_rng(seed)
    model, tuning, sensors = HEU3, NEES_TUNING, NEES_SENSORS
    k, t, u = model.K, model.T, model.U
    est = PathEstimator(model, sensors, tuning, rudder_limit_rad=0.6, rudder_rate_limit_rad_s=0.7)
    q_d = k / t * tuning.rudder_equivalent_walk_rad_sqrt_s
    truth = np.array([2.0, 0.1, 0.0, tuning.initial_drift_std_m_s * rng.normal(),
                      k / t * tuning.initial_rudder_equivalent_std_rad * rng.normal(),
                      sensors.gyro_bias_rad_s * rng.normal()])  # fmt: skip
    dt, sub = 0.08, 8
    h = dt / sub

    def measure(x):
        return (x[E] + sensors.position_white_m * rng.normal(), x[PSI] + sensors.heading_std_rad * rng.normal(),
                x[R] + x[B] + sensors.gyro_std_rad_s * rng.normal(),
                u * math.sin(x[PSI]) + x[V] + sensors.velocity_std_m_s * rng.normal())  # fmt: skip

    e_m, psi_m, r_m, _ = measure(truth)
    est.initialise(0.0, e_m, psi_m, r_m)
    servo, command, out = 0.0, 0.0, []
    for step in range(1, int(round(CHECK_TIMES_S[-1] / dt)) + 1):
        for _ in range(sub):  # the truth, finely integrated, with its servo and random walks
            servo += min(max(command - servo, -0.7 * h), 0.7 * h)
            e, psi, r, v, d, b = truth
            truth = truth + h * np.array([u * math.sin(psi) + v, r, (k * servo - r) / t + d, 0.0, 0.0, 0.0])
            truth += math.sqrt(h) * rng.normal(size=6) * np.array([
                tuning.cross_track_model_std, 0.0, tuning.yaw_rate_model_std, tuning.drift_walk_m_s_sqrt_s, q_d,
                sensors.gyro_bias_walk_rad_s_sqrt_s])  # fmt: skip
        time_s = step * dt
        est.predict(time_s, command)
        e_m, psi_m, r_m, lat_m = measure(truth)
        est.update_cross_track(e_m)
        est.update_heading_error(psi_m)
        est.update_yaw_rate(r_m)
        est.update_lateral_velocity(lat_m)
        x = est.x
        command = min(max(-(2.0 * x[PSI] + 0.2 * x[E] + 1.0 * x[R] + t * x[D] / k), -0.6), 0.6)
        if any(abs(time_s - c) < 1e-9 for c in CHECK_TIMES_S):
            error = (truth - x[:6]).copy()
            error[PSI] = math.remainder(error[PSI], 2.0 * math.pi)
            out.append(float(error @ np.linalg.solve(est.P[:6, :6], error)))
    return out


def test_estimation_errors_are_consistent_with_the_covariance():
    runs = 40
    nees = np.array([_nees_run(seed) for seed in range(runs)])  # (runs, checkpoints)
    average = nees.mean(axis=0)
    low, high = chi2.ppf([0.005, 0.995], 6 * runs) / runs  # 99 % two-sided bounds of the average over the runs
    assert np.all((average >= low) & (average <= high)), f"ANEES {np.round(average, 2)} outside [{low:.2f}, {high:.2f}]"


# -- drift and gyro bias ----------------------------------------------------------------------------------------


def test_follower_recovers_a_constant_drift_and_a_gyro_bias():
    path = WaypointPath.from_ne([(0.0, 0.0), (400.0, 0.0)])
    follower = PathFollower(path, HEU3, RECOMMENDED, GNSS.with_(position_wander_m=0.0), start_index=1)
    bias = math.radians(0.8)
    steps, rows = fly(follower, GNSS.with_(position_wander_m=0.0), start=(0.0, 0.0, 0.0, 0.0),
                      cross_current_east_m_s=0.2, gyro_bias_rad_s=bias, seed=3)  # fmt: skip
    late = [s for s, row in zip(steps, rows, strict=True) if row[0] > 60.0]
    assert len(late) > 100
    drift = np.array([s.estimate.drift_m_s + s.estimate.sideslip_m_s for s in late])
    assert np.mean(drift) == pytest.approx(0.2, abs=0.02)
    assert np.mean([s.estimate.gyro_bias_rad_s for s in late]) == pytest.approx(bias, abs=math.radians(0.1))
    assert np.sqrt(np.mean(rows[rows[:, 0] > 60.0, 4] ** 2)) < 0.35  # and it holds the line against the current


def test_the_paper_pilot_recovers_drift_and_disturbance_without_velocity():
    # only (r, psi_bar, e) measured (the paper's sensors): the drift shows through e' = U sin(psi_bar) + v
    from experiments.closed_loop import Scenario, SensorNoise

    scenario = Scenario(plant=HEU3, disturbance=YawDisturbance(bias=0.03), cross_current_m_s=0.2, duration_s=90.0,
                        noise=SensorNoise(math.radians(0.3), math.radians(0.5), 0.1, seed=2))  # fmt: skip
    pilot = MpcPilot(HEU3, RECOMMENDED, sensors=sensor_model(scenario.noise, 0.08))
    run = simulate(scenario, pilot)
    assert np.mean(run.drift_estimate_m_s[-200:]) == pytest.approx(0.2, abs=0.02)
    assert np.mean(run.disturbance_estimate[-200:]) == pytest.approx(0.03, abs=0.01)


# -- pieces -----------------------------------------------------------------------------------------------------


def test_prediction_integrates_the_yaw_channel_exactly():
    est = PathEstimator(HEU3, GNSS, EstimatorTuning(sideslip_std_m_s=0.0))
    est.initialise(0.0, 1.0, 0.0, 0.0)
    est.predict(0.8, 0.1)  # servo rate unlimited here: the rudder steps to 0.1
    state = plant_step(HEU3, np.array([0.0, 0.0, 1.0, 0.0]), 0.1, YawDisturbance(), 0.0, 0.0, 0.8, 400)
    assert est.x[R] == pytest.approx(state[0], rel=1e-9)
    assert est.x[PSI] == pytest.approx(state[1], rel=1e-9)
    assert est.x[E] == pytest.approx(state[2], abs=1e-4)  # first order in the heading change over 0.1 s steps


def test_servo_mean_follows_the_rate_limit():
    assert servo_mean(0.0, 0.3, 1.0, 0.1) == pytest.approx((0.05, 0.1))  # still moving: ramps
    assert servo_mean(0.0, 0.05, 1.0, 0.1) == pytest.approx((0.0375, 0.05))  # arrives after 0.05 s, then holds
    assert servo_mean(0.2, 0.2, 1.0, 0.1) == pytest.approx((0.2, 0.2))


def test_reframe_rotates_the_drift_and_keeps_the_covariance_symmetric_positive():
    est = PathEstimator(HEU3, GNSS)
    est.initialise(0.0, 0.5, 0.1, 0.0)
    est.x[V] = 0.2
    est.reframe(-3.0, -1.4, math.pi / 2, GNSS.position_std_m**2)
    assert est.x[E] == -3.0 and est.x[PSI] == pytest.approx(-1.4) and abs(est.x[V]) < 1e-12
    assert np.allclose(est.P, est.P.T) and np.all(np.linalg.eigvalsh(est.P) > -1e-12)
    assert est.P[V, V] >= EstimatorTuning().initial_drift_std_m_s ** 2  # the new across-track drift is unknown


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"drift_walk_m_s_sqrt_s": 0.0}, "estimator tuning drift_walk_m_s_sqrt_s must be finite and > 0, got 0.0"),
        ({"sideslip_std_m_s": -1.0}, "estimator tuning sideslip_std_m_s must be finite and >= 0, got -1.0"),
        ({"sideslip_time_s": math.nan}, "estimator tuning sideslip_time_s must be finite and > 0, got nan"),
    ],
)
def test_bad_tuning(kwargs, message):
    with pytest.raises(ValueError, match=message):
        EstimatorTuning(**kwargs)


def test_presets_and_bad_sensor_models():
    assert list(SENSOR_PRESETS) == ["ideal", "rtk", "gnss", "phone"]
    assert sensor_preset("gnss") is GNSS and SENSOR_PRESETS["ideal"].is_ideal and not GNSS.is_ideal
    stds = [SENSOR_PRESETS[n].position_std_m for n in ("rtk", "gnss", "phone")]
    assert stds == sorted(stds)  # better receivers, smaller errors
    with pytest.raises(ValueError, match="unknown sensor preset 'survey'; known: ideal, rtk, gnss, phone"):
        sensor_preset("survey")
    with pytest.raises(ValueError, match="sensor model 'x': heading_std_rad must be a finite number >= 0, got -1"):
        SensorModel("x", heading_std_rad=-1)
    with pytest.raises(ValueError, match="sensor model 'x': gnss_rate_hz must be > 0"):
        SensorModel("x", gnss_rate_hz=0.0)
    with pytest.raises(RuntimeError, match="predict before the estimator was initialised"):
        PathEstimator(HEU3, GNSS).predict(1.0, 0.0)


# -- unobservable states are held ----------------------------------------------------------------------------------


def _follower_run(plant, seed, ground_velocity):
    from dataclasses import replace

    from experiments.closed_loop import north_path, simulate_follower

    noise = replace(NOISE, seed=seed)
    sensors = sensor_model(noise, RECOMMENDED.sample_time_s).with_(velocity_std_m_s=0.05)
    follower = PathFollower(north_path(), plant, RECOMMENDED, sensors, 0.0, start_index=1)
    run = simulate_follower(fig6_scenario(120.0, plant, noise), follower, ground_velocity=ground_velocity)
    assert run.fallbacks == 0
    assert follower.estimator.sideslip_held is not ground_velocity
    return compute_metrics(run, band_m=0.5, after_s=60.0)


@pytest.mark.parametrize("plant", [HEU3_PAPER, HEU3], ids=["literal K", "physical K"])
def test_without_ground_velocity_the_sideslip_is_held_and_the_rudder_calm(plant):
    # the companion's whole step on the noisy paper scenario, with and without the ground velocity in the samples;
    # a free sideslip soaked up the position noise without it: 2.5x (literal) and 3.6x (physical) the rudder travel
    with_velocity = _follower_run(plant, 0, ground_velocity=True)
    without = _follower_run(plant, 0, ground_velocity=False)
    travel_ratio = without.rudder_travel_deg_per_s / with_velocity.rudder_travel_deg_per_s
    assert travel_ratio <= 1.2, f"rudder travel {travel_ratio:.2f}x with the ground velocity"  # 1.05 / 1.10
    # the same accuracy: measured 0.062 / 0.040 m (literal) and 0.067 / 0.045 m (physical) RMS after 60 s
    assert without.rms_after_m <= max(0.1, 1.6 * with_velocity.rms_after_m), (without, with_velocity)


def test_holding_the_sideslip_zeroes_it_and_releasing_restores_its_prior():
    est = PathEstimator(HEU3, GNSS)
    est.initialise(0.0, 1.0, 0.1)
    est.hold_sideslip(True)
    for k in range(1, 20):
        est.predict(0.1 * k, 0.05)
        est.update_measurements(1.0, 0.1, 0.0)
    assert est.x[6] == 0.0 and not est.P[6].any() and not est.P[:, 6].any()
    est.hold_sideslip(False)
    assert est.P[6, 6] == pytest.approx(EstimatorTuning().sideslip_std_m_s**2)
    est.update_lateral_velocity(0.3)
    assert est.x[6] != 0.0


def test_new_sensor_noise_keeps_the_state_and_changes_the_gain():
    from usvcore.sensors import RTK

    est = PathEstimator(HEU3, GNSS)
    est.initialise(0.0, 1.0, 0.1)
    est.predict(0.1, 0.0)
    x, p = est.x.copy(), est.P.copy()
    est.set_sensors(RTK)
    assert np.array_equal(est.x, x) and np.array_equal(est.P, p)
    est.update_cross_track(2.0)
    assert est.x[E] == pytest.approx(2.0, abs=0.05)  # a 2.8 cm fix outweighs the 0.85 m prior
    with pytest.raises(TypeError, match="SensorModel"):
        est.set_sensors("rtk")


# -- the cross-track uncertainty the crew sees (xte_sd_m) ---------------------------------------------------------


def _straight_run(sensors: SensorModel, seed: int, duration_s: float = 300.0) -> tuple[list[float], list[float],
                                                                                        list[float]]:  # fmt: skip
    """A boat holding a straight line 1.5 m off it (heading along it, no rudder) measured at the receiver's rate
    with its white noise and its Gauss-Markov wander (usvcore.sensors' model); returns, after 20 s, the estimate's
    error against the truth, its ``cross_track_std_m`` and sqrt(P_ee) at each fix."""
    rng = np.random.default_rng(seed)
    est = PathEstimator(HEU3, sensors, EstimatorTuning(sideslip_std_m_s=0.0))
    dt, true_e = 1.0 / sensors.gnss_rate_hz, 1.5
    phi = math.exp(-dt / sensors.position_wander_time_s)
    wander = sensors.position_wander_m * rng.normal()
    errors, band, filter_only = [], [], []
    est.initialise(0.0, true_e + wander + sensors.position_white_m * rng.normal(), 0.0)
    for k in range(1, int(duration_s / dt)):
        wander = phi * wander + sensors.position_wander_m * math.sqrt(1.0 - phi * phi) * rng.normal()
        est.predict(k * dt, 0.0)
        est.update_cross_track(true_e + wander + sensors.position_white_m * rng.normal())
        est.update_heading_error(sensors.heading_std_rad * rng.normal())
        est.update_yaw_rate(sensors.gyro_std_rad_s * rng.normal())
        if k * dt >= 20.0:
            estimate = est.estimate()
            errors.append(estimate.cross_track_m - true_e)
            band.append(estimate.cross_track_std_m)
            filter_only.append(math.sqrt(estimate.covariance[E, E]))
    return errors, band, filter_only


def test_the_cross_track_std_is_the_covariance_entry_and_the_receivers_wander():
    from usvcore.sensors import IDEAL, RTK

    for sensors in (GNSS, RTK, IDEAL, NEES_SENSORS):
        est = PathEstimator(HEU3, sensors)
        est.initialise(0.0, 1.0, 0.05)
        for k in range(1, 50):
            est.predict(0.1 * k, 0.0)
            est.update_cross_track(1.0)
        estimate = est.estimate()
        assert estimate.cross_track_std_m == pytest.approx(math.hypot(math.sqrt(est.P[E, E]),
                                                                      sensors.position_wander_m), rel=1e-12)
    assert NEES_SENSORS.position_wander_m == 0.0  # white noise only: the filter's own sqrt(P_ee)


@pytest.mark.parametrize("sensors", [GNSS, NEES_SENSORS], ids=["gnss (wander)", "white"])
def test_the_band_covers_the_true_cross_track_error_as_a_one_sigma_band(sensors):
    """About 68 % of the estimate's errors within its 1-sigma band and nearly all within 3 sigma, over runs long
    against the wander's minute; without the wander (sqrt(P_ee) alone) an ordinary GNSS's band would cover
    a fraction of them (measured over these runs: gnss 0.65 within 1 sigma, 0.99 within 3; sqrt(P_ee) alone 0.09
    and 0.30; white noise 0.74 and 1.0)."""
    errors, band, filter_only = [], [], []
    for seed in range(6 if sensors.position_wander_m > 0.0 else 2):  # the wander's minute needs long runs
        e, b, f = _straight_run(sensors, seed)
        errors += e
        band += b
        filter_only += f
    z = np.abs(np.array(errors)) / np.array(band)
    within1, within3 = float(np.mean(z <= 1.0)), float(np.mean(z <= 3.0))
    assert 0.5 <= within1 <= 0.85 and within3 >= 0.97, (within1, within3)
    if sensors.position_wander_m > 0.0:
        alone = float(np.mean(np.abs(np.array(errors)) <= np.array(filter_only)))
        assert alone < 0.4, alone


def test_the_band_narrows_with_a_regained_fix_only_as_fast_as_the_estimate_takes_it_in():
    from usvcore.sensors import RTK

    est = PathEstimator(HEU3, GNSS)
    est.initialise(0.0, 0.0, 0.0)
    for k in range(1, 100):
        est.predict(0.2 * k, 0.0)
        est.update_cross_track(0.0)
    before = est.estimate().cross_track_std_m
    est.set_sensors(RTK, ramp_s=10.0)
    start = est.estimate().cross_track_std_m
    widths = []
    for k in range(1, 150):
        est.predict(20.0 + 0.1 * k, 0.0)
        est.update_cross_track(0.0)
        widths.append(est.estimate().cross_track_std_m)
    # the estimate still holds the old fixes' wander: not the regained fix's 3 cm at once (the band scales with the
    # position noise counted along the ramp and RTK's wander is a smaller share of its noise: 0.69 of 0.87 m)
    assert 0.7 * before < start <= before
    assert all(a >= b - 1e-9 for a, b in zip(widths[:90], widths[1:91], strict=False))  # narrowing along the ramp
    assert widths[-1] == pytest.approx(math.hypot(math.sqrt(est.P[E, E]), RTK.position_wander_m), rel=1e-9)
    assert widths[-1] < 0.05 and widths[20] > 0.2  # 3 cm at the end, 0.3 m 2 s into the 10 s ramp (measured)


def _sequential_updates(est, x, p, measurements):
    """The textbook scalar EKF updates one after another (x += k nu, P -= k (P h)^T, k = P h / s), each linearised
    at the estimate the previous ones left, the heading error wrapped after each: what update_measurements must
    equal."""
    x, p = x.copy(), p.copy()
    u = est.speed_m_s
    for kind, value, variance in measurements:
        h = np.zeros(7)
        if kind == "e":
            h[E], innovation = 1.0, value - x[E]
        elif kind == "psi":
            h[PSI], innovation = 1.0, wrap_pi(value - x[PSI])
        elif kind == "gyro":
            h[R] = h[B] = 1.0
            innovation = value - (x[R] + x[B])
        else:
            h[PSI], h[V], h[6] = u * math.cos(x[PSI]), 1.0, 1.0
            innovation = value - (u * math.sin(x[PSI]) + x[V] + x[6])
        ph = p @ h
        s = h @ ph + variance
        x = x + ph / s * innovation
        x[PSI] = wrap_pi(x[PSI])
        p = p - np.outer(ph / s, ph)
    return x, p


@pytest.mark.parametrize("seed", range(6))
def test_the_fused_measurement_update_equals_the_sequential_scalar_updates(seed):
    rng = np.random.default_rng(seed)
    est = PathEstimator(HEU3, GNSS)
    est.initialise(0.0, 0.0, 0.0)
    est.set_speed(1.0 + rng.random())
    a = rng.normal(size=(7, 7))
    p = a @ a.T * 0.1 + 0.01 * np.eye(7)
    x = rng.normal(0.0, [1.0, 0.5, 0.1, 0.2, 0.05, 0.01, 0.1])
    if seed == 0:
        x[PSI] = math.pi - 1e-3  # the update moves the heading error across +/- pi: it stays wrapped
    values = {"e": rng.normal(), "psi": wrap_pi(x[PSI] + rng.normal(0.0, 0.3)), "gyro": rng.normal(0.0, 0.1),
              "vel": rng.normal(0.0, 0.5)}  # fmt: skip
    present = [k for k in values if seed < 2 or rng.random() < 0.6]  # all four, or a subset in the fixed order
    scales = {"e": 1.0 + 3.0 * rng.random(), "vel": 1.0 + rng.random()}
    variances = {"e": est._r_e * scales["e"], "psi": est._r_psi, "gyro": est._r_r, "vel": est._r_vel * scales["vel"]}
    est.x, est.P = x.copy(), p.copy()
    given = {k: values[k] if k in present else None for k in values}
    est.update_measurements(given["e"], given["psi"], given["gyro"], given["vel"], cross_track_scale=scales["e"],
                            lateral_velocity_scale=scales["vel"])  # fmt: skip
    expected_x, expected_p = _sequential_updates(est, x, p, [(k, values[k], variances[k]) for k in present])
    assert np.allclose(est.x, expected_x, rtol=0.0, atol=1e-12), (present, est.x - expected_x)
    assert np.allclose(est.P, expected_p, rtol=0.0, atol=1e-12), present
    assert np.array_equal(est.P, est.P.T)  # a symmetric P stays exactly symmetric
    if seed == 0:
        assert -math.pi < est.x[PSI] <= math.pi and abs(abs(est.x[PSI]) - math.pi) < 0.5


def test_one_measurement_alone_is_the_same_update():
    est = PathEstimator(HEU3, GNSS)
    est.initialise(0.0, 0.5, 0.1)
    est.predict(0.1, 0.02)
    x, p = est.x.copy(), est.P.copy()
    nis = est.update_lateral_velocity(0.3, 2.0)
    expected_x, expected_p = _sequential_updates(est, x, p, [("vel", 0.3, est._r_vel * 2.0)])
    assert np.allclose(est.x, expected_x, rtol=0.0, atol=1e-12) and np.allclose(est.P, expected_p, atol=1e-12)
    h = np.array([0.0, est.speed_m_s * math.cos(x[PSI]), 0.0, 1.0, 0.0, 0.0, 1.0])
    nu = 0.3 - est.speed_m_s * math.sin(x[PSI]) - x[V] - x[6]
    assert nis == pytest.approx(nu * nu / (h @ p @ h + est._r_vel * 2.0), rel=1e-12)


def test_the_sideslip_prior_narrows_with_a_precise_position_and_follows_a_fix_change():
    """An RTK-class position hands the hull's steady sway to the drift (a narrow sideslip prior); a coarser one keeps
    the wide prior, also when the fix changes mid-run (set_sensors)."""
    tuning = EstimatorTuning()
    assert tuning.sideslip_std_for(SENSOR_PRESETS["rtk"].position_std_m) == tuning.precise_sideslip_std_m_s
    assert tuning.sideslip_std_for(SENSOR_PRESETS["ideal"].position_std_m) == tuning.precise_sideslip_std_m_s
    assert tuning.sideslip_std_for(GNSS.position_std_m) == tuning.sideslip_std_m_s
    assert EstimatorTuning(sideslip_std_m_s=0.0).sideslip_std_for(0.0) == 0.0  # removed stays removed
    est = PathEstimator(HEU3, GNSS, tuning)
    assert est.P[-1, -1] == pytest.approx(tuning.sideslip_std_m_s**2)
    est.set_sensors(SENSOR_PRESETS["rtk"])
    est.reset()
    assert est.P[-1, -1] == pytest.approx(tuning.precise_sideslip_std_m_s**2)
    with pytest.raises(ValueError, match="precise_sideslip_std_m_s"):
        EstimatorTuning(precise_sideslip_std_m_s=-1.0)
