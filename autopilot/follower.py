"""The companion's whole control step: state estimator + path tracker + MPC, one :meth:`PathFollower.step` per sample.

Each telemetry sample (:class:`NavSample`, what a flight controller reports: any field may be missing, samples come
at irregular times) goes through

1. the estimator's prediction to the sample time on the reference being followed (``autopilot.estimator``), with the
   command the actuator held since the previous step;
2. the path tracker (``autopilot.path.PathTracker``) on the measured position: waypoint switches, with the
   wheel-over point from the boat's turning radius; on a switch the estimate is re-expressed on the new reference;
3. the measurement updates (cross-track error, heading error, gyro, lateral ground velocity);
4. the MPC (``autopilot.mpc``) on the estimate: (r, psi_bar, e), the yaw disturbance and the lateral drift.

The MPC never sees a raw measurement: the estimator is the one source of what it sees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from autopilot.angles import wrap_pi
from autopilot.controller_config import ControllerConfig
from autopilot.estimator import EstimatorTuning, NavEstimate, PathEstimator
from autopilot.mpc import Mpc, MpcStatus
from autopilot.nomoto import NomotoModel
from autopilot.path import PathTracker, Segment, WaypointPath, WaypointReached, segment_errors
from autopilot.sensors import DEFAULT_SENSORS, SensorModel

#: the turning radius used for the wheel-over point, when none is given, is the boat's at this share of the rudder
#: limit (U / (K delta)): the turn is planned below full rudder, so the controller has margin to correct it
TURN_RUDDER_FRACTION = 0.6
#: time constant of the low-pass filter on the measured ground speed that sets U (s)
SPEED_FILTER_TIME_S = 2.0
#: U never goes below this share of the configured speed (a boat stopped by a wave still has a model)
MIN_SPEED_FRACTION = 0.2


@dataclass(frozen=True)
class NavSample:
    """One telemetry sample as a flight controller reports it: SI units, radians, local North-East frame of the
    path. Any field may be None (that message did not arrive this time); samples come at irregular times."""

    time_s: float  # the flight controller's clock (time_boot_ms / 1000)
    north_m: float | None = None  # position (GLOBAL_POSITION_INT through the path's LocalFrame)
    east_m: float | None = None
    velocity_north_m_s: float | None = None  # velocity over ground (GLOBAL_POSITION_INT vx, vy)
    velocity_east_m_s: float | None = None
    heading_rad: float | None = None  # ATTITUDE.yaw (or hdg)
    yaw_rate_rad_s: float | None = None  # ATTITUDE.yawspeed (gyro)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None and f.name != "time_s":
                continue
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"NavSample.{f.name} must be a finite number, got {value!r}")
        if (self.north_m is None) != (self.east_m is None):
            raise ValueError("NavSample.north_m and NavSample.east_m must come together (one position)")
        if (self.velocity_north_m_s is None) != (self.velocity_east_m_s is None):
            raise ValueError("NavSample.velocity_north_m_s and NavSample.velocity_east_m_s must come together")


@dataclass(frozen=True)
class FollowerStep:
    """What one :meth:`PathFollower.step` decided.

    Attributes
    ----------
    command : clamped command for the actuator (same units as ``applied_command``)
    status : how the MPC got it (FAILED with ``fallback`` also before the estimator is initialised: no position or
        heading yet, the command is then 0)
    fallback : True when the safe fallback was used
    estimate : the estimator's state after this sample
    events : waypoints reached at this sample (MISSION_ITEM_REACHED / MISSION_SET_CURRENT)
    target_index, finished : the tracker's state after this sample
    """

    command: float
    status: MpcStatus
    fallback: bool
    estimate: NavEstimate
    events: tuple[WaypointReached, ...]
    target_index: int
    finished: bool


def turning_radius_m(model: NomotoModel, config: ControllerConfig, fraction: float = TURN_RUDDER_FRACTION) -> float:
    """Steady turning radius U / (K delta) of the Nomoto model at ``fraction`` of the rudder limit."""
    rate = abs(model.K) * fraction * config.rudder_limit_rad
    return model.U / rate if rate > 0.0 else 0.0


class PathFollower:
    """Estimator + PathTracker + MPC (the companion's whole control step).

    Parameters
    ----------
    path : the waypoints to follow
    model : the Nomoto model (K, T, U) of the plant the command drives: the boat's rudder for the steering
        back-end, the flight controller's closed rate loop r' = (K u - r) / T for the yaw-rate back-end
    controller : MPC horizons, weights, limits (the rate limit is the servo's, also used by the estimator)
    sensors : measurement noise (default: the ordinary-GNSS preset)
    turn_radius_m : turning radius for the wheel-over point; None: the model's at ``TURN_RUDDER_FRACTION`` of the
        rudder limit; 0: no turn anticipation
    acceptance_radius_m, start_index : as for :class:`autopilot.path.PathTracker`
    tuning : the estimator's process noise (default ``EstimatorTuning()``)
    """

    def __init__(
        self,
        path: WaypointPath,
        model: NomotoModel,
        controller: ControllerConfig,
        sensors: SensorModel = DEFAULT_SENSORS,
        turn_radius_m: float | None = None,
        *,
        acceptance_radius_m: float = 2.0,
        start_index: int = 0,
        tuning: EstimatorTuning | None = None,
    ) -> None:
        if turn_radius_m is None:
            turn_radius_m = turning_radius_m(model, controller)
        if not (math.isfinite(turn_radius_m) and turn_radius_m >= 0.0):
            raise ValueError(
                f"turn_radius_m must be a finite distance >= 0 (0 = no anticipation), got {turn_radius_m!r}"
            )
        self.path = path
        self.model = model
        self.controller = controller
        self.sensors = sensors
        self.turn_radius_m = float(turn_radius_m)
        self.tracker = PathTracker(path, acceptance_radius_m, start_index=start_index, turn_radius_m=turn_radius_m)
        self.mpc = Mpc(model, controller)
        self.estimator = PathEstimator(
            model, sensors, tuning,
            rudder_limit_rad=controller.rudder_limit_rad, rudder_rate_limit_rad_s=controller.rudder_rate_limit_rad_s,
        )  # fmt: skip
        self.statuses: dict[MpcStatus, int] = dict.fromkeys(MpcStatus, 0)
        self._set_speed = model.U
        self.reset()

    # -- state -----------------------------------------------------------------------------------------------------

    def reset(self) -> None:
        """(Re-)engage: forget the estimates, the speed measured and the previous sample."""
        self.estimator.reset()
        self.estimator.set_speed(self._set_speed)
        self._speed = self._set_speed
        self._speed_measured = False
        self._last_time: float | None = None
        self._last_position: tuple[float, float] | None = None
        self._segment: Segment | None = None

    @property
    def target_index(self) -> int:
        return self.tracker.target_index

    @property
    def finished(self) -> bool:
        return self.tracker.finished

    @property
    def speed_m_s(self) -> float:
        """The speed U the model uses now."""
        return self._speed

    def set_target(self, index: int) -> None:
        """DO_JUMP / the operator changed the current item: steer from where the boat is to waypoint ``index``."""
        position = self._last_position
        if position is None:
            self.tracker.set_target(index)
        else:
            self.tracker.set_target(index, position[0], position[1])
            self._switch_reference(position)

    def set_speed(self, speed_m_s: float) -> None:
        """DO_CHANGE_SPEED: the speed U of the model until the measured ground speed takes over again."""
        if not (math.isfinite(speed_m_s) and speed_m_s > 0.0):
            raise ValueError(f"speed must be a finite speed > 0 m/s, got {speed_m_s!r}")
        self._set_speed = float(speed_m_s)
        self._apply_speed(self._set_speed)
        self._speed_measured = False

    def _apply_speed(self, speed: float) -> None:
        speed = max(speed, MIN_SPEED_FRACTION * self._set_speed)
        self._speed = speed
        self.estimator.set_speed(speed)
        self.mpc.set_speed(speed)

    # -- the step --------------------------------------------------------------------------------------------------

    def _estimated_pose(self, position: tuple[float, float]) -> tuple[float, float, float]:
        """(north, east, heading) of the estimate on the current segment, at the measured along-track position."""
        seg = self._segment
        x = self.estimator.x
        if seg is None or seg.is_degenerate:
            return position[0], position[1], float(x[1])
        along = (position[0] - seg.start_n) * seg.cos_t + (position[1] - seg.start_e) * seg.sin_t
        e_hat = float(x[0])
        north = seg.start_n + along * seg.cos_t - e_hat * seg.sin_t
        east = seg.start_e + along * seg.sin_t + e_hat * seg.cos_t
        return north, east, wrap_pi(seg.tangent_rad + float(x[1]))

    def _switch_reference(self, position: tuple[float, float]) -> None:
        """The tracker's segment changed: re-express the estimate on it."""
        new = self.tracker.errors(position[0], position[1], 0.0)  # also fixes a go-to-point leg's start
        new_segment = self.tracker.active_segment
        old = self._segment
        if old is None or not self.estimator.initialised:
            self._segment = new_segment
            return
        north, east, heading = self._estimated_pose(position)
        self._segment = new_segment
        err = segment_errors(new_segment, north, east, heading) if new_segment is not None else new
        rotation = wrap_pi(err.tangent_rad - old.tangent_rad)
        self.estimator.reframe(err.cross_track_m, err.heading_error_rad, rotation, self.sensors.position_std_m**2)

    def step(self, sample: NavSample, applied_command: float) -> FollowerStep:
        """One control step on a fresh sample. ``applied_command`` is what the actuator held since the previous
        step (rudder rad for the steering back-end; yaw-rate command rad/s for the yaw-rate back-end, whose model
        is the flight controller's closed rate loop r' = (K u - r) / T). Non-finite fields raise ValueError naming
        the field; a sample not newer than the previous one raises ValueError (skip it)."""
        if not isinstance(sample, NavSample):
            raise TypeError(f"sample must be a NavSample, got {type(sample).__name__}")
        if (
            isinstance(applied_command, bool)
            or not isinstance(applied_command, int | float)
            or not math.isfinite(applied_command)
        ):
            raise ValueError(f"applied_command must be a finite number, got {applied_command!r}")
        if self._last_time is not None and not sample.time_s > self._last_time:
            raise ValueError(
                f"NavSample.time_s {sample.time_s!r} s is not newer than the previous sample's {self._last_time!r} s"
            )
        previous_time = self._last_time
        self._last_time = sample.time_s
        est = self.estimator
        if sample.velocity_north_m_s is not None and sample.velocity_east_m_s is not None:
            self._measure_speed(sample, previous_time)
        if est.initialised:
            est.predict(sample.time_s, float(applied_command))
        position = None
        events: tuple[WaypointReached, ...] = ()
        if sample.north_m is not None and sample.east_m is not None:
            position = (float(sample.north_m), float(sample.east_m))
            self._last_position = position
            heading = sample.heading_rad if sample.heading_rad is not None else 0.0
            track = self.tracker.update(position[0], position[1], heading)
            events = track.events
            if self.tracker.active_segment is not self._segment:
                self._switch_reference(position)
        seg = self._segment
        if not est.initialised:
            if position is None or sample.heading_rad is None or seg is None:
                return self._waiting(sample.time_s, events)
            err = segment_errors(seg, position[0], position[1], sample.heading_rad)
            est.initialise(sample.time_s, err.cross_track_m, err.heading_error_rad, sample.yaw_rate_rad_s,
                           float(applied_command))  # fmt: skip
        else:
            assert seg is not None  # initialised implies a segment
            if position is not None:
                est.update_cross_track(segment_errors(seg, position[0], position[1], 0.0).cross_track_m)
            if sample.heading_rad is not None:
                est.update_heading_error(wrap_pi(sample.heading_rad - seg.tangent_rad))
            if sample.yaw_rate_rad_s is not None:
                est.update_yaw_rate(sample.yaw_rate_rad_s)
            if sample.velocity_north_m_s is not None and sample.velocity_east_m_s is not None:
                lateral = -sample.velocity_north_m_s * seg.sin_t + sample.velocity_east_m_s * seg.cos_t
                est.update_lateral_velocity(lateral)
        estimate = est.estimate()
        dt = sample.time_s - previous_time if previous_time is not None else self.controller.sample_time_s
        x = np.array([estimate.yaw_rate_rad_s, estimate.heading_error_rad, estimate.cross_track_m])
        result = self.mpc.step(x, estimate.disturbance, estimate.drift_m_s, float(applied_command), dt)
        self.statuses[result.status] += 1
        return FollowerStep(result.command_rad, result.status, result.fallback, estimate, events,
                            self.tracker.target_index, self.tracker.finished)  # fmt: skip

    def _measure_speed(self, sample: NavSample, previous_time: float | None) -> None:
        assert sample.velocity_north_m_s is not None and sample.velocity_east_m_s is not None
        ground = math.hypot(sample.velocity_north_m_s, sample.velocity_east_m_s)
        if not self._speed_measured or previous_time is None:
            speed = ground
        else:
            a = math.exp(-(sample.time_s - previous_time) / SPEED_FILTER_TIME_S)
            speed = a * self._speed + (1.0 - a) * ground
        self._speed_measured = True
        self._apply_speed(speed)

    def _waiting(self, time_s: float, events: tuple[WaypointReached, ...]) -> FollowerStep:
        estimate = self.estimator.estimate()
        estimate = NavEstimate(time_s, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, estimate.covariance, initialised=False)
        return FollowerStep(0.0, MpcStatus.FAILED, True, estimate, events, self.tracker.target_index,
                            self.tracker.finished)  # fmt: skip
