"""A minimal stand-in for ``autopilot.follower`` (the estimator's seam, built in another issue): PathTracker + MpcPilot
behind the seam's exact names, with no state estimator of its own.

It exists so that the companion can run before the estimator lands; the companion imports ``autopilot.follower``
when it is there and this module only otherwise (``autopilot.companion.steer``). It does what the seam promises
without filtering: missing fields of a sample are taken from the previous sample, the measured heading and yaw rate
go to the MPC as they are (the observer and the drift filter of ``MpcPilot`` are its only estimators), and the
speed over ground (from the velocity) is the U the MPC predicts with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.closed_loop import MpcPilot
from autopilot.controller_config import ControllerConfig
from autopilot.mpc import MpcStatus
from autopilot.nomoto import NomotoModel
from autopilot.path import PathTracker, WaypointPath, WaypointReached


@dataclass(frozen=True)
class NavSample:
    """One telemetry sample (see the seam: SI units, radians, the path's North-East frame; None = not this time)."""

    time_s: float
    north_m: float | None = None
    east_m: float | None = None
    velocity_north_m_s: float | None = None
    velocity_east_m_s: float | None = None
    heading_rad: float | None = None
    yaw_rate_rad_s: float | None = None


@dataclass(frozen=True)
class NavEstimate:
    """What the follower steered on (here: the measurement itself, plus the observer's and drift filter's output)."""

    cross_track_m: float
    heading_error_rad: float
    yaw_rate_rad_s: float
    drift_m_s: float
    disturbance: float
    gyro_bias_rad_s: float = 0.0


@dataclass(frozen=True)
class FollowerStep:
    command: float
    status: MpcStatus
    fallback: bool
    estimate: NavEstimate
    events: tuple[WaypointReached, ...]
    target_index: int
    finished: bool


_FIELDS = ("north_m", "east_m", "heading_rad", "yaw_rate_rad_s")


class PathFollower:
    """PathTracker + MpcPilot, one :meth:`step` per fresh sample."""

    def __init__(self, path: WaypointPath, model: NomotoModel, controller: ControllerConfig, sensors: object = None,
                 turn_radius_m: float | None = None, acceptance_radius_m: float = 2.0) -> None:  # fmt: skip
        self.path = path
        self.model = model
        self.controller = controller
        self._tracker = PathTracker(path, acceptance_radius_m, turn_radius_m=turn_radius_m or 0.0)
        self._pilot = MpcPilot(model, controller)
        self._speed = model.U
        self.reset()

    def reset(self) -> None:
        self._pilot.reset()
        self._last_time: float | None = None
        self._last: dict[str, float] = {}

    def set_target(self, index: int) -> None:
        self._tracker.set_target(index)
        self._pilot.new_segment()

    def set_speed(self, speed_m_s: float) -> None:
        if not (math.isfinite(speed_m_s) and speed_m_s > 0.0):
            raise ValueError(f"speed must be a finite speed > 0 m/s, got {speed_m_s!r}")
        self._speed = float(speed_m_s)
        self._pilot.mpc.set_speed(speed_m_s)

    @property
    def target_index(self) -> int:
        return self._tracker.target_index

    @property
    def finished(self) -> bool:
        return self._tracker.finished

    def step(self, sample: NavSample, applied_command: float) -> FollowerStep:
        for name in ("time_s", *_FIELDS, "velocity_north_m_s", "velocity_east_m_s"):
            value = getattr(sample, name)
            if value is not None and not math.isfinite(value):
                raise ValueError(f"NavSample.{name} is not finite: {value!r}")
        if not math.isfinite(applied_command):
            raise ValueError(f"applied_command is not finite: {applied_command!r}")
        if self._last_time is not None and sample.time_s <= self._last_time:
            raise ValueError(f"sample at {sample.time_s!r} s is not newer than the previous one at "
                             f"{self._last_time!r} s")  # fmt: skip
        values = dict(self._last)
        for name in _FIELDS:
            value = getattr(sample, name)
            if value is not None:
                values[name] = float(value)
        missing = [name for name in _FIELDS if name not in values]
        if missing:
            raise ValueError(f"no {', '.join(missing)} received yet")
        speed = self._speed
        if sample.velocity_north_m_s is not None and sample.velocity_east_m_s is not None:
            speed = max(0.1, math.hypot(sample.velocity_north_m_s, sample.velocity_east_m_s))
        dt = self.controller.sample_time_s if self._last_time is None else sample.time_s - self._last_time
        track = self._tracker.update(values["north_m"], values["east_m"], values["heading_rad"])
        out = self._pilot.track(track, values["yaw_rate_rad_s"], applied_command, dt, speed)
        self._last_time = sample.time_s
        self._last = values
        status = out.status if out.status is not None else MpcStatus.OPTIMAL
        estimate = NavEstimate(track.error.cross_track_m, track.error.heading_error_rad, values["yaw_rate_rad_s"],
                               out.drift_estimate_m_s, out.disturbance_estimate)  # fmt: skip
        return FollowerStep(out.command_rad, status, out.fallback, estimate, track.events, track.target_index,
                            track.finished)  # fmt: skip
