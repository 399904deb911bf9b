"""Identification maneuvers on the simulated boat: the paper's zigzag and turning-circle tests (Fig. 4-5).

They drive a ``World`` (any plant model, with its sea and its sensor noise) from straight running at cruise speed
and log what the boat's sensors see, as ``autopilot.identification.ManeuverLog``, so the companion's K/T
identification (eq. 23-27, or the output-error fit) can be run against the simulator exactly as on the water.
Pure: simulated time only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.maneuver_log import ManeuverLog
from autopilot.maneuver_simulation import ZigzagController
from experiments.world_loop import fly_world
from sim.config import SimConfig
from sim.sensors import Measurement
from sim.vessel import ActuatorCommand, VesselState
from sim.world import World

SAMPLE_DT_S = 0.1


def cruising_world(config: SimConfig) -> tuple[World, float]:
    """A world whose boat runs straight north at cruise speed with the throttle that holds it; (world, throttle)."""
    world = World(config)
    throttle = world.model.steady_throttle(config.vessel.cruise_speed_m_s)
    world.set_state(VesselState(u_m_s=config.vessel.cruise_speed_m_s, prop=throttle))
    return world, throttle


def zigzag(
    config: SimConfig, *, rudder_deg: float = 15.0, switch_deg: float = 15.0, duration_s: float = 40.0,
    sample_dt_s: float = SAMPLE_DT_S,
) -> ManeuverLog:  # fmt: skip
    """A +/-``rudder_deg`` / ``switch_deg`` zigzag from cruise on course north, logged from the sensors."""
    if not (0.0 < sample_dt_s < duration_s):
        raise ValueError(f"need 0 < sample_dt_s < duration_s, got {sample_dt_s!r} and {duration_s!r}")
    world, throttle = cruising_world(config)
    law = ZigzagController(0.0, math.radians(rudder_deg), math.radians(switch_deg))
    rows = []

    def control(meas: Measurement) -> ActuatorCommand:
        rows.append((meas.time_s, meas.heading_rad, meas.rudder_rad, meas.yaw_rate_rad_s))
        return ActuatorCommand(law.command(meas.heading_rad), throttle)

    fly_world(world, control, sample_dt_s, int(round(duration_s / sample_dt_s)))
    arr = np.array(rows)
    return ManeuverLog(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3])


@dataclass(frozen=True)
class TurningCircle:
    """Steady turn at a fixed rudder: circle diameter over ground, yaw rate and the speed it settled at."""

    rudder_deg: float
    diameter_m: float
    yaw_rate_rad_s: float
    speed_m_s: float


def turning_circle(
    config: SimConfig, *, rudder_deg: float = 15.0, settle_s: float = 60.0, max_record_s: float = 600.0
) -> TurningCircle:
    """Hold ``rudder_deg`` at cruise throttle; after ``settle_s`` measure one full circle (heading through 360 deg).

    Raises ValueError if the boat does not complete a circle within ``max_record_s`` (rudder too small).
    """
    world, throttle = cruising_world(config)
    command = ActuatorCommand(math.radians(rudder_deg), throttle)
    world.step(command, settle_s)
    north: list[float] = []
    east: list[float] = []
    rates: list[float] = []
    speeds: list[float] = []
    turned, heading = 0.0, world.state.heading_rad
    while turned < 2.0 * math.pi:
        if len(north) * SAMPLE_DT_S >= max_record_s:
            raise ValueError(
                f"rudder_deg = {rudder_deg}: the boat turned only {math.degrees(turned):.0f} deg in "
                f"max_record_s = {max_record_s} s, not a full circle"
            )
        world.step(command, SAMPLE_DT_S)
        s = world.state
        turned += abs(math.remainder(s.heading_rad - heading, 2.0 * math.pi))
        heading = s.heading_rad
        north.append(s.north_m)
        east.append(s.east_m)
        rates.append(s.r_rad_s)
        speeds.append(math.hypot(s.u_m_s, s.v_m_s))
    diameter = 0.5 * (max(north) - min(north) + max(east) - min(east))
    return TurningCircle(rudder_deg, diameter, float(np.mean(rates)), float(np.mean(speeds)))
