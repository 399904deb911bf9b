"""Every controller a campaign can compare, built in this one place (add or swap one here, e.g. a path follower).

In-process, a controller is a ``Steering``: given the boat's sensor reading it returns the rudder and throttle to
hold until the next reading, and says when the mission is done. The MPC controllers are what the companion flies:
``autopilot.follower.PathFollower`` (the state estimator in front of the tracker and the MPC: the MPC never sees a
raw measurement), fed every MPC sample time with the reading as a ``NavSample`` (position, velocity over ground,
heading, gyro), with the estimator's noise model from the run's sensor preset (``[sea] preset``, else
``sim/default.toml``'s ``sensors.preset``), the companion's wheel-over radius (the model's at
``autopilot.follower.TURN_RUDDER_FRACTION`` of the rudder limit) and acceptance radius, at the throttle that holds
cruise speed in calm water. LOS + PID (``experiments.closed_loop.LosPidPilot``) steers on the estimate of the same
Kalman filter (same preset) through ``autopilot.path.PathTracker``; "los-pid-raw" is the same law on the raw
reading. "auto" is the simulator's own AUTO follower (``sim.navigator.Navigator``: L1 guidance, turn-rate and speed
loops) at the flight controller's 50 Hz, on the raw reading as a flight controller's navigator uses it.

The pilots' Nomoto model is the boat's nominal K and T (``vessel.K_1_s``, ``vessel.T_s``) times the campaign's
``K_factor`` and ``T_factor``, at cruise speed; the follower re-discretises the MPC only on a 5 % speed grid of the
low-passed ground speed, its discretisations cached per grid speed (``autopilot.follower``).

At SITL fidelity "auto" is the simulator's follower flying AUTO, and the MPC controllers are the companion process
(``python -m autopilot run``, steering back-end: rudder as RC override in MANUAL) with the same preset, observer
setting and sensor preset (``ControllerKind.companion``: its ``--set`` overrides), so the two fidelities fly the
same control step and differ by MAVLink and the telemetry rate. LOS + PID exists only in-process;
``check_fidelity`` refuses it at SITL.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from autopilot.controller_config import LOS_PID_BASELINE, PAPER, RECOMMENDED, ControllerConfig
from autopilot.nomoto import NomotoModel
from autopilot.path import PathTracker, WaypointPath
from sim.clock import CONTROL_DT_S
from sim.navigator import Navigator, NavParams
from sim.sensors import Measurement
from usvcore.geo import LocalFrame
from usvcore.mission import MissionItem
from usvcore.sensors import sensor_preset

# the MPC (OSQP, scipy.sparse) is imported when a controller is built, not when a campaign file is checked:
# a bad file is named at once (benchmarks/bench_cli_startup.py)
if TYPE_CHECKING:
    from autopilot.follower import PathFollower
    from experiments.closed_loop import LosPidPilot

FIDELITIES = ("in-process", "sitl")
#: waypoint acceptance radius of the path-tracking pilots: the simulator's WP_RADIUS default, as AUTO uses
ACCEPTANCE_RADIUS_M = NavParams().wp_radius_m


@dataclass(frozen=True)
class SteerStep:
    """One control decision: hold ``rudder_rad`` and ``throttle`` for ``dt_s``; ``finished``: mission done."""

    rudder_rad: float
    throttle: float
    finished: bool = False


class Steering(Protocol):
    """A controller in the campaign loop (see module docstring)."""

    control_dt_s: float

    def steer(self, meas: Measurement) -> SteerStep: ...


@dataclass(frozen=True)
class BoatContext:
    """What a controller may know about the boat and its mission."""

    path: WaypointPath  # home first, in the simulator's North-East frame
    mission_items: tuple[MissionItem, ...]  # item 0 home (for the AUTO follower)
    frame: LocalFrame  # the simulator's North-East frame around home
    model: NomotoModel  # the controller's (possibly mismatched) model of the boat
    cruise_throttle: float  # throttle that holds cruise speed in calm water
    rudder_limit_rad: float  # the boat's rudder limit
    sensors: str = "gnss"  # the sensor preset (usvcore.sensors) the estimators assume: the run's


class FollowerSteering:
    """The companion's control step (``autopilot.follower.PathFollower``) on the boat's readings."""

    def __init__(self, follower: PathFollower, ctx: BoatContext, dt_s: float):
        from autopilot.follower import NavSample

        self._sample = NavSample
        self.follower = follower
        self.control_dt_s = dt_s
        self.throttle = ctx.cruise_throttle
        self.previous = 0.0

    def steer(self, meas: Measurement) -> SteerStep:
        sample = self._sample(time_s=meas.time_s, north_m=meas.north_m, east_m=meas.east_m,
                           velocity_north_m_s=meas.vel_north_m_s, velocity_east_m_s=meas.vel_east_m_s,
                           heading_rad=meas.heading_rad, yaw_rate_rad_s=meas.yaw_rate_rad_s)  # fmt: skip
        step = self.follower.step(sample, self.previous)
        if step.finished:
            return SteerStep(0.0, 0.0, finished=True)
        self.previous = step.command
        return SteerStep(step.command, self.throttle)


class LosPidSteering:
    """LOS + PID along the path (PathTracker errors, fresh reading each step), on the estimate or the raw reading."""

    def __init__(self, pilot: LosPidPilot, ctx: BoatContext, dt_s: float, rudder_limit_rad: float):
        self.pilot = pilot
        self.control_dt_s = dt_s
        radius = ctx.model.U / (ctx.model.K * rudder_limit_rad)
        self.tracker = PathTracker(ctx.path, acceptance_radius_m=ACCEPTANCE_RADIUS_M, start_index=1,
                                   turn_radius_m=radius)  # fmt: skip
        self.throttle = ctx.cruise_throttle
        self.previous = 0.0

    def steer(self, meas: Measurement) -> SteerStep:
        step = self.tracker.update(meas.north_m, meas.east_m, meas.heading_rad)
        if step.finished:
            return SteerStep(0.0, 0.0, finished=True)
        if step.events:
            self.pilot.controller.reset()
        e = step.error
        x = np.array([meas.yaw_rate_rad_s, e.heading_error_rad, e.cross_track_m])
        out = self.pilot.command(x, self.previous, self.control_dt_s)
        self.previous = out.command_rad
        return SteerStep(out.command_rad, self.throttle)


class AutoSteering:
    """The simulator's AUTO follower, as its flight controller runs it (every CONTROL_DT_S)."""

    control_dt_s = CONTROL_DT_S

    def __init__(self, ctx: BoatContext):
        self.params = NavParams(rudder_limit_rad=ctx.rudder_limit_rad)
        self.navigator = Navigator(ctx.frame, self.params)
        self.navigator.start_mission(list(ctx.mission_items), 1)

    def steer(self, meas: Measurement) -> SteerStep:
        out = self.navigator.update(meas, self.params)
        return SteerStep(out.command.rudder_rad, out.command.throttle, finished=out.finished)


def _mpc(config: ControllerConfig) -> Callable[[BoatContext], Steering]:
    def build(ctx: BoatContext) -> Steering:
        from autopilot.follower import PathFollower

        # as the companion builds it (autopilot.companion: turn radius unset, its acceptance radius)
        follower = PathFollower(ctx.path, ctx.model, config, ctx.sensors, None,
                                acceptance_radius_m=ACCEPTANCE_RADIUS_M, start_index=1)  # fmt: skip
        return FollowerSteering(follower, ctx, config.sample_time_s)

    return build


def _los_pid(*, estimated: bool) -> Callable[[BoatContext], Steering]:
    def build(ctx: BoatContext) -> Steering:
        from experiments.closed_loop import LosPidPilot

        cfg = LOS_PID_BASELINE
        sensors = sensor_preset(ctx.sensors) if estimated else None
        return LosPidSteering(LosPidPilot(ctx.model, cfg, sensors=sensors), ctx, PAPER.sample_time_s,
                              cfg.rudder_limit_rad)  # fmt: skip

    return build


def _companion(preset: str, *, observer: bool) -> tuple[str, ...]:
    return (f'controller.preset="{preset}"', f"controller.use_observer={'true' if observer else 'false'}")


@dataclass(frozen=True)
class ControllerKind:
    """A named controller: how to build it in-process, and whether it can fly at SITL fidelity."""

    description: str
    build: Callable[[BoatContext], Steering]
    sitl: bool = False  # flies at SITL fidelity
    companion: tuple[str, ...] | None = None  # at SITL: the companion's --set overrides (None: AUTO, no companion)


CONTROLLERS: dict[str, ControllerKind] = {
    "mpc-paper": ControllerKind("MPC + observer, the paper's Np 3 / Nc 1", _mpc(PAPER), True,
                                _companion("paper", observer=True)),
    "mpc-paper-no-observer": ControllerKind(
        "MPC without observer, the paper's horizons", _mpc(PAPER.with_(name="paper, no observer", use_observer=False)),
        True, _companion("paper", observer=False),
    ),
    "mpc-recommended": ControllerKind("MPC + observer + drift estimate (recommended)", _mpc(RECOMMENDED), True,
                                      _companion("recommended", observer=True)),
    "mpc-recommended-no-observer": ControllerKind(
        "recommended MPC without the yaw observer",
        _mpc(RECOMMENDED.with_(name="recommended, no observer", use_observer=False)), True,
        _companion("recommended", observer=False),
    ),
    "los-pid": ControllerKind("line of sight + PID heading (baseline), on the estimate", _los_pid(estimated=True)),
    "los-pid-raw": ControllerKind("line of sight + PID heading on the raw reading", _los_pid(estimated=False)),
    "auto": ControllerKind("the simulator's AUTO follower (L1)", AutoSteering, sitl=True),
}


def check_fidelity(name: str, fidelity: str) -> str | None:
    """None if controller ``name`` can run at ``fidelity``, else the reason it cannot."""
    if fidelity == "sitl" and not CONTROLLERS[name].sitl:
        sitl = ", ".join(repr(n) for n, k in CONTROLLERS.items() if k.sitl)
        return (f"cannot run at SITL fidelity: it exists only in-process (over MAVLink fly {sitl}); "
                "use --fidelity in-process for it")  # fmt: skip
    return None


def build_steering(name: str, ctx: BoatContext) -> Steering:
    """The in-process controller ``name`` for this boat and mission."""
    if not math.isfinite(ctx.model.K) or ctx.model.K <= 0.0:
        raise ValueError(f"the controller's model needs K > 0, got {ctx.model.K!r}")
    return CONTROLLERS[name].build(ctx)
