"""The identification maneuvers (section IV): the zigzag rudder law (Fig. 5) and simulated zigzag and turning-circle
(Fig. 4) logs of a Nomoto boat, for the simulator, the documentation and the tests.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from autopilot.config import RUDDER_RATE_LIMIT_RAD_S
from autopilot.maneuver_log import ManeuverLog
from autopilot.nomoto import NomotoModel


@dataclass
class ZigzagController:
    """The zigzag test's rudder law (Fig. 5): put ``rudder_rad`` over; when the heading has swung
    ``switch_rad`` from ``course_rad`` to that side, put it over to the other side; repeat.

    Plant-independent: the simulator drives any vessel model with :meth:`command`.
    """

    course_rad: float
    rudder_rad: float = math.radians(15.0)
    switch_rad: float = math.radians(15.0)
    side: float = 1.0  # +1: starboard rudder first (heading increases for K > 0)

    def command(self, heading_rad: float) -> float:
        """Rudder command for the current heading (radians)."""
        offset = math.remainder(heading_rad - self.course_rad, 2.0 * math.pi)
        if self.side > 0 and offset >= self.switch_rad:
            self.side = -1.0
        elif self.side < 0 and offset <= -self.switch_rad:
            self.side = 1.0
        return self.side * self.rudder_rad


def _simulate(
    model: NomotoModel, rudder_law: Callable[[float], float], *, duration_s: float, dt: float, lead_in_s: float,
    noise_deg: float, yaw_rate_noise_deg_s: float, rudder_rate_rad_s: float, seed: int, substeps: int,
) -> ManeuverLog:  # fmt: skip
    """Integrate the boat with the exact ZOH model of ``NomotoModel.discretize`` (its r and heading-error rows; the
    heading error is the heading on a path of tangent 0) at ``substeps`` steps per sample, the rudder rate limited
    and updated every substep."""
    if not (dt > 0.0 and duration_s > dt):
        raise ValueError(f"need 0 < dt < duration_s, got dt={dt!r}, duration_s={duration_s!r}")
    if substeps < 1:
        raise ValueError(f"substeps must be at least 1, got {substeps!r}")
    rng = np.random.default_rng(seed)
    n = int(round(duration_s / dt)) + 1
    h = dt / substeps
    step = model.discretize(h)
    (a_rr, _, _), (a_pr, a_pp, _), _ = step.a.tolist()  # plain floats: r and heading only, numpy is slow here
    b_r, b_p, _ = step.b[:, 0].tolist()
    r = psi = delta = 0.0
    max_move = rudder_rate_rad_s * h
    out = np.empty((n, 4))
    for k in range(n):
        t = k * dt
        out[k] = (t, psi, delta, r)
        for j in range(substeps):
            target = 0.0 if t + j * h < lead_in_s else rudder_law(psi)
            delta += max(-max_move, min(max_move, target - delta))
            r, psi = a_rr * r + b_r * delta, a_pr * r + a_pp * psi + b_p * delta
    noisy = out[:, 1] + rng.normal(0.0, math.radians(noise_deg), n)
    heading = np.mod(noisy + math.pi, 2.0 * math.pi) - math.pi  # logged wrapped, as a compass gives it
    rate = out[:, 3] + rng.normal(0.0, math.radians(yaw_rate_noise_deg_s), n)
    return ManeuverLog(out[:, 0], heading, out[:, 2], rate)


def simulate_zigzag(
    model: NomotoModel, *, rudder_deg: float = 15.0, switch_deg: float = 15.0, duration_s: float = 60.0,
    dt: float = 0.1, lead_in_s: float = 2.0, noise_deg: float = 0.5, yaw_rate_noise_deg_s: float = 0.2,
    rudder_rate_rad_s: float = RUDDER_RATE_LIMIT_RAD_S, seed: int = 0, substeps: int = 10,
) -> ManeuverLog:  # fmt: skip
    """A ±``rudder_deg`` / ±``switch_deg`` zigzag (Fig. 5) of a Nomoto boat, from straight running on course 0.

    The rudder is rate limited (servo), the heading carries Gaussian noise of ``noise_deg`` and the yaw rate of
    ``yaw_rate_noise_deg_s`` (seeded). The log records the actual rudder at each sample.
    """
    law = ZigzagController(0.0, math.radians(rudder_deg), math.radians(switch_deg))
    return _simulate(model, law.command, duration_s=duration_s, dt=dt, lead_in_s=lead_in_s, noise_deg=noise_deg,
                     yaw_rate_noise_deg_s=yaw_rate_noise_deg_s, rudder_rate_rad_s=rudder_rate_rad_s, seed=seed,
                     substeps=substeps)  # fmt: skip


def simulate_turning_circle(
    model: NomotoModel, *, rudder_deg: float = 15.0, duration_s: float = 60.0, dt: float = 0.1,
    lead_in_s: float = 2.0, noise_deg: float = 0.5, yaw_rate_noise_deg_s: float = 0.2,
    rudder_rate_rad_s: float = RUDDER_RATE_LIMIT_RAD_S, seed: int = 0, substeps: int = 10,
) -> ManeuverLog:  # fmt: skip
    """A turning-circle test (Fig. 4): straight running, then the rudder put over to ``rudder_deg`` and held."""
    rudder = math.radians(rudder_deg)
    return _simulate(model, lambda _psi: rudder, duration_s=duration_s, dt=dt, lead_in_s=lead_in_s,
                     noise_deg=noise_deg, yaw_rate_noise_deg_s=yaw_rate_noise_deg_s,
                     rudder_rate_rad_s=rudder_rate_rad_s, seed=seed, substeps=substeps)  # fmt: skip


__all__ = ["ZigzagController", "simulate_turning_circle", "simulate_zigzag"]
