"""Lateral drift estimator: a two-state Kalman filter on the cross-track error and its drift (beyond the paper).

The paper's disturbance enters only the yaw-rate equation, so a cross current (a drift of the cross-track
error itself) is invisible to its observer and leaves a steady offset of about a metre (DESIGN.md). We extend the
kinematics (3) with a slowly varying lateral drift v:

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

import numpy as np


@dataclass(frozen=True)
class DriftEstimate:
    """Output of one drift-filter update.

    Attributes
    ----------
    drift_m_s : v_hat, estimated lateral drift of the cross-track error (m/s, positive increases e)
    cross_track_m : filtered cross-track error (m)
    drift_std_m_s : standard deviation of v_hat from the filter covariance
    """

    drift_m_s: float
    cross_track_m: float
    drift_std_m_s: float


class DriftEstimator:
    """Kalman filter on (e, v).

    Parameters
    ----------
    process_std : q, random-walk intensity of the drift, m/s per sqrt(s)
    measurement_std_m : standard deviation of the cross-track error measurement, m
    initial_drift_std_m_s : prior standard deviation of v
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
        self._x = np.zeros(2)
        self._p = np.diag([self.measurement_std_m**2, self.initial_drift_std_m_s**2])
        self._last_sin: float | None = None

    @property
    def drift(self) -> float:
        return float(self._x[1])

    def update(self, cross_track_m: float, heading_error_rad: float, speed_m_s: float, dt: float) -> DriftEstimate:
        """Fuse the cross-track error and heading error measured now; ``dt`` is the time since the last call
        (ignored on the first call, which initialises e)."""
        for name, value in (
            ("cross_track_m", cross_track_m),
            ("heading_error_rad", heading_error_rad),
            ("speed_m_s", speed_m_s),
        ):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
        s = math.sin(heading_error_rad)
        if self._last_sin is None:
            self._x[0] = cross_track_m
            self._last_sin = s
            return self._estimate()
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be > 0 s between samples, got {dt!r}")
        # predict: x = F x + known heading contribution; F = [[1, dt], [0, 1]]
        x0, v0 = self._x
        x_pred = np.array([x0 + dt * speed_m_s * 0.5 * (self._last_sin + s) + dt * v0, v0])
        p = self._p
        q2 = self.process_std**2
        # covariance of the integrated random walk over dt (exact for white-noise acceleration of e)
        qd = q2 * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
        p00 = p[0, 0] + 2.0 * dt * p[0, 1] + dt * dt * p[1, 1]
        p01 = p[0, 1] + dt * p[1, 1]
        p_pred = np.array([[p00, p01], [p01, p[1, 1]]]) + qd
        # update with the measured e
        innovation = cross_track_m - x_pred[0]
        s_cov = p_pred[0, 0] + self.measurement_std_m**2
        gain = p_pred[:, 0] / s_cov
        self._x = x_pred + gain * innovation
        self._p = p_pred - np.outer(gain, p_pred[0, :])
        self._last_sin = s
        return self._estimate()

    def _estimate(self) -> DriftEstimate:
        return DriftEstimate(
            drift_m_s=float(self._x[1]),
            cross_track_m=float(self._x[0]),
            drift_std_m_s=float(math.sqrt(max(self._p[1, 1], 0.0))),
        )
