"""Path-frame state estimator: an extended Kalman filter between the flight controller's measurements and the MPC.

State (relative to the reference the boat follows: a straight leg or the turn's arc, see ``autopilot.reference``)

    x = [e, psi_bar, r, v, d, b]

cross-track error e (m, + = right), heading error psi_bar (rad), yaw rate r (rad/s), lateral drift v (m/s, + moves
the boat right: current, leeway), yaw disturbance d (rad/s^2, the d of eq. 7) and gyro bias b (rad/s).

Model: the paper's error model (eq. 1-7) with the Serret-Frenet curvature term and the drift of ``autopilot.drift``,

    e' = U sin(psi_bar) + v,   psi_bar' = r - kappa U,   r' = (K delta - r) / T + d,   v' = w_v,  d' = w_d,  b' = w_b

with kappa the reference's curvature (eq. 1; 0 on a straight leg) and the random walks w_v, w_d, w_b. Over an
interval dt with the rudder delta and d held (zero-order hold, as in eq. 14) the yaw channel is integrated exactly,

    r+ = phi r + (1 - phi) w,   psi_bar+ = psi_bar + a r + c w - kappa U dt,   phi = exp(-dt/T), a = T (1 - phi),
    c = dt - a,  w = K delta + T d,

and e to first order in the heading change over the interval (exact for psi_bar constant):

    e+ = e + v dt + U [sin(psi_bar) dt + cos(psi_bar) (T c r + (dt^2/2 - T c) w - kappa U dt^2 / 2)].

Long gaps are integrated in steps of at most ``MAX_PREDICT_STEP_S``. The rudder delta is the servo's mean position
over the interval: it moves from where it was towards the command at most at the rudder rate limit (the servo the
MPC's constraints describe), so a step in the command is not taken as an instant step in the rudder.

Measurements (each optional: a sample may carry any subset, at irregular times):

    cross-track e_m = e + n_e          (position through the reference's geometry)
    heading     psi_m = psi_bar + n_h  (ATTITUDE.yaw minus the reference's tangent)
    gyro        r_m = r + b + n_r      (ATTITUDE.yawspeed)
    lateral ground velocity  v_m = U sin(psi_bar) + v + n_v   (GLOBAL_POSITION_INT vx, vy across the reference)

fused one at a time (scalar updates, Joseph form) with noise from a ``autopilot.sensors.SensorModel``. The yaw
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

from autopilot.angles import wrap_pi
from autopilot.nomoto import NomotoModel
from autopilot.sensors import SensorModel

#: state layout
E, PSI, R, V, D, B = range(6)
N_STATES = 6
#: longest interval integrated in one prediction step (s)
MAX_PREDICT_STEP_S = 0.1
#: measurement variances never go below these (a perfect sensor still leaves the filter well-conditioned)
_MIN_STD = {"e": 1e-3, "psi": 1e-4, "r": 1e-4, "vel": 1e-3}


@dataclass(frozen=True)
class EstimatorTuning:
    """Process noise and priors of the filter (the measurement noise comes from the sensor model).

    Parameters
    ----------
    drift_walk_m_s_sqrt_s : random walk of the lateral drift v
    rudder_equivalent_walk_rad_sqrt_s : random walk of the yaw disturbance in rudder-equivalent units (d T / K)
    yaw_rate_model_std : white yaw acceleration the Nomoto model misses, rad/s^2 per sqrt(Hz)
    cross_track_model_std : white lateral velocity the model misses (sway in turns), m/s per sqrt(Hz)
    initial_drift_std_m_s, initial_rudder_equivalent_std_rad : prior standard deviations of v and d (d in
        rudder-equivalent units)
    """

    drift_walk_m_s_sqrt_s: float = 0.03
    rudder_equivalent_walk_rad_sqrt_s: float = 0.03
    yaw_rate_model_std: float = 0.002
    cross_track_model_std: float = 0.02
    initial_drift_std_m_s: float = 0.3
    initial_rudder_equivalent_std_rad: float = 0.05

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise ValueError(f"estimator tuning {name} must be finite and > 0, got {value!r}")


@dataclass(frozen=True)
class NavEstimate:
    """What the estimator believes now (relative to the reference being followed).

    Attributes
    ----------
    time_s : the sample time the estimate is for
    cross_track_m : e (+ = right of the reference, autopilot.path's sign)
    heading_error_rad : psi_bar, wrapped
    yaw_rate_rad_s : r, gyro bias removed
    drift_m_s : lateral drift v
    disturbance : yaw disturbance d (rad/s^2, units of autopilot.observer)
    gyro_bias_rad_s : b
    covariance : (6, 6) covariance of (e, psi_bar, r, v, d, b)
    initialised : False until a sample with position and heading arrived (the values are then zeros)
    """

    time_s: float
    cross_track_m: float
    heading_error_rad: float
    yaw_rate_rad_s: float
    drift_m_s: float
    disturbance: float
    gyro_bias_rad_s: float
    covariance: np.ndarray
    initialised: bool = True

    @property
    def std(self) -> np.ndarray:
        """Standard deviations of (e, psi_bar, r, v, d, b)."""
        return np.sqrt(np.maximum(np.diag(self.covariance), 0.0))

    @property
    def state(self) -> np.ndarray:
        return np.array([self.cross_track_m, self.heading_error_rad, self.yaw_rate_rad_s, self.drift_m_s,
                         self.disturbance, self.gyro_bias_rad_s])  # fmt: skip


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
    model : the Nomoto model (K, T, U) the controller uses; :meth:`set_speed` changes U
    sensors : noise of the measurements
    tuning : process noise and priors
    rudder_limit_rad, rudder_rate_limit_rad_s : the servo (the applied command is clipped and rate limited)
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
        self._set_noise()
        self.reset()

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
        ])  # fmt: skip
        self._p0 = np.diag([
            self._r_e,
            self._r_psi,
            self._r_r + s.gyro_bias_rad_s**2 + 0.01,
            t.initial_drift_std_m_s**2,
            (d_scale * t.initial_rudder_equivalent_std_rad) ** 2,
            max(s.gyro_bias_rad_s, 1e-4) ** 2,
        ])  # fmt: skip

    def reset(self) -> None:
        """Forget everything: the next sample with a cross-track error and a heading error initialises."""
        self.x = np.zeros(N_STATES)
        self.P = self._p0.copy()
        self.initialised = False
        self.time_s: float | None = None
        self._servo: float | None = None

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

    def _predict_step(self, dt: float, rudder: float, kappa: float) -> None:
        k, t = self.model.K, self.model.T
        u = self._speed
        e, psi, r, v, d, _b = self.x.tolist()
        phi = math.exp(-dt / t)
        a = t * (1.0 - phi)
        c = dt - a
        w = k * rudder + t * d
        cos_p, sin_p = math.cos(psi), math.sin(psi)
        heading_change = t * c * r + (0.5 * dt * dt - t * c) * w - 0.5 * kappa * u * dt * dt
        x = self.x
        x[E] = e + v * dt + u * (sin_p * dt + cos_p * heading_change)
        x[PSI] = wrap_pi(psi + a * r + c * w - kappa * u * dt)
        x[R] = phi * r + (1.0 - phi) * w
        f = np.eye(N_STATES)
        f[E, PSI] = u * (cos_p * dt - sin_p * heading_change)
        f[E, R] = u * cos_p * t * c
        f[E, V] = dt
        f[E, D] = u * cos_p * (0.5 * dt * dt - t * c) * t
        f[PSI, R] = a
        f[PSI, D] = c * t
        f[R, R] = phi
        f[R, D] = (1.0 - phi) * t
        q = np.diag(self._qc * dt)
        # the drift of a current turns with the reference: along an arc its lateral part changes at kappa U times
        # the (unknown) along-track part
        if kappa != 0.0:
            q[V, V] += (kappa * u * self.tuning.initial_drift_std_m_s) ** 2 * dt
        self.P = f @ self.P @ f.T + q

    # -- measurement updates ---------------------------------------------------------------------------------------

    def _update(self, h: np.ndarray, innovation: float, variance: float) -> float:
        """Scalar Kalman update; returns the normalised innovation squared."""
        ph = self.P @ h
        s = float(h @ ph) + variance
        gain = ph / s
        self.x += gain * innovation
        i_kh = np.eye(N_STATES) - np.outer(gain, h)
        self.P = i_kh @ self.P @ i_kh.T + variance * np.outer(gain, gain)  # Joseph form: stays symmetric positive
        self.x[PSI] = wrap_pi(self.x[PSI])
        return innovation * innovation / s

    def update_cross_track(self, cross_track_m: float) -> float:
        h = np.zeros(N_STATES)
        h[E] = 1.0
        return self._update(h, cross_track_m - self.x[E], self._r_e)

    def update_heading_error(self, heading_error_rad: float) -> float:
        h = np.zeros(N_STATES)
        h[PSI] = 1.0
        return self._update(h, wrap_pi(heading_error_rad - self.x[PSI]), self._r_psi)

    def update_yaw_rate(self, gyro_rad_s: float) -> float:
        h = np.zeros(N_STATES)
        h[R] = 1.0
        h[B] = 1.0
        return self._update(h, gyro_rad_s - self.x[R] - self.x[B], self._r_r)

    def update_lateral_velocity(self, lateral_velocity_m_s: float) -> float:
        """Ground velocity across the reference (+ = to the right), from the GNSS velocity."""
        u, psi = self._speed, self.x[PSI]
        h = np.zeros(N_STATES)
        h[PSI] = u * math.cos(psi)
        h[V] = 1.0
        return self._update(h, lateral_velocity_m_s - u * math.sin(psi) - self.x[V], self._r_vel)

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
        x = self.x
        return NavEstimate(
            time_s=self.time_s if self.time_s is not None else math.nan,
            cross_track_m=float(x[E]),
            heading_error_rad=float(x[PSI]),
            yaw_rate_rad_s=float(x[R]),
            drift_m_s=float(x[V]),
            disturbance=float(x[D]),
            gyro_bias_rad_s=float(x[B]),
            covariance=self.P.copy(),
            initialised=self.initialised,
        )
