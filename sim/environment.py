"""The sea around the boat: ocean current, wind with gusts, slow wave drift; together the paper's disturbance d(t).

How each part acts on the boat (``Disturbance`` in ``sim.vessel``):

- Current (set and drift) moves the hull over ground: it is added to the kinematics and changes no force, since
  the hull's velocities are relative to the water. Speed ``U_c + A sin(2 pi t / P)`` towards ``current_to_deg``.
  For the paper's error model (eq. 7) a cross current is a drift of the cross-track error e itself, which the
  paper's yaw-only d(t) cannot represent (docs/design/paper.md#what-the-paper-cannot-do).
- Wind gives a body force and a yaw moment from the apparent wind (true wind minus the boat's velocity over
  ground), with Isherwood-like coefficients (Fossen 2011, sec. 10.1):
  ``X = -q A_F C_X cos g,  Y = -q A_L C_Y sin g,  N = -q A_L L C_N sin 2g``,  q = rho_a V_rw^2 / 2,
  g = angle of the apparent wind off the bow (from which it comes, + = from starboard); the moment turns the bow
  away from the wind. Gusts: a first-order
  Gauss-Markov process ``b' = -b / tau + w`` (exact discrete form), standard deviation ``gust_std_m_s``,
  sampled every ``SAMPLE_DT_S`` of simulated time whatever the caller's step, so a seed fixes the sea.
- Waves: only the slowly varying second-order drift force matters for path following (first-order motion
  averages out over a wave period). Mean drift ``F = rho g Hs^2 / 8 * L_p * R``, ``L_p`` the projected length
  facing the waves, ``R = min(1, (L_p / lambda)^2)`` the share of wave energy a hull this short reflects
  (lambda = g Tp^2 / (2 pi)); it is modulated by a seeded Gauss-Markov factor ``1 + b`` (std 0.5), pushes the hull
  towards where the waves go and turns it beam-on with a small moment.

The paper's scalar d(t) (a yaw acceleration, eq. 6) is ``moment_yaw_n_m / (Iz - N_rdot)``. The paper's own test
disturbance, ``d(t) = A sin(w t)`` (Fig. 6: A = 2, w = 0.1), can be added directly as a yaw moment
``(Iz - N_rdot) A sin(w t)`` with ``yaw_sine_amplitude_rad_s2`` and ``yaw_sine_frequency_rad_s``.
Every random number comes from the ``numpy.random.Generator`` given at construction: same seed, same sea.
"""

from __future__ import annotations

import math

import numpy as np

from sim.config import EnvironmentConfig, VesselConfig
from sim.vessel import Disturbance, VesselState

GRAVITY_M_S2 = 9.81
_WIND_CX, _WIND_CY, _WIND_CN = 0.7, 0.9, 0.08
_WAVE_MOMENT_ARM = 0.05  # of the length: small beam-on turning moment of the drift force
_WAVE_DRIFT_STD = 0.5  # relative std of the slowly varying part of the drift force
#: the random processes (gusts, wave drift) are sampled on this fixed grid of simulated time and held in between,
#: so the sea's realisation depends on the seed alone, not on how callers step the simulation; their correlation
#: times are seconds, so 0.1 s resolves them
SAMPLE_DT_S = 0.1


class GaussMarkov:
    """First-order Gauss-Markov process with std ``sigma`` and correlation time ``tau`` (exact discretisation)."""

    def __init__(self, sigma: float, tau: float, rng: np.random.Generator):
        self.sigma, self.tau, self.value = sigma, tau, 0.0
        self._rng = rng
        self._buffer: list[float] = []
        self._last_dt = -1.0
        self._a = self._b = 0.0

    def step(self, dt: float) -> float:
        if self.sigma == 0.0:
            return 0.0
        if dt != self._last_dt:
            self._a = math.exp(-dt / self.tau)
            self._b = self.sigma * math.sqrt(1.0 - self._a * self._a)
            self._last_dt = dt
        if not self._buffer:  # draw normals in blocks: one numpy call per 1024 steps keeps the hot loop fast
            self._buffer = self._rng.standard_normal(1024).tolist()
        self.value = self._a * self.value + self._b * self._buffer.pop()
        return self.value


class Environment:
    """Current, wind and waves evolving in simulated time; ``advance`` then ``loads`` each physics step."""

    def __init__(self, cfg: EnvironmentConfig, vessel: VesselConfig, rng: np.random.Generator):
        self.cfg = cfg
        gust_rng, wave_rng = rng.spawn(2)
        self.gust = GaussMarkov(cfg.gust_std_m_s, cfg.gust_time_constant_s, gust_rng)
        drift_std = _WAVE_DRIFT_STD if cfg.wave_height_m > 0.0 else 0.0
        self.wave_drift = GaussMarkov(drift_std, cfg.wave_drift_time_constant_s, wave_rng)
        self.time_s = 0.0
        self._samples = 0  # random-process samples taken, at SAMPLE_DT_S, 2 SAMPLE_DT_S, ...
        self._length = vessel.length_m
        self._m33 = vessel.inertia_kg_m2 + vessel.added_inertia_yaw_kg_m2
        self._beam = vessel.beam_m
        to = math.radians(cfg.current_to_deg)
        self._current_dir = (math.cos(to), math.sin(to))
        wf = math.radians(cfg.wind_from_deg)
        self._wind_to = (-math.cos(wf), -math.sin(wf))  # unit vector the wind blows towards
        self._q_factor = 0.5 * cfg.air_density_kg_m3
        self._wave_from = math.radians(cfg.wave_from_deg)
        wavelength = GRAVITY_M_S2 * cfg.wave_period_s**2 / (2.0 * math.pi)
        self._wave_lambda = wavelength
        self._windy = cfg.wind_speed_m_s > 0.0 or cfg.gust_std_m_s > 0.0
        self._wave_pressure = cfg.water_density_kg_m3 * GRAVITY_M_S2 * cfg.wave_height_m**2 / 8.0

    def advance(self, dt: float) -> None:
        """Move the clock on by ``dt`` seconds, and the random processes over the sample times it passes."""
        self.time_s += dt
        # a tolerance of 1 us so that ten steps of 0.01 s reach the sample at 0.1 s despite rounding
        while (self._samples + 1) * SAMPLE_DT_S <= self.time_s + 1e-6:
            self._samples += 1
            self.gust.step(SAMPLE_DT_S)
            self.wave_drift.step(SAMPLE_DT_S)

    def current_ne(self) -> tuple[float, float]:
        c = self.cfg
        speed = c.current_speed_m_s
        if c.current_variation_m_s:
            speed += c.current_variation_m_s * math.sin(2.0 * math.pi * self.time_s / c.current_period_s)
        return speed * self._current_dir[0], speed * self._current_dir[1]

    def wind_speed_m_s(self) -> float:
        """True wind speed now (mean + gust, never negative)."""
        return max(0.0, self.cfg.wind_speed_m_s + self.gust.value)

    def loads(self, state: VesselState) -> Disturbance:
        """The disturbance acting on a hull in ``state`` now (see module docstring)."""
        return Disturbance(*self.loads_floats(state.heading_rad, state.u_m_s, state.v_m_s))

    def loads_floats(self, psi: float, u: float, v: float) -> tuple[float, float, float, float, float]:
        """``loads`` on plain floats for the hot loop: (current N, current E, force X, force Y, moment N)."""
        cn, ce = self.current_ne()
        fx = fy = fn = 0.0
        w = self.wind_speed_m_s() if self._windy else 0.0
        if w > 0.0 or self._wave_pressure > 0.0:
            c, s = math.cos(psi), math.sin(psi)
        if w > 0.0:
            # apparent wind = true wind - boat velocity over ground, in body axes
            vn = u * c - v * s + cn
            ve = u * s + v * c + ce
            an, ae = w * self._wind_to[0] - vn, w * self._wind_to[1] - ve
            ax, ay = an * c + ae * s, -an * s + ae * c  # body components of the air velocity
            q = self._q_factor * (ax * ax + ay * ay)
            g = math.atan2(-ay, -ax)  # direction the apparent wind comes from, off the bow
            fx -= q * self.cfg.wind_area_front_m2 * _WIND_CX * math.cos(g)
            fy -= q * self.cfg.wind_area_side_m2 * _WIND_CY * math.sin(g)
            fn -= q * self.cfg.wind_area_side_m2 * self._length * _WIND_CN * math.sin(2.0 * g)
        if self._wave_pressure > 0.0:
            beta = self._wave_from - psi  # waves come from this angle off the bow
            sb, cb = math.sin(beta), math.cos(beta)
            projected = abs(self._length * sb) + abs(self._beam * cb)
            reflect = min(1.0, (projected / self._wave_lambda) ** 2)
            force = self._wave_pressure * projected * reflect * max(0.0, 1.0 + self.wave_drift.value)
            fx -= force * cb
            fy -= force * sb
            fn -= force * _WAVE_MOMENT_ARM * self._length * math.sin(2.0 * beta)
        if self.cfg.yaw_sine_amplitude_rad_s2:
            cfg = self.cfg
            fn += self._m33 * cfg.yaw_sine_amplitude_rad_s2 * math.sin(cfg.yaw_sine_frequency_rad_s * self.time_s)
        return cn, ce, fx, fy, fn
