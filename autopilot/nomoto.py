"""The paper's first-order Nomoto boat and its path-following error model.

Nomoto (eq. 4-5):   T r' + r = K delta + d(t)
Error model (eq. 7) with state x = [r, psi_bar, e] (yaw rate, heading error, cross-track error):

    x' = A x + B delta + g d,   A = [[-1/T, 0, 0], [1, 0, 0], [0, U, 0]],  B = [K/T, 0, 0]^T,  g = [1, 0, 0]^T

As printed, (6)-(7) put d straight into r' (not d/T); we follow (7). The discretisation is the exact
zero-order hold of (A, [B g]) at any sample time (eq. 14), not forward Euler.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NomotoModel:
    """First-order Nomoto steering model at a cruise speed.

    Parameters
    ----------
    K
        rudder gain, 1/s (yaw rate per radian of rudder at steady state)
    T
        time constant, s (> 0)
    U
        cruise speed, m/s (>= 0)
    """

    K: float
    T: float
    U: float

    def __post_init__(self) -> None:
        if not np.isfinite(self.K):
            raise ValueError(f"K must be finite, got {self.K!r}")
        if not (np.isfinite(self.T) and self.T > 0.0):
            raise ValueError(f"T must be a positive time constant in seconds, got {self.T!r}")
        if not (np.isfinite(self.U) and self.U >= 0.0):
            raise ValueError(f"U must be a non-negative speed in m/s, got {self.U!r}")

    def yaw_acceleration(self, r: float, delta: float, d: float = 0.0) -> float:
        """r' of eq. (6): -r/T + K/T delta + d."""
        return (-r + self.K * delta) / self.T + d

    def continuous(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, g) of eq. (7), with B and g as column vectors (3x1)."""
        a = np.array([[-1.0 / self.T, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, self.U, 0.0]])
        b = np.array([[self.K / self.T], [0.0], [0.0]])
        g = np.array([[1.0], [0.0], [0.0]])
        return a, b, g

    def discretize(self, dt: float) -> DiscreteModel:
        """Exact zero-order-hold discretisation at sample time ``dt`` (eq. 14)."""
        if not (np.isfinite(dt) and dt > 0.0):
            raise ValueError(f"sample time must be positive, got {dt!r}")
        a, b, g = self.continuous()
        n = a.shape[0]
        m = np.zeros((n + 2, n + 2))
        m[:n, :n] = a
        m[:n, n : n + 1] = b
        m[:n, n + 1 : n + 2] = g
        from scipy.linalg import expm  # imported here: scipy.linalg costs ~1 s, and the simulator never needs it

        phi = expm(m * dt)
        return DiscreteModel(a=phi[:n, :n], b=phi[:n, n : n + 1], g=phi[:n, n + 1 : n + 2], dt=dt)


@dataclass(frozen=True)
class DiscreteModel:
    """x(k+1) = a x(k) + b u(k) + g d(k) (eq. 14)."""

    a: np.ndarray
    b: np.ndarray
    g: np.ndarray
    dt: float

    def step(self, x: np.ndarray, u: float, d: float = 0.0) -> np.ndarray:
        x_next: np.ndarray = self.a @ x + self.b[:, 0] * u + self.g[:, 0] * d
        return x_next
