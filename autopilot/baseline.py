"""Baseline a user would otherwise have: line-of-sight guidance with a PID heading controller.

Line of sight (the paper's reference [2]): the desired heading error for a cross-track error e and a lookahead
distance Delta is

    psi_bar_d = -atan(e / Delta)

(steering toward a point Delta ahead on the path, since e' = U sin psi_bar). The heading controller is a PID on
the heading tracking error with derivative on the measured yaw rate (no derivative kick):

    delta = -(kp (psi_bar - psi_bar_d) + ki integral(psi_bar - psi_bar_d) + kd r)

tuned by pole placement on the Nomoto model T r' + r = K delta: kp = T wn^2 / K, kd = max(2 zeta wn T - 1, 0) / K,
ki = kp wn * integral_ratio, with anti-windup (the integrator is frozen while the rudder is saturated). The command
is clamped to the same rudder angle and rate limits as the MPC.

Gains that follow the boat. A heading loop faster than the rudder can move is not a controller but a relay: with
the proportional gain kp = T wn^2 / K, a heading error of psi_typ asks for kp psi_typ of rudder, which must stay
within the angle limit, and moving it within about 1 / wn must stay within the servo rate rho:

    wn <= sqrt(K delta_max / (T psi_typ)),     wn^3 <= rho K / (T psi_typ)

So the configured wn is an upper bound, lowered to what the boat's K, T and the servo allow (the literal-K boat keeps
6 rad/s; the physical one, K 57 times smaller, gets about 1.6 rad/s instead of chattering at full rudder). The
line-of-sight loop must stay slower than the heading loop (U / Delta <= wn / 3), so the lookahead grows with it:
Delta = max(lookahead_m, 3 U / wn).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.config import RUDDER_LIMIT_RAD, RUDDER_RATE_LIMIT_RAD_S
from autopilot.nomoto import NomotoModel
from usvcore.angles import wrap_pi


@dataclass(frozen=True)
class LosPidConfig:
    """Baseline tuning.

    Parameters
    ----------
    lookahead_m
        LOS lookahead distance Delta
    natural_frequency_rad_s, damping
        closed-loop heading poles wn, zeta
    integral_ratio
        ki = kp * wn * integral_ratio
    rudder_limit_rad, rudder_rate_limit_rad_s
        actuator limits
    typical_heading_error_rad
        psi_typ of the bandwidth bounds (module docstring)
    """

    lookahead_m: float
    natural_frequency_rad_s: float
    damping: float = 0.9
    integral_ratio: float = 0.1
    rudder_limit_rad: float = RUDDER_LIMIT_RAD
    rudder_rate_limit_rad_s: float = RUDDER_RATE_LIMIT_RAD_S
    typical_heading_error_rad: float = math.radians(10.0)

    def __post_init__(self) -> None:
        for name in (
            "lookahead_m",
            "natural_frequency_rad_s",
            "damping",
            "rudder_limit_rad",
            "rudder_rate_limit_rad_s",
            "typical_heading_error_rad",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        if not (math.isfinite(self.integral_ratio) and self.integral_ratio >= 0.0):
            raise ValueError(f"integral_ratio must be finite and >= 0, got {self.integral_ratio!r}")


def heading_bandwidth(model: NomotoModel, config: LosPidConfig) -> float:
    """wn: the configured natural frequency, lowered to what the rudder's angle and rate limits allow on this boat
    (module docstring)."""
    if model.K == 0.0:
        raise ValueError("the Nomoto gain K must be non-zero to tune the heading PID")
    k, t, psi = abs(model.K), model.T, config.typical_heading_error_rad
    by_angle = math.sqrt(k * config.rudder_limit_rad / (t * psi))
    by_rate = float((config.rudder_rate_limit_rad_s * k / (t * psi)) ** (1.0 / 3.0))
    return min(config.natural_frequency_rad_s, by_angle, by_rate)


@dataclass(frozen=True)
class PidGains:
    kp: float
    ki: float
    kd: float
    natural_frequency_rad_s: float = math.nan  # the wn the gains were placed for

    @classmethod
    def for_model(cls, model: NomotoModel, config: LosPidConfig) -> PidGains:
        """Pole placement on the Nomoto heading model at :func:`heading_bandwidth` (see module docstring)."""
        wn = heading_bandwidth(model, config)
        zeta, t, k = config.damping, model.T, model.K
        kp = t * wn * wn / k
        kd = max(2.0 * zeta * wn * t - 1.0, 0.0) / k
        return cls(kp=kp, ki=kp * wn * config.integral_ratio, kd=kd, natural_frequency_rad_s=wn)


class LosPidController:
    """LOS guidance + PID heading control with rudder angle and rate limits."""

    def __init__(self, model: NomotoModel, config: LosPidConfig) -> None:
        self.config = config
        self.gains = PidGains.for_model(model, config)
        self.lookahead_m = max(config.lookahead_m, 3.0 * model.U / self.gains.natural_frequency_rad_s)
        self._integral = 0.0

    def reset(self) -> None:
        self._integral = 0.0

    def desired_heading_error(self, cross_track_m: float) -> float:
        return -math.atan2(cross_track_m, self.lookahead_m)

    def step(
        self, yaw_rate: float, heading_error: float, cross_track_m: float, previous_command: float, dt: float
    ) -> float:
        """The rudder command (rad) for this sample; ``dt`` is the time since the previous one."""
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        g, c = self.gains, self.config
        tracking = wrap_pi(heading_error - self.desired_heading_error(cross_track_m))
        raw = -(g.kp * tracking + g.ki * (self._integral + tracking * dt) + g.kd * yaw_rate)
        max_change = c.rudder_rate_limit_rad_s * dt
        command = min(max(raw, previous_command - max_change), previous_command + max_change)
        command = min(max(command, -c.rudder_limit_rad), c.rudder_limit_rad)
        if command == raw:  # anti-windup: integrate only while unsaturated
            self._integral += tracking * dt
        return command
