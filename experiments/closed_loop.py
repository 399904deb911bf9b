"""Closed-loop simulation of the paper's path-following scenario on the NONLINEAR kinematics (pure functions).

Plant (eq. 3 and 5, with the disturbance as it enters eq. 7, plus a cross current v_c beyond the paper):

    r' = (-r + K delta) / T + d(t),    psi_bar' = r,    e' = U sin(psi_bar) + v_c,    s' = U cos(psi_bar)

(s is the along-track distance, for plotting the trajectory). The rudder is held over each control interval
(zero-order hold) and the plant is integrated with fixed-step RK4 sub-steps (``KinematicsPlant``, flown by the
experiments' one loop, ``experiments.world_loop.fly_world``). Every controller sees the measured state at the sample
instants only, never d: the MPC pilot runs the disturbance observer on measured r.

The scenario of Fig. 6: K = 24.1592, T = 0.4073 s, U = 1.55 m/s, 0.08 s sampling, start (0, -45/57.3, 15),
d = 2 sin(2 pi 0.1 t). We read the "frequency 0.1" as 0.1 Hz: it reproduces the paper's settings' behaviour
(settling inside 0.5 m after about 60 s, overshoot to about -4.8 m, the observer cutting the RMS error about
fourfold; docs/design/paper.md#the-disturbance-frequency); read as 0.1 rad/s the observer-less MPC wanders up to 21 m
off the path (11 m RMS after 60 s), nothing like Fig. 6, and the observer's benefit is some 40-fold instead
(see ``paper_disturbance``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from autopilot.baseline import LosPidConfig, LosPidController
from autopilot.controller_config import ControllerConfig
from autopilot.drift import DriftEstimator
from autopilot.estimator import NavEstimate, PathEstimator
from autopilot.estimator_tuning import EstimatorTuning
from autopilot.follower import NavSample, PathFollower
from autopilot.mpc import Mpc, MpcStatus
from autopilot.nomoto import NomotoModel
from autopilot.observer import DisturbanceObserver
from autopilot.path import TrackStep, WaypointPath
from experiments.world_loop import fly_world
from usvcore.sensors import DEFAULT_SENSORS, IDEAL, SensorModel

#: the paper's initial state (r, psi_bar, e) of Fig. 6
PAPER_INITIAL_STATE = (0.0, -45.0 / 57.3, 15.0)


@dataclass(frozen=True)
class YawDisturbance:
    """d(t) = bias + amplitude sin(frequency t), rad/s^2 in the yaw-rate equation."""

    amplitude: float = 0.0
    frequency_rad_s: float = 0.0
    bias: float = 0.0

    def __call__(self, t: float) -> float:
        return self.bias + self.amplitude * math.sin(self.frequency_rad_s * t)


def paper_disturbance() -> YawDisturbance:
    """The sinusoid of Fig. 6: amplitude 2, frequency 0.1 (read as Hz, see module docstring)."""
    return YawDisturbance(amplitude=2.0, frequency_rad_s=2.0 * math.pi * 0.1)


@dataclass(frozen=True)
class SensorNoise:
    """White Gaussian noise on what the controller measures (the plant itself is not affected), seeded.

    Parameters
    ----------
    yaw_rate_std_rad_s
        gyro noise on r
    heading_std_rad
        compass/GNSS heading noise on psi_bar
    cross_track_std_m
        position noise on e
    seed
        random seed (runs are reproducible)
    """

    yaw_rate_std_rad_s: float = 0.0
    heading_std_rad: float = 0.0
    cross_track_std_m: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("yaw_rate_std_rad_s", "heading_std_rad", "cross_track_std_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")

    @property
    def std(self) -> np.ndarray:
        return np.array([self.yaw_rate_std_rad_s, self.heading_std_rad, self.cross_track_std_m])


def sensor_model(noise: SensorNoise, sample_time_s: float) -> SensorModel:
    """The estimator's noise model for a scenario's white measurement noise at every sample (``IDEAL`` for none)."""
    if not (noise.cross_track_std_m or noise.heading_std_rad or noise.yaw_rate_std_rad_s):
        return IDEAL
    return SensorModel(name="scenario", position_white_m=noise.cross_track_std_m, heading_std_rad=noise.heading_std_rad,
                       gyro_std_rad_s=noise.yaw_rate_std_rad_s, gnss_rate_hz=1.0 / sample_time_s)  # fmt: skip


@dataclass(frozen=True)
class Scenario:
    """A closed-loop run: plant, environment, initial state, duration.

    Parameters
    ----------
    plant
        the Nomoto boat simulated (the controller may use a different model)
    disturbance
        yaw disturbance d(t)
    cross_current_m_s
        steady drift of the cross-track error (a current across the path)
    initial_state
        (r, psi_bar, e) at t = 0
    duration_s, sample_time_s
        run length and control period
    substeps
        RK4 steps per control period
    noise
        measurement noise seen by the controller (none by default, as in the paper)
    """

    plant: NomotoModel
    disturbance: YawDisturbance = field(default_factory=paper_disturbance)
    cross_current_m_s: float = 0.0
    initial_state: tuple[float, float, float] = PAPER_INITIAL_STATE
    duration_s: float = 120.0
    sample_time_s: float = 0.08
    substeps: int = 4
    noise: SensorNoise = field(default_factory=SensorNoise)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration_s) and self.duration_s > 0.0):
            raise ValueError(f"duration_s must be > 0, got {self.duration_s!r}")
        if not (math.isfinite(self.sample_time_s) and 0.0 < self.sample_time_s <= self.duration_s):
            raise ValueError(f"sample_time_s must be in (0, duration_s], got {self.sample_time_s!r}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"substeps must be an integer >= 1, got {self.substeps!r}")
        if len(self.initial_state) != 3 or not all(math.isfinite(v) for v in self.initial_state):
            raise ValueError(f"initial_state must be 3 finite values (r, psi_bar, e), got {self.initial_state!r}")


@dataclass(frozen=True)
class PilotOutput:
    """What a pilot decides at one sample.

    ``status`` is how the MPC got the command (None for a pilot without one): a companion reports INACCURATE and
    FAILED steps to the operator; ``fallback`` is True when the solver failed and the safe fallback was used.
    """

    command_rad: float
    disturbance_estimate: float = 0.0
    drift_estimate_m_s: float = 0.0
    fallback: bool = False
    status: MpcStatus | None = None
    estimate: NavEstimate | None = None  # the Kalman filter's state, when the configuration uses it


class Pilot(Protocol):
    """A controller in the loop: sees the measured state and the rudder applied over the last interval."""

    name: str

    def command(self, x: np.ndarray, previous_command: float, dt: float) -> PilotOutput: ...


class MpcPilot:
    """State estimation + MPC (eq. 22), one :meth:`command` per fresh measurement.

    With ``config.estimator`` set (RECOMMENDED) the measurement goes through the Kalman filter of
    :mod:`autopilot.estimator` (noise from ``sensors``, default the ordinary-GNSS preset) and the MPC sees only its
    estimate: filtered (r, psi_bar, e), yaw disturbance and lateral drift. Without it (the paper's configuration)
    the disturbance observer (10) and the lateral drift filter run on the raw measurement, as in Fig. 6.

    For a companion process use :class:`autopilot.follower.PathFollower`, which takes samples as the flight
    controller reports them. Here: on every new sample, ``PathTracker.update`` and then :meth:`track` with the
    time since the previous sample (it may vary) and the measured speed. :meth:`track` calls :meth:`new_segment`
    when the tracker switched to another leg; call it yourself if you use :meth:`command` directly. Call
    :meth:`reset` when control is (re-)engaged after a pause or a long telemetry gap. A sample with the same
    timestamp as the previous one (dt = 0) is refused with a ValueError: skip it.
    """

    def __init__(
        self, model: NomotoModel, config: ControllerConfig, name: str | None = None, sensors: SensorModel | None = None
    ) -> None:
        self.name = name or config.name
        self.config = config
        self.mpc = Mpc(model, config)
        self.observer = DisturbanceObserver(model, config.observer_convergence_s)
        self.drift = DriftEstimator(config.drift_process_std, config.drift_measurement_std_m)
        self.sensors = sensors if sensors is not None else DEFAULT_SENSORS
        self.estimator: PathEstimator | None = None
        if config.estimator is not None:
            # the kinematics simulated here have no sway (course = heading) and no velocity is measured: no sideslip
            self.estimator = PathEstimator(
                model, self.sensors, config.estimator.with_(sideslip_std_m_s=0.0),
                rudder_limit_rad=config.rudder_limit_rad, rudder_rate_limit_rad_s=config.rudder_rate_limit_rad_s,
            )  # fmt: skip
        self.statuses: dict[MpcStatus, int] = dict.fromkeys(MpcStatus, 0)
        self._time_s = 0.0
        self._tangent: float | None = None
        self._pending_rotation: float | None = None

    def reset(self) -> None:
        """Forget all estimates and the previous sample (engaging again after a pause): the next :meth:`command`
        only initialises the estimators."""
        self.observer.reset()
        self.drift.reset()
        if self.estimator is not None:
            self.estimator.reset()
        self.statuses = dict.fromkeys(MpcStatus, 0)
        self._tangent = None
        self._pending_rotation = None

    def new_segment(self, rotation_rad: float = 0.0) -> None:
        """The path switched to another leg, whose tangent is ``rotation_rad`` from the old one: the Kalman filter
        re-expresses its state on it at the next :meth:`command` (drift rotated, r, d and gyro bias kept); the
        paper's drift filter restarts. The yaw-disturbance estimate does not depend on the path and is kept."""
        self.drift.reset()
        self._pending_rotation = float(rotation_rad)

    def track(
        self,
        step: TrackStep,
        yaw_rate_rad_s: float,
        previous_command: float,
        dt: float,
        speed_m_s: float | None = None,
    ) -> PilotOutput:
        """:meth:`command` on the errors of one :meth:`autopilot.path.PathTracker.update`, calling :meth:`new_segment`
        first when that update switched waypoints (the companion's loop: tracker.update, then pilot.track)."""
        error = step.error
        if step.events:
            old = self._tangent if self._tangent is not None else error.tangent_rad
            self.new_segment(math.remainder(error.tangent_rad - old, 2.0 * math.pi))
        self._tangent = error.tangent_rad
        x = np.array([yaw_rate_rad_s, error.heading_error_rad, error.cross_track_m])
        return self.command(x, previous_command, dt, speed_m_s)

    def command(self, x: np.ndarray, previous_command: float, dt: float, speed_m_s: float | None = None) -> PilotOutput:
        """One control step on a fresh measurement.

        Parameters
        ----------
        x
            measured (r rad/s, psi_bar rad, e m), e.g. from :class:`autopilot.path.PathTracker` errors
        previous_command
            the rudder applied since the previous measurement (rad)
        dt
            seconds since the previous measurement (> 0; ignored by the estimators on the first call after a reset).
            It bounds the rudder change of this step (rate limit * dt); the prediction keeps the configured sample
            time.
        speed_m_s
            measured speed over ground along the path; the MPC is re-discretised when it differs from the
            model's U by more than ``config.speed_tolerance``, and the estimators use it as it is
        """
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be > 0 s since the previous measurement, got {dt!r}")
        r, psi, e = (float(v) for v in x)
        if not (math.isfinite(r) and math.isfinite(psi) and math.isfinite(e)):
            raise ValueError(f"measured state x must be 3 finite values (r, psi_bar, e), got {x!r}")
        if not math.isfinite(previous_command):
            raise ValueError(f"previous_command must be finite, got {previous_command!r}")
        if speed_m_s is not None:
            self.mpc.set_speed(speed_m_s)
        speed = self.mpc.model.U if speed_m_s is None else speed_m_s
        if self.estimator is not None:
            return self._command_estimated(r, psi, e, previous_command, dt, speed)
        d_hat = self.observer.update(r, previous_command, dt).disturbance if self.config.use_observer else 0.0
        v_hat = self.drift.update(e, psi, speed, dt).drift_m_s if self.config.use_drift else 0.0
        result = self.mpc.step(x, d_hat, v_hat, previous_command, dt)
        self.statuses[result.status] += 1
        return PilotOutput(result.command_rad, d_hat, v_hat, result.fallback, result.status)

    def _command_estimated(
        self, r: float, psi: float, e: float, previous_command: float, dt: float, speed: float
    ) -> PilotOutput:
        est = self.estimator
        assert est is not None
        est.set_speed(speed)
        if not est.initialised:
            self._time_s = 0.0
            est.initialise(0.0, e, psi, r, previous_command)
        else:
            self._time_s += dt
            est.predict(self._time_s, previous_command)
            if self._pending_rotation is not None:  # re-express the prediction on the new leg
                rotation = self._pending_rotation
                est.reframe(e, float(est.x[1]) - rotation, rotation, self.sensors.position_std_m**2)
            est.update_cross_track(e)
            est.update_heading_error(psi)
            est.update_yaw_rate(r)
        self._pending_rotation = None
        estimate = est.estimate()
        x_hat = np.array([estimate.yaw_rate_rad_s, estimate.heading_error_rad, estimate.cross_track_m])
        d_hat = estimate.disturbance if self.config.use_observer else 0.0
        v_hat = estimate.drift_m_s if self.config.use_drift else 0.0
        result = self.mpc.step(x_hat, d_hat, v_hat, previous_command, dt)
        self.statuses[result.status] += 1
        return PilotOutput(result.command_rad, d_hat, v_hat, result.fallback, result.status, estimate)


class LosPidPilot:
    """Line of sight + PID heading baseline, on the raw measurement or, with ``sensors`` given, on the estimate of
    the same Kalman filter as the recommended MPC (a fair comparison of the control laws under noise)."""

    def __init__(
        self, model: NomotoModel, config: LosPidConfig, name: str = "LOS + PID", sensors: SensorModel | None = None
    ) -> None:
        self.name = name
        self.controller = LosPidController(model, config)
        self.estimator: PathEstimator | None = None
        if sensors is not None:
            self.estimator = PathEstimator(
                model, sensors, EstimatorTuning(sideslip_std_m_s=0.0),
                rudder_limit_rad=config.rudder_limit_rad, rudder_rate_limit_rad_s=config.rudder_rate_limit_rad_s,
            )  # fmt: skip
        self._time_s = 0.0

    def command(self, x: np.ndarray, previous_command: float, dt: float) -> PilotOutput:
        r, psi, e = float(x[0]), float(x[1]), float(x[2])
        est = self.estimator
        if est is None:
            return PilotOutput(self.controller.step(r, psi, e, previous_command, dt))
        if not est.initialised:
            self._time_s = 0.0
            est.initialise(0.0, e, psi, r, previous_command)
        else:
            self._time_s += dt
            est.predict(self._time_s, previous_command)
            est.update_cross_track(e)
            est.update_heading_error(psi)
            est.update_yaw_rate(r)
        hat = est.estimate()
        command = self.controller.step(hat.yaw_rate_rad_s, hat.heading_error_rad, hat.cross_track_m, previous_command,
                                       dt)  # fmt: skip
        return PilotOutput(command, hat.disturbance, hat.drift_m_s, estimate=hat)


@dataclass(frozen=True)
class SimulationResult:
    """Time series of one run; arrays indexed by sample k (states at t_k, command applied over [t_k, t_k+1))."""

    name: str
    time_s: np.ndarray  # (N+1,)
    states: np.ndarray  # (N+1, 3): r, psi_bar, e
    along_track_m: np.ndarray  # (N+1,)
    rudder_rad: np.ndarray  # (N,)
    disturbance_true: np.ndarray  # (N,) d at t_k
    disturbance_estimate: np.ndarray  # (N,)
    drift_estimate_m_s: np.ndarray  # (N,)
    fallbacks: int

    @property
    def cross_track_m(self) -> np.ndarray:
        return self.states[:, 2]


def plant_derivative(
    plant: NomotoModel, state: np.ndarray, rudder: float, disturbance: float, cross_current: float
) -> np.ndarray:
    """Time derivative of (r, psi_bar, e, s) on the nonlinear kinematics."""
    r, psi, _e, _s = state
    return np.array(
        [
            (-r + plant.K * rudder) / plant.T + disturbance,
            r,
            plant.U * math.sin(psi) + cross_current,
            plant.U * math.cos(psi),
        ]
    )


def plant_step(
    plant: NomotoModel,
    state: np.ndarray,
    rudder: float,
    disturbance: Callable[[float], float],
    cross_current: float,
    t: float,
    dt: float,
    substeps: int,
) -> np.ndarray:
    """Integrate the plant over [t, t + dt] with the rudder held, RK4 with ``substeps`` steps."""
    h = dt / substeps
    y = np.array(state, dtype=float)
    for i in range(substeps):
        ti = t + i * h
        k1 = plant_derivative(plant, y, rudder, disturbance(ti), cross_current)
        k2 = plant_derivative(plant, y + 0.5 * h * k1, rudder, disturbance(ti + 0.5 * h), cross_current)
        k3 = plant_derivative(plant, y + 0.5 * h * k2, rudder, disturbance(ti + 0.5 * h), cross_current)
        k4 = plant_derivative(plant, y + h * k3, rudder, disturbance(ti + h), cross_current)
        y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return y


class KinematicsPlant:
    """The scenario's plant as the one loop (``experiments.world_loop.fly_world``) flies it: ``measure`` is the true
    (r, psi_bar, e, s) now (a controller's sensor adds the scenario's noise to it), ``step`` holds the rudder over
    a control period (``plant_step``, psi_bar kept wrapped). ``states`` keeps every sample, ``steps`` of them after
    the start fill the scenario's duration."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.steps = int(round(scenario.duration_s / scenario.sample_time_s))
        self.states = np.zeros((self.steps + 1, 4))
        self.states[0, :3] = scenario.initial_state
        self.k = 0  # the sample the plant is at

    @property
    def time_s(self) -> float:
        return self.k * self.scenario.sample_time_s

    def measure(self) -> np.ndarray:
        now: np.ndarray = self.states[self.k]
        return now

    def step(self, rudder_rad: float, dt: float) -> None:
        s = self.scenario
        after = plant_step(s.plant, self.states[self.k], rudder_rad, s.disturbance, s.cross_current_m_s, self.time_s,
                           dt, s.substeps)  # fmt: skip
        after[1] = math.remainder(after[1], 2.0 * math.pi)  # keep psi_bar wrapped
        self.states[self.k + 1] = after
        self.k += 1

    def result(self, name: str, rudder: np.ndarray, d_true: np.ndarray, d_hat: np.ndarray, v_hat: np.ndarray,
               fallbacks: int) -> SimulationResult:  # fmt: skip
        return SimulationResult(name, np.arange(self.steps + 1) * self.scenario.sample_time_s,
                                self.states[:, :3].copy(), self.states[:, 3].copy(), rudder, d_true, d_hat, v_hat,
                                fallbacks)  # fmt: skip


def simulate(scenario: Scenario, pilot: Pilot) -> SimulationResult:
    """Run ``pilot`` against the scenario's plant and return the time series."""
    plant = KinematicsPlant(scenario)
    dt, n = scenario.sample_time_s, plant.steps
    rudder, d_true, d_hat, v_hat = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    rng = np.random.default_rng(scenario.noise.seed)
    noise = rng.normal(size=(n, 3)) * scenario.noise.std
    fallbacks, previous = 0, 0.0

    def control(state: np.ndarray) -> float:
        nonlocal fallbacks, previous
        k = plant.k
        measured = state[:3] + noise[k]
        measured[1] = math.remainder(measured[1], 2.0 * math.pi)
        out = pilot.command(measured, previous, dt)
        rudder[k] = out.command_rad
        d_true[k] = scenario.disturbance(plant.time_s)
        d_hat[k] = out.disturbance_estimate
        v_hat[k] = out.drift_estimate_m_s
        fallbacks += int(out.fallback)
        previous = out.command_rad
        return out.command_rad

    fly_world(plant, control, dt, n)
    return plant.result(pilot.name, rudder, d_true, d_hat, v_hat, fallbacks)


@dataclass(frozen=True)
class Metrics:
    """Path-following quality of one run.

    Attributes
    ----------
    settling_time_s
        first time after which |e| stays within the band for the rest of the run, which must last at
        least ``min_dwell_s`` (inf: never; a run that merely ends inside the band has not settled)
    first_entry_s
        first time |e| is within the band
    overshoot_m
        largest excursion past the path on the side opposite the initial error (>= 0)
    rms_after_settling_m
        RMS of |e| after the settling time (nan if never settled)
    max_after_settling_m
        largest |e| after the settling time (nan if never settled)
    rms_after_m
        RMS of |e| after ``after_s``
    max_after_m
        largest |e| after ``after_s``
    steady_error_m
        mean |e| over the last 10 % of the run
    rudder_rate_rms_deg_s
        RMS of the rudder rate over the run
    rudder_travel_deg_per_s
        total rudder travel divided by the run length
    """

    settling_time_s: float
    first_entry_s: float
    overshoot_m: float
    rms_after_settling_m: float
    max_after_settling_m: float
    rms_after_m: float
    max_after_m: float
    steady_error_m: float
    rudder_rate_rms_deg_s: float
    rudder_travel_deg_per_s: float


def compute_metrics(
    result: SimulationResult, band_m: float = 0.5, after_s: float = 60.0, min_dwell_s: float = 10.0
) -> Metrics:
    """Metrics of one run: settling inside ``band_m`` (for at least ``min_dwell_s`` until the end), errors after
    settling and after ``after_s``."""
    t, e = result.time_s, result.cross_track_m
    outside = np.abs(e) > band_m
    inside_idx = np.flatnonzero(~outside)
    first_entry = float(t[inside_idx[0]]) if inside_idx.size else math.inf
    last_out = np.flatnonzero(outside)
    k_settle = int(last_out[-1]) + 1 if last_out.size else 0
    if k_settle < len(t) and t[-1] - t[k_settle] >= min_dwell_s:
        settling = float(t[k_settle])
        tail = np.abs(e[k_settle:])
        rms_settled, max_settled = float(np.sqrt(np.mean(tail**2))), float(tail.max())
    else:
        settling, rms_settled, max_settled = math.inf, math.nan, math.nan
    sign0 = math.copysign(1.0, e[0]) if e[0] != 0.0 else 1.0
    overshoot = float(max(0.0, np.max(-sign0 * e)))
    late = np.abs(e[t >= after_s])
    rms_after = float(np.sqrt(np.mean(late**2))) if late.size else math.nan
    max_after = float(late.max()) if late.size else math.nan
    steady = float(np.mean(np.abs(e[-max(1, len(e) // 10) :])))
    dt = float(t[1] - t[0])
    rate = np.diff(np.concatenate([[0.0], result.rudder_rad])) / dt
    duration = float(t[-1] - t[0])
    return Metrics(
        settling_time_s=settling,
        first_entry_s=first_entry,
        overshoot_m=overshoot,
        rms_after_settling_m=rms_settled,
        max_after_settling_m=max_settled,
        rms_after_m=rms_after,
        max_after_m=max_after,
        steady_error_m=steady,
        rudder_rate_rms_deg_s=float(np.degrees(np.sqrt(np.mean(rate**2)))),
        rudder_travel_deg_per_s=float(np.degrees(np.sum(np.abs(rate)) * dt) / duration),
    )


def simulate_follower(
    scenario: Scenario, follower: PathFollower, *, ground_velocity: bool = True, velocity_std_m_s: float = 0.05
) -> SimulationResult:
    """Run the companion's whole control step (:class:`autopilot.follower.PathFollower`) on the scenario's plant.

    The path runs north through the origin, so the cross-track error e is the east position and psi_bar the
    heading; each sample carries the position (e plus the scenario's position noise, the along-track position
    exact), the heading and the gyro with the scenario's noise, and, with ``ground_velocity``, the velocity over
    ground (U cos psi_bar, U sin psi_bar + current, white noise ``velocity_std_m_s`` per axis). ``follower`` must
    follow a path along north through the origin (:func:`north_path`); the noise is seeded by the scenario."""
    plant = KinematicsPlant(scenario)
    n = plant.steps
    rudder, d_true, d_hat, v_hat = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    rng = np.random.default_rng(scenario.noise.seed)
    noise = rng.normal(size=(n, 3)) * scenario.noise.std
    velocity_noise = rng.normal(size=(n, 2)) * velocity_std_m_s
    u = scenario.plant.U
    fallbacks, previous = 0, 0.0

    def control(state: np.ndarray) -> float:
        nonlocal fallbacks, previous
        k, t = plant.k, plant.time_s
        r, psi, e, along = state
        velocity: tuple[float | None, float | None] = (None, None)
        if ground_velocity:
            velocity = (u * math.cos(psi) + velocity_noise[k, 0],
                        u * math.sin(psi) + scenario.cross_current_m_s + velocity_noise[k, 1])  # fmt: skip
        sample = NavSample(t, along, e + noise[k, 2], velocity[0], velocity[1],
                           math.remainder(psi + noise[k, 1], 2.0 * math.pi), r + noise[k, 0])  # fmt: skip
        step = follower.step(sample, previous)
        rudder[k] = step.command
        d_true[k] = scenario.disturbance(t)
        d_hat[k], v_hat[k] = step.estimate.disturbance, step.estimate.drift_m_s
        fallbacks += int(step.fallback)
        previous = step.command
        return step.command

    fly_world(plant, control, scenario.sample_time_s, n)
    return plant.result("follower", rudder, d_true, d_hat, v_hat, fallbacks)


def north_path(length_m: float = 100_000.0) -> WaypointPath:
    """A straight path along north through the origin, long enough for any scenario (for :func:`simulate_follower`)."""
    return WaypointPath.from_ne([(-1000.0, 0.0), (length_m, 0.0)])
