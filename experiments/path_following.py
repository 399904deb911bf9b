"""Fly a path follower in the simulated world, without MAVLink: the companion's control loop on simulated time.

Each telemetry period the world's sensors are read as the flight controller would report them (position through the
path's frame, velocity over ground, heading, gyro: ``sim.sensors``), turned into an ``autopilot.follower.NavSample``
and given to the follower (or, for the baseline, its errors to a LOS + PID controller); the command is held on the
rudder over the next period at a constant throttle. The truth is logged beside it, so runs can be scored by the
boat's real distance to the path. Pure: no I/O, no wall clock, seeded by the world's config.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from autopilot.baseline import LosPidController
from autopilot.follower import FollowerStep, NavSample, PathFollower
from autopilot.gnss_quality import gnss_report, reported_sensors
from autopilot.path import PathTracker, WaypointPath
from experiments.world_loop import fly_world
from sim.config import SimConfig
from sim.sensors import Measurement
from sim.vessel import ActuatorCommand, VesselState
from sim.world import World

#: telemetry period of a flight controller streaming ATTITUDE and GLOBAL_POSITION_INT at 10 Hz (s)
TELEMETRY_PERIOD_S = 0.1


def nearest_leg(path: WaypointPath, north_m: float, east_m: float) -> tuple[float, float]:
    """(distance from a point to the path's polyline, the direction of its nearest leg)."""
    best, course = math.inf, 0.0
    for seg in path.segments:
        dn, de = north_m - seg.start_n, east_m - seg.start_e
        s = min(max(dn * seg.cos_t + de * seg.sin_t, 0.0), seg.length_m)
        distance = math.hypot(dn - s * seg.cos_t, de - s * seg.sin_t)
        if distance < best:
            best, course = distance, seg.tangent_rad
    if not path.segments:
        w = path.waypoints[0]
        best = math.hypot(north_m - w.north_m, east_m - w.east_m)
    return best, course


def path_distance_m(path: WaypointPath, north_m: float, east_m: float) -> float:
    """Distance from a point to the path's polyline (its nearest leg)."""
    return nearest_leg(path, north_m, east_m)[0]


@dataclass(frozen=True)
class PathRun:
    """One run: per telemetry sample the time, true position, command, true distance to the path, and the steps.

    ``distance_m`` is the boat's true distance to the polyline; ``reference_error_m`` its true cross-track error to
    the reference the follower steers along (the legs and the fillets of its planned turns; nan for the baseline);
    ``finished`` whether the last waypoint was reached.
    """

    time_s: np.ndarray
    north_m: np.ndarray
    east_m: np.ndarray
    heading_rad: np.ndarray
    command: np.ndarray
    distance_m: np.ndarray
    reference_error_m: np.ndarray
    course_rad: np.ndarray  # direction of the nearest leg
    finished: bool
    steps: tuple[FollowerStep, ...]
    reached: tuple[int, ...]

    def rms_m(self, after_s: float = 0.0) -> float:
        d = self.distance_m[self.time_s >= after_s]
        return float(np.sqrt(np.mean(d * d))) if d.size else math.nan

    def max_m(self, after_s: float = 0.0) -> float:
        d = self.distance_m[self.time_s >= after_s]
        return float(d.max()) if d.size else math.nan

    @property
    def rudder_travel_deg_per_min(self) -> float:
        """Total travel of the rudder command per minute."""
        duration = float(self.time_s[-1] - self.time_s[0]) if self.time_s.size > 1 else math.nan
        return float(np.degrees(np.sum(np.abs(np.diff(self.command))))) / duration * 60.0

    @property
    def max_heading_departure_rad(self) -> float:
        """Largest departure of the heading from the nearest leg's direction, counted through whole turns: a boat that
        loops in a circle departs by more than pi (2 pi per loop), one that wags or turns a corner by less."""
        departure = np.unwrap(self.heading_rad) - np.unwrap(self.course_rad)
        departure -= 2.0 * math.pi * round(float(departure[0]) / (2.0 * math.pi))
        return float(np.max(np.abs(departure)))

    @property
    def turned_rad(self) -> float:
        """Total heading change over the run (a boat looping in circles turns far more than the path does)."""
        return float(np.sum(np.abs(np.diff(np.unwrap(self.heading_rad)))))


def sample_of(meas: Measurement, path: WaypointPath, world: World) -> NavSample:
    """The NavSample a companion builds from the flight controller's telemetry: position through the path's frame
    (or the world's when the path has none), velocity over ground, heading, gyro."""
    frame = path.frame if path.frame is not None else world.frame
    north, east = frame.to_ne(meas.lat_deg, meas.lon_deg)
    return NavSample(meas.time_s, north, east, meas.vel_north_m_s, meas.vel_east_m_s, meas.heading_rad,
                     meas.yaw_rate_rad_s)  # fmt: skip


def start_state(config: SimConfig, path: WaypointPath, world: World) -> VesselState:
    """At the path's first waypoint (in the world's frame), heading along the first leg, at cruise speed."""
    first = path.waypoints[0]
    heading = path.segments[0].tangent_rad if path.segments else 0.0
    throttle = world.model.steady_throttle(config.vessel.cruise_speed_m_s)
    return VesselState(first.north_m, first.east_m, heading, config.vessel.cruise_speed_m_s, prop=throttle)


def _run(
    config: SimConfig,
    path: WaypointPath,
    decide: Callable[[NavSample, float], tuple[float, FollowerStep | None, bool, tuple[int, ...]]],
    max_time_s: float,
    period_s: float,
    follower: PathFollower | None = None,
    observe: Callable[[Measurement], None] | None = None,
) -> PathRun:
    world = World(config)
    world.set_state(start_state(config, path, world))
    throttle = world.model.steady_throttle(config.vessel.cruise_speed_m_s)
    rows: list[tuple[float, ...]] = []
    steps: list[FollowerStep] = []
    reached: list[int] = []
    previous = [0.0]  # the command held over the last period

    def control(meas: Measurement) -> ActuatorCommand | None:
        if observe is not None:
            observe(meas)
        sample = sample_of(meas, path, world)
        command, step, finished, events = decide(sample, previous[0])
        previous[0] = command
        reached.extend(events)
        if step is not None:
            steps.append(step)
        s = world.state
        piece = follower.reference if follower is not None else None
        ref_error = piece.errors(s.north_m, s.east_m, s.heading_rad).cross_track_m if piece is not None else math.nan
        distance, course = nearest_leg(path, s.north_m, s.east_m)
        rows.append((world.time_s, s.north_m, s.east_m, s.heading_rad, command, distance, ref_error, course))
        return None if finished else ActuatorCommand(command, throttle)

    finished = fly_world(world, control, period_s, int(math.ceil(max_time_s / period_s)))
    a = np.array(rows)
    return PathRun(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4], a[:, 5], a[:, 6], a[:, 7], finished, tuple(steps),
                   tuple(reached))  # fmt: skip


def fly_follower(
    config: SimConfig,
    follower: PathFollower,
    *,
    max_time_s: float = 600.0,
    period_s: float = TELEMETRY_PERIOD_S,
    reported_noise: bool = False,
) -> PathRun:
    """Fly ``follower`` along its path from the first waypoint until it finishes (or ``max_time_s``). With
    ``reported_noise`` the follower's measurement noise follows the receiver's report (GPS_RAW_INT's fields through
    ``autopilot.gnss_quality``, the follower's own sensors as the fallback), as the companion's does."""
    fallback = follower.sensors

    def observe(meas: Measurement) -> None:
        report = gnss_report(round(meas.time_s * 1e6), meas.fix_type, meas.h_acc_mm, meas.vel_acc_mm_s,
                             meas.hdg_acc_deg_e5)  # fmt: skip
        model = reported_sensors(report, fallback, meas.time_s)
        if model != follower.sensors:
            follower.set_sensors(model)

    def decide(sample: NavSample, previous: float) -> tuple[float, FollowerStep | None, bool, tuple[int, ...]]:
        step = follower.step(sample, previous)
        return step.command, step, step.finished, tuple(ev.index for ev in step.events)

    return _run(config, follower.path, decide, max_time_s, period_s, follower, observe if reported_noise else None)


def fly_baseline(
    config: SimConfig,
    path: WaypointPath,
    controller: LosPidController,
    *,
    acceptance_radius_m: float = 2.0,
    max_time_s: float = 600.0,
    period_s: float = TELEMETRY_PERIOD_S,
) -> PathRun:
    """Fly the LOS + PID baseline on the raw measurements (as a user without an estimator would)."""
    tracker = PathTracker(path, acceptance_radius_m, start_index=1)
    last = [math.nan]

    def decide(sample: NavSample, previous: float) -> tuple[float, FollowerStep | None, bool, tuple[int, ...]]:
        assert sample.north_m is not None and sample.east_m is not None and sample.heading_rad is not None
        track = tracker.update(sample.north_m, sample.east_m, sample.heading_rad)
        dt = sample.time_s - last[0] if math.isfinite(last[0]) else period_s
        last[0] = sample.time_s
        rate = sample.yaw_rate_rad_s if sample.yaw_rate_rad_s is not None else 0.0
        err = track.error
        command = controller.step(rate, err.heading_error_rad, err.cross_track_m, previous, dt)
        return command, None, track.finished, tuple(ev.index for ev in track.events)

    return _run(config, path, decide, max_time_s, period_s)
