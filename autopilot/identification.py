"""Identification of the Nomoto indices K and T from turning-circle and zigzag logs (section IV, eq. 23-27).

Model (eq. 5, no disturbance):  T psi'' + psi' = K (delta + b),  b an optional rudder bias (a trimmed-off rudder).

Three estimators, one result type (:class:`IdentificationResult`):

- :func:`fit_nomoto` (the default, :func:`identify`): output-error least squares. The rudder is held between
  samples (zero-order hold) and the model is integrated exactly; K, T, the initial yaw rate, the initial heading and
  the rudder bias are fitted to the measured (unwrapped) heading. For a fixed T the heading is linear in the other
  four, so T is found first by a scalar search (variable projection), then all five are refined together with
  ``scipy.optimize.least_squares``; standard errors come from the Jacobian at the optimum.
- :func:`paper_method`: the paper's per-sample estimate. Central differences give psi' (eq. 23) and psi''
  (eq. 24; eq. 25 as printed is a third difference, so the second difference of eq. 24 is used). K = psi'/delta
  (eq. 26) holds in a steady turn, T = (K delta - psi')/psi'' (eq. 27) needs a non-zero yaw acceleration, and both
  are averaged. Samples with small |delta| or |psi''| are skipped. Heading noise is divided by h^2 in psi'', which
  biases T towards zero: already at 0.1 degree of noise T comes out about 95% low (benchmarks/bench_identification),
  so an estimate whose re-simulated model misses the measured heading is refused. Offered for comparison.
- :func:`turning_circle_gain`: K = r_ss / delta from the steady part of a turning circle (T is not observable
  there and is reported as NaN with a warning).

The heading is what every boat logs, so the estimators use it; a logged yaw rate (gyro) is optional and, when
present, is checked against the fitted model (a warning names a gyro in the wrong unit or sign).

The log and its CSV form are ``autopilot.maneuver_log``; data that cannot identify the model raise its
``IdentificationError`` (a ValueError) carrying an ``Unidentifiable`` reason: no result is returned for it, ever.
The maneuvers themselves (``ZigzagController``, ``simulate_zigzag``, ``simulate_turning_circle``) are
``autopilot.maneuver_simulation``.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from autopilot.maneuver_log import IdentificationError, ManeuverLog, Unidentifiable
from autopilot.nomoto import NomotoModel

#: fewest samples any estimator accepts
MIN_SAMPLES = 20
#: the rudder must move by more than this (rad) for the fit to see a response (about 1 degree)
MIN_RUDDER_EXCITATION_RAD = math.radians(1.0)


class Method(enum.Enum):
    OUTPUT_ERROR_FIT = "output-error least-squares fit"
    PAPER = "paper eq. 23-27 (per-sample differences, averaged)"
    TURNING_CIRCLE = "steady turning circle, K = r_ss / delta"


@dataclass(frozen=True)
class IdentificationResult:
    """Identified Nomoto indices with their quality.

    K (1/s), T (s) and their standard errors ``K_std``, ``T_std`` (from the fit's Jacobian, or the spread of the
    per-sample values for the paper's method); ``rms_residual_rad`` is the RMS heading error of the identified model
    re-simulated on the log; ``rudder_bias_rad`` the fitted rudder offset b (0 when not fitted).
    """

    K: float
    T: float
    method: Method
    rms_residual_rad: float
    K_std: float
    T_std: float
    n_samples: int
    rudder_bias_rad: float = 0.0
    warnings: tuple[str, ...] = field(default=())

    def model(self, U: float) -> NomotoModel:
        """The identified boat at cruise speed ``U`` (m/s)."""
        return NomotoModel(K=self.K, T=self.T, U=U)


# --- the exact ZOH response -----------------------------------------------------------------------------------


class RudderHold(enum.Enum):
    """How the rudder moves between two logged samples."""

    ZERO_ORDER = "held at the sample's value (a commanded step)"
    LINEAR = "linear from one sample to the next (a measured servo position)"


def nomoto_response(
    time_s: np.ndarray, rudder_rad: np.ndarray, K: float, T: float, *, r0: float = 0.0, psi0: float = 0.0,
    bias_rad: float = 0.0, hold: RudderHold = RudderHold.LINEAR,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Heading and yaw rate of T r' + r = K (delta + b), psi' = r, integrated exactly between samples.

    With u = K (delta + b), a = exp(-h/T), du = u(k+1) - u(k) (0 for a zero-order hold) and c = 1 - T (1 - a)/h:

        r(k+1)   = a r(k) + (1 - a) u(k) + c du
        psi(k+1) = psi(k) + T (1 - a) r(k) + (h - T (1 - a)) u(k) + (h/2 - T + T^2 (1 - a)/h) du

    A linear hold matters: a rate-limited rudder read at 10 Hz, treated as a step, looks half a sample early, which
    biases a 0.4 s time constant by about 15%. Uniform sampling uses a linear filter, otherwise a loop.
    """
    from scipy.signal import lfilter  # imported here: scipy.signal costs seconds, and a CLI's --help needs none

    h = np.diff(time_s)
    u_all = K * (rudder_rad + bias_rad)
    u = u_all[:-1]
    du = np.diff(u_all) if hold is RudderHold.LINEAR else np.zeros_like(u)
    n = time_s.size
    r = np.empty(n)
    r[0] = r0
    one_minus_a = -np.expm1(-h / T)
    drive = one_minus_a * u + (1.0 - T * one_minus_a / h) * du
    if n > 1 and np.ptp(h) <= 1e-9 * h[0]:
        a = 1.0 - float(one_minus_a[0])
        r[1:], _ = lfilter([1.0], [1.0, -a], drive, zi=[a * r0])
    else:
        a_k = 1.0 - one_minus_a
        for k in range(n - 1):
            r[k + 1] = a_k[k] * r[k] + drive[k]
    dpsi = T * one_minus_a * r[:-1] + (h - T * one_minus_a) * u + (h / 2.0 - T + T * T * one_minus_a / h) * du
    psi = np.empty(n)
    psi[0] = psi0
    np.cumsum(dpsi, out=psi[1:])
    psi[1:] += psi0
    return psi, r


# --- checks shared by the estimators -------------------------------------------------------------------------


def _check_length(log: ManeuverLog) -> None:
    if len(log) < MIN_SAMPLES:
        raise IdentificationError(Unidentifiable.TOO_SHORT, f"{len(log)} samples, at least {MIN_SAMPLES} are needed")


def _unwrapped(log: ManeuverLog) -> np.ndarray:
    return np.unwrap(log.heading_rad)


def _check_rudder_steps(log: ManeuverLog) -> None:
    span = float(np.ptp(log.rudder_rad))
    if span <= MIN_RUDDER_EXCITATION_RAD:
        level = math.degrees(float(np.mean(log.rudder_rad)))
        raise IdentificationError(
            Unidentifiable.NO_EXCITATION,
            f"the rudder stays at {level:.2f} deg (range {math.degrees(span):.2f} deg): without a rudder step T cannot "
            "be identified (a zigzag or a turning circle entered from straight running is needed; "
            "turning_circle_gain gives K from a steady turn)",
        )


# --- output-error fit -----------------------------------------------------------------------------------------


def fit_nomoto(
    log: ManeuverLog,
    *,
    fit_bias: bool = True,
    hold: RudderHold = RudderHold.LINEAR,
    max_relative_std: float = 0.1,
    min_explained: float = 0.5,
) -> IdentificationResult:
    """Output-error least-squares fit of K, T (and initial yaw rate, initial heading, rudder bias) to the heading.

    The rudder bias needs the rudder on both sides (a zigzag); in a turning circle it trades against K, so fit one
    with ``fit_bias=False``. Raises IdentificationError unless the log has a rudder step, the model explains at
    least ``min_explained`` of the heading's variance (else NOISE_ONLY), and both K and T have standard errors below
    ``max_relative_std`` of their values (else ILL_CONDITIONED).
    """
    from scipy.optimize import least_squares, minimize_scalar  # imported here, as in nomoto_response

    _check_length(log)
    _check_rudder_steps(log)
    t, delta, psi_meas = log.time_s, log.rudder_rad, _unwrapped(log)
    n = len(log)

    def basis(T: float) -> np.ndarray:
        """Columns whose weights are [K, K b, r0, psi0] for a fixed T (the heading is linear in them)."""
        cols = [nomoto_response(t, delta, 1.0, T, hold=hold)[0]]
        if fit_bias:
            cols.append(nomoto_response(t, np.ones(n), 1.0, T)[0])
        cols.append(nomoto_response(t, np.zeros(n), 1.0, T, r0=1.0)[0])
        cols.append(np.ones(n))
        return np.column_stack(cols)

    def projected_cost(log_T: float) -> float:
        x = basis(math.exp(log_T))
        theta, *_ = np.linalg.lstsq(x, psi_meas, rcond=None)
        return float(np.sum((psi_meas - x @ theta) ** 2))

    h_min = float(np.min(np.diff(t)))
    lo, hi = math.log(h_min / 4.0), math.log(max(log.duration_s, 10.0 * h_min))
    grid = np.linspace(lo, hi, 40)
    costs = [projected_cost(g) for g in grid]
    best = int(np.argmin(costs))
    if best in (0, grid.size - 1):
        raise IdentificationError(
            Unidentifiable.ILL_CONDITIONED,
            f"the best time constant lies at the edge of the searched range {math.exp(lo):.3g}..{math.exp(hi):.3g} s",
        )
    search = minimize_scalar(projected_cost, bounds=(grid[best - 1], grid[best + 1]), method="bounded")
    T0 = math.exp(search.x)
    theta, *_ = np.linalg.lstsq(basis(T0), psi_meas, rcond=None)
    K0 = float(theta[0])
    if fit_bias:
        b0 = float(theta[1]) / K0 if K0 != 0.0 else 0.0
        r00, psi00 = float(theta[2]), float(theta[3])
    else:
        b0, r00, psi00 = 0.0, float(theta[1]), float(theta[2])

    def residual(p: np.ndarray) -> np.ndarray:
        K, log_T, r0, psi0 = p[:4]
        b = p[4] if fit_bias else 0.0
        psi: np.ndarray = nomoto_response(t, delta, K, math.exp(log_T), r0=r0, psi0=psi0, bias_rad=b, hold=hold)[0]
        error: np.ndarray = psi - psi_meas
        return error

    p0 = np.array([K0, math.log(T0), r00, psi00] + ([b0] if fit_bias else []))
    sol = least_squares(residual, p0, x_scale="jac", method="lm")
    p = sol.x
    res = sol.fun
    dof = n - p.size
    rms = float(np.sqrt(np.mean(res**2)))
    variance = float(np.var(psi_meas))
    explained = 1.0 - float(np.mean(res**2)) / variance if variance > 0.0 else 0.0
    K, T = float(p[0]), math.exp(float(p[1]))
    if explained < min_explained:
        raise IdentificationError(
            Unidentifiable.NOISE_ONLY,
            f"the fitted model explains {100 * explained:.0f}% of the heading variance (RMS residual "
            f"{math.degrees(rms):.2f} deg); the heading does not respond to the rudder",
        )
    jac = sol.jac
    try:
        cov = np.linalg.inv(jac.T @ jac) * float(res @ res) / dof
    except np.linalg.LinAlgError:
        raise IdentificationError(Unidentifiable.ILL_CONDITIONED, "the fit's Jacobian is singular") from None
    K_std = math.sqrt(max(cov[0, 0], 0.0))
    T_std = T * math.sqrt(max(cov[1, 1], 0.0))  # delta method: T = exp(log T)
    for name, value, std in (("K", K, K_std), ("T", T, T_std)):
        if not (math.isfinite(value) and math.isfinite(std)) or std > max_relative_std * abs(value):
            raise IdentificationError(
                Unidentifiable.ILL_CONDITIONED,
                f"{name} = {value:.4g} with standard error {std:.3g} (over {100 * max_relative_std:.0f}% of it)",
            )
    warnings = []
    if not sol.success:
        warnings.append(f"least_squares stopped: {sol.message}")
    b = float(p[4]) if fit_bias else 0.0
    if log.yaw_rate_rad_s is not None:
        warnings.extend(_check_yaw_rate(log, K, T, float(p[2]), b, hold))
    return IdentificationResult(K=K, T=T, method=Method.OUTPUT_ERROR_FIT, rms_residual_rad=rms, K_std=K_std,
                                T_std=T_std, n_samples=n, rudder_bias_rad=b, warnings=tuple(warnings))  # fmt: skip


def _check_yaw_rate(log: ManeuverLog, K: float, T: float, r0: float, bias: float, hold: RudderHold) -> list[str]:
    """Compare the logged yaw rate with the fitted model's: a gyro in the wrong unit or sign shows as a gain."""
    r_model = nomoto_response(log.time_s, log.rudder_rad, K, T, r0=r0, bias_rad=bias, hold=hold)[1]
    power = float(r_model @ r_model)
    if power == 0.0:
        return []
    gain = float(log.yaw_rate_rad_s @ r_model) / power
    if abs(gain - 1.0) > 0.1:
        return [f"the logged yaw rate is {gain:.2f} times the heading's rate of turn: check its unit and sign"]
    return []


def _rms_with_free_start(log: ManeuverLog, K: float, T: float) -> float:
    """RMS heading residual of the model (K, T) on ``log``, its initial yaw rate and heading fitted (linear)."""
    t, psi_meas = log.time_s, _unwrapped(log)
    forced = nomoto_response(t, log.rudder_rad, K, T)[0]
    x = np.column_stack([nomoto_response(t, np.zeros(len(log)), 1.0, T, r0=1.0)[0], np.ones(len(log))])
    theta, *_ = np.linalg.lstsq(x, psi_meas - forced, rcond=None)
    return float(np.sqrt(np.mean((psi_meas - forced - x @ theta) ** 2)))


# --- the paper's method ---------------------------------------------------------------------------------------


def central_differences(log: ManeuverLog) -> tuple[np.ndarray, np.ndarray]:
    """psi' (eq. 23) and psi'' (eq. 24) at the interior samples 1..n-2 of a uniformly sampled log."""
    t = log.time_s
    h = np.diff(t)
    if np.ptp(h) > 1e-6 * h[0]:
        raise IdentificationError(Unidentifiable.BAD_DATA, "eq. 23-24 need uniform sampling; resample the log")
    step = float(h[0])
    phi = _unwrapped(log)
    rate = (phi[2:] - phi[:-2]) / (2.0 * step)
    accel = (phi[2:] - 2.0 * phi[1:-1] + phi[:-2]) / step**2
    return rate, accel


def heading_noise_std(log: ManeuverLog) -> float:
    """Heading measurement noise (rad, one sigma) estimated from the data alone.

    The fourth difference psi(k+2) - 4 psi(k+1) + 6 psi(k) - 4 psi(k-1) + psi(k-2) removes the smooth motion and
    multiplies white noise variance by 70; its median absolute value (robust to the few samples at rudder steps)
    / 0.6745 / sqrt(70) estimates sigma.
    """
    phi = _unwrapped(log)
    if phi.size < 5:
        raise IdentificationError(Unidentifiable.TOO_SHORT, f"{phi.size} samples, at least 5 are needed")
    d4 = phi[4:] - 4.0 * phi[3:-1] + 6.0 * phi[2:-2] - 4.0 * phi[1:-3] + phi[:-4]
    return float(np.median(np.abs(d4)) / 0.6745 / math.sqrt(70.0))


def _enough(use: np.ndarray, what: str) -> np.ndarray:
    """``use`` if it selects at least MIN_SAMPLES samples, else NO_EXCITATION naming ``what`` was too rare."""
    if use.sum() < MIN_SAMPLES:
        raise IdentificationError(Unidentifiable.NO_EXCITATION, f"only {int(use.sum())} samples with {what}")
    return use


def _mean_and_std_error(samples: np.ndarray) -> tuple[float, float]:
    return float(np.mean(samples)), float(np.std(samples) / math.sqrt(samples.size))


def paper_method(
    log: ManeuverLog, *, turning_log: ManeuverLog | None = None, min_rudder_rad: float = math.radians(5.0),
    min_yaw_accel_rad_s2: float = 0.02, max_relative_std: float = 0.5, max_model_error_rad: float = math.radians(1.0),
) -> IdentificationResult:  # fmt: skip
    """The paper's per-sample estimate (eq. 23-27), averaged.

    K = psi'/delta (eq. 26) is averaged over the samples of ``turning_log`` (the turning test; default ``log``)
    with |delta| >= ``min_rudder_rad``; with that K, T = (K delta - psi')/psi'' (eq. 27) is averaged over the
    samples of ``log`` with |psi''| >= ``min_yaw_accel_rad_s2``. (Eq. 27 with the per-sample K of eq. 26 would be
    identically zero, so K must come first.) Refuses a result that is not positive and finite, whose standard
    error exceeds ``max_relative_std`` of it, or whose model, re-simulated on ``log``, misses the heading by more
    than ``max_model_error_rad`` beyond the heading noise (:func:`heading_noise_std`). The last check matters: the
    noise in the denominator psi'' biases T towards zero while the scatter still looks moderate.
    """
    _check_length(log)
    k_log = log if turning_log is None else turning_log
    _check_length(k_log)
    k_rate, _ = central_differences(k_log)
    k_delta = k_log.rudder_rad[1:-1]
    use = _enough(np.abs(k_delta) >= min_rudder_rad, f"|rudder| >= {math.degrees(min_rudder_rad):.1f} deg for eq. 26")
    K, K_std = _mean_and_std_error(k_rate[use] / k_delta[use])

    rate, accel = central_differences(log)
    delta = log.rudder_rad[1:-1]
    use = _enough(np.abs(accel) >= min_yaw_accel_rad_s2, f"|psi''| >= {min_yaw_accel_rad_s2} rad/s^2 for eq. 27")
    T, T_std = _mean_and_std_error((K * delta[use] - rate[use]) / accel[use])
    for name, value, std in (("K", K, K_std), ("T", T, T_std)):
        if not (math.isfinite(value) and value > 0.0):
            raise IdentificationError(Unidentifiable.ILL_CONDITIONED, f"eq. 23-27 give {name} = {value:.4g}")
        if std > max_relative_std * value:
            raise IdentificationError(
                Unidentifiable.ILL_CONDITIONED,
                f"eq. 23-27 give {name} = {value:.4g} with standard error {std:.3g} (the per-sample values scatter; "
                "heading noise is amplified by 1/h^2 in psi'')",
            )
    rms = _rms_with_free_start(log, K, T)
    noise = heading_noise_std(log)
    model_error = math.sqrt(max(rms * rms - noise * noise, 0.0))
    if model_error > max_model_error_rad:
        raise IdentificationError(
            Unidentifiable.ILL_CONDITIONED,
            f"eq. 23-27 give K = {K:.4g}, T = {T:.4g}, whose model misses the heading by "
            f"{math.degrees(model_error):.2f} deg RMS beyond its {math.degrees(noise):.2f} deg noise (limit "
            f"{math.degrees(max_model_error_rad):.2f} deg): the heading noise divided by h^2 in psi'' swamps eq. 27",
        )
    warnings = ("eq. 25 as printed is a third difference; psi'' from the second difference of eq. 24",)
    return IdentificationResult(K=K, T=T, method=Method.PAPER, rms_residual_rad=rms, K_std=K_std, T_std=T_std,
                                n_samples=len(log), warnings=warnings)  # fmt: skip


# --- steady turning circle ------------------------------------------------------------------------------------


def turning_circle_gain(
    log: ManeuverLog, *, steady_fraction: float = 0.5, min_rudder_rad: float = math.radians(5.0),
    max_rate_change: float = 0.05,
) -> IdentificationResult:  # fmt: skip
    """K = r_ss / delta from the last ``steady_fraction`` of a turning-circle log.

    r_ss is the slope of the unwrapped heading over that window (least squares; less noisy than differencing).
    Refuses a window where the rudder moves, is below ``min_rudder_rad``, or where the yaw rate of its two halves
    differs by more than ``max_rate_change`` (relative: NOT_STEADY). T is NaN: a steady turn does not show it.
    """
    _check_length(log)
    if not 0.0 < steady_fraction <= 1.0:
        raise ValueError(f"steady_fraction must be in (0, 1], got {steady_fraction!r}")
    start = int(len(log) * (1.0 - steady_fraction))
    window = log.slice(start, len(log))
    _check_length(window)
    delta = window.rudder_rad
    if np.ptp(delta) > MIN_RUDDER_EXCITATION_RAD or abs(float(np.mean(delta))) < min_rudder_rad:
        raise IdentificationError(
            Unidentifiable.NO_EXCITATION,
            f"the rudder over the steady window is {math.degrees(float(np.mean(delta))):.2f} deg "
            f"(range {math.degrees(float(np.ptp(delta))):.2f} deg); a constant rudder of at least "
            f"{math.degrees(min_rudder_rad):.1f} deg is needed",
        )
    t, psi = window.time_s, _unwrapped(window)
    x = np.column_stack([t - t[0], np.ones(t.size)])
    theta, ssr, *_ = np.linalg.lstsq(x, psi, rcond=None)
    half = t.size // 2
    rates = [np.polyfit(t[s], psi[s], 1)[0] for s in (slice(0, half), slice(half, None))]
    r_ss = float(theta[0])
    if r_ss == 0.0 or abs(rates[1] - rates[0]) > max_rate_change * abs(r_ss):
        raise IdentificationError(
            Unidentifiable.NOT_STEADY,
            f"yaw rate {math.degrees(rates[0]):.3f} deg/s then {math.degrees(rates[1]):.3f} deg/s over the window",
        )
    res = psi - x @ theta
    slope_std = math.sqrt(float(res @ res) / (t.size - 2) / float(np.sum((t - t.mean()) ** 2)))
    d = float(np.mean(delta))
    K = r_ss / d
    return IdentificationResult(
        K=K, T=math.nan, method=Method.TURNING_CIRCLE, rms_residual_rad=float(np.sqrt(np.mean(res**2))),
        K_std=slope_std / abs(d), T_std=math.nan, n_samples=len(window),
        warnings=("T is not observable in a steady turn: NaN",),
    )  # fmt: skip


def identify(log: ManeuverLog, method: Method = Method.OUTPUT_ERROR_FIT, **options: Any) -> IdentificationResult:
    """Identify with ``method`` (default: the output-error fit); ``options`` go to that estimator."""
    estimators: dict[Method, Callable[..., IdentificationResult]] = {
        Method.OUTPUT_ERROR_FIT: fit_nomoto, Method.PAPER: paper_method, Method.TURNING_CIRCLE: turning_circle_gain,
    }  # fmt: skip
    return estimators[Method(method)](log, **options)
