"""Vessel dynamics: the paper's first-order Nomoto boat and a 3-DOF surge-sway-yaw maneuvering model.

State (``VesselState``): position north/east over ground (m), heading psi (rad), body velocities relative to the
water u (surge), v (sway) in m/s, yaw rate r (rad/s), the actual rudder angle delta (rad) and the propeller speed n
as a fraction of full (-1..1). The command (``ActuatorCommand``) is the commanded rudder and throttle; the servo's
angle and rate limits and the propeller's first-order lag are applied here, in the plant.

Kinematics (both models, exact heading, not linearised), with the ocean current (Vc_n, Vc_e) moving the hull:

    north' = u cos psi - v sin psi + Vc_n,   east' = u sin psi + v cos psi + Vc_e,   psi' = r

Actuators:  delta moves towards clip(delta_c, +/-limit) at most at the servo rate;  n' = (throttle - n) / T_prop;
thrust = T_max n|n| forward (half of that in reverse).

Surge (both models):  (m - X_udot) u' = thrust + X_rudder + [coupling] - X_u u - X_|u|u |u| u + X_ext,
with X_|u|u chosen so that full throttle gives ``max_speed_m_s`` in calm water.

``NomotoVessel`` (paper eq. 4-6):  r' = (K delta - r) / T + d,  d = N_ext / (Iz - N_rdot) (a yaw acceleration, the
paper's d(t));  K and T scale with speed as K = K0 U/U0, T = T0 U0/U (constant non-dimensional K', T'),
both floored at 10 % of U0 (K stays at its floor astern, where the rudder has no flow, as in the 3-DOF model);
sway only from external force:  (m - Y_vdot) v' = -Y_v v - Y_|v|v |v| v + Y_ext (leeway).

``ThreeDofVessel`` (Fossen 2011, ch. 6-7, CG at the origin, diagonal added mass):

    M nu' + C_RB(nu) nu + C_A(nu) nu + D(nu) nu = tau_rudder + tau_prop + tau_ext
    M = diag(m - X_udot, m - Y_vdot, Iz - N_rdot)
    C_RB nu = [-m v r, m u r, 0],   C_A nu = [Y_vdot v r, -X_udot u r, (X_udot - Y_vdot) u v]   (Munk moment)
    D nu = [X_u u, s (Y_v v + Y_r r), s (N_v v + N_r r)] + [X_|u|u |u| u, Y_|v|v |v| v, N_|r|r |r| r]
    with s = max(|u| / U0, 0.1): the hull's linear sway/yaw derivatives grow with speed, as lift on a hull does

The rudder is a lifting foil at x_r (< 0, aft) in the hull flow plus part of the propeller slipstream:
V_x^2 = max(u, 0)^2 + w 8 thrust / (rho pi D_p^2),  v_r = v + x_r r,  alpha = delta + atan2(v_r, V_x),
L = 1/2 rho A_r C_L(alpha) (V_x^2 + v_r^2) with C_L = C_La alpha, held beyond the stall angle (35 deg),
tau_rudder = [-L sin delta, -L cos delta, -x_r L cos delta]: positive rudder turns to starboard (r > 0), as the
Nomoto model's K > 0 does. With the defaults (``sim/default.toml``) a +/-15 deg zigzag at cruise identifies as
K = 0.52 1/s, T = 0.46 s (``autopilot.identification.fit_nomoto``), near the physical HEU-3 reading K = 0.42 1/s,
T = 0.41 s, and the steady 15 deg turning circle is 20 m across (Fig. 4), 7.7 m at full rudder.

All functions here are pure; the hot loop uses plain Python floats (no numpy for 3-vectors) for speed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from sim.config import VesselConfig

_MIN_SPEED_SCALE = 0.1  # speed-scaled damping and Nomoto gains never drop below 10 % of their cruise values


@dataclass(frozen=True, slots=True)
class ActuatorCommand:
    """What the flight controller asks of the actuators: rudder angle (rad, + = turn to starboard), throttle -1..1."""

    rudder_rad: float = 0.0
    throttle: float = 0.0


@dataclass(frozen=True, slots=True)
class VesselState:
    """Full plant state; velocities are relative to the water, positions over ground in the home frame."""

    north_m: float = 0.0
    east_m: float = 0.0
    heading_rad: float = 0.0
    u_m_s: float = 0.0
    v_m_s: float = 0.0
    r_rad_s: float = 0.0
    rudder_rad: float = 0.0
    prop: float = 0.0  # propeller speed, fraction of full (-1..1)


@dataclass(frozen=True, slots=True)
class Disturbance:
    """Environmental loads at one instant: current over ground (m/s, NE) and body-frame force/moment of wind+waves."""

    current_north_m_s: float = 0.0
    current_east_m_s: float = 0.0
    force_surge_n: float = 0.0
    force_sway_n: float = 0.0
    moment_yaw_n_m: float = 0.0


CALM = Disturbance()


def thrust_share(prop: float) -> float:
    """Thrust as a fraction of full forward thrust for propeller speed ``prop`` (-1..1): n|n|, half of it astern."""
    return prop * prop if prop >= 0.0 else -0.5 * prop * prop


class _Model:
    """Shared parts: actuators, surge, kinematics, RK4. Subclasses give the sway/yaw derivatives."""

    def __init__(self, cfg: VesselConfig):
        self.cfg = cfg
        self.u0 = cfg.cruise_speed_m_s
        self.rudder_limit = cfg.rudder_limit_rad
        self.rudder_rate = cfg.rudder_rate_rad_s
        self.tau_prop = cfg.prop_time_constant_s
        self.t_max = cfg.max_thrust_n
        self.m11 = cfg.mass_kg + cfg.added_mass_surge_kg
        self.m22 = cfg.mass_kg + cfg.added_mass_sway_kg
        self.m33 = cfg.inertia_kg_m2 + cfg.added_inertia_yaw_kg_m2
        self.xu = cfg.surge_linear_damping_n_s_m
        # quadratic surge drag so that full thrust balances the drag at max speed (> 0: VesselConfig checks it)
        umax = cfg.max_speed_m_s
        self.xuu = (self.t_max - self.xu * umax) / (umax * umax)

    def steady_throttle(self, speed_m_s: float) -> float:
        """Throttle that holds ``speed_m_s`` straight ahead in calm water (a feed-forward for speed controllers)."""
        u = max(0.0, speed_m_s)
        drag = self.xu * u + self.xuu * u * u
        return min(1.0, math.sqrt(drag / self.t_max))

    def step(self, state: VesselState, command: ActuatorCommand, disturbance: Disturbance, dt: float) -> VesselState:
        """Advance ``dt`` seconds: exact actuator laws, then RK4 for the hull with the mean actuator values."""
        d = disturbance
        return VesselState(
            *self.integrate(
                (state.north_m, state.east_m, state.heading_rad, state.u_m_s, state.v_m_s, state.r_rad_s,
                 state.rudder_rad, state.prop),
                command.rudder_rad, command.throttle,
                (d.current_north_m_s, d.current_east_m_s, d.force_surge_n, d.force_sway_n, d.moment_yaw_n_m), dt,
            )
        )  # fmt: skip

    def _make_integrate(self) -> Callable[..., tuple]:
        """The RK4 step as a closure over local constants (the hot loop: no attribute lookups, no objects built).

        Called by each model's ``__init__`` once ``_prepare`` and ``_hull`` are set.
        """
        lim, rate, tau, t_max = self.rudder_limit, self.rudder_rate, self.tau_prop, self.t_max
        prepare, f, share = self._prepare, self._hull, thrust_share
        exp, pi, atan2, sin, cos = math.exp, math.pi, math.atan2, math.sin, math.cos
        decay_cache = [-1.0, 0.0]  # (dt, exp(-dt / T_prop)): World steps at one dt, so exp runs once

        def integrate(x: tuple, rudder_cmd: float, throttle: float, dist: tuple, dt: float) -> tuple:
            north, east, psi, u, v, r, delta0, prop0 = x
            cn, ce, fx, fy, fn = dist
            # rudder servo: angle limit on the command, rate limit on the motion (actual != commanded)
            target = lim if rudder_cmd > lim else (-lim if rudder_cmd < -lim else rudder_cmd)
            max_move = rate * dt
            move = target - delta0
            delta1 = delta0 + (max_move if move > max_move else (-max_move if move < -max_move else move))
            throttle = 1.0 if throttle > 1.0 else (-1.0 if throttle < -1.0 else throttle)
            if dt != decay_cache[0]:
                decay_cache[0], decay_cache[1] = dt, exp(-dt / tau)
            prop1 = throttle + (prop0 - throttle) * decay_cache[1]
            # the hull sees the actuators' mean over the step; what stays constant over the step is computed once
            k = prepare(0.5 * (delta0 + delta1), 0.5 * t_max * (share(prop0) + share(prop1)), fx, fy, fn)
            h = 0.5 * dt
            a1, b1, c1, d1, e1, g1 = f(psi, u, v, r, k)
            a2, b2, c2, d2, e2, g2 = f(psi + h * c1, u + h * d1, v + h * e1, r + h * g1, k)
            a3, b3, c3, d3, e3, g3 = f(psi + h * c2, u + h * d2, v + h * e2, r + h * g2, k)
            a4, b4, c4, d4, e4, g4 = f(psi + dt * c3, u + dt * d3, v + dt * e3, r + dt * g3, k)
            w = dt / 6.0
            psi1 = psi + w * (c1 + 2.0 * (c2 + c3) + c4)
            if psi1 > pi or psi1 <= -pi:
                psi1 = atan2(sin(psi1), cos(psi1))
            return (
                north + w * (a1 + 2.0 * (a2 + a3) + a4) + cn * dt,
                east + w * (b1 + 2.0 * (b2 + b3) + b4) + ce * dt,
                psi1,
                u + w * (d1 + 2.0 * (d2 + d3) + d4),
                v + w * (e1 + 2.0 * (e2 + e3) + e4),
                r + w * (g1 + 2.0 * (g2 + g3) + g4),
                delta1,
                prop1,
            )

        return integrate

    # set by each model: _prepare(delta, thrust, fx, fy, fn) -> step constants k; _hull(psi, u, v, r, k) -> derivatives
    _prepare: Callable[..., tuple]
    _hull: Callable[..., tuple]
    #: ``step`` on plain float tuples, the hot loop: ``integrate(x, rudder_cmd, throttle, dist, dt) -> x``, with x the
    #: VesselState fields in order and dist the Disturbance's (set by each model from ``_make_integrate``)
    integrate: Callable[..., tuple]


class NomotoVessel(_Model):
    """The paper's first-order Nomoto boat (eq. 4-6) with speed scaling, surge dynamics and leeway."""

    def __init__(self, cfg: VesselConfig):
        super().__init__(cfg)
        self.k0, self.t0 = cfg.K_1_s, cfg.T_s
        self.yv = cfg.sway_damping_n_s_m
        self.yvv = cfg.sway_quadratic_damping_n_s2_m2

        self._hull = self._make_hull()
        self.integrate = self._make_integrate()

    def _make_hull(self):
        """The hull derivatives as a closure over local constants (the hot loop: no attribute lookups)."""
        k0, t0, u0, m11, m22, m33 = self.k0, self.t0, self.u0, self.m11, self.m22, self.m33
        xu, xuu, yv, yvv, cos, sin = self.xu, self.xuu, self.yv, self.yvv, math.cos, math.sin

        self._prepare = lambda delta, thrust, fx, fy, fn: (delta, thrust, fx, fy, fn)

        def hull(psi, u, v, r, k):
            delta, thrust, fx, fy, fn = k
            c, s = cos(psi), sin(psi)
            au = u if u >= 0.0 else -u
            scale = au / u0 if au > _MIN_SPEED_SCALE * u0 else _MIN_SPEED_SCALE
            av = v if v >= 0.0 else -v
            # K = K0 s, T = T0 / s:  r' = (K delta - r) / T + d; astern the rudder has no flow: K stays at its floor
            k = k0 * (scale if u > 0.0 else _MIN_SPEED_SCALE)
            r_dot = (k * delta - r) * scale / t0 + fn / m33
            u_dot = (thrust - xu * u - xuu * au * u + fx) / m11
            v_dot = (-yv * scale * v - yvv * av * v + fy) / m22
            return (u * c - v * s, u * s + v * c, r, u_dot, v_dot, r_dot)

        return hull


class ThreeDofVessel(_Model):
    """Fossen-style 3-DOF maneuvering model: rigid body + added mass, Munk moment, damping, rudder lift, thrust."""

    def __init__(self, cfg: VesselConfig, water_density_kg_m3: float = 1025.0):
        super().__init__(cfg)
        self.m = cfg.mass_kg
        self.xa, self.ya = cfg.added_mass_surge_kg, cfg.added_mass_sway_kg
        self.yv, self.yr = cfg.sway_damping_n_s_m, cfg.sway_yaw_damping_n_s
        self.nv, self.nr = cfg.yaw_sway_damping_n_s, cfg.yaw_damping_n_m_s
        self.yvv, self.nrr = cfg.sway_quadratic_damping_n_s2_m2, cfg.yaw_quadratic_damping_n_m_s2
        self.xr = cfg.rudder_x_m
        self.lift = 0.5 * water_density_kg_m3 * cfg.rudder_area_m2 * cfg.rudder_lift_slope_1_rad
        self.wash = cfg.prop_wash * 8.0 / (water_density_kg_m3 * math.pi * cfg.prop_diameter_m**2)
        self.stall = math.radians(cfg.rudder_stall_deg)

        self._hull = self._make_hull()
        self.integrate = self._make_integrate()

    def _make_hull(self):
        """The hull derivatives as a closure over local constants (the hot loop: no attribute lookups)."""
        u0, m11, m22, m33, xr, lift_k, wash = self.u0, self.m11, self.m22, self.m33, self.xr, self.lift, self.wash
        m_ya, m_xa, munk = self.m + self.ya, self.m + self.xa, self.ya - self.xa
        xu, xuu, yv, yr, nv, nr, yvv, nrr = self.xu, self.xuu, self.yv, self.yr, self.nv, self.nr, self.yvv, self.nrr
        cos, sin, atan2, sqrt, stall = math.cos, math.sin, math.atan2, math.sqrt, self.stall

        def prepare(delta, thrust, fx, fy, fn):
            wash_v2 = wash * thrust if thrust > 0.0 else 0.0  # slipstream's share of the rudder inflow, squared
            return (delta, cos(delta), sin(delta), thrust, wash_v2, fx, fy, fn)

        self._prepare = prepare

        def hull(psi, u, v, r, k):
            delta, cd, sd, thrust, wash_v2, fx, fy, fn = k
            c, s = cos(psi), sin(psi)
            au = u if u >= 0.0 else -u
            scale = au / u0 if au > _MIN_SPEED_SCALE * u0 else _MIN_SPEED_SCALE
            # rudder: lifting foil in the hull flow plus part of the slipstream
            ua = u if u > 0.0 else 0.0
            vx2 = ua * ua + wash_v2
            vr = v + xr * r
            alpha = delta + atan2(vr, sqrt(vx2))
            alpha = stall if alpha > stall else (-stall if alpha < -stall else alpha)
            lift = lift_k * alpha * (vx2 + vr * vr)
            y_rud = -lift * cd
            av = v if v >= 0.0 else -v
            ar = r if r >= 0.0 else -r
            # M nu' = tau - C_RB nu - C_A nu - D nu
            u_dot = (thrust - lift * sd + m_ya * v * r - xu * u - xuu * au * u + fx) / m11
            v_dot = (y_rud - m_xa * u * r - scale * (yv * v + yr * r) - yvv * av * v + fy) / m22
            r_dot = (xr * y_rud - munk * u * v - scale * (nv * v + nr * r) - nrr * ar * r + fn) / m33
            return (u * c - v * s, u * s + v * c, r, u_dot, v_dot, r_dot)

        return hull


def make_model(cfg: VesselConfig, water_density_kg_m3: float = 1025.0) -> NomotoVessel | ThreeDofVessel:
    """The plant ``cfg.model`` names ("nomoto" or "3dof")."""
    if cfg.model == "nomoto":
        return NomotoVessel(cfg)
    return ThreeDofVessel(cfg, water_density_kg_m3)


def dynamics(
    state: VesselState,
    command: ActuatorCommand,
    disturbance: Disturbance,
    dt: float,
    model: NomotoVessel | ThreeDofVessel,
) -> VesselState:
    """Pure one-step plant update (RK4 over ``dt``) for ``model``; see the module docstring for the equations."""
    return model.step(state, command, disturbance, dt)
