"""Disturbance observer (eq. 10-12) and lateral drift filter: convergence, tracking lag, irregular dt, bad input."""

import math

import numpy as np
import pytest

from autopilot.config import HEU3, HEU3_PAPER
from autopilot.drift import DriftEstimator
from autopilot.nomoto import NomotoModel
from autopilot.observer import DisturbanceObserver, observer_gain


def _yaw_rate_run(model: NomotoModel, d_of_t, rudder_of_t, times):
    """Exact ZOH yaw-rate samples of r' = (-r + K delta)/T + d with d and delta held per interval."""
    r = [0.0]
    for k in range(len(times) - 1):
        dt = times[k + 1] - times[k]
        phi = math.exp(-dt / model.T)
        r.append(phi * r[-1] + (1 - phi) * (model.K * rudder_of_t(times[k]) + model.T * d_of_t(times[k])))
    return np.array(r)


def test_gain_from_convergence_time():
    assert observer_gain(2.0) == pytest.approx(math.log(50.0) / 2.0)


@pytest.mark.parametrize("model", [HEU3, HEU3_PAPER])
def test_converges_to_constant_disturbance_from_measured_r_only(model):
    times = np.arange(0.0, 10.0, 0.08)
    d_true = 0.7
    rudder = lambda t: 0.1 * math.sin(t)  # noqa: E731 - some excitation, the observer must not care
    r = _yaw_rate_run(model, lambda t: d_true, rudder, times)
    obs = DisturbanceObserver(model, convergence_time_s=2.0)
    estimates = []
    for k, t in enumerate(times):
        delta = rudder(times[k - 1]) if k else 0.0
        estimates.append(obs.update(r[k], delta, t - times[k - 1] if k else 0.0).disturbance)
    estimates = np.array(estimates)
    # the error falls to 2 % after the convergence time (measured from the first update with a previous sample)
    k_conv = int(np.searchsorted(times, 2.0 + 0.08))
    assert abs(estimates[k_conv] - d_true) <= 0.02 * d_true + 1e-9
    assert abs(estimates[-1] - d_true) < 1e-6


def test_irregular_sample_times_still_exact():
    rng = np.random.default_rng(1)
    times = np.cumsum(np.concatenate([[0.0], rng.uniform(0.02, 0.3, 80)]))
    r = _yaw_rate_run(HEU3, lambda t: -0.3, lambda t: 0.05, times)
    obs = DisturbanceObserver(HEU3, convergence_time_s=1.0)
    for k in range(len(times)):
        est = obs.update(r[k], 0.05, times[k] - times[k - 1] if k else 0.0)
        if k:
            assert est.measured == pytest.approx(-0.3, abs=1e-9)  # every interval recovers d exactly
            # and the filter is exact in continuous time: e1(t) = e1(0) exp(-l1 t) (eq. 12) whatever the steps
            assert est.disturbance == pytest.approx(-0.3 * (1.0 - math.exp(-obs.gain * (times[k] - times[0]))))
    assert obs.estimate == pytest.approx(-0.3, abs=1e-6)


def test_follows_slow_sinusoid_with_bounded_lag():
    w, amp, conv = 0.2, 1.0, 1.0
    times = np.arange(0.0, 60.0, 0.05)
    r = _yaw_rate_run(HEU3, lambda t: amp * math.sin(w * t), lambda t: 0.0, times)
    obs = DisturbanceObserver(HEU3, convergence_time_s=conv)
    est = np.array([obs.update(r[k], 0.0, 0.05 if k else 0.0).disturbance for k in range(len(times))])
    tail = times > 20.0
    error = est[tail] - amp * np.sin(w * times[tail])
    l1 = observer_gain(conv)
    # first-order filter: tracking error amplitude amp * w / sqrt(l1^2 + w^2) (+ half a sample of hold delay)
    bound = amp * w / math.sqrt(l1**2 + w**2) + amp * w * 0.05
    assert np.max(np.abs(error)) <= 1.05 * bound


def test_reset_forgets_previous_sample():
    obs = DisturbanceObserver(HEU3, convergence_time_s=1.0, initial_estimate=0.2)
    obs.update(0.0, 0.0, 0.0)
    obs.update(0.3, 0.0, 0.1)
    obs.reset()
    assert obs.estimate == 0.2
    assert obs.update(5.0, 0.0, 0.0).disturbance == 0.2  # first sample after reset only initialises


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"r": math.nan, "delta": 0.0, "dt": 0.1}, "yaw rate r must be finite"),
        ({"r": 0.0, "delta": math.inf, "dt": 0.1}, "rudder delta must be finite"),
        ({"r": 0.0, "delta": 0.0, "dt": 0.0}, "dt must be > 0"),
        ({"r": 0.0, "delta": 0.0, "dt": -0.1}, "dt must be > 0"),
    ],
)
def test_bad_observer_input(kwargs, message):
    obs = DisturbanceObserver(HEU3, convergence_time_s=1.0)
    obs.update(0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match=message):
        obs.update(**kwargs)


def test_bad_convergence_time():
    with pytest.raises(ValueError, match="convergence time must be > 0"):
        DisturbanceObserver(HEU3, convergence_time_s=0.0)


def test_drift_filter_recovers_cross_current_and_ignores_heading_motion():
    dt, speed, v_true = 0.1, 1.5, 0.2
    est = DriftEstimator(process_std=0.02, measurement_std_m=0.05)
    e = 3.0
    psi = 0.3
    for k in range(400):
        psi_next = 0.3 * math.cos(0.05 * (k + 1))
        e += dt * (speed * 0.5 * (math.sin(psi) + math.sin(psi_next)) + v_true)
        psi = psi_next
        out = est.update(e, psi, speed, dt if k else 0.0)
    assert out.drift_m_s == pytest.approx(v_true, abs=5e-3)
    assert out.cross_track_m == pytest.approx(e, abs=0.01)
    assert 0.0 < out.drift_std_m_s < 0.05


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"process_std": 0.0, "measurement_std_m": 0.05}, "process_std must be finite and > 0"),
        ({"process_std": 0.02, "measurement_std_m": math.nan}, "measurement_std_m must be finite and > 0"),
    ],
)
def test_bad_drift_filter_settings(kwargs, message):
    with pytest.raises(ValueError, match=message):
        DriftEstimator(**kwargs)


def test_drift_filter_is_the_kalman_filter_of_its_model():
    # the hand-written 2x2 filter against the textbook matrix form of the same model, on irregular steps
    dt_all = np.random.default_rng(4).uniform(0.02, 0.3, 60)
    q, r_std, p_v, speed = 0.03, 0.1, 0.5, 1.5
    est = DriftEstimator(process_std=q, measurement_std_m=r_std, initial_drift_std_m_s=p_v)
    e_meas = 2.0 + 0.15 * np.cumsum(dt_all) + 0.05 * np.sin(np.arange(60))
    psi = 0.2 * np.cos(0.3 * np.arange(61))
    est.update(2.0, psi[0], speed, 0.0)
    x, cov = np.array([2.0, 0.0]), np.diag([r_std**2, p_v**2])
    h = np.array([[1.0, 0.0]])
    for k, dt in enumerate(dt_all):
        f = np.array([[1.0, dt], [0.0, 1.0]])
        qd = q**2 * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])  # integrated random walk
        x = f @ x + np.array([dt * speed * 0.5 * (math.sin(psi[k]) + math.sin(psi[k + 1])), 0.0])
        cov = f @ cov @ f.T + qd
        gain = cov @ h.T / (h @ cov @ h.T + r_std**2)
        x = x + (gain * (e_meas[k] - x[0])).ravel()
        cov = (np.eye(2) - gain @ h) @ cov
        out = est.update(float(e_meas[k]), float(psi[k + 1]), speed, float(dt))
        assert out.cross_track_m == pytest.approx(x[0], abs=1e-12)
        assert out.drift_m_s == pytest.approx(x[1], abs=1e-12)
        assert out.drift_std_m_s == pytest.approx(math.sqrt(cov[1, 1]), rel=1e-9)
