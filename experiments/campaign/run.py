"""The pure run function: one ``RunSpec`` -> one result row (a flat dict of plain values).

``execute`` never raises for a problem of the run itself: it returns a row with ``status = "failed"``, the error and
the seed, so a campaign records it and goes on. In-process (``run_in_process``) the boat (``sim.world``: the Nomoto
or 3-DOF model in its seeded sea, with its sensors) is stepped directly by the controller from
``experiments.campaign.controllers`` in the one in-process loop (``experiments.world_loop.fly_world``), no
MAVLink: the same spec row and seed give bit-identical numbers on any worker. At SITL fidelity
(``experiments.campaign.sitl``) the simulator runs as a process over MAVLink at a speed-up.
"""

from __future__ import annotations

import math
import traceback
from typing import Any

import numpy as np

from experiments.campaign.controllers import BoatContext, build_steering
from experiments.campaign.metrics import METRIC_COLUMNS, score
from experiments.campaign.scenario import controller_model, max_duration_s, mission_path, sim_config
from experiments.campaign.spec import RunSpec
from experiments.world_loop import fly_world
from sim.sensors import Measurement
from sim.vessel import ActuatorCommand, VesselState
from sim.world import World


def run_in_process(run: RunSpec) -> dict[str, Any]:
    """Fly the run's mission in-process and score the true trajectory (``experiments.campaign.metrics``)."""
    config = sim_config(run)
    path = mission_path(run)
    waypoints = np.array([(w.north_m, w.east_m) for w in path.waypoints])
    first = path.segments[0] if path.segments else None
    heading = first.tangent_rad if first is not None else 0.0
    world = World(config)
    throttle = world.model.steady_throttle(config.vessel.cruise_speed_m_s)
    world.set_state(VesselState(heading_rad=heading, u_m_s=config.vessel.cruise_speed_m_s, prop=throttle))
    ctx = BoatContext(path=path, mission_items=run.mission.items, frame=world.frame,
                      model=controller_model(run, config), cruise_throttle=throttle,
                      rudder_limit_rad=config.vessel.rudder_limit_rad, sensors=config.sensors.preset)  # fmt: skip
    steering = build_steering(run.controller, ctx)
    dt = steering.control_dt_s
    steps = math.ceil(max_duration_s(run, path, config.vessel.cruise_speed_m_s) / dt)
    times, positions, rudders = [], [], []

    def control(meas: Measurement) -> ActuatorCommand | None:
        decision = steering.steer(meas)
        s = world.state
        times.append(world.time_s)
        positions.append((s.north_m, s.east_m))
        rudders.append(s.rudder_rad)
        return None if decision.finished else ActuatorCommand(decision.rudder_rad, decision.throttle)

    completed = fly_world(world, control, dt, steps + 1)  # bounded by the duration limit
    return score(np.array(times), np.array(positions), np.array(rudders), waypoints, completed=completed,
                 corner_radius_m=run.corner_radius_m, settle_band_m=run.settle_band_m)  # fmt: skip


def failed_row(run: RunSpec, error: str) -> dict[str, Any]:
    """The row of a run that did not finish: what was run (with its seed), the error, no metrics."""
    return {**run.describe(), "status": "failed", "error": error, **dict.fromkeys(METRIC_COLUMNS, math.nan)}


def execute(run: RunSpec) -> dict[str, Any]:
    """Run one spec row; a failure becomes a ``status = "failed"`` row naming the error (never raises)."""
    try:
        if run.fidelity == "sitl":
            from experiments.campaign.sitl import run_sitl

            metrics = run_sitl(run)
        else:
            metrics = run_in_process(run)
    except Exception as exc:  # every failure of one run is recorded, not raised
        where = traceback.extract_tb(exc.__traceback__)[-1]
        return failed_row(run, f"{type(exc).__name__}: {exc} (at {where.filename.rsplit('/', 1)[-1]}:{where.lineno})")
    return {**run.describe(), "status": "ok", "error": "", **metrics}
