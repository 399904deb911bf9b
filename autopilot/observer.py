"""Nonlinear disturbance observer of section III-A (eq. 10-12), in its exact discrete form.

The observer (10), with p(x) = l1 r (only the yaw-rate channel carries the disturbance, g2 = [1 0 0]^T, so
l2 and l3 never act) and the yaw-rate row of the error model (7), r' = f1(x) + b1 delta + d with
f1 = -r/T and b1 = K/T, reads

    d_hat = z + l1 r,     z' = -l1 z - l1 (l1 r + f1(x) + b1 delta).

Differentiating d_hat and substituting r' gives the error dynamics (11)-(12):

    d_hat' = l1 (d - d_hat),    e1' = -l1 e1,   e1 = d - d_hat,

a first-order filter of the disturbance with time constant 1/l1. We choose l1 from the time the estimation
error needs to fall to 2 %: l1 = ln(50) / t_conv.

Discretisation. The filter is integrated exactly over each sample interval [t_k, t_k + dt] under the usual
zero-order-hold assumption (rudder and disturbance constant over the interval):

    d_hat(k+1) = a d_hat(k) + (1 - a) d_k,     a = exp(-l1 dt),

where d_k is recovered from the measured yaw rate through the exact ZOH solution of r' = (-r + K delta)/T + d,

    r(k+1) = phi r(k) + (1 - phi) (K delta_k + T d_k),   phi = exp(-dt / T)
    =>  d_k = [ (r(k+1) - phi r(k)) / (1 - phi) - K delta_k ] / T.

So the observer uses only measured r and the applied rudder, never d; dt may change from sample to sample
(the flight controller's timestamps), and a constant d is recovered exactly once the filter has converged.

Noise. d_k differentiates r: white gyro noise of standard deviation s_r gives d_k a standard deviation of
s_r sqrt(1 + phi^2) / ((1 - phi) T), which the filter reduces by sqrt((1 - a) / (1 + a)). A shorter convergence
time follows a varying disturbance more closely but passes more gyro noise to the rudder (through u_ss = -T d/K
in the offset-free target); ``ObserverEstimate.measured`` exposes d_k for checking a tuning on logged data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.nomoto import NomotoModel

#: the estimation error has fallen to this fraction of its initial value after the convergence time
CONVERGENCE_FRACTION = 0.02


def observer_gain(convergence_time_s: float) -> float:
    """l1 of eq. (12) such that |e1| falls to 2 % of its initial value in ``convergence_time_s``."""
    if not (math.isfinite(convergence_time_s) and convergence_time_s > 0.0):
        raise ValueError(f"observer convergence time must be > 0 s, got {convergence_time_s!r}")
    return math.log(1.0 / CONVERGENCE_FRACTION) / convergence_time_s


@dataclass(frozen=True)
class ObserverEstimate:
    """What one observer update returns.

    Attributes
    ----------
    disturbance
        d_hat, the estimated yaw disturbance in rad/s^2 (the d of eq. 7)
    measured
        d_k, the disturbance recovered from this interval's yaw-rate change (before filtering)
    """

    disturbance: float
    measured: float


class DisturbanceObserver:
    """Disturbance observer (10) for the yaw channel of the Nomoto model, exact discrete form.

    Parameters
    ----------
    model
        the Nomoto model (K, T) the controller uses
    convergence_time_s
        time for the estimation error to fall to 2 % (sets l1)
    initial_estimate
        d_hat before the first update

    Examples
    --------
    >>> from autopilot.config import HEU3
    >>> obs = DisturbanceObserver(HEU3, convergence_time_s=2.0)
    >>> obs.update(r=0.0, delta=0.0, dt=0.1).disturbance   # first sample only initialises
    0.0
    """

    def __init__(self, model: NomotoModel, convergence_time_s: float, initial_estimate: float = 0.0) -> None:
        self.model = model
        self.gain = observer_gain(convergence_time_s)
        if not math.isfinite(initial_estimate):
            raise ValueError(f"initial_estimate must be finite, got {initial_estimate!r}")
        self._initial = float(initial_estimate)
        self.reset()

    def reset(self) -> None:
        """Forget the previous sample and return to the initial estimate."""
        self._estimate = self._initial
        self._last_r: float | None = None

    @property
    def estimate(self) -> float:
        """The current d_hat."""
        return self._estimate

    def update(self, r: float, delta: float, dt: float) -> ObserverEstimate:
        """Take the yaw rate ``r`` (rad/s) measured now, the rudder ``delta`` (rad) applied since the previous
        sample, and the time ``dt`` (s) since it. The first call only stores r."""
        if not math.isfinite(r):
            raise ValueError(f"yaw rate r must be finite, got {r!r}")
        if not math.isfinite(delta):
            raise ValueError(f"rudder delta must be finite, got {delta!r}")
        if self._last_r is None:
            self._last_r = float(r)
            return ObserverEstimate(disturbance=self._estimate, measured=self._estimate)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be > 0 s between samples, got {dt!r}")
        k, t = self.model.K, self.model.T
        phi = math.exp(-dt / t)
        measured = ((r - phi * self._last_r) / (1.0 - phi) - k * delta) / t
        a = math.exp(-self.gain * dt)
        self._estimate = a * self._estimate + (1.0 - a) * measured
        self._last_r = float(r)
        return ObserverEstimate(disturbance=self._estimate, measured=measured)
