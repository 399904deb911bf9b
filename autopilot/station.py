"""Station keeping: the path-following MPC in a position-keeping mode, holding the boat at a point against current and
wind (NAV_LOITER_TIME, NAV_LOITER_UNLIM, the shore's "hold here").

A rudder-and-propeller boat cannot push sideways; it holds a point the way a skipper does, bow into what sets it off
and just enough way on to stem it. So the hold is split along a *hold line*, the line through the point P in the
direction chi the heading policy asks for (into the estimated disturbance, or a fixed heading):

- across the line, the path-following MPC of ``autopilot.mpc`` on the estimator of ``autopilot.estimator``, exactly
  as on a leg: e is the cross-track error to the hold line, the estimator's lateral drift v the set across it, and
  the offset-free target crabs against it (docs/design/paper.md#what-the-paper-cannot-do). What differs is the
  speed: through the water the boat makes only what stems the set (tenths of a m/s), so the Nomoto model is taken at
  that speed with constant non-dimensional K' = K L / U and T' = T U / L (K scaled by U / U0 and T by U0 / U, as
  the simulator's Nomoto plant and the usual manoeuvring theory do) and its prediction step is longer
  (``StationSettings.prediction_step_s``), so the horizon covers the seconds a slow boat needs to move sideways;
- along the line, a small Kalman filter (``AlongTrackEstimator``) on the along-track offset s from P, the speed
  through the water u and the along-track set c (s' = u cos psi_bar + c, u' = (u_cmd - u) / T_u, c a random walk),
  measured by the position and the ground velocity along the line; the speed command stems the estimated set and
  closes on the point at a bounded speed: u_cmd = (v_des - c) / cos psi_bar, v_des = clip(-s / t_close, +/-v_max),
  within [-astern, cruise]. The set c absorbs whatever the throttle-to-speed map gets wrong (it is the same
  offset-free arrangement as the MPC's drift).

Heading policy. Into the disturbance: the estimated set over ground is c along the line plus v across it. The
line starts along the boat's heading; ``heading_after_s`` into the hold it is laid towards the direction the set
comes from, then follows it at most ``heading_rate_rad_s`` (the estimate is re-expressed on the turned line, as on
a segment switch), and not at all while the set is below ``min_set_m_s`` (no direction to point into). A fixed
heading (param4 of the loiter item, or the operator's) lays the line along it for the whole hold; the boat crabs
along it by the MPC's offset-free target.

What limits it (measured, README "Station keeping"): at a hold the propeller gives only the 2-3 N that stem the sea,
and the rudder, in that slipstream and the tenths of a m/s through the water, gives two thirds of the yaw moment
the 5 m/s wind needs at the one heading where nothing pushes the hull sideways; no heading holds the boat still
(docs/design/plant.md#no-heading-holds-the-boat-still), so the bow falls off the line with the rudder hard over and
the boat drifts until a lull. With ordinary GNSS the receiver's own wander is a floor under any hold
(docs/design/plant.md#the-receivers-floor).

Pure: samples and the applied commands in, commands out; no I/O, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from autopilot.controller_config import ControllerConfig
from autopilot.estimator import PSI, E, NavEstimate, PathEstimator, V
from autopilot.estimator_tuning import EstimatorTuning
from autopilot.follower import SENSOR_RAMP_S, NavSample
from autopilot.mpc import Mpc, MpcStatus
from autopilot.nomoto import NomotoModel
from autopilot.reference import Line
from usvcore.angles import wrap_pi
from usvcore.segment import Segment
from usvcore.sensors import SensorModel

#: half-length of the hold line (m): far longer than any drift, so the boat is always abeam of it
HOLD_LINE_HALF_LENGTH_M = 500.0
#: a hold begins when the boat is this close to its point (m): the hold's own approach slows it from cruise onto
#: the point (the follower does not slow down for a waypoint)
HOLD_APPROACH_M = 10.0
#: after a telemetry gap longer than this (s) the estimates start again from the next sample (as the follower's)
MAX_SAMPLE_GAP_S = 5.0


@dataclass(frozen=True)
class StationSettings:
    """Tuning of the hold (chosen on the benchmark's scenario: ``experiments.station_keeping``).

    Parameters
    ----------
    model_speed_m_s
        the speed through the water the Nomoto model (K, T) is scaled to at a hold
    min_speed_m_s
        the speed U the cross-line kinematics never go below (the MPC's crab target divides by it)
    prediction_step_s
        the MPC's prediction step at a hold (its horizon is Np of these)
    closing_time_s, max_closing_speed_m_s
        along the line, the ground speed asked for is -s / closing_time_s, at most max_closing_speed_m_s
    surge_time_s
        time constant of the speed through the water behind its command
    max_astern_m_s
        most astern speed asked for (a rudder steers badly astern: the hold backs only to check an overshoot)
    heading_rate_rad_s, heading_after_s
        into the disturbance: this long after the hold began (the set is not known before: the boat is still
        slowing down) the line is laid into the estimated set at once, then turns with it at most this fast
    min_set_m_s
        a set below this gives the line no direction to turn to
    set_walk_m_s_sqrt_s
        random walk of the along-line set c
    """

    model_speed_m_s: float = 0.3
    min_speed_m_s: float = 0.15
    prediction_step_s: float = 0.25
    closing_time_s: float = 6.0
    max_closing_speed_m_s: float = 0.4
    surge_time_s: float = 2.0
    max_astern_m_s: float = 0.3
    heading_rate_rad_s: float = 0.02
    heading_after_s: float = 20.0
    min_set_m_s: float = 0.03
    set_walk_m_s_sqrt_s: float = 0.01

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            number = not isinstance(value, bool) and isinstance(value, int | float)
            if not (number and math.isfinite(value) and value > 0):
                raise ValueError(f"station setting {f.name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class StationStep:
    """What one :meth:`StationKeeper.step` decided.

    Attributes
    ----------
    command
        the MPC's command (rudder rad, or yaw rate rad/s for the yaw-rate back-end), within the limits
    speed_m_s
        the speed through the water asked for (negative: astern)
    status
        how the MPC got the command (FAILED before the first position and heading)
    fallback
        True when the safe fallback was used (and before the first position and heading)
    estimate
        the cross-line estimate (on the hold line)
    along_m
        the along-line estimate of the offset from the point (+ = ahead of it)
    set_along_m_s
        the along-line estimate of the set (+ = pushing the boat ahead)
    distance_m
        the estimated distance to the point
    heading_rad
        the hold line's direction chi now (the heading the boat is held at, before its crab)
    """

    command: float
    speed_m_s: float
    status: MpcStatus
    fallback: bool
    estimate: NavEstimate
    along_m: float
    set_along_m_s: float
    distance_m: float
    heading_rad: float


class AlongTrackEstimator:
    """Kalman filter on (s, u, c): along-line offset from the point, speed through the water, along-line set.

    s' = u cos(psi_bar) + c, u' = (u_cmd - u) / T_u, c' = w_c; measured: s (position), s' (ground velocity along)."""

    def __init__(self, settings: StationSettings, sensors: SensorModel) -> None:
        self.settings = settings
        self.sensors = sensors
        self.x = np.zeros(3)
        self.P = np.diag([sensors.position_std_m**2, 0.3**2, 0.3**2])
        self.initialised = False

    def initialise(self, along_m: float, speed_m_s: float) -> None:
        self.x = np.array([along_m, speed_m_s, 0.0])
        self.P = np.diag([max(self.sensors.position_std_m, 1e-3) ** 2, 0.3**2, 0.3**2])
        self.initialised = True

    def predict(self, dt: float, speed_command_m_s: float, cos_heading: float) -> None:
        tau = self.settings.surge_time_s
        phi = math.exp(-dt / tau)
        s, u, c = self.x.tolist()
        # u relaxes exactly towards the command; s integrates it (first order in the heading)
        gain = tau * (1.0 - phi)
        s_new = s + cos_heading * (speed_command_m_s * dt + (u - speed_command_m_s) * gain) + c * dt
        self.x = np.array([s_new, speed_command_m_s + (u - speed_command_m_s) * phi, c])
        f = np.array([[1.0, cos_heading * gain, dt], [0.0, phi, 0.0], [0.0, 0.0, 1.0]])
        q = np.diag([0.01**2 * dt, 0.05**2 * dt, self.settings.set_walk_m_s_sqrt_s**2 * dt])
        p = f @ self.P @ f.T + q
        self.P = 0.5 * (p + p.T)

    def _update(self, h: np.ndarray, innovation: float, variance: float) -> None:
        ph = self.P @ h
        gain = ph / (float(h @ ph) + variance)
        self.x = self.x + gain * innovation
        self.P = self.P - np.outer(gain, ph)

    def update_along(self, along_m: float, variance_scale: float = 1.0) -> None:
        r = max(self.sensors.position_std_m, 1e-3) ** 2 * variance_scale
        self._update(np.array([1.0, 0.0, 0.0]), along_m - float(self.x[0]), r)

    def update_ground_speed(self, along_speed_m_s: float, cos_heading: float, variance_scale: float = 1.0) -> None:
        r = max(self.sensors.velocity_std_m_s, 1e-3) ** 2 * variance_scale
        h = np.array([0.0, cos_heading, 1.0])
        self._update(h, along_speed_m_s - float(h @ self.x), r)

    def rotate_set(self, set_m_s: float) -> None:
        """The along-line set after the line turned (the caller mixes it with the cross-line drift)."""
        self.x[2] = set_m_s


def scaled_model(model: NomotoModel, speed_m_s: float) -> NomotoModel:
    """The Nomoto model at ``speed_m_s`` with constant non-dimensional K' and T' (K ~ U, T ~ 1 / U)."""
    ratio = speed_m_s / model.U if model.U > 0.0 else 1.0
    return NomotoModel(K=model.K * ratio, T=model.T / ratio, U=speed_m_s)


def _fix_share(time_s: float, previous_s: float | None, rate_hz: float) -> float:
    if previous_s is None:
        return 1.0
    interval = time_s - previous_s
    return max(1.0, 1.0 / (rate_hz * interval)) if interval > 0.0 else 1.0


class StationKeeper:
    """Hold a point with the MPC across the hold line and the along-line filter; see the module docstring.

    Parameters
    ----------
    model
        the boat's Nomoto model at cruise (the follower's)
    controller
        the follower's MPC configuration (weights, horizons, limits); at a hold its prediction step becomes
        ``settings.prediction_step_s``
    sensors, tuning
        as for the follower
    cruise_speed_m_s
        the fastest the hold asks for
    settings
        the hold's tuning
    """

    def __init__(self, model: NomotoModel, controller: ControllerConfig, sensors: SensorModel,
                 tuning: EstimatorTuning | None = None, *, cruise_speed_m_s: float,
                 settings: StationSettings | None = None) -> None:  # fmt: skip
        if not (math.isfinite(cruise_speed_m_s) and cruise_speed_m_s > 0.0):
            raise ValueError(f"cruise_speed_m_s must be a finite speed > 0, got {cruise_speed_m_s!r}")
        self.settings = settings or StationSettings()
        self.cruise_speed_m_s = float(cruise_speed_m_s)
        self.sensors = sensors
        self.model = scaled_model(model, self.settings.model_speed_m_s)
        self.controller = controller.with_(name=f"{controller.name}, station",
                                           sample_time_s=self.settings.prediction_step_s)  # fmt: skip
        self.mpc = Mpc(self.model, self.controller)
        if tuning is None:
            tuning = controller.estimator if controller.estimator is not None else EstimatorTuning()
        self.estimator = PathEstimator(
            self.model, sensors, tuning,
            rudder_limit_rad=controller.rudder_limit_rad, rudder_rate_limit_rad_s=controller.rudder_rate_limit_rad_s,
        )  # fmt: skip
        self.along = AlongTrackEstimator(self.settings, sensors)
        self.statuses: dict[MpcStatus, int] = dict.fromkeys(MpcStatus, 0)
        self.point: tuple[float, float] | None = None
        self.fixed_heading_rad: float | None = None
        self._chi = 0.0
        self._line: Line | None = None
        self._last_time: float | None = None
        self._last_position_time: float | None = None
        self._started_s: float | None = None
        self._aligned = False
        self._mpc_speed = self.model.U

    # -- the hold ---------------------------------------------------------------------------------------------------

    def hold(self, north_m: float, east_m: float, heading_rad: float | None = None) -> None:
        """Hold (north_m, east_m) from the next sample on; ``heading_rad`` a fixed heading (None: into the
        disturbance). The estimates start again."""
        for name, value in (("north_m", north_m), ("east_m", east_m)):
            if not math.isfinite(value):
                raise ValueError(f"hold point {name} must be finite, got {value!r}")
        if heading_rad is not None and not math.isfinite(heading_rad):
            raise ValueError(f"hold heading must be finite or None (into the disturbance), got {heading_rad!r}")
        self.point = (float(north_m), float(east_m))
        self.fixed_heading_rad = None if heading_rad is None else wrap_pi(heading_rad)
        self._line = None
        self._last_time = None
        self._last_position_time = None
        self._started_s = None
        self._aligned = False
        self.estimator.reset()
        self.along.initialised = False

    @property
    def heading_rad(self) -> float:
        return self._chi

    def set_sensors(self, sensors: SensorModel, ramp_s: float = SENSOR_RAMP_S) -> None:
        """The measurement noise from now on (as ``PathFollower.set_sensors``)."""
        self.sensors = sensors
        self.along.sensors = sensors
        self.estimator.set_sensors(sensors, ramp_s)

    def _make_line(self, chi: float) -> Line:
        assert self.point is not None
        n, e = self.point
        c, s = math.cos(chi), math.sin(chi)
        h = HOLD_LINE_HALF_LENGTH_M
        return Line(Segment.between(n - h * c, e - h * s, n + h * c, e + h * s))

    def _along_of(self, north_m: float, east_m: float) -> float:
        assert self.point is not None
        return (north_m - self.point[0]) * math.cos(self._chi) + (east_m - self.point[1]) * math.sin(self._chi)

    def _turn_line(self, rotation: float, position: tuple[float, float]) -> None:
        """Turn the hold line by ``rotation`` about the point; the estimates re-expressed on it."""
        old = self._line
        assert old is not None
        x = self.estimator.x
        north, east = old.pose(position[0], position[1], float(x[E]))
        heading = wrap_pi(self._chi + float(x[PSI]))
        v, c = float(x[V]), float(self.along.x[2])
        self._chi = wrap_pi(self._chi + rotation)
        self._line = self._make_line(self._chi)
        new = self._line.errors(north, east, heading)
        self.estimator.reframe(new.cross_track_m, new.heading_error_rad, rotation, self.sensors.position_std_m**2)
        cr, sr = math.cos(rotation), math.sin(rotation)
        # the set over ground is c t + v n; on the turned axes (t, n rotated by ``rotation``)
        self.estimator.x[V] = -c * sr + v * cr
        self.along.rotate_set(c * cr + v * sr)
        self.along.x[0] = self._along_of(north, east)

    def _policy_rotation(self, dt: float) -> float:
        """How far the line turns this step: towards the direction the set comes from."""
        if self.fixed_heading_rad is not None:
            return 0.0  # the line was laid along it
        started = self._started_s
        if started is None or self.estimator.time_s is None or \
                self.estimator.time_s - started < self.settings.heading_after_s:  # fmt: skip
            return 0.0
        step = self.settings.heading_rate_rad_s * dt
        v, c = float(self.estimator.x[V]), float(self.along.x[2])
        if math.hypot(v, c) < self.settings.min_set_m_s:
            return 0.0
        # into the set: the line's direction is opposite the set, i.e. (t, n) components (-c, -v)
        want = math.atan2(-v, -c)
        if not self._aligned:  # the first look at the set: lay the line into it at once, then follow it slowly
            self._aligned = True
            return want
        return max(-step, min(step, want))

    # -- the step -----------------------------------------------------------------------------------------------

    def step(self, sample: NavSample, applied_command: float, applied_speed_m_s: float) -> StationStep:
        """One control step on a fresh sample; ``applied_command`` and ``applied_speed_m_s`` are what the actuators
        were given since the previous step. ValueError for a sample not newer than the previous one."""
        if self.point is None:
            raise RuntimeError("StationKeeper.step before hold(): no point to hold")
        for name, value in (("applied_command", applied_command), ("applied_speed_m_s", applied_speed_m_s)):
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if self._last_time is not None and not sample.time_s > self._last_time:
            raise ValueError(
                f"NavSample.time_s {sample.time_s!r} s is not newer than the previous sample's {self._last_time!r} s"
            )
        previous = self._last_time
        self._last_time = sample.time_s
        est, along = self.estimator, self.along
        if previous is not None and sample.time_s - previous > MAX_SAMPLE_GAP_S:
            est.reset()
            along.initialised = False
        position = (sample.north_m, sample.east_m) if sample.north_m is not None and sample.east_m is not None \
            else None  # fmt: skip
        has_velocity = sample.velocity_north_m_s is not None and sample.velocity_east_m_s is not None
        est.hold_sideslip(not has_velocity)
        if not est.initialised:
            if position is None or sample.heading_rad is None:
                return self._waiting(sample.time_s)
            self._chi = self.fixed_heading_rad if self.fixed_heading_rad is not None else wrap_pi(sample.heading_rad)
            self._line = self._make_line(self._chi)
            ref = self._line.errors(position[0], position[1], sample.heading_rad)
            est.initialise(sample.time_s, ref.cross_track_m, ref.heading_error_rad, sample.yaw_rate_rad_s,
                           applied_command)  # fmt: skip
            speed = 0.0
            if has_velocity:
                assert sample.velocity_north_m_s is not None and sample.velocity_east_m_s is not None
                speed = sample.velocity_north_m_s * math.cos(self._chi) + sample.velocity_east_m_s * math.sin(self._chi)
            along.initialise(self._along_of(*position), speed)
            if self._started_s is None:
                self._started_s = sample.time_s
            self._last_position_time = sample.time_s
        else:
            dt = sample.time_s - (previous if previous is not None else sample.time_s)
            cos_h = math.cos(float(est.x[PSI]))
            est.predict(sample.time_s, applied_command)
            along.predict(dt, applied_speed_m_s, cos_h)
            rotation = self._policy_rotation(dt)
            if rotation != 0.0 and position is not None:
                self._turn_line(rotation, position)
            assert self._line is not None
            rate_hz = self.sensors.gnss_rate_hz
            cross = heading_error = lateral = along_speed = None
            scale = 1.0
            if position is not None:
                ref = self._line.errors(position[0], position[1], 0.0)
                cross = ref.cross_track_m
                scale = _fix_share(sample.time_s, self._last_position_time, rate_hz)
                self._last_position_time = sample.time_s
            if sample.heading_rad is not None:
                heading_error = wrap_pi(sample.heading_rad - self._chi)
            if has_velocity:
                assert sample.velocity_north_m_s is not None and sample.velocity_east_m_s is not None
                c, s = math.cos(self._chi), math.sin(self._chi)
                lateral = -sample.velocity_north_m_s * s + sample.velocity_east_m_s * c
                along_speed = sample.velocity_north_m_s * c + sample.velocity_east_m_s * s
            est.update_measurements(cross, heading_error, sample.yaw_rate_rad_s, lateral,
                                    cross_track_scale=scale, lateral_velocity_scale=scale)  # fmt: skip
            cos_h = math.cos(float(est.x[PSI]))
            if position is not None:
                along.update_along(self._along_of(*position), scale)
            if along_speed is not None:
                along.update_ground_speed(along_speed, cos_h, scale)
        return self._command(sample.time_s, previous, applied_command)

    def _command(self, time_s: float, previous: float | None, applied_command: float) -> StationStep:
        st = self.settings
        s_hat, u_hat, c_hat = self.along.x.tolist()
        estimate = self.estimator.estimate()
        cos_h = max(math.cos(estimate.heading_error_rad), 0.5)
        wanted = max(-st.max_closing_speed_m_s, min(st.max_closing_speed_m_s, -s_hat / st.closing_time_s))
        speed = max(-st.max_astern_m_s, min(self.cruise_speed_m_s, (wanted - c_hat) / cos_h))
        # the cross-line kinematics at the speed the boat makes through the water (on a grid: cached matrices)
        u = max(abs(u_hat), st.min_speed_m_s)
        self.estimator.set_speed(u)
        gridded = st.min_speed_m_s * 1.05 ** round(math.log(u / st.min_speed_m_s) / math.log(1.05))
        if gridded != self._mpc_speed:
            self.mpc.set_speed(gridded)
            self._mpc_speed = gridded
        dt = time_s - previous if previous is not None else self.controller.sample_time_s
        x = np.array([estimate.yaw_rate_rad_s, estimate.heading_error_rad, estimate.cross_track_m])
        result = self.mpc.step(x, estimate.disturbance, estimate.drift_m_s, applied_command, dt)
        self.statuses[result.status] += 1
        distance = math.hypot(s_hat, estimate.cross_track_m)
        return StationStep(result.command_rad, speed, result.status, result.fallback, estimate, s_hat, c_hat,
                           distance, self._chi)  # fmt: skip

    def _waiting(self, time_s: float) -> StationStep:
        estimate = self.estimator.estimate()
        estimate = NavEstimate(time_s, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, estimate.covariance, initialised=False)
        return StationStep(0.0, 0.0, MpcStatus.FAILED, True, estimate, 0.0, 0.0, math.nan, self._chi)
