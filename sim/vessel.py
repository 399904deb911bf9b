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

``NomotoModel`` (paper eq. 4-6):  r' = (K delta - r) / T + d,  d = N_ext / (Iz - N_rdot) (a yaw acceleration, the
paper's d(t));  K and T scale with speed as K = K0 U/U0, T = T0 U0/U (constant non-dimensional K', T');
sway only from external force:  (m - Y_vdot) v' = -Y_v v - Y_|v|v |v| v + Y_ext (leeway).

``ThreeDofModel`` (Fossen 2011, ch. 6-7, CG at the origin, diagonal added mass):

    M nu' + C_RB(nu) nu + C_A(nu) nu + D(nu) nu = tau_rudder + tau_prop + tau_ext
    M = diag(m - X_udot, m - Y_vdot, Iz - N_rdot)
    C_RB nu = [-m v r, m u r, 0],   C_A nu = [Y_vdot v r, -X_udot u r, (X_udot - Y_vdot) u v]   (Munk moment)
    D nu = s [X_u u, Y_v v + Y_r r, N_v v + N_r r] + [X_|u|u |u| u, Y_|v|v |v| v, N_|r|r |r| r],  s = max(|u|/U0, 0.1)

The rudder is a lifting foil at x_r (< 0, aft) in the hull flow plus part of the propeller slipstream:
V_x^2 = max(u, 0)^2 + w 8 thrust / (rho pi D_p^2),  v_r = v + x_r r,  alpha = delta + atan2(v_r, V_x),
L = 1/2 rho A_r C_L(alpha) (V_x^2 + v_r^2) with C_L = C_La alpha (stalls at 35 deg),
tau_rudder = [-L sin delta, -L cos delta, -x_r L cos delta]: positive rudder turns to starboard (r > 0), as the
Nomoto model's K > 0 does.

All functions here are pure; the hot loop uses plain Python floats (no numpy for 3-vectors) for speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.config import ConfigError, VesselConfig

_STALL_RAD = math.radians(35.0)
_PROP_DIAMETER_M = 0.15  # HEU-3's propeller, for the slipstream speed behind it
_MIN_SPEED_SCALE = 0.1  # speed-scaled damping and Nomoto gains never drop below 10 % of their cruise values


@dataclass(frozen=True)
class ActuatorCommand:
    """What the flight controller asks of the actuators: rudder angle (rad, + = turn to starboard), throttle -1..1."""

    rudder_rad: float = 0.0
    throttle: float = 0.0


@dataclass(frozen=True)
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


@dataclass(frozen=True)
class Disturbance:
    """Environmental loads at one instant: current over ground (m/s, NE) and body-frame force/moment of wind+waves."""

    current_north_m_s: float = 0.0
    current_east_m_s: float = 0.0
    force_surge_n: float = 0.0
    force_sway_n: float = 0.0
    moment_yaw_n_m: float = 0.0


CALM = Disturbance()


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
        # quadratic surge drag so that full thrust balances the drag at max speed
        umax = cfg.max_speed_m_s
        self.xuu = (self.t_max - self.xu * umax) / (umax * umax)
        if self.xuu <= 0.0:
            raise ConfigError(
                f"vessel.surge_linear_damping_n_s_m = {self.xu} is too large: at max_speed_m_s = {umax} its drag "
                f"exceeds max_thrust_n = {self.t_max}; lower it below {self.t_max / umax:.3g}"
            )

    def thrust(self, prop: float) -> float:
        t = self.t_max * prop * abs(prop)
        return t if prop >= 0.0 else 0.5 * t

    def steady_throttle(self, speed_m_s: float) -> float:
        """Throttle that holds ``speed_m_s`` straight ahead in calm water (a feed-forward for speed controllers)."""
        u = max(0.0, speed_m_s)
        drag = self.xu * u + self.xuu * u * u
        return min(1.0, math.sqrt(drag / self.t_max))

    def step(self, state: VesselState, command: ActuatorCommand, disturbance: Disturbance, dt: float) -> VesselState:
        """Advance ``dt`` seconds: exact actuator laws, then RK4 for the hull with the mean actuator values."""
        # rudder servo: angle limit on the command, rate limit on the motion (actual != commanded)
        lim = self.rudder_limit
        target = min(lim, max(-lim, command.rudder_rad))
        max_move = self.rudder_rate * dt
        delta1 = state.rudder_rad + min(max_move, max(-max_move, target - state.rudder_rad))
        throttle = min(1.0, max(-1.0, command.throttle))
        prop1 = throttle + (state.prop - throttle) * math.exp(-dt / self.tau_prop)
        delta = 0.5 * (state.rudder_rad + delta1)
        thrust = 0.5 * (self.thrust(state.prop) + self.thrust(prop1))

        cn, ce = disturbance.current_north_m_s, disturbance.current_east_m_s
        fx, fy, fn = disturbance.force_surge_n, disturbance.force_sway_n, disturbance.moment_yaw_n_m
        f = self._hull
        psi, u, v, r = state.heading_rad, state.u_m_s, state.v_m_s, state.r_rad_s
        h = 0.5 * dt
        k1 = f(psi, u, v, r, delta, thrust, fx, fy, fn)
        k2 = f(psi + h * k1[2], u + h * k1[3], v + h * k1[4], r + h * k1[5], delta, thrust, fx, fy, fn)
        k3 = f(psi + h * k2[2], u + h * k2[3], v + h * k2[4], r + h * k2[5], delta, thrust, fx, fy, fn)
        k4 = f(psi + dt * k3[2], u + dt * k3[3], v + dt * k3[4], r + dt * k3[5], delta, thrust, fx, fy, fn)
        w = dt / 6.0
        d = [w * (a + 2.0 * b + 2.0 * c + e) for a, b, c, e in zip(k1, k2, k3, k4, strict=True)]
        psi1 = psi + d[2]
        return VesselState(
            north_m=state.north_m + d[0] + cn * dt,
            east_m=state.east_m + d[1] + ce * dt,
            heading_rad=math.atan2(math.sin(psi1), math.cos(psi1)),
            u_m_s=u + d[3],
            v_m_s=v + d[4],
            r_rad_s=r + d[5],
            rudder_rad=delta1,
            prop=prop1,
        )

    def _hull(self, psi, u, v, r, delta, thrust, fx, fy, fn):  # pragma: no cover - overridden
        raise NotImplementedError


class NomotoModel(_Model):
    """The paper's first-order Nomoto boat (eq. 4-6) with speed scaling, surge dynamics and leeway."""

    def __init__(self, cfg: VesselConfig):
        super().__init__(cfg)
        self.k0, self.t0 = cfg.K_1_s, cfg.T_s
        self.yv = cfg.sway_damping_n_s_m
        self.yvv = cfg.sway_quadratic_damping_n_s2_m2

    def _hull(self, psi, u, v, r, delta, thrust, fx, fy, fn):
        c, s = math.cos(psi), math.sin(psi)
        scale = max(abs(u) / self.u0, _MIN_SPEED_SCALE)
        # K = K0 s, T = T0 / s:  r' = (K delta - r) / T + d
        r_dot = (self.k0 * scale * delta - r) * scale / self.t0 + fn / self.m33
        u_dot = (thrust - self.xu * u - self.xuu * abs(u) * u + fx) / self.m11
        v_dot = (-self.yv * scale * v - self.yvv * abs(v) * v + fy) / self.m22
        return (u * c - v * s, u * s + v * c, r, u_dot, v_dot, r_dot)


class ThreeDofModel(_Model):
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
        self.wash = cfg.prop_wash * 8.0 / (water_density_kg_m3 * math.pi * _PROP_DIAMETER_M**2)

    def _hull(self, psi, u, v, r, delta, thrust, fx, fy, fn):
        c, s = math.cos(psi), math.sin(psi)
        scale = max(abs(u) / self.u0, _MIN_SPEED_SCALE)
        # rudder: lifting foil in the hull flow plus part of the slipstream
        ua = u if u > 0.0 else 0.0
        vx2 = ua * ua + (self.wash * thrust if thrust > 0.0 else 0.0)
        vr = v + self.xr * r
        alpha = delta + math.atan2(vr, math.sqrt(vx2))
        alpha = _STALL_RAD if alpha > _STALL_RAD else (-_STALL_RAD if alpha < -_STALL_RAD else alpha)
        lift = self.lift * alpha * (vx2 + vr * vr)
        cd, sd = math.cos(delta), math.sin(delta)
        y_rud = -lift * cd
        # M nu' = tau - C_RB nu - C_A nu - D nu
        u_dot = (thrust - lift * sd + (self.m + self.ya) * v * r - self.xu * u - self.xuu * abs(u) * u + fx) / (
            self.m11
        )
        v_dot = (
            y_rud - (self.m + self.xa) * u * r - scale * (self.yv * v + self.yr * r) - self.yvv * abs(v) * v + fy
        ) / self.m22
        r_dot = (
            self.xr * y_rud - (self.ya - self.xa) * u * v - scale * (self.nv * v + self.nr * r) - self.nrr * abs(r) * r
        ) / self.m33 + fn / self.m33
        return (u * c - v * s, u * s + v * c, r, u_dot, v_dot, r_dot)


def make_model(cfg: VesselConfig, water_density_kg_m3: float = 1025.0) -> NomotoModel | ThreeDofModel:
    """The plant ``cfg.model`` names ("nomoto" or "3dof")."""
    if cfg.model == "nomoto":
        return NomotoModel(cfg)
    return ThreeDofModel(cfg, water_density_kg_m3)


def dynamics(
    state: VesselState,
    command: ActuatorCommand,
    disturbance: Disturbance,
    dt: float,
    model: NomotoModel | ThreeDofModel,
) -> VesselState:
    """Pure one-step plant update (RK4 over ``dt``) for ``model``; see the module docstring for the equations."""
    return model.step(state, command, disturbance, dt)
