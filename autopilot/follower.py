"""The companion's whole control step: state estimator + path tracker + MPC, one :meth:`PathFollower.step` per sample.

Each telemetry sample (:class:`NavSample`, what a flight controller reports: any field may be missing, samples come
at irregular times) goes through

1. the estimator's prediction to the sample time on the reference being followed (``autopilot.estimator``), with the
   command the actuator held since the previous step;
2. the path tracker (``autopilot.path.PathTracker``) on the measured position: waypoint switches, with the
   wheel-over point from the boat's turning radius; on a switch the estimate is re-expressed on the new reference;
3. the measurement updates (cross-track error, heading error, gyro, lateral ground velocity), one call for the
   sample's fields (``PathEstimator.update_measurements``);
4. the MPC (``autopilot.mpc``) on the estimate: (r, psi_bar, e), the yaw disturbance and the lateral drift.

The MPC never sees a raw measurement: the estimator is the one source of what it sees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from autopilot.controller_config import ControllerConfig
from autopilot.estimator import NavEstimate, PathEstimator
from autopilot.estimator_tuning import EstimatorTuning
from autopilot.mpc import Mpc, MpcStatus
from autopilot.nomoto import NomotoModel
from autopilot.path import PathTracker, SwitchReason, WaypointPath, WaypointReached, wheel_over_distance
from autopilot.reference import Arc, Line, Piece, ReferenceError, curvature_ahead, fillet
from usvcore.angles import wrap_pi
from usvcore.frozen_init import dict_init
from usvcore.segment import PathError, Segment
from usvcore.sensors import DEFAULT_SENSORS, SensorModel, sensor_preset

#: the turning radius used for the wheel-over point, when none is given, is the boat's at this share of the rudder
#: limit (U / (K delta)): the turn is planned below full rudder, so the controller has margin to correct it
TURN_RUDDER_FRACTION = 0.6
#: time constant of the low-pass filter on the measured ground speed that sets U (s)
SPEED_FILTER_TIME_S = 2.0
#: after a telemetry gap longer than this (s) the estimate starts again from the next sample's measurements instead
#: of being predicted over it (the rudder and the disturbance cannot be taken as held for that long)
MAX_SAMPLE_GAP_S = 5.0
#: relative step of the speed grid the MPC is discretised on (its ``speed_tolerance`` is 5 %)
SPEED_STEP = 0.05
#: U never goes below this share of the configured speed (a boat stopped by a wave still has a model)
MIN_SPEED_FRACTION = 0.2
#: a better position noise (a regained RTK fix) is taken in over this long (s): see PathEstimator.set_sensors
SENSOR_RAMP_S = 10.0
#: no ground velocity for this long (s): the estimator holds the sideslip, which only the velocity observes
SIDESLIP_HOLD_AFTER_S = 1.0
_LOG_SPEED_STEP = math.log1p(SPEED_STEP)
_NUMBER = (int, float)  # for isinstance: ``int | float`` builds a union object at every check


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
        for name in _SAMPLE_FIELDS:
            value = getattr(self, name)
            if value is None and name != "time_s":
                continue
            if isinstance(value, bool) or not isinstance(value, _NUMBER) or not math.isfinite(value):
                raise ValueError(f"NavSample.{name} must be a finite number, got {value!r}")
        if (self.north_m is None) != (self.east_m is None):
            raise ValueError("NavSample.north_m and NavSample.east_m must come together (one position)")
        if (self.velocity_north_m_s is None) != (self.velocity_east_m_s is None):
            raise ValueError("NavSample.velocity_north_m_s and NavSample.velocity_east_m_s must come together")


_SAMPLE_FIELDS = tuple(f.name for f in fields(NavSample))


@dict_init  # built every control step
@dataclass(frozen=True)
class FollowerStep:
    """What one :meth:`PathFollower.step` decided.

    Attributes
    ----------
    command
        clamped command for the actuator (same units as ``applied_command``)
    status
        how the MPC got it (FAILED with ``fallback`` also before the estimator is initialised: no position or
        heading yet, the command is then 0)
    fallback
        True when the safe fallback was used
    estimate
        the estimator's state after this sample
    events
        waypoints reached at this sample (MISSION_ITEM_REACHED / MISSION_SET_CURRENT)
    target_index
        the tracker's target waypoint after this sample
    finished
        whether the tracker has passed the last waypoint after this sample
    """

    command: float
    status: MpcStatus
    fallback: bool
    estimate: NavEstimate
    events: tuple[WaypointReached, ...]
    target_index: int
    finished: bool


def _fix_share(time_s: float, previous_s: float | None, rate_hz: float) -> float:
    """How many times over a measurement's variance counts when samples come faster than the GNSS updates (the
    flight controller repeats a fix's error until the next one): 1 / (rate * interval), at least 1."""
    if previous_s is None:
        return 1.0
    interval = time_s - previous_s
    return max(1.0, 1.0 / (rate_hz * interval)) if interval > 0.0 else 1.0


def turning_radius_m(model: NomotoModel, config: ControllerConfig, fraction: float = TURN_RUDDER_FRACTION) -> float:
    """Steady turning radius U / (K delta) of the Nomoto model at ``fraction`` of the rudder limit."""
    rate = abs(model.K) * fraction * config.rudder_limit_rad
    return model.U / rate if rate > 0.0 else 0.0


class PathFollower:
    """Estimator + PathTracker + MPC (the companion's whole control step).

    Parameters
    ----------
    path
        the waypoints to follow
    model
        the Nomoto model (K, T, U) of the plant the command drives: the boat's rudder for the steering
        back-end, the flight controller's closed rate loop r' = (K u - r) / T for the yaw-rate back-end
    controller
        MPC horizons, weights, limits (the rate limit is the servo's, also used by the estimator)
    sensors
        measurement noise, a model or a preset's name (``usvcore.sensors``; default: the ordinary-GNSS preset)
    turn_radius_m
        turning radius for the wheel-over point; None: the model's at ``TURN_RUDDER_FRACTION`` of the
        rudder limit; 0: no turn anticipation
    acceptance_radius_m, start_index
        as for :class:`autopilot.path.PathTracker`
    tuning
        the estimator's process noise (default: the controller's ``estimator``, else ``EstimatorTuning()``)
    """

    def __init__(
        self,
        path: WaypointPath,
        model: NomotoModel,
        controller: ControllerConfig,
        sensors: SensorModel | str = DEFAULT_SENSORS,
        turn_radius_m: float | None = None,
        *,
        acceptance_radius_m: float = 2.0,
        start_index: int = 0,
        tuning: EstimatorTuning | None = None,
    ) -> None:
        if isinstance(sensors, str):
            sensors = sensor_preset(sensors)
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
        if tuning is None:
            tuning = controller.estimator if controller.estimator is not None else EstimatorTuning()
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
        self._piece: Piece | None = None
        self._fillet: tuple[Segment, Arc, Segment] | None = None
        self._ref: ReferenceError | None = None  # the boat on the reference at the last position
        self._ref_time = 0.0
        self._last_position_time: float | None = None
        self._last_velocity_time: float | None = None
        self._velocity_seen_s: float | None = None  # the last sample with a ground velocity (or the first sample)
        self._turn_cache: tuple[object, Arc | None, float] = (None, None, 0.0)
        self._lines: dict[int, Line] = {}
        self._mpc_speed = self.mpc.model.U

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

    @property
    def reference(self) -> Piece | None:
        """The piece of the reference (a leg or a turn's fillet) the estimate is expressed on."""
        return self._piece

    def set_target(self, index: int) -> None:
        """DO_JUMP / the operator changed the current item: steer from where the boat is to waypoint ``index``."""
        position = self._last_position
        self._fillet = None
        if position is None:
            self.tracker.set_target(index)
            return
        self.tracker.set_target(index, position[0], position[1])
        segment = self.tracker.active_segment
        if segment is not None:
            self._switch_reference(self._line(segment), position)

    def set_sensors(self, sensors: SensorModel) -> None:
        """The measurement noise from now on (``autopilot.gnss_quality``: the fix the flight controller reports
        changed); the estimate carries over, a better noise is taken in over ``SENSOR_RAMP_S``."""
        self.sensors = sensors
        self.estimator.set_sensors(sensors, SENSOR_RAMP_S)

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
        # the MPC gets the speed on a grid of SPEED_STEP around the set speed: its discretisations are cached per
        # speed, and a speed that wanders (a current along some legs, waves) must not rebuild them every few steps
        steps = round(math.log(speed / self._set_speed) / _LOG_SPEED_STEP)
        gridded = self._set_speed * (1.0 + SPEED_STEP) ** steps
        if gridded != self._mpc_speed:
            self.mpc.set_speed(gridded)
            self._mpc_speed = gridded

    # -- the reference -------------------------------------------------------------------------------------------

    def _select_piece(
        self, position: tuple[float, float], leg_error: PathError
    ) -> tuple[Piece, ReferenceError] | tuple[None, None]:
        """The piece of the reference the boat at ``position`` is on: inside a planned turn its fillet (or the leg
        before or after it), else the tracker's leg; with the boat's errors to it (``leg_error``: the tracker's to
        its active leg at this position, reused rather than computed again)."""
        if self._fillet is not None:
            before, arc, after = self._fillet
            on_arc = arc.errors(position[0], position[1], 0.0)
            if on_arc.progress_m < 0.0:
                line = self._line(before)
                return line, line.errors(position[0], position[1], 0.0)
            if on_arc.progress_m < arc.length_m:
                return arc, on_arc
            self._fillet = None
        segment = self.tracker.active_segment
        if segment is None:
            return None, None
        return self._line(segment), Line.errors_from(leg_error)

    def _line(self, segment: Segment) -> Line:
        """The reference piece of a leg, one object per leg while it is followed (compared by identity each step)."""
        cached = self._lines.get(id(segment))
        if cached is None or cached.segment is not segment:
            if len(self._lines) > 8:
                self._lines.clear()
            cached = self._lines[id(segment)] = Line(segment)
        return cached

    def _switch_reference(self, piece: Piece, position: tuple[float, float]) -> None:
        """Express the estimate on ``piece`` from now on: the estimated pose's errors to it (not a reset)."""
        old = self._piece
        self._piece = piece
        if old is None or not self.estimator.initialised or old == piece:
            return
        x = self.estimator.x
        old_tangent = old.errors(position[0], position[1], 0.0).tangent_rad
        north, east = old.pose(position[0], position[1], float(x[0]))
        heading = wrap_pi(old_tangent + float(x[1]))
        new = piece.errors(north, east, heading)
        rotation = wrap_pi(new.tangent_rad - old_tangent)
        self.estimator.reframe(new.cross_track_m, new.heading_error_rad, rotation, self.sensors.position_std_m**2)

    def _curvature_preview(self, time_s: float) -> list[float] | None:
        """kappa over the MPC's horizon from where the boat is on the reference (None: straight ahead)."""
        ref, piece = self._ref, self._piece
        if ref is None or piece is None:
            return None
        cfg = self.controller
        travelled = self._speed * (time_s - self._ref_time)  # since the last position
        if isinstance(piece, Arc):
            ahead = curvature_ahead(0.0, piece, ref.remaining_m - travelled, self._speed, cfg.sample_time_s, cfg.np_)
            return ahead if any(ahead) else None
        arc: Arc | None = None
        distance = math.inf
        if self._fillet is not None:  # before the fillet's start on the old leg
            arc = self._fillet[1]
            distance = -arc.errors(*self._last_position_or_nan(), 0.0).progress_m - travelled
        else:
            target, last = self.tracker.target_index, len(self.path) - 1
            segment = self.tracker.active_segment
            if segment is not None and target < last and self.turn_radius_m > 0.0:
                arc, wheel_over = self._next_turn(segment, self.path.segments[target])
                if arc is not None:
                    distance = ref.remaining_m - wheel_over - travelled
        if arc is None or distance > self._speed * cfg.sample_time_s * cfg.np_:
            return None
        return curvature_ahead(distance, arc, arc.length_m, self._speed, cfg.sample_time_s, cfg.np_)

    def _next_turn(self, segment: Segment, following: Segment) -> tuple[Arc | None, float]:
        """The fillet onto ``following`` and its wheel-over distance (cached: the same pair comes every step)."""
        key, arc, wheel_over = self._turn_cache
        if not (isinstance(key, tuple) and key[0] is segment and key[1] is following):
            arc = fillet(segment, following, self.turn_radius_m)
            wheel_over = wheel_over_distance(self.turn_radius_m, segment, following)
            self._turn_cache = ((segment, following), arc, wheel_over)
        return arc, wheel_over

    def _last_position_or_nan(self) -> tuple[float, float]:
        return self._last_position if self._last_position is not None else (math.nan, math.nan)

    # -- the step --------------------------------------------------------------------------------------------------

    def step(self, sample: NavSample, applied_command: float) -> FollowerStep:
        """One control step on a fresh sample. ``applied_command`` is what the actuator held since the previous
        step (rudder rad for the steering back-end; yaw-rate command rad/s for the yaw-rate back-end, whose model
        is the flight controller's closed rate loop r' = (K u - r) / T). Non-finite fields raise ValueError naming
        the field; a sample not newer than the previous one raises ValueError (skip it)."""
        if not isinstance(sample, NavSample):
            raise TypeError(f"sample must be a NavSample, got {type(sample).__name__}")
        if (
            isinstance(applied_command, bool)
            or not isinstance(applied_command, _NUMBER)
            or not math.isfinite(applied_command)
        ):
            raise ValueError(f"applied_command must be a finite number, got {applied_command!r}")
        if self._last_time is not None and not sample.time_s > self._last_time:
            raise ValueError(
                f"NavSample.time_s {sample.time_s!r} s is not newer than the previous sample's {self._last_time!r} s"
            )
        previous_time = self._last_time
        self._last_time = sample.time_s
        command = float(applied_command)
        est = self.estimator
        has_velocity = sample.velocity_north_m_s is not None and sample.velocity_east_m_s is not None
        if has_velocity:
            self._measure_speed(sample, previous_time)
            self._velocity_seen_s = sample.time_s
            est.hold_sideslip(False)
        elif self._velocity_seen_s is None:
            self._velocity_seen_s = sample.time_s  # counted from the first sample
        elif sample.time_s - self._velocity_seen_s > SIDESLIP_HOLD_AFTER_S:
            est.hold_sideslip(True)
        if est.initialised and previous_time is not None and sample.time_s - previous_time > MAX_SAMPLE_GAP_S:
            est.reset()  # too long to predict over: start again from this sample's measurements
        if est.initialised:
            kappa = self._piece.curvature_1_m if self._piece is not None else 0.0
            est.predict(sample.time_s, command, kappa)
        position = None
        events: tuple[WaypointReached, ...] = ()
        selected: Piece | None = None
        ref_here: ReferenceError | None = None  # the boat's errors to ``selected``
        if sample.north_m is not None and sample.east_m is not None:
            position = (float(sample.north_m), float(sample.east_m))
            self._last_position = position
            before = self.tracker.active_segment
            heading = sample.heading_rad if sample.heading_rad is not None else 0.0
            track = self.tracker.update(position[0], position[1], heading)
            events = track.events
            if events:
                self._fillet = None
                after = self.tracker.active_segment
                if len(events) == 1 and events[0].reason is SwitchReason.WHEEL_OVER and before is not None:
                    assert after is not None
                    arc = fillet(before, after, self.turn_radius_m)
                    self._fillet = (before, arc, after) if arc is not None else None
            selected, ref_here = self._select_piece(position, track.error)
            if selected is not None and selected is not self._piece:
                self._switch_reference(selected, position)
        piece = self._piece
        if piece is None or position is None and not est.initialised:
            return self._waiting(sample.time_s, events)
        if position is None:
            ref = self._ref
        elif piece is selected and ref_here is not None:
            ref = ref_here
        else:
            ref = piece.errors(*position, 0.0)
        if position is not None:
            self._ref, self._ref_time = ref, sample.time_s
        assert ref is not None
        tangent = ref.tangent_rad
        if not est.initialised:
            if sample.heading_rad is None or position is None:
                return self._waiting(sample.time_s, events)
            est.initialise(sample.time_s, ref.cross_track_m, wrap_pi(sample.heading_rad - tangent),
                           sample.yaw_rate_rad_s, command)  # fmt: skip
            self._last_position_time = sample.time_s
        else:
            rate_hz = self.sensors.gnss_rate_hz
            cross_track = heading_error = lateral = None  # None: not in this sample
            cross_track_scale = lateral_scale = 1.0
            if position is not None:
                cross_track = ref.cross_track_m
                cross_track_scale = _fix_share(sample.time_s, self._last_position_time, rate_hz)
                self._last_position_time = sample.time_s
            if sample.heading_rad is not None:
                heading_error = wrap_pi(sample.heading_rad - tangent)
            if has_velocity:
                assert sample.velocity_north_m_s is not None and sample.velocity_east_m_s is not None
                lateral = -sample.velocity_north_m_s * math.sin(tangent) + sample.velocity_east_m_s * math.cos(tangent)
                lateral_scale = _fix_share(sample.time_s, self._last_velocity_time, rate_hz)
            est.update_measurements(
                cross_track, heading_error, sample.yaw_rate_rad_s, lateral,
                cross_track_scale=cross_track_scale, lateral_velocity_scale=lateral_scale,
            )  # fmt: skip
        if has_velocity:
            self._last_velocity_time = sample.time_s
        estimate = est.estimate()
        dt = sample.time_s - previous_time if previous_time is not None else self.controller.sample_time_s
        x = np.array([estimate.yaw_rate_rad_s, estimate.heading_error_rad, estimate.cross_track_m])
        preview = self._curvature_preview(sample.time_s)
        result = self.mpc.step(x, estimate.disturbance, estimate.drift_m_s, command, dt,
                               curvature=None if preview is None else np.array(preview))  # fmt: skip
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
