"""SITL fidelity: one run as the real thing, the simulator as a process (``python -m sim``) over MAVLink/UDP.

The run's boat, sea, sensors, seed and home go to the simulator as ``--set`` overrides; the ``gcs`` library
uploads the mission (verified by reading it back). "auto": it switches to AUTO and arms, and the flight
controller's own follower flies. An MPC controller: the companion process (``python -m autopilot run``, steering
back-end, the controller's preset and observer setting, the run's K and T with its mismatch factors) is started on
the simulator's second link; the shore switches to MANUAL, arms and engages it with MAV_CMD_MISSION_START, and it
flies until it says "disengaged: mission complete" (any other disengagement fails the run with its reason).
Both at ``sitl_speedup``. The run is scored from the moment the controller takes over; until then (the
simulator's start, the upload, arming, engaging) the boat drifts with the current, so a SITL run starts
``start_offset_m`` from home (metres; an in-process run starts at home, 0); the companion is started before the
simulator to keep that short. The trajectory is LOCAL_POSITION_NED (north/east around home, on the simulated
clock) and the rudder is SERVO_OUTPUT_RAW's steering channel (the commanded rudder: the servo's actual angle is
not on the wire), both asked for at ``SAMPLE_HZ`` simulated with MAV_CMD_SET_MESSAGE_INTERVAL. The run ends at
"Mission complete" or at the simulated-time limit, and is scored like an in-process run.

Unlike in-process runs a SITL run is not bit-identical from one execution to the next: the simulator paces itself
on the wall clock, so which simulated instant a command lands on varies slightly.
"""

from __future__ import annotations

import contextlib
import math
import tempfile
import threading
import time
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from experiments.campaign.controllers import CONTROLLERS, check_fidelity
from experiments.campaign.metrics import score
from experiments.campaign.scenario import controller_model, max_duration_s, mission_path, sim_config
from experiments.campaign.spec import SEA_CHOICE_KEYS, SEA_KEYS, RunSpec
from usvcore.companion_contract import COMPONENT_ID as COMPANION_COMPONENT

SAMPLE_HZ = 10.0
_PWM_TRIM, _PWM_HALF_SPAN = 1500.0, 400.0
_READY_TIMEOUT_S = 30.0
_WALL_MARGIN_S = 30.0  # wall seconds allowed beyond the simulated-time limit / speed-up (start, upload, load)


def sim_arguments(run: RunSpec) -> list[str]:
    """``python -m sim`` overrides of the run's boat and sea (the simulator checks them again)."""
    args = ["--set", f"vessel.model={run.boat}"]
    for key, value in run.sea:
        section = SEA_CHOICE_KEYS[key][0] if key in SEA_CHOICE_KEYS else SEA_KEYS[key][0]
        if section in ("environment", "sensors"):
            text = f'"{value}"' if isinstance(value, str) else repr(value)  # a TOML value
            args += ["--set", f"{section}.{key}={text}"]
    return args


_ENGAGE_TIMEOUT_S = 30.0


class _Recorder:
    """Collects (sim time, north, east), (sim time, rudder norm) and how the mission ended, from the receive thread."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.positions: list[tuple[float, float, float]] = []
        self.rudder: list[tuple[float, float]] = []
        self.complete = threading.Event()
        self.stopped: list[str] = []  # the companion's "disengaged: ..." texts other than mission complete

    def on_message(self, msg: Any) -> None:
        kind = msg.get_type()
        with self.lock:
            if kind == "LOCAL_POSITION_NED":
                self.positions.append((msg.time_boot_ms / 1000.0, msg.x, msg.y))
            elif kind == "SERVO_OUTPUT_RAW":
                self.rudder.append((msg.time_usec / 1e6, (msg.servo1_raw - _PWM_TRIM) / _PWM_HALF_SPAN))
            elif kind == "STATUSTEXT":
                text = msg.text
                if msg.get_srcComponent() == COMPANION_COMPONENT:
                    if "disengaged" in text:
                        if "mission complete" in text:
                            self.complete.set()
                        else:
                            self.stopped.append(text)
                elif text.startswith("Mission complete"):
                    self.complete.set()


def _engage(conn: Any, system_id: int) -> None:
    """MAV_CMD_MISSION_START to the companion, again while it answers TEMPORARILY_REJECTED (it has not yet heard
    the shore or a fresh position), bounded."""
    from gcs.commands import CommandSender, CommandTimeouts
    from gcs.errors import CommandDenied

    sender = CommandSender(conn, system_id, COMPANION_COMPONENT, timeouts=CommandTimeouts(attempts=8))
    deadline = time.monotonic() + _ENGAGE_TIMEOUT_S
    while True:  # bounded by the deadline
        try:
            sender.send(mavlink.MAV_CMD_MISSION_START, 0, 0)
            return
        except CommandDenied as exc:
            if "TEMPORARILY_REJECTED" not in str(exc) or time.monotonic() > deadline:
                raise
            time.sleep(0.3)


def run_sitl(run: RunSpec) -> dict[str, Any]:
    """Fly the run on ``python -m sim`` (AUTO, or the companion process for an MPC controller); the metric columns
    (``experiments.campaign.metrics``)."""
    from gcs.connection import Connection
    from gcs.vehicle import Vehicle
    from sim.process import free_udp_port, start_sim

    kind = CONTROLLERS[run.controller]
    if not kind.sitl:
        raise ValueError(f"controller {run.controller!r} {check_fidelity(run.controller, 'sitl')}")
    config = sim_config(run)
    path = mission_path(run)
    waypoints = np.array([(w.north_m, w.east_m) for w in path.waypoints])
    limit_s = max_duration_s(run, path, config.vessel.cruise_speed_m_s)
    shore_port, companion_port = free_udp_port(), free_udp_port()
    links = [f"udpin:127.0.0.1:{shore_port}"]
    if kind.companion is not None:
        links.append(f"udpin:127.0.0.1:{companion_port}")
    rec = _Recorder()
    with contextlib.ExitStack() as stack:
        companion = None
        if kind.companion is not None:  # started first: the boat drifts with the current from the simulator's start
            from autopilot.companion.process import start_companion

            model = controller_model(run, config)
            log_dir = stack.enter_context(tempfile.TemporaryDirectory(prefix="campaign-companion-"))
            overrides = [*kind.companion, f"steering.K_1_s={model.K!r}", f"steering.T_s={model.T!r}",
                         f'sensors="{config.sensors.preset}"']
            companion = stack.enter_context(start_companion(f"udpout:127.0.0.1:{companion_port}", backend="steering",
                                                            log_dir=log_dir, overrides=overrides))  # fmt: skip
        sim = stack.enter_context(start_sim(links, speedup=run.sitl_speedup, seed=run.seed, home=run.mission.home,
                                            extra_args=sim_arguments(run),
                                            ready_timeout_s=_READY_TIMEOUT_S))  # fmt: skip
        conn = stack.enter_context(Connection(f"udpout:127.0.0.1:{shore_port}"))
        boat = Vehicle.wait(conn, timeout_s=10.0)
        conn.subscribe(rec.on_message, ("LOCAL_POSITION_NED", "SERVO_OUTPUT_RAW", "STATUSTEXT"))
        interval_us = 1e6 / SAMPLE_HZ
        for msg_id in (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW):
            boat.commands.sender.send(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)
        boat.missions.upload(list(run.mission.items))
        boat.set_mode("AUTO" if companion is None else "MANUAL")
        boat.arm()
        if companion is not None:
            _engage(conn, boat.system_id)
        with rec.lock:  # scored from here: the controller steers from now on
            start_s = rec.positions[-1][0] if rec.positions else 0.0
        deadline = time.monotonic() + limit_s / run.sitl_speedup + _WALL_MARGIN_S
        while time.monotonic() < deadline:  # bounded: wall time for the simulated limit, plus a margin
            if rec.complete.wait(0.05):
                break
            with rec.lock:
                if rec.positions and rec.positions[-1][0] - start_s >= limit_s:
                    break
                if rec.stopped:
                    raise RuntimeError(f"the companion stopped steering: {rec.stopped[0]}")
            if sim.poll() is not None:
                raise RuntimeError(f"the simulator stopped (exit {sim.poll()}): {sim.stderr.strip()[-500:]}")
            if companion is not None and companion.process.poll() is not None:
                raise RuntimeError(f"the companion exited ({companion.process.poll()}): {companion.output[-500:]}")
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
