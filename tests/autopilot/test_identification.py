"""K/T identification (eq. 23-27): the fit recovers known boats, the paper's method is worse, bad data refused."""

import math

import numpy as np
import pytest

from autopilot.config import HEU3
from autopilot.identification import (
    Method,
    RudderHold,
    fit_nomoto,
    heading_noise_std,
    identify,
    nomoto_response,
    paper_method,
    turning_circle_gain,
)
from autopilot.maneuver_log import IdentificationError, ManeuverLog, Unidentifiable, load_csv, save_csv
from autopilot.maneuver_simulation import ZigzagController, simulate_turning_circle, simulate_zigzag
from autopilot.nomoto import NomotoModel

SLOW_BOAT = NomotoModel(K=0.2, T=3.0, U=1.5)


def rel_error(estimate: float, true: float) -> float:
    return abs(estimate / true - 1.0)


BOATS = [pytest.param(HEU3, id="HEU3-physical"), pytest.param(SLOW_BOAT, id="K0.2-T3")]


@pytest.mark.parametrize("boat", BOATS)
@pytest.mark.parametrize("seed", [0, 1])
def test_fit_recovers_k_and_t_within_5_percent(boat, seed):
    log = simulate_zigzag(boat, noise_deg=0.5, seed=seed)
    result = identify(log)
    assert result.method is Method.OUTPUT_ERROR_FIT
    assert rel_error(result.K, boat.K) < 0.05
    assert rel_error(result.T, boat.T) < 0.05
    assert result.rms_residual_rad == pytest.approx(math.radians(0.5), rel=0.15)  # residual is the noise
    assert 0.0 < result.K_std < 0.02 * boat.K and 0.0 < result.T_std < 0.03 * boat.T
    assert result.n_samples == len(log) and result.warnings == ()
    assert abs(result.rudder_bias_rad) < math.radians(0.1)
    assert result.model(boat.U) == NomotoModel(result.K, result.T, boat.U)


def test_fit_finds_a_rudder_bias():
    """A rudder trimmed 2 degrees off: the fit returns it instead of bending K and T."""
    log = simulate_zigzag(SLOW_BOAT, seed=3)
    biased = ManeuverLog(log.time_s, log.heading_rad, log.rudder_rad - math.radians(2.0), log.yaw_rate_rad_s)
    result = fit_nomoto(biased)
    assert math.degrees(result.rudder_bias_rad) == pytest.approx(2.0, abs=0.2)
    assert rel_error(result.K, SLOW_BOAT.K) < 0.05 and rel_error(result.T, SLOW_BOAT.T) < 0.05


def test_paper_method_is_refused_under_noise_and_worse_than_the_fit_at_low_noise():
    turning = simulate_turning_circle(HEU3, noise_deg=0.5, seed=4)
    noisy = simulate_zigzag(HEU3, noise_deg=0.5, seed=4)
    with pytest.raises(IdentificationError, match="eq. 23-27 give T") as err:
        paper_method(noisy, turning_log=turning)
    assert err.value.reason is Unidentifiable.ILL_CONDITIONED
    # even 0.02 deg of noise biases eq. 27's T towards zero; the re-simulated model gives it away
    quiet = {"noise_deg": 0.02, "yaw_rate_noise_deg_s": 0.0, "seed": 5}
    zigzag, turning = simulate_zigzag(HEU3, **quiet), simulate_turning_circle(HEU3, **quiet)
    with pytest.raises(IdentificationError, match="misses the heading by .* beyond its 0.02 deg noise") as err:
        paper_method(zigzag, turning_log=turning)
    assert err.value.reason is Unidentifiable.ILL_CONDITIONED
    paper = paper_method(zigzag, turning_log=turning, max_model_error_rad=math.inf)  # the numbers it would give
    fit = fit_nomoto(zigzag)
    assert paper.method is Method.PAPER and paper.K > 0 and paper.T > 0
    assert rel_error(paper.T, HEU3.T) > 0.5 > 0.02 > rel_error(fit.T, HEU3.T)
    assert paper.rms_residual_rad > 10 * fit.rms_residual_rad


def test_paper_method_on_clean_data_is_close():
    clean = {"noise_deg": 0.0, "yaw_rate_noise_deg_s": 0.0}
    result = paper_method(simulate_zigzag(HEU3, **clean), turning_log=simulate_turning_circle(HEU3, **clean))
    assert rel_error(result.K, HEU3.K) < 0.02
    assert rel_error(result.T, HEU3.T) < 0.06
    assert "third difference" in result.warnings[0]
    assert math.degrees(result.rms_residual_rad) < 0.2


@pytest.mark.parametrize("noise_deg", [0.0, 0.1, 0.5, 2.0])
def test_heading_noise_is_estimated_from_the_data(noise_deg):
    log = simulate_zigzag(SLOW_BOAT, noise_deg=noise_deg, seed=13)
    assert math.degrees(heading_noise_std(log)) == pytest.approx(noise_deg, rel=0.15, abs=0.005)


@pytest.mark.parametrize("boat", BOATS)
def test_turning_circle_gain(boat):
    log = simulate_turning_circle(boat, duration_s=60.0, seed=6)
    result = turning_circle_gain(log)
    assert result.method is Method.TURNING_CIRCLE
    assert rel_error(result.K, boat.K) < 0.01
    assert 0.0 < result.K_std < 0.005 * boat.K
    assert math.isnan(result.T) and "not observable" in result.warnings[0]


def test_turning_circle_that_never_settles_is_refused():
    log = simulate_turning_circle(SLOW_BOAT, duration_s=8.0, seed=7)  # T = 3 s: still accelerating
    with pytest.raises(IdentificationError) as err:
        turning_circle_gain(log)
    assert err.value.reason is Unidentifiable.NOT_STEADY


def _log(n=200, dt=0.1, rudder=None, heading=None, rate=None):
    t = np.arange(n) * dt
    return ManeuverLog(t, np.zeros(n) if heading is None else heading, np.zeros(n) if rudder is None else rudder,
                       rate)  # fmt: skip


def _noise_only():
    """Zigzag rudder, but the heading is only noise: the boat did not answer (or the log is mixed up)."""
    base = simulate_zigzag(HEU3, seed=8)
    noise = np.random.default_rng(8).normal(0.0, math.radians(0.5), len(base))
    return ManeuverLog(base.time_s, noise, base.rudder_rad)


def _steady_turn():
    """Constant rudder from the first sample, the boat already turning steadily: T has no effect."""
    t = np.arange(400) * 0.1
    r = HEU3.K * math.radians(15.0)
    heading = np.mod(r * t + np.random.default_rng(9).normal(0, math.radians(0.5), t.size) + math.pi, 2 * math.pi)
    return ManeuverLog(t, heading - math.pi, np.full(t.size, math.radians(15.0)))


@pytest.mark.parametrize(
    "make,reason,message",
    [
        (lambda: _log(n=10, rudder=np.linspace(0, 0.2, 10)), Unidentifiable.TOO_SHORT, "10 samples"),
        (lambda: simulate_zigzag(HEU3, duration_s=4.0, seed=2), Unidentifiable.ILL_CONDITIONED, "standard error"),
        (lambda: _log(), Unidentifiable.NO_EXCITATION, "rudder stays at 0.00 deg"),
        (_steady_turn, Unidentifiable.NO_EXCITATION, "rudder stays at 15.00 deg"),
        (_noise_only, Unidentifiable.NOISE_ONLY, "does not respond"),
    ],
)
def test_fit_refuses_data_that_cannot_identify(make, reason, message):
    with pytest.raises(IdentificationError, match=message) as err:
        fit_nomoto(make())
    assert err.value.reason is reason
    assert isinstance(err.value, ValueError)


def test_steady_turn_still_gives_k_from_the_turning_circle():
    assert rel_error(turning_circle_gain(_steady_turn()).K, HEU3.K) < 0.01


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"time_s": [0.0, 0.1, 0.1, 0.3]}, r"sample 2 \(0.1 s\) does not come after sample 1"),
        ({"time_s": [0.0, 0.2, 0.1, 0.3]}, "time_s must increase strictly"),
        ({"heading_rad": [0.0, math.nan, 0.0, 0.0]}, r"heading_rad is not finite at sample 1 \(nan\)"),
        ({"rudder_rad": [0.0, 0.0, 0.0]}, "rudder_rad has 3 samples but time_s has 4"),
        ({"yaw_rate_rad_s": [0.0, 0.0, math.inf, 0.0]}, "yaw_rate_rad_s is not finite at sample 2"),
        ({"heading_rad": np.zeros((4, 1))}, "heading_rad must be 1-D"),
    ],
)
def test_malformed_logs_are_refused(kwargs, message):
    columns = {"time_s": [0.0, 0.1, 0.2, 0.3], "heading_rad": [0.0] * 4, "rudder_rad": [0.0] * 4} | kwargs
    with pytest.raises(IdentificationError, match=message) as err:
        ManeuverLog(**columns)
    assert err.value.reason is Unidentifiable.BAD_DATA


def test_paper_method_refuses_zero_rudder():
    with pytest.raises(IdentificationError, match="eq. 26") as err:
        paper_method(_log())
    assert err.value.reason is Unidentifiable.NO_EXCITATION


def test_csv_round_trip_and_errors(tmp_path):
    log = simulate_zigzag(SLOW_BOAT, duration_s=30.0, seed=10)
    path = tmp_path / "zigzag.csv"
    save_csv(log, path)
    back = load_csv(path)
    assert np.allclose(back.time_s, log.time_s) and np.allclose(back.rudder_rad, log.rudder_rad)
    assert np.allclose(back.heading_rad, log.heading_rad) and np.allclose(back.yaw_rate_rad_s, log.yaw_rate_rad_s)
    assert rel_error(fit_nomoto(back).K, fit_nomoto(log).K) < 1e-6
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,heading_deg,rudder_deg\n0,1,2\n0.1,x,2\n")
    with pytest.raises(IdentificationError, match=r"bad.csv:3: heading_deg: 'x' is not a number"):
        load_csv(bad)
    bad.write_text("time_s,heading_deg\n0,1\n")
    with pytest.raises(IdentificationError, match="bad.csv:1: missing column.s. rudder_deg"):
        load_csv(bad)
    bad.write_text("time_s,heading_deg,rudder_deg\n0,1,2\n0.1,1\n")  # a short row (found by mypy: float(None))
    with pytest.raises(IdentificationError, match=r"bad.csv:3: rudder_deg: missing \(the row is short\)"):
        load_csv(bad)


def test_response_matches_the_discrete_model_and_handles_uneven_sampling():
    """nomoto_response with a zero-order hold equals NomotoModel's exact ZOH step; uneven sampling agrees with
    the same signal sampled evenly."""
    boat = HEU3
    t = np.arange(0.0, 10.0, 0.08)
    delta = np.where(t < 2.0, 0.0, math.radians(15.0))
    psi, r = nomoto_response(t, delta, boat.K, boat.T, r0=0.01, hold=RudderHold.ZERO_ORDER)
    disc = boat.discretize(0.08)
    x = np.array([0.01, 0.0, 0.0])
    for k in range(t.size - 1):
        x = disc.step(x, float(delta[k]))
    assert x[0] == pytest.approx(r[-1], abs=1e-12) and x[1] == pytest.approx(psi[-1], abs=1e-12)
    ramp = np.clip((t - 2.0) / 0.96, 0.0, 1.0) * 0.3  # kinks at samples 25 and 37, which are kept
    even = nomoto_response(t, ramp, boat.K, boat.T)[0]
    picked = np.random.default_rng(0).choice(np.arange(1, t.size), 60, replace=False)
    keep = np.unique(np.r_[0, 25, 37, picked])
    uneven = nomoto_response(t[keep], ramp[keep], boat.K, boat.T)[0]
    assert np.allclose(uneven, even[keep], atol=1e-3)  # a piecewise-linear rudder is exact under a linear hold


def test_zigzag_controller_switches_at_the_heading_limits():
    law = ZigzagController(course_rad=math.pi - 0.1)  # course near the wrap: offsets computed across +/-pi
    assert law.command(math.pi - 0.1) == pytest.approx(math.radians(15))
    assert law.command(-math.pi + 0.2) < 0  # 17 degrees to starboard, across the wrap
    assert law.command(math.pi - 0.2) < 0
    assert law.command(math.pi - 0.1 - math.radians(15.5)) > 0
    log = simulate_zigzag(HEU3, duration_s=40.0, noise_deg=0.0)
    swing = np.degrees(np.unwrap(log.heading_rad))
    assert 15.0 < swing.max() < 25.0 and -25.0 < swing.min() < -15.0  # overshoot past the 15 degree switch
    assert set(np.round(np.degrees(log.rudder_rad[log.time_s > 5.0]))) >= {-15.0, 15.0}


@pytest.mark.parametrize("scale,flagged", [(1.0, False), (-1.0, True), (math.pi / 180.0, True)])
def test_fit_flags_a_yaw_rate_in_the_wrong_sign_or_unit(scale, flagged):
    log = simulate_zigzag(HEU3, seed=11)
    scaled = ManeuverLog(log.time_s, log.heading_rad, log.rudder_rad, log.yaw_rate_rad_s * scale)
    warnings = fit_nomoto(scaled).warnings
    assert (len(warnings) == 1 and f"{scale:.2f} times" in warnings[0]) if flagged else warnings == ()


def test_fit_on_unevenly_sampled_log():
    """Telemetry drops samples: the fit integrates each interval exactly, so a log with 30% of its samples lost
    still gives K and T within 5%."""
    log = simulate_zigzag(SLOW_BOAT, seed=12)
    keep = np.sort(np.random.default_rng(12).choice(len(log), int(0.7 * len(log)), replace=False))
    sparse = ManeuverLog(log.time_s[keep], log.heading_rad[keep], log.rudder_rad[keep])
    result = fit_nomoto(sparse)
    assert rel_error(result.K, SLOW_BOAT.K) < 0.05 and rel_error(result.T, SLOW_BOAT.T) < 0.05
    assert result.n_samples == keep.size


@pytest.mark.parametrize("boat", BOATS)
def test_fit_on_a_turning_circle_needs_the_bias_fixed(boat):
    """A turning circle has the rudder on one side only, so a rudder bias trades against K; with the bias fixed at
    zero the step into the turn gives K and T, and with it free the fit is either still right or refused."""
    log = simulate_turning_circle(boat, seed=1)
    fixed = fit_nomoto(log, fit_bias=False)
    assert rel_error(fixed.K, boat.K) < 0.05 and rel_error(fixed.T, boat.T) < 0.05
    try:
        free = fit_nomoto(log)
    except IdentificationError as err:
        assert err.reason is Unidentifiable.ILL_CONDITIONED
    else:
        assert rel_error(free.K, boat.K) < 0.05 and rel_error(free.T, boat.T) < 0.1
        assert free.K_std > 10 * fixed.K_std  # the bias makes K far less certain
