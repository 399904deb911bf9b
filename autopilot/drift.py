"""Lateral drift estimator: a two-state Kalman filter on the cross-track error and its drift (beyond the paper).

The paper's disturbance enters only the yaw-rate equation, so a cross current (a drift of the cross-track
error itself) is invisible to its observer and leaves a steady offset of about a metre
(docs/design/paper.md#what-the-paper-cannot-do). We extend the kinematics (3) with a slowly varying lateral drift v:

    e' = U sin(psi_bar) + v,     v' = w (random walk, spectral density q^2).

Discretised over a sample interval with the heading error averaged (trapezoid) over the interval:

    e(k+1) = e(k) + dt U (sin psi_bar(k) + sin psi_bar(k+1)) / 2 + dt v(k)
    v(k+1) = v(k)

and the measured cross-track error e(k+1) corrects both. The MPC turns v_hat into an offset-free heading target
psi_ss = -asin(v_hat / U) (see ``autopilot.mpc``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class DriftEstimate:
    """Output of one drift-filter update.

    Attributes
    ----------
    drift_m_s
        v_hat, estimated lateral drift of the cross-track error (m/s, positive increases e)
    cross_track_m
        filtered cross-track error (m)
    drift_std_m_s
        standard deviation of v_hat from the filter covariance
    """

    drift_m_s: float
    cross_track_m: float
    drift_std_m_s: float


class DriftEstimator:
    """Kalman filter on (e, v).

    Parameters
    ----------
    process_std
        q, random-walk intensity of the drift, m/s per sqrt(s)
    measurement_std_m
        standard deviation of the cross-track error measurement, m
    initial_drift_std_m_s
        prior standard deviation of v
    """

    def __init__(self, process_std: float, measurement_std_m: float, initial_drift_std_m_s: float = 0.5) -> None:
        for name, value in (
            ("process_std", process_std),
            ("measurement_std_m", measurement_std_m),
            ("initial_drift_std_m_s", initial_drift_std_m_s),
        ):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        self.process_std = float(process_std)
        self.measurement_std_m = float(measurement_std_m)
        self.initial_drift_std_m_s = float(initial_drift_std_m_s)
        self.reset()

    def reset(self) -> None:
        # state (e, v) and covariance [[p00, p01], [p01, p11]] as plain floats: a 2x2 filter runs every control
        # step, and numpy's per-call overhead would cost more than the arithmetic
        self._e = 0.0
        self._v = 0.0
        self._p00 = self.measurement_std_m**2
        self._p01 = 0.0
        self._p11 = self.initial_drift_std_m_s**2
        self._last_sin: float | None = None

    @property
    def drift(self) -> float:
        return self._v

    def update(self, cross_track_m: float, heading_error_rad: float, speed_m_s: float, dt: float) -> DriftEstimate:
        """Fuse the cross-track error and heading error measured now; ``dt`` is the time since the last call
        (ignored on the first call, which initialises e)."""
        if not (math.isfinite(cross_track_m) and math.isfinite(heading_error_rad) and math.isfinite(speed_m_s)):
            raise ValueError(
                "cross_track_m, heading_error_rad and speed_m_s must be finite, got "
                f"{cross_track_m!r}, {heading_error_rad!r}, {speed_m_s!r}"
            )
        s = math.sin(heading_error_rad)
        if self._last_sin is None:
            self._e = float(cross_track_m)
            self._last_sin = s
            return self._estimate()
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be > 0 s between samples, got {dt!r}")
        # predict with F = [[1, dt], [0, 1]] plus the known heading contribution
        e_pred = self._e + dt * speed_m_s * 0.5 * (self._last_sin + s) + dt * self._v
        q2 = self.process_std**2  # covariance of the integrated random walk over dt
        p00 = self._p00 + 2.0 * dt * self._p01 + dt * dt * self._p11 + q2 * dt**3 / 3.0
        p01 = self._p01 + dt * self._p11 + q2 * dt * dt / 2.0
        p11 = self._p11 + q2 * dt
        # update with the measured e
        innovation = cross_track_m - e_pred
        s_cov = p00 + self.measurement_std_m**2
        k0, k1 = p00 / s_cov, p01 / s_cov
        self._e = e_pred + k0 * innovation
        self._v = self._v + k1 * innovation
        self._p00, self._p01, self._p11 = p00 - k0 * p00, p01 - k0 * p01, p11 - k1 * p01
        self._last_sin = s
        return self._estimate()

    def _estimate(self) -> DriftEstimate:
        return DriftEstimate(drift_m_s=self._v, cross_track_m=self._e, drift_std_m_s=math.sqrt(max(self._p11, 0.0)))
