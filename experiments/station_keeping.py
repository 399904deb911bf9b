"""Station keeping in the simulated world, in-process: the companion's hold (``autopilot.station``) beside the
simulator's own ArduPilot-like Loiter (``sim.navigator``, LOIT_RADIUS), same sea, same seed, same start.

The boat comes at the point at cruise speed, heading north, from ``HOLD_APPROACH_M`` short of it (where the
companion begins a hold), and holds it: the companion's ``StationKeeper`` on the telemetry a flight controller
reports (its speed command turned into throttle as the steering back-end does), or the simulator's navigator
keeping station on its own sensors. Scored on the true position: RMS and largest distance to
the point from ``SETTLE_S`` on, over ``MEASURE_S``. Pure: no I/O, no wall clock, seeded by the world's config.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from autopilot.companion.backends import station_throttle
from autopilot.config import HEU3
from autopilot.controller_config import RECOMMENDED
from autopilot.follower import NavSample
from autopilot.station import HOLD_APPROACH_M, StationKeeper, StationSettings
from experiments.world_loop import fly_world
from sim.config import SimConfig, load_config, with_overrides
from sim.nav_params import NavParams
from sim.navigator import Navigator
from sim.sensors import Measurement
from sim.vessel import ActuatorCommand, VesselState
from sim.world import World
from usvcore.sensors import sensor_preset

#: the issue's figures are over 120 s after 20 s to settle
SETTLE_S = 20.0
MEASURE_S = 120.0
#: the companion's telemetry period (ATTITUDE and GLOBAL_POSITION_INT at 10 Hz) and the simulator's control period
TELEMETRY_PERIOD_S = 0.1
LOITER_PERIOD_S = 0.02
#: the sea of the issue's figures: 0.2 m/s current flowing east, 5 m/s wind from the north with the default gusts
STATION_SEA = {"current_speed_m_s": 0.2, "current_to_deg": 90.0, "wind_speed_m_s": 5.0, "wind_from_deg": 0.0}


def station_config(preset: str, seed: int = 1, **environment: float) -> SimConfig:
    """The default boat (3-DOF) in ``STATION_SEA`` (with ``environment`` changes) and the ``preset`` sensors."""
    return with_overrides(load_config(), seed=seed, environment={**STATION_SEA, **environment},
                          sensors={"preset": preset})  # fmt: skip


@dataclass(frozen=True)
class HoldRun:
    """True distance to the point per control period (and the time), the heading, and the receiver's wander (the
    distance its slow position error puts the reported position off the true one)."""

    time_s: np.ndarray
    distance_m: np.ndarray
    heading_rad: np.ndarray
    wander_m: np.ndarray

    def window(self) -> np.ndarray:
        return self.distance_m[(self.time_s >= SETTLE_S) & (self.time_s <= SETTLE_S + MEASURE_S)]

    @property
    def rms_m(self) -> float:
        d = self.window()
        return float(np.sqrt(np.mean(d * d)))

    @property
    def max_m(self) -> float:
        return float(self.window().max())

    @property
    def wander_rms_m(self) -> float:
        """RMS of the receiver's wander over the window: the floor of a hold that keeps its reported position on
        the point."""
        w = self.wander_m[(self.time_s >= SETTLE_S) & (self.time_s <= SETTLE_S + MEASURE_S)]
        return float(np.sqrt(np.mean(w * w)))

    def last_rms_m(self, seconds: float) -> float:
        """RMS over the last ``seconds`` of the window (the hold without its settling)."""
        end = SETTLE_S + MEASURE_S
        d = self.distance_m[(self.time_s >= end - seconds) & (self.time_s <= end)]
        return float(np.sqrt(np.mean(d * d)))


def _start(world: World, config: SimConfig) -> tuple[float, float]:
    """The boat ``HOLD_APPROACH_M`` short of the point, heading for it at cruise speed; the point."""
    speed = config.vessel.cruise_speed_m_s
    world.set_state(VesselState(-HOLD_APPROACH_M, 0.0, 0.0, speed, prop=world.model.steady_throttle(speed)))
    return 0.0, 0.0


def _fly(config: SimConfig, period_s: float, decide: Callable[[Measurement], ActuatorCommand],
         point: Callable[[World], tuple[float, float]]) -> HoldRun:  # fmt: skip
    world = World(config)
    target = point(world)
    rows: list[tuple[float, float, float, float]] = []

    def control(meas: Measurement) -> ActuatorCommand | None:
        if world.time_s > SETTLE_S + MEASURE_S:
            return None
        s = world.state
        rows.append((world.time_s, math.hypot(s.north_m - target[0], s.east_m - target[1]), s.heading_rad,
                     math.hypot(*world.sensors.position_wander_ne_m)))  # fmt: skip
        return decide(meas)

    fly_world(world, control, period_s, int(math.ceil((SETTLE_S + MEASURE_S) / period_s)) + 2)
    a = np.array(rows)
    return HoldRun(a[:, 0], a[:, 1], a[:, 2], a[:, 3])


def fly_station_keeper(config: SimConfig, *, heading_rad: float | None = None,
                       settings: StationSettings | None = None) -> HoldRun:  # fmt: skip
    """The companion's hold at the start point (the estimator told the sensors' grade, as ``sensor_noise`` would)."""
    nav = NavParams()
    keeper = StationKeeper(HEU3, RECOMMENDED, sensor_preset(config.sensors.preset),
                           cruise_speed_m_s=config.vessel.cruise_speed_m_s, settings=settings)  # fmt: skip
    applied = [0.0, config.vessel.cruise_speed_m_s]

    def point(world: World) -> tuple[float, float]:
        p = _start(world, config)
        keeper.hold(*p, heading_rad)
        return p

    def decide(meas: Measurement) -> ActuatorCommand:
        sample = NavSample(meas.time_s, meas.north_m, meas.east_m, meas.vel_north_m_s, meas.vel_east_m_s,
                           meas.heading_rad, meas.yaw_rate_rad_s)  # fmt: skip
        step = keeper.step(sample, applied[0], applied[1])
        applied[0], applied[1] = step.command, step.speed_m_s
        return ActuatorCommand(step.command, station_throttle(step.speed_m_s, nav.cruise_speed_m_s,
                                                              nav.cruise_throttle))  # fmt: skip

    return _fly(config, TELEMETRY_PERIOD_S, decide, point)


def fly_loiter(config: SimConfig) -> HoldRun:
    """The simulator's own station keeping (its LOITER: within LOIT_RADIUS, back when drifted out) at the start
    point."""
    params = NavParams(rudder_limit_rad=config.vessel.rudder_limit_rad)
    holder: list[Navigator] = []

    def point(world: World) -> tuple[float, float]:
        p = _start(world, config)
        nav = Navigator(world.frame, params)
        # GUIDED to the point the boat is on: it arrives at once and keeps station there with the code LOITER uses
        # (hold_position would hold the first *measured* position, metres off with ordinary GNSS)
        nav.goto(*world.frame.to_wgs84(*p))
        holder.append(nav)
        return p

    def decide(meas: Measurement) -> ActuatorCommand:
        return holder[0].update(meas, params).command

    return _fly(config, LOITER_PERIOD_S, decide, point)
