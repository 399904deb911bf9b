"""SITL fidelity: one run as the real thing, the simulator as a process (``python -m sim``) over MAVLink/UDP.

The run's boat, sea, sensors, seed and home go to the simulator as ``--set`` overrides; the ``gcs`` library
uploads the mission (verified by reading it back), switches to AUTO and arms, and the boat flies with the flight
controller's own follower at ``sitl_speedup``. The trajectory is LOCAL_POSITION_NED (north/east around home, on
the simulated clock) and the rudder is SERVO_OUTPUT_RAW's steering channel (the commanded rudder: the servo's
actual angle is not on the wire), both asked for at ``SAMPLE_HZ`` simulated with MAV_CMD_SET_MESSAGE_INTERVAL. The
run ends at "Mission complete" or at the simulated-time limit, and is scored like an in-process run.

Unlike in-process runs a SITL run is not bit-identical from one execution to the next: the simulator paces itself
on the wall clock, so which simulated instant a command lands on varies slightly.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.campaign.metrics import score
from sim.campaign.scenario import max_duration_s, mission_path, sim_config
from sim.campaign.spec import SEA_KEYS, RunSpec

SAMPLE_HZ = 10.0
_PWM_TRIM, _PWM_HALF_SPAN = 1500.0, 400.0
_READY_TIMEOUT_S = 30.0
_WALL_MARGIN_S = 30.0  # wall seconds allowed beyond the simulated-time limit / speed-up (start, upload, load)


def sim_arguments(run: RunSpec) -> list[str]:
    """``python -m sim`` overrides of the run's boat and sea (the simulator checks them again)."""
    args = ["--set", f"vessel.model={run.boat}"]
    for key, value in run.sea:
        section = SEA_KEYS[key][0]
        if section in ("environment", "sensors"):
            args += ["--set", f"{section}.{key}={value!r}"]
    return args


class _Recorder:
    """Collects (sim time, north, east) and (sim time, rudder norm) from the receive thread."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.positions: list[tuple[float, float, float]] = []
        self.rudder: list[tuple[float, float]] = []
        self.complete = threading.Event()

    def on_message(self, msg: Any) -> None:
        kind = msg.get_type()
        with self.lock:
            if kind == "LOCAL_POSITION_NED":
                self.positions.append((msg.time_boot_ms / 1000.0, msg.x, msg.y))
            elif kind == "SERVO_OUTPUT_RAW":
                self.rudder.append((msg.time_usec / 1e6, (msg.servo1_raw - _PWM_TRIM) / _PWM_HALF_SPAN))
            elif kind == "STATUSTEXT" and msg.text.startswith("Mission complete"):
                self.complete.set()


def run_sitl(run: RunSpec) -> dict[str, Any]:
    """Fly the run on ``python -m sim`` with its AUTO follower; the metric columns (``sim.campaign.metrics``)."""
    from gcs.connection import Connection
    from gcs.vehicle import Vehicle
    from sim.process import free_udp_port, start_sim

    if run.controller != "auto":
        raise ValueError(f"controller {run.controller!r} cannot fly at SITL fidelity (only 'auto')")
    config = sim_config(run)
    path = mission_path(run)
    waypoints = np.array([(w.north_m, w.east_m) for w in path.waypoints])
    limit_s = max_duration_s(run, path, config.vessel.cruise_speed_m_s)
    port = free_udp_port()
    rec = _Recorder()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=run.sitl_speedup, seed=run.seed, home=run.mission.home,
                   extra_args=sim_arguments(run), ready_timeout_s=_READY_TIMEOUT_S) as sim, \
            Connection(f"udpout:127.0.0.1:{port}") as conn:  # fmt: skip
        boat = Vehicle.wait(conn, timeout_s=10.0)
        conn.subscribe(rec.on_message, ("LOCAL_POSITION_NED", "SERVO_OUTPUT_RAW", "STATUSTEXT"))
        interval_us = 1e6 / SAMPLE_HZ
        for msg_id in (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW):
            boat.commands.sender.send(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)
        boat.missions.upload(list(run.mission.items))
        boat.set_mode("AUTO")
        boat.arm()
        with rec.lock:
            start_s = rec.positions[-1][0] if rec.positions else 0.0
        deadline = time.monotonic() + limit_s / run.sitl_speedup + _WALL_MARGIN_S
        while time.monotonic() < deadline:  # bounded: wall time for the simulated limit, plus a margin
            if rec.complete.wait(0.05):
                break
            with rec.lock:
                if rec.positions and rec.positions[-1][0] - start_s >= limit_s:
                    break
            if sim.poll() is not None:
                raise RuntimeError(f"the simulator stopped (exit {sim.poll()}): {sim.stderr.strip()[-500:]}")
        completed = rec.complete.is_set()
        with rec.lock:
            positions = [p for p in rec.positions if p[0] >= start_s]
            rudder = [r for r in rec.rudder if r[0] >= start_s]
    if len(positions) < 2:
        raise RuntimeError(f"only {len(positions)} LOCAL_POSITION_NED samples came back from the simulator")
    pos = np.array(positions)
    times = pos[:, 0] - pos[0, 0]
    if rudder:
        r = np.array(rudder)
        rudder_rad = np.interp(pos[:, 0], r[:, 0], r[:, 1]) * config.vessel.rudder_limit_rad
    else:
        rudder_rad = np.full(len(pos), math.nan)
    return score(times, pos[:, 1:3], rudder_rad, waypoints, completed=completed,
                 corner_radius_m=run.corner_radius_m, settle_band_m=run.settle_band_m)  # fmt: skip
