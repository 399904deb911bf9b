"""Can the simulated boat hold still in a sea at all? The static balance of a rudder-and-propeller hull at a point.

A boat standing still over ground moves through the water at minus the current, so its hull loads, the wind's and
the waves' mean loads are fixed by its heading alone; its propeller must stem what acts along it, and then the
thrust is fixed too. Two things remain to balance: the force across the hull and the yaw moment. The heading is
the one free choice (it zeroes the force across, ``lateral_balance``); the rudder must then give the moment, and
what it can give at that thrust is bounded by its angle limit (``HoldBalance.rudder_margin_n_m``). A negative
margin means no heading holds the boat still: a hold then drifts whatever its controller does.

The loads are the plant's own (``sim.vessel`` and ``sim.environment`` evaluated, not re-derived), at the mean wind
(the gusts at zero) or at ``wind_speed_m_s``; the wave drift at its mean. Pure; used by ``benchmarks.bench_station``
and docs/design/plant.md#no-heading-holds-the-boat-still.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.config import SimConfig, with_overrides
from sim.environment import Environment
from sim.vessel import ThreeDofVessel

#: headings scanned for the lateral balance (deg step); refined by bisection between grid points
_GRID_DEG = 2.0
_BISECTIONS = 40


@dataclass(frozen=True)
class HoldBalance:
    """The static balance at one heading, the boat still over ground.

    Attributes
    ----------
    heading_rad
        the heading
    thrust_n
        the thrust that stems the loads along the hull (0 when they push it ahead: the hold would go astern)
    moment_needed_n_m
        the yaw moment the rudder must give (+ = to starboard): minus the hull's, wind's and waves' moment
    rudder_moment_max_n_m
        the most the rudder gives at that thrust, at its angle limit on the side needed
    lateral_force_n
        the force across the hull left over (+ = to starboard) with the rudder at the angle that gives the moment
        (or at its limit)
    """

    heading_rad: float
    thrust_n: float
    moment_needed_n_m: float
    rudder_moment_max_n_m: float
    lateral_force_n: float

    @property
    def rudder_margin_n_m(self) -> float:
        """Rudder moment to spare (< 0: the rudder cannot hold the heading)."""
        return self.rudder_moment_max_n_m - abs(self.moment_needed_n_m)


def _loads(model: ThreeDofVessel, env: Environment, psi: float, delta: float, thrust: float) -> tuple[float, ...]:
    """Net surge force, sway force and yaw moment on the still boat at heading ``psi`` (N, N, N m)."""
    cn, ce = env.current_ne()
    c, s = math.cos(psi), math.sin(psi)
    u, v = -(cn * c + ce * s), -(-cn * s + ce * c)  # through the water: minus the current, in body axes
    _, _, fx, fy, fn = env.loads_floats(psi, u, v)
    k = model._prepare(delta, thrust, fx, fy, fn)
    _, _, _, u_dot, v_dot, r_dot = model._hull(psi, u, v, 0.0, k)
    return u_dot * model.m11, v_dot * model.m22, r_dot * model.m33


def balance_at(config: SimConfig, heading_rad: float, *, wind_speed_m_s: float | None = None) -> HoldBalance:
    """The static balance at ``heading_rad`` in ``config``'s sea (``wind_speed_m_s``: instead of its mean wind)."""
    if config.vessel.model != "3dof":
        raise ValueError(f"the hold statics need the 3-DOF plant (its rudder and hull loads), "
                         f"got {config.vessel.model!r}")  # fmt: skip
    if wind_speed_m_s is not None:
        config = with_overrides(config, environment={"wind_speed_m_s": wind_speed_m_s})
    model = ThreeDofVessel(config.vessel, config.environment.water_density_kg_m3)
    env = Environment(config.environment, config.vessel, np.random.default_rng(0))  # the gusts at zero
    lim = model.rudder_limit
    thrust = 0.0
    delta = 0.0
    for _ in range(8):  # thrust and rudder angle depend on each other through the rudder's drag: a few passes
        surge, _, _ = _loads(model, env, heading_rad, delta, 0.0)
        thrust = max(0.0, -surge)
        _, _, bare = _loads(model, env, heading_rad, 0.0, thrust)
        side = 1.0 if bare < 0.0 else -1.0  # the rudder side that opposes the moment
        lo, hi = 0.0, lim
        if side * _loads(model, env, heading_rad, side * lim, thrust)[2] < 0.0:
            delta = side * lim  # not enough even at the limit
        else:
            for _ in range(_BISECTIONS):
                mid = 0.5 * (lo + hi)
                over = side * _loads(model, env, heading_rad, side * mid, thrust)[2] >= 0.0
                lo, hi = (lo, mid) if over else (mid, hi)
            delta = side * hi
    _, _, bare = _loads(model, env, heading_rad, 0.0, thrust)
    side = 1.0 if bare < 0.0 else -1.0
    at_limit = _loads(model, env, heading_rad, side * lim, thrust)[2]
    _, lateral, _ = _loads(model, env, heading_rad, delta, thrust)
    return HoldBalance(heading_rad, thrust, -bare, abs(at_limit - bare), lateral)


def lateral_balance(config: SimConfig, *, wind_speed_m_s: float | None = None) -> HoldBalance:
    """The balance at the heading that zeroes the force across the hull and needs the least rudder moment (of the
    headings that zero it), found on a grid and refined by bisection. ValueError if no heading zeroes it."""
    headings = np.radians(np.arange(0.0, 360.0, _GRID_DEG))
    rows = [balance_at(config, float(h), wind_speed_m_s=wind_speed_m_s) for h in headings]
    found: list[HoldBalance] = []
    for i, a in enumerate(rows):
        b = rows[(i + 1) % len(rows)]
        if a.lateral_force_n == 0.0 or (a.lateral_force_n < 0.0) != (b.lateral_force_n < 0.0):
            lo, hi, f_lo = a.heading_rad, a.heading_rad + math.radians(_GRID_DEG), a.lateral_force_n
            for _ in range(_BISECTIONS):
                mid = 0.5 * (lo + hi)
                f_mid = balance_at(config, mid, wind_speed_m_s=wind_speed_m_s).lateral_force_n
                lo, hi, f_lo = (mid, hi, f_mid) if (f_mid < 0.0) == (f_lo < 0.0) else (lo, mid, f_lo)
            heading = math.remainder(0.5 * (lo + hi), 2.0 * math.pi) % (2.0 * math.pi)
            found.append(balance_at(config, heading, wind_speed_m_s=wind_speed_m_s))
    # a balance with thrust ahead (the rudder in its wash) and the most rudder to spare
    ahead = [b for b in found if b.thrust_n > 0.0]
    if not ahead:
        raise ValueError("no heading balances the force across the hull with the propeller ahead")
    return max(ahead, key=lambda b: b.rudder_margin_n_m)
