"""Every controller a campaign can compare, built in this one place (add or swap one here, e.g. a path follower).

In-process, a controller is a ``Steering``: given the boat's sensor reading it returns the rudder and throttle to
hold until the next reading, and says when the mission is done. The MPC and LOS + PID pilots
(``autopilot.closed_loop``) steer along the mission's path through ``autopilot.path.PathTracker`` at the MPC's
sample time, at the throttle that holds cruise speed in calm water; "auto" is the simulator's own AUTO follower
(``sim.navigator.Navigator``: L1 guidance, turn-rate and speed loops) at the flight controller's 50 Hz.

The pilots' Nomoto model is the boat's nominal K and T (``vessel.K_1_s``, ``vessel.T_s``) times the campaign's
``K_factor`` and ``T_factor``; the PathTracker anticipates turns at the model's full-rudder turning radius
U / (K delta_max) (the wheel-over point), as a companion would.

At SITL fidelity "auto" is the simulator's follower flying AUTO, and the MPC controllers are the companion process
(``python -m autopilot run``, steering back-end: rudder as RC override in MANUAL) with the same preset and observer
setting (``ControllerKind.companion``: its ``--set`` overrides). The companion steers with its path follower
(``autopilot.follower``: the estimator in front of the same MPC), so SITL and in-process MPC runs differ by that
estimator as well as by MAVLink. LOS + PID exists only in-process; ``check_fidelity`` refuses it at SITL.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from autopilot.closed_loop import LosPidPilot, MpcPilot
from autopilot.controller_config import LOS_PID_BASELINE, PAPER, RECOMMENDED, ControllerConfig
from autopilot.nomoto import NomotoModel
from autopilot.path import PathTracker, WaypointPath
from sim.navigator import Navigator, NavParams
from sim.runner import CONTROL_DT_S
from sim.sensors import Measurement
from usvcore.geo import LocalFrame
from usvcore.mission import MissionItem

FIDELITIES = ("in-process", "sitl")
#: waypoint acceptance radius of the path-tracking pilots: the simulator's WP_RADIUS default, as AUTO uses
ACCEPTANCE_RADIUS_M = NavParams().wp_radius_m
_MIN_MODEL_SPEED_M_S = 0.3  # the MPC's model is never re-discretised for a slower speed than this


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


class PathPilotSteering:
    """An ``autopilot.closed_loop`` pilot steering along the path (PathTracker errors, fresh sample each step)."""

    def __init__(self, pilot: MpcPilot | LosPidPilot, ctx: BoatContext, dt_s: float, rudder_limit_rad: float):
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
        dt = self.control_dt_s
        if isinstance(self.pilot, MpcPilot):
            speed = max(_MIN_MODEL_SPEED_M_S, meas.ground_speed_m_s)
            out = self.pilot.track(step, meas.yaw_rate_rad_s, self.previous, dt, speed_m_s=speed)
        else:
            if step.events:
                self.pilot.controller.reset()
            e = step.error
            x = np.array([meas.yaw_rate_rad_s, e.heading_error_rad, e.cross_track_m])
            out = self.pilot.command(x, self.previous, dt)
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
        return PathPilotSteering(MpcPilot(ctx.model, config), ctx, config.sample_time_s, config.rudder_limit_rad)

    return build


def _los_pid(ctx: BoatContext) -> Steering:
    cfg = LOS_PID_BASELINE
    return PathPilotSteering(LosPidPilot(ctx.model, cfg), ctx, PAPER.sample_time_s, cfg.rudder_limit_rad)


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
    "los-pid": ControllerKind("line of sight + PID heading (baseline)", _los_pid),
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
