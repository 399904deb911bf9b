"""Path-frame state estimator: an extended Kalman filter between the flight controller's measurements and the MPC.

State (relative to the reference the boat follows: a straight leg or the turn's arc, see ``autopilot.reference``)

    x = [e, psi_bar, r, v, d, b, s]

cross-track error e (m, + = right), heading error psi_bar (rad), yaw rate r (rad/s), lateral drift v (m/s, + moves
the boat right: current, leeway), yaw disturbance d (rad/s^2, the d of eq. 7), gyro bias b (rad/s) and the hull's
sideslip s (m/s): a real hull's velocity does not point along its heading while it yaws (sway lags the bow), so
the course over ground and the heading differ by a quickly varying amount that a slowly varying drift must not
absorb (it would feed the MPC's crab-angle target and close a loop through the rudder).

Model: the paper's error model (eq. 1-7) with the Serret-Frenet curvature term and the drift of ``autopilot.drift``,

    e' = U sin(psi_bar) + v + s,   psi_bar' = r - kappa U,   r' = (K delta - r) / T + d,
    v' = w_v,  d' = w_d,  b' = w_b,  s' = -s / tau_s + w_s

with kappa the reference's curvature (eq. 1; 0 on a straight leg), the random walks w_v, w_d, w_b and the
sideslip a first-order Gauss-Markov process (correlation time tau_s, about the sway time constant). Over an
interval dt with the rudder delta and d held (zero-order hold, as in eq. 14) the yaw channel is integrated exactly,

    r+ = phi r + (1 - phi) w,   psi_bar+ = psi_bar + a r + c w - kappa U dt,   phi = exp(-dt/T), a = T (1 - phi),
    c = dt - a,  w = K delta + T d,

and e to first order in the heading change over the interval (exact for psi_bar constant):

    e+ = e + v dt + s tau_s (1 - exp(-dt/tau_s)) + U [sin(psi_bar) dt + cos(psi_bar) (T c r + (dt^2/2 - T c) w
         - kappa U dt^2 / 2)].

Long gaps are integrated in steps of at most ``MAX_PREDICT_STEP_S``. The rudder delta is the servo's mean position
over the interval: it moves from where it was towards the command at most at the rudder rate limit (the servo the
MPC's constraints describe), so a step in the command is not taken as an instant step in the rudder.

Measurements (each optional: a sample may carry any subset, at irregular times):

    cross-track e_m = e + n_e          (position through the reference's geometry)
    heading     psi_m = psi_bar + n_h  (ATTITUDE.yaw minus the reference's tangent)
    gyro        r_m = r + b + n_r      (ATTITUDE.yawspeed)
    lateral ground velocity  v_m = U sin(psi_bar) + v + s + n_v   (GLOBAL_POSITION_INT vx, vy across the reference)

fused one after another (scalar EKF updates in the short form P - k (P h)^T, each linearised where the previous
left the estimate; one sample's are computed together, :meth:`PathEstimator.update_measurements`) with noise from a
``usvcore.sensors.SensorModel``
(:meth:`PathEstimator.set_sensors` changes it mid-run, the state kept: the fix the flight controller reports changed,
see ``autopilot.gnss_quality``). Only the ground velocity observes the sideslip apart from the drift; without it
(:meth:`PathEstimator.hold_sideslip`) the sideslip is held at zero with no variance instead of following the
position noise. The yaw
disturbance's random walk is tuned in rudder-equivalent units (d = K / T delta_eq), so one tuning fits boats whose K
differs a hundredfold (the paper's literal K and the physical one).

Segment switches: the state is re-expressed on the new reference (:meth:`PathEstimator.reframe`), not reset: e and
psi_bar become the errors of the same estimated pose to the new reference, the drift is rotated (its component along
the new reference's normal; the unknown along-track part adds variance), r, d and b carry over.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from autopilot.estimator_tuning import EstimatorTuning
from autopilot.nomoto import NomotoModel
from usvcore.angles import wrap_pi
from usvcore.frozen_init import dict_init
from usvcore.sensors import SensorModel

#: state layout
E, PSI, R, V, D, B, S = range(7)
N_STATES = 7
#: the entries of the transition matrix F that are not the identity's and only the interval dt sets (e's
#: derivatives by psi_bar, r and d move with the state: _predict_step sets them)
_F_STEP_ENTRIES = ((E, V), (E, S), (PSI, R), (PSI, D), (R, R), (R, D), (S, S))
#: the measurement basis (columns e, psi_bar, r + b, v + s): every measurement's h is a combination of these
_BASIS = np.zeros((N_STATES, 4))
_BASIS[E, 0] = _BASIS[PSI, 1] = _BASIS[R, 2] = _BASIS[B, 2] = _BASIS[V, 3] = _BASIS[S, 3] = 1.0
_dot = np.dot  # on 7 x 7 arrays np.dot costs a third of the @ operator (numpy's matmul is a generalised ufunc)
#: longest interval integrated in one prediction step (s)
MAX_PREDICT_STEP_S = 0.1
#: measurement variances never go below these (a perfect sensor still leaves the filter well-conditioned)
_MIN_STD = {"e": 1e-3, "psi": 1e-4, "r": 1e-4, "vel": 1e-3}


@dict_init  # built every control step
@dataclass(frozen=True)
class NavEstimate:
    """What the estimator believes now (relative to the reference being followed).

    Attributes
    ----------
    time_s
        the sample time the estimate is for
    cross_track_m
        e (+ = right of the reference, autopilot.path's sign)
    heading_error_rad
        psi_bar, wrapped
    yaw_rate_rad_s
        r, gyro bias removed
    drift_m_s
        lateral drift v
    disturbance
        yaw disturbance d (rad/s^2, units of autopilot.observer)
    gyro_bias_rad_s
        b
    covariance
        (7, 7) covariance of (e, psi_bar, r, v, d, b, s)
    initialised
        False until a sample with position and heading arrived (the values are then zeros)
    sideslip_m_s
        s, the lateral velocity of the hull's sideslip
    position_wander_m
        the receiver's slow position wander (per axis, the sensor model's): an error of the measured position the
        filter has no state for, so no averaging removes it from the estimate
    """

    time_s: float
    cross_track_m: float
    heading_error_rad: float
    yaw_rate_rad_s: float
    drift_m_s: float
    disturbance: float
    gyro_bias_rad_s: float
    covariance: NDArray[np.float64]
    initialised: bool = True
    sideslip_m_s: float = 0.0
    position_wander_m: float = 0.0

    @property
    def std(self) -> NDArray[np.float64]:
        """Standard deviations of (e, psi_bar, r, v, d, b, s)."""
        return np.sqrt(np.maximum(np.diag(self.covariance), 0.0))

    @property
    def cross_track_std_m(self) -> float:
        """The 1-sigma uncertainty of ``cross_track_m`` about the true cross-track error (m): the covariance's e
        entry and the receiver's wander together, sqrt(P_ee + wander^2).

        The filter takes the wander for white noise (``usvcore.sensors``: it has no state for it), so P_ee alone
        shrinks to what averaging many fixes gives (0.1 m with an ordinary GNSS at 5 Hz) while the estimate follows
        the wandering fixes (0.8 m off for a minute): the crew's band must hold that error too."""
        return math.sqrt(max(float(self.covariance[E, E]), 0.0) + self.position_wander_m**2)

    @property
    def state(self) -> np.ndarray:
        """(e, psi_bar, r, v, d, b, s), the covariance's order."""
        return np.array([self.cross_track_m, self.heading_error_rad, self.yaw_rate_rad_s, self.drift_m_s,
                         self.disturbance, self.gyro_bias_rad_s, self.sideslip_m_s])  # fmt: skip


def servo_mean(position: float, command: float, rate_limit: float, dt: float) -> tuple[float, float]:
    """(mean position over dt, position at the end) of a servo moving from ``position`` towards ``command`` at
    most at ``rate_limit``."""
    move = command - position
    reach = abs(move) / rate_limit if rate_limit > 0.0 else 0.0
    if reach >= dt:  # still moving at the end
        step = math.copysign(rate_limit * dt, move)
        return position + 0.5 * step, position + step
    # arrives after ``reach`` seconds, then holds
    mean = (reach * (position + 0.5 * move) + (dt - reach) * command) / dt
    return mean, command


class PathEstimator:
    """Extended Kalman filter on (e, psi_bar, r, v, d, b); see the module docstring.

    Parameters
    ----------
    model
        the Nomoto model (K, T, U) the controller uses; :meth:`set_speed` changes U
    sensors
        noise of the measurements
    tuning
        process noise and priors
    rudder_limit_rad, rudder_rate_limit_rad_s
        the servo (the applied command is clipped and rate limited)
    """

    def __init__(
        self,
        model: NomotoModel,
        sensors: SensorModel,
        tuning: EstimatorTuning | None = None,
        *,
        rudder_limit_rad: float = math.inf,
        rudder_rate_limit_rad_s: float = math.inf,
    ) -> None:
        if model.K == 0.0:
            raise ValueError("the Nomoto gain K must be non-zero for the estimator")
        self.model = model
        self.sensors = sensors
        self.tuning = tuning or EstimatorTuning()
        self.rudder_limit_rad = float(rudder_limit_rad)
        self.rudder_rate_limit_rad_s = float(rudder_rate_limit_rad_s)
        self._speed = model.U
        self._slip_held = False
        self._ramp: tuple[float, float, float, float] | None = None  # (start s, length s, from r_e, from r_vel)
        self._target_r = (0.0, 0.0)
        self._set_noise()
        self.reset()

    def set_sensors(self, sensors: SensorModel, ramp_s: float = 0.0) -> None:
        """New measurement noise from now on (the fix changed: RTK lost under a bridge, back again): the state and
        its covariance carry over, only the weight of the next measurements changes.

        A better position or velocity noise is taken in over ``ramp_s`` seconds (geometrically, from the noise
        before): a regained RTK fix moves the position by what the two fixes' errors differ by, and taken at once
        that step goes straight to the rudder. A worse noise counts at once."""
        if not isinstance(sensors, SensorModel):
            raise TypeError(f"sensors must be a SensorModel, got {type(sensors).__name__}")
        if not (math.isfinite(ramp_s) and ramp_s >= 0.0):
            raise ValueError(f"ramp_s must be a finite time >= 0 s, got {ramp_s!r}")
        before = (self._r_e, self._r_vel)
        self.sensors = sensors
        self._set_noise()
        target = (self._r_e, self._r_vel)
        if self._ramp is None and ramp_s > 0.0 and self.time_s is not None and before > target:
            self._ramp = (self.time_s, ramp_s, max(before[0], target[0]), max(before[1], target[1]))
        if self._ramp is not None:
            self._target_r = target
            self._apply_ramp()

    def _apply_ramp(self) -> None:
        """The position and velocity variances along the ramp of :meth:`set_sensors` at the estimator's time."""
        assert self._ramp is not None
        start, length, from_e, from_vel = self._ramp
        target_e, target_vel = self._target_r
        left = max(0.0, 1.0 - ((self.time_s or start) - start) / length)
        self._r_e = target_e * (max(from_e, target_e) / target_e) ** left
        self._r_vel = target_vel * (max(from_vel, target_vel) / target_vel) ** left
        if left == 0.0:
            self._ramp = None

    @property
    def sideslip_held(self) -> bool:
        return self._slip_held

    def hold_sideslip(self, held: bool) -> None:
        """Hold the sideslip at zero (True) while nothing observes it: without a ground velocity the position alone
        cannot tell it from the drift and the heading, and a free sideslip state would follow the position noise
        (and the rudder with it). Released (False), it starts again from its stationary prior."""
        if held == self._slip_held:
            return
        self._slip_held = bool(held)
        self._step_dt = math.nan  # the sideslip's process noise changes
        self.x[S] = 0.0
        self.P[S, :] = 0.0
        self.P[:, S] = 0.0
        if not held:
            self.P[S, S] = self._slip_var

    def _set_noise(self) -> None:
        s, t, m = self.sensors, self.tuning, self.model
        self._r_e = max(s.position_std_m, _MIN_STD["e"]) ** 2
        self._r_psi = max(s.heading_std_rad, _MIN_STD["psi"]) ** 2
        self._r_r = max(s.gyro_std_rad_s, _MIN_STD["r"]) ** 2
        self._r_vel = max(s.velocity_std_m_s, _MIN_STD["vel"]) ** 2
        d_scale = abs(m.K) / m.T  # d per rad of rudder-equivalent
        self._qc = np.array([
            t.cross_track_model_std**2,
            0.0,
            t.yaw_rate_model_std**2,
            t.drift_walk_m_s_sqrt_s**2,
            (d_scale * t.rudder_equivalent_walk_rad_sqrt_s) ** 2,
            max(s.gyro_bias_walk_rad_s_sqrt_s, 1e-6) ** 2,
            0.0,  # the sideslip's noise enters through its exact discretisation
        ])  # fmt: skip
        self._slip_var = t.sideslip_std_for(s.position_std_m) ** 2
        self._f = np.eye(N_STATES)
        self._half_f = 0.5 * self._f
        self._half_f_t = self._half_f.T  # a view: follows _half_f's entries
        self._step_dt = math.nan  # _set_step fills F's dt entries, Q and the constants of the next prediction
        self._p0 = np.diag([
            self._r_e,
            self._r_psi,
            self._r_r + s.gyro_bias_rad_s**2 + 0.01,
            t.initial_drift_std_m_s**2,
            (d_scale * t.initial_rudder_equivalent_std_rad) ** 2,
            max(s.gyro_bias_rad_s, 1e-4) ** 2,
            self._slip_var,
        ])  # fmt: skip

    def reset(self) -> None:
        """Forget everything: the next sample with a cross-track error and a heading error initialises."""
        self.x = np.zeros(N_STATES)
        self.P = self._p0.copy()
        self._hold_prior()
        if self._ramp is not None:  # a new start: the sensors' noise as it is
            self._ramp = None
            self._r_e, self._r_vel = self._target_r
        self.initialised = False
        self.time_s: float | None = None
        self._servo: float | None = None

    def _hold_prior(self) -> None:
        if self._slip_held:
            self.P[S, :] = 0.0
            self.P[:, S] = 0.0

    @property
    def speed_m_s(self) -> float:
        return self._speed

    def set_speed(self, speed_m_s: float) -> None:
        """The speed through the water U used by the kinematics (>= 0)."""
        if not (math.isfinite(speed_m_s) and speed_m_s >= 0.0):
            raise ValueError(f"speed must be a finite speed >= 0 m/s, got {speed_m_s!r}")
        self._speed = float(speed_m_s)

    def initialise(self, time_s: float, cross_track_m: float, heading_error_rad: float,
                   yaw_rate_rad_s: float | None = None, command: float = 0.0) -> None:  # fmt: skip
        """Start from a first measurement (bias and disturbance unknown, drift zero)."""
        self.x = np.zeros(N_STATES)
        self.P = self._p0.copy()
        self._hold_prior()
        self.x[E] = cross_track_m
        self.x[PSI] = wrap_pi(heading_error_rad)
        if yaw_rate_rad_s is not None:
            self.x[R] = yaw_rate_rad_s
        self.time_s = float(time_s)
        self._servo = min(max(command, -self.rudder_limit_rad), self.rudder_limit_rad)
        self.initialised = True

    # -- prediction ------------------------------------------------------------------------------------------------

    def predict(self, time_s: float, command: float, curvature_1_m: float = 0.0) -> None:
        """Propagate to ``time_s`` with ``command`` (the actuator's command since the previous sample) held."""
        if not self.initialised or self.time_s is None:
            raise RuntimeError("predict before the estimator was initialised")
        dt_total = time_s - self.time_s
        if not (math.isfinite(dt_total) and dt_total > 0.0):
            raise ValueError(f"sample time must be after the previous one ({self.time_s!r} s), got {time_s!r}")
        command = min(max(command, -self.rudder_limit_rad), self.rudder_limit_rad)
        steps = max(1, math.ceil(dt_total / MAX_PREDICT_STEP_S - 1e-9))
        dt = dt_total / steps
        servo = command if self._servo is None else self._servo
        for _ in range(steps):
            mean, servo = servo_mean(servo, command, self.rudder_rate_limit_rad_s, dt)
            self._predict_step(dt, mean, curvature_1_m)
        self._servo = servo
        self.time_s = float(time_s)
        if self._ramp is not None:
            self._apply_ramp()

    def _predict_step(self, dt: float, rudder: float, kappa: float) -> None:
        k, t = self.model.K, self.model.T
        u = self._speed
        e, psi, r, v, d, _b, slip = self.x.tolist()
        if dt != self._step_dt:
            self._set_step(dt)
        phi, a, c, decay, slip_integral = self._step
        w = k * rudder + t * d
        cos_p, sin_p = math.cos(psi), math.sin(psi)
        heading_change = t * c * r + (0.5 * dt * dt - t * c) * w - 0.5 * kappa * u * dt * dt
        x = self.x
        x[E] = e + v * dt + slip * slip_integral + u * (sin_p * dt + cos_p * heading_change)
        x[S] = decay * slip
        x[PSI] = wrap_pi(psi + a * r + c * w - kappa * u * dt)
        x[R] = phi * r + (1.0 - phi) * w
        # the entries of F that move with the state (the others only with dt: _set_step), in F and in F / 2
        f, half_f = self._f, self._half_f
        de_dpsi = f[E, PSI] = u * (cos_p * dt - sin_p * heading_change)
        de_dr = f[E, R] = u * cos_p * t * c
        de_dd = f[E, D] = u * cos_p * (0.5 * dt * dt - t * c) * t
        half_f[E, PSI], half_f[E, R], half_f[E, D] = 0.5 * de_dpsi, 0.5 * de_dr, 0.5 * de_dd
        q = self._q
        # the drift of a current turns with the reference: along an arc its lateral part changes at kappa U times
        # the (unknown) along-track part
        if kappa != 0.0:
            q = q.copy()
            q[V, V] += (kappa * u * self.tuning.initial_drift_std_m_s) ** 2 * dt
        # P+ = F P F^T + Q, made symmetric as (M + M^T) / 2: with M = F P (F / 2)^T that is M + M^T, the same
        # numbers (halving is exact in binary floating point), two array operations fewer
        p = _dot(_dot(f, self.P), self._half_f_t)
        self.P = p + p.T + q

    def _set_step(self, dt: float) -> None:
        """What the prediction over ``dt`` needs that only dt changes (samples mostly come at one rate): the yaw
        channel's phi, a, c, the sideslip's decay and integral (module docstring), those entries of F, and Q."""
        t, tau_s = self.model.T, self.tuning.sideslip_time_s
        phi = math.exp(-dt / t)
        a = t * (1.0 - phi)
        c = dt - a
        decay = math.exp(-dt / tau_s)
        slip_integral = tau_s * (1.0 - decay)
        self._step = (phi, a, c, decay, slip_integral)
        self._step_dt = dt
        for (row, col), value in zip(_F_STEP_ENTRIES, (
            dt,  # de+/dv
            slip_integral,  # de+/ds
            a,  # dpsi+/dr
            c * t,  # dpsi+/dd
            phi,  # dr+/dr
            (1.0 - phi) * t,  # dr+/dd
            decay,  # ds+/ds
        ), strict=True):  # fmt: skip
            self._f[row, col] = value
            self._half_f[row, col] = 0.5 * value
        q = self._qc * dt
        q[S] = 0.0 if self._slip_held else self._slip_var * (1.0 - decay * decay)
        self._q = np.diag(q)

    # -- measurement updates ---------------------------------------------------------------------------------------

    def update_cross_track(self, cross_track_m: float, variance_scale: float = 1.0) -> float:
        """Fuse a cross-track error; ``variance_scale`` (>= 1) inflates the noise of a repeated GNSS fix. Returns
        the normalised innovation squared (as the other ``update_*``)."""
        return self._fuse(cross_track_m, None, None, None, variance_scale, 1.0)

    def update_heading_error(self, heading_error_rad: float) -> float:
        return self._fuse(None, heading_error_rad, None, None, 1.0, 1.0)

    def update_yaw_rate(self, gyro_rad_s: float) -> float:
        """Fuse a gyro reading (r + b)."""
        return self._fuse(None, None, gyro_rad_s, None, 1.0, 1.0)

    def update_lateral_velocity(self, lateral_velocity_m_s: float, variance_scale: float = 1.0) -> float:
        """Ground velocity across the reference (+ = to the right), from the GNSS velocity; ``variance_scale`` as
        for :meth:`update_cross_track`."""
        return self._fuse(None, None, None, lateral_velocity_m_s, 1.0, variance_scale)

    def update_measurements(
        self,
        cross_track_m: float | None = None,
        heading_error_rad: float | None = None,
        gyro_rad_s: float | None = None,
        lateral_velocity_m_s: float | None = None,
        *,
        cross_track_scale: float = 1.0,
        lateral_velocity_scale: float = 1.0,
    ) -> None:
        """Fuse one sample's measurements (any may be None: not in this sample), in this order: cross-track error,
        heading error, gyro, lateral ground velocity; the same as the four ``update_*`` calls one after another."""
        self._fuse(cross_track_m, heading_error_rad, gyro_rad_s, lateral_velocity_m_s, cross_track_scale,
                   lateral_velocity_scale)  # fmt: skip

    def _fuse(
        self,
        cross_track_m: float | None,
        heading_error_rad: float | None,
        gyro_rad_s: float | None,
        lateral_velocity_m_s: float | None,
        cross_track_scale: float,
        lateral_velocity_scale: float,
    ) -> float:
        """The scalar Kalman updates of the given measurements one after another, each linearised at the estimate
        the previous ones left (module docstring), applied to x and P at once; returns the last one's normalised
        innovation squared nu^2 / s (0 with no measurement).

        Update k is x += g_k nu_k, P -= g_k ph_k^T with ph_k = P_k-1 h_k, s_k = h_k^T ph_k + r_k, g_k = ph_k / s_k.
        Every h is a combination h = B eta of the four columns of ``_BASIS`` (e, psi_bar, r + b, v + s; the ground
        velocity's eta is (0, U cos psi_bar, 0, 1)), so with C = P_0 B and G = B^T P_0 B (4 x 4)

            ph_k = C beta_k,   beta_k = eta_k - sum_j<k beta_j (eta_k^T G beta_j) / s_j,   s_k = eta_k^T G beta_k + r_k,

        and what the measurements predict, B^T x, moves by G beta_k nu_k / s_k at each update. That recursion runs on
        plain floats (four entries: cheaper than numpy's calls); x and P then change once,

            x = x_0 + C sum_k beta_k nu_k / s_k,   P = P_0 - sum_k (ph_k / s_k) ph_k^T,

        the sequential updates' numbers to rounding (tests/autopilot/test_estimator.py holds them to it). The heading
        error is kept wrapped after each update, as the sequential updates keep it.
        """
        c = _dot(self.P, _BASIS)
        c_rows = c.tolist()
        # G = B^T C: B's columns pick (sums of) C's rows (unrolled: a generator over four entries costs ten times)
        g00, g01, g02, g03 = c_rows[E]
        g10, g11, g12, g13 = c_rows[PSI]
        (a0, a1, a2, a3), (d0, d1, d2, d3) = c_rows[R], c_rows[B]
        g20, g21, g22, g23 = a0 + d0, a1 + d1, a2 + d2, a3 + d3
        (a0, a1, a2, a3), (d0, d1, d2, d3) = c_rows[V], c_rows[S]
        g30, g31, g32, g33 = a0 + d0, a1 + d1, a2 + d2, a3 + d3
        x0 = self.x
        e_, psi_, r_, _v, _d, b_, s_ = x0.tolist()
        z0, z1, z2, z3 = e_, psi_, r_ + b_, _v + s_  # B^T x
        gain0 = gain1 = gain2 = gain3 = 0.0  # sum_k beta_k nu_k / s_k
        done: list[tuple[float, float, float, float, float, float, float, float, float]] = []  # beta, G beta, 1/s
        columns: list[tuple[float, float, float, float]] = []  # beta_k / sqrt(s_k): C times them is Y (below)
        nis = 0.0
        for kind in range(4):
            # eta_k (h0..h3) and G eta_k (q0..q3): the unit measurements pick a column of G
            if kind == 0:
                if cross_track_m is None:
                    continue
                h0, h1, h2, h3, q0, q1, q2, q3 = 1.0, 0.0, 0.0, 0.0, g00, g10, g20, g30
                nu, r = cross_track_m - z0, self._r_e * cross_track_scale
            elif kind == 1:
                if heading_error_rad is None:
                    continue
                h0, h1, h2, h3, q0, q1, q2, q3 = 0.0, 1.0, 0.0, 0.0, g01, g11, g21, g31
                nu, r = wrap_pi(heading_error_rad - z1), self._r_psi
            elif kind == 2:
                if gyro_rad_s is None:
                    continue
                h0, h1, h2, h3, q0, q1, q2, q3 = 0.0, 0.0, 1.0, 0.0, g02, g12, g22, g32
                nu, r = gyro_rad_s - z2, self._r_r
            else:
                if lateral_velocity_m_s is None:
                    continue
                u = self._speed
                h0, h1, h2, h3 = 0.0, u * math.cos(z1), 0.0, 1.0
                q0, q1, q2, q3 = h1 * g01 + g03, h1 * g11 + g13, h1 * g21 + g23, h1 * g31 + g33
                nu, r = lateral_velocity_m_s - u * math.sin(z1) - z3, self._r_vel * lateral_velocity_scale
            b0, b1, b2, b3 = h0, h1, h2, h3
            for p0, p1, p2, p3, t0, t1, t2, t3, inv_s in done:  # beta_j and G beta_j, taken out of beta_k, G beta_k
                w = (h0 * t0 + h1 * t1 + h2 * t2 + h3 * t3) * inv_s
                b0, b1, b2, b3 = b0 - w * p0, b1 - w * p1, b2 - w * p2, b3 - w * p3
                q0, q1, q2, q3 = q0 - w * t0, q1 - w * t1, q2 - w * t2, q3 - w * t3
            s = h0 * q0 + h1 * q1 + h2 * q2 + h3 * q3 + r
            inv_s = 1.0 / s
            step = nu * inv_s
            z0, z1, z2, z3 = z0 + q0 * step, z1 + q1 * step, z2 + q2 * step, z3 + q3 * step
            if not -math.pi < z1 <= math.pi:
                z1 = wrap_pi(z1)
            gain0, gain1, gain2, gain3 = gain0 + b0 * step, gain1 + b1 * step, gain2 + b2 * step, gain3 + b3 * step
            done.append((b0, b1, b2, b3, q0, q1, q2, q3, inv_s))
            root = math.sqrt(inv_s)
            columns.append((b0 * root, b1 * root, b2 * root, b3 * root))
            nis = nu * step
        if not done:
            return 0.0
        # Y's columns ph_k / sqrt(s_k) (P -= Y Y^T: numpy forms Y Y^T symmetric, so P stays so) and, last, the gain
        # sum's C times
        columns.append((gain0, gain1, gain2, gain3))
        y = _dot(c, np.array(columns).T)  # (7, m + 1)
        x = x0 + y[:, -1]
        x[PSI] = z1  # wrapped as the updates went
        self.x = x
        ph = y[:, :-1]
        self.P = self.P - _dot(ph, ph.T)
        return nis

    # -- reference changes -----------------------------------------------------------------------------------------

    def reframe(self, cross_track_m: float, heading_error_rad: float, rotation_rad: float,
                along_track_variance_m2: float) -> None:  # fmt: skip
        """Re-express the state on a new reference whose tangent is ``rotation_rad`` from the old one (new minus old).

        ``cross_track_m`` and ``heading_error_rad`` are the estimated pose's errors to the new reference (computed by
        the caller's geometry). The old e's variance and the along-track position's variance mix by the rotation; the
        drift keeps its component across the new reference (the along-track part is unknown: its prior variance is
        added), r, d and b carry over unchanged.
        """
        if not self.initialised:
            return
        c, s = math.cos(rotation_rad), math.sin(rotation_rad)
        x, p = self.x, self.P
        x[E] = cross_track_m
        x[PSI] = wrap_pi(heading_error_rad)
        x[V] = c * x[V]
        t = np.eye(N_STATES)
        t[E, E] = c
        t[V, V] = c
        p = t @ p @ t.T
        p[E, E] += s * s * along_track_variance_m2
        p[V, V] += s * s * self.tuning.initial_drift_std_m_s**2
        self.P = p

    # -- output ----------------------------------------------------------------------------------------------------

    def estimate(self) -> NavEstimate:
        e, psi, r, v, d, b, s = self.x.tolist()
        time_s = self.time_s if self.time_s is not None else math.nan
        return NavEstimate(time_s, e, psi, r, v, d, b, self.P.copy(), self.initialised, s, self._wander_now())

    def _wander_now(self) -> float:
        """The receiver's wander the estimate still carries: the sensor model's, and along a ramp of
        :meth:`set_sensors` (a better fix) in proportion to the position noise the filter counts with, since the
        estimate takes the better fixes in only as fast as that noise comes down."""
        s = self.sensors
        if s.position_wander_m == 0.0:
            return 0.0
        return s.position_wander_m * math.sqrt(self._r_e) / max(s.position_std_m, _MIN_STD["e"])
