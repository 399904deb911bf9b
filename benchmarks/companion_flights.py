"""Flights for the companion's ratio test (tests/companion/test_ratio.py) and its benchmark (bench_companion): the
same mission, seed and sea flown by the simulator's own AUTO follower, by the companion's MPC + observer, and by the
MPC without the observer, each a real simulator (and companion) process on 127.0.0.1.

The mission is a lawnmower of 150 m legs across a steady 0.2 m/s current (the current flows east, the long legs run
north and south), with waves; cross-track errors come from the flight controller's GLOBAL_POSITION_INT as the shore
receives it, measured the same way for every controller (``autopilot.companion.metrics``) on the simulator's true
position (its truth stream), not on the noisy one the controllers see.
"""

from __future__ import annotations

import math
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as M

from autopilot.companion.log import read_log
from autopilot.companion.metrics import TrackErrors, track_errors
from autopilot.companion.mission_plan import plan_mission
from autopilot.companion.process import start_companion
from gcs import Connection, Vehicle
from gcs.commands import CommandSender
from gcs.errors import CommandDenied
from gcs.statustext import StatusTextJoiner
from sim.config import CALM_SEA
from sim.process import free_udp_port, start_sim, wait_until
from usvcore.geo import LocalFrame
from usvcore.mission import MissionItem

HOME = (45.7745, 126.678)
#: east current (to 90 deg) across the north-south legs, waves from the north, the simulator's default wind and
#: gusts, and the white part of the ordinary-GNSS sensor preset (0.3 m position, 0.05 m/s velocity, 1 deg heading,
#: 0.3 deg/s gyro). The preset's slow position wander (0.8 m over a minute) is left out here: it is a bias no
#: controller can see, and both would follow it (with it, the figures are in the issue's closing note)
RATIO_SEA = ("environment.current_speed_m_s=0.2", "environment.current_to_deg=90.0", "environment.wave_height_m=0.3",
             'vessel.model="3dof"', 'sensors.preset="ideal"', "sensors.gps_noise_m=0.3",
             "sensors.gps_speed_noise_m_s=0.05", "sensors.heading_noise_deg=1.0",
             "sensors.yaw_rate_noise_deg_s=0.3")  # fmt: skip
#: calm water (sim.config.CALM_SEA) and ideal sensors for identification runs: with the default GNSS-grade sensors
#: the zigzag fit's T comes out about a third long (see the issue's closing note)
CALM = (*(f"environment.{key}={value}" for key, value in CALM_SEA.items()), 'sensors.preset="ideal"')
#: the simulator's true position (SIM_N, SIM_E), what the errors are measured on (simulated Hz; capped by the wall rate)
TRUTH_HZ = 5.0
LEGS_NE = ((0.0, 0.0), (150.0, 0.0), (150.0, 30.0), (0.0, 30.0), (0.0, 60.0), (150.0, 60.0))
SPEEDUP = 20.0
SEED = 11


def lawnmower() -> list[MissionItem]:
    frame = LocalFrame(*HOME)
    items = [MissionItem(0, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, x=HOME[0], y=HOME[1])]
    for seq, (north, east) in enumerate(LEGS_NE[1:], start=1):
        lat, lon = frame.to_wgs84(north, east)
        items.append(MissionItem(seq, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, x=lat, y=lon))
    return items


#: a companion whose command leaves this long after its telemetry, in simulated time, flew on a starved machine
#: (half the 0.08 s control step): its errors measure the machine, not the controller
STARVED_DELAY_S = 0.04


@dataclass(frozen=True)
class Flight:
    name: str
    errors: TrackErrors
    wall_s: float
    #: the companion's telemetry -> command delay, 95th percentile, in simulated seconds (0 for AUTO: in the FC)
    delay_p95_sim_s: float = 0.0
    #: the true positions (north, east from home) the errors come from, to measure them again another way
    track: tuple[tuple[float, float], ...] = ()

    @property
    def starved(self) -> bool:
        return self.delay_p95_sim_s > STARVED_DELAY_S


def command_delay_p95_sim_s(log_dir: Path) -> float:
    """The 95th percentile of the engagement log's step latency (wall ms) in simulated seconds: times the rate at
    which the flight controller's clock ran against the wall during the engagement."""
    log = sorted(log_dir.glob("engagement-*.csv"))[-1]  # the newest: this flight's
    columns, _meta = read_log(log)
    wall = [float(v) for v in columns["wall_time_s"]]
    fc = [float(v) for v in columns["fc_time_s"]]
    latencies = sorted(float(v) for v in columns["latency_ms"])
    if len(latencies) < 2 or wall[-1] <= wall[0]:
        return math.inf
    rate = (fc[-1] - fc[0]) / (wall[-1] - wall[0])
    return latencies[int(0.95 * (len(latencies) - 1))] / 1000.0 * rate


class TruePositions:
    """Collects the simulator's truth stream (SIM_N, SIM_E: North-East metres from home) from a connection."""

    def __init__(self, conn: Connection) -> None:
        self.points: list[tuple[float, float]] = []
        self._north: float | None = None
        conn.subscribe(self._on_value, {"NAMED_VALUE_FLOAT"})

    def _on_value(self, msg: M.MAVLink_message) -> None:
        name = msg.name if isinstance(msg.name, str) else msg.name.decode(errors="replace")
        name = name.split("\x00", 1)[0]
        if name == "SIM_N":
            self._north = float(msg.value)
        elif name == "SIM_E" and self._north is not None:
            self.points.append((self._north, float(msg.value)))
            self._north = None


def errors_of(ne: Sequence[tuple[float, float]], settle_m: float = 30.0) -> TrackErrors:
    """Errors on the mission's legs (waypoint 1 on; the approach from wherever the boat drifted to before it was
    started is not part of the mission), straight legs from ``settle_m`` after each waypoint. ``ne``: true positions
    from home (the mission's frame is home's)."""
    plan = plan_mission(lawnmower(), 1)
    first = plan.path.waypoints[0]
    reached = next((k for k, (n, e) in enumerate(ne) if math.hypot(n - first.north_m, e - first.east_m) < 15.0), None)
    assert reached is not None, "the boat never reached the mission's first waypoint"
    return track_errors(plan.path, ne[reached:], settle_m=settle_m, corner_m=10.0)


def fly_auto(speedup: float = SPEEDUP, seed: int = SEED, sea: Sequence[str] = RATIO_SEA) -> Flight:
    """The simulator's own L1 follower (AUTO) on the mission; ``sea``: the simulator's ``--set`` items."""
    shore, other = free_udp_port(), free_udp_port()
    extra = [a for item in sea for a in ("--set", item)] + ["--truth-hz", str(TRUTH_HZ)]
    with start_sim([f"udpin:127.0.0.1:{shore}", f"udpin:127.0.0.1:{other}"], speedup=speedup, seed=seed, home=HOME,
                   extra_args=extra) as _sim, Connection(f"udpout:127.0.0.1:{shore}") as conn:  # fmt: skip
        vehicle = Vehicle.wait(conn, timeout_s=20)
        truth = TruePositions(conn)
        vehicle.missions.upload(lawnmower())
        vehicle.set_mode("AUTO")
        start = time.monotonic()
        vehicle.arm()
        last = len(LEGS_NE) - 1
        done = wait_until(lambda: vehicle.state.mission_seq == last and (vehicle.state.wp_dist_m or 99) < 3.0, 400.0,
                          interval_s=0.2)  # fmt: skip
        wall = time.monotonic() - start
        vehicle.close()
    assert done, "AUTO did not finish the mission"
    return Flight("AUTO (simulator's L1)", errors_of(truth.points), wall, track=tuple(truth.points))


def engage(conn: Connection, timeout_s: float = 30.0) -> None:
    """MISSION_START to the companion (component 191), retried while it answers TEMPORARILY_REJECTED."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            CommandSender(conn, 1, M.MAV_COMP_ID_ONBOARD_COMPUTER).send(M.MAV_CMD_MISSION_START, 0, 0)
            return
        except CommandDenied as exc:
            if "TEMPORARILY_REJECTED" not in str(exc) or time.monotonic() > deadline:
                raise
            time.sleep(0.3)


def fly_companion(name: str, backend: str, config: Path | None, overrides: Sequence[str] = (),
                  speedup: float = SPEEDUP, seed: int = SEED, log_dir: Path | None = None,
                  sea: Sequence[str] = RATIO_SEA) -> Flight:  # fmt: skip
    """The companion engaged on the mission (the vehicle armed in the back-end's mode); errors from the shore's
    positions. ``log_dir`` keeps the engagement's CSV; ``sea``: the simulator's ``--set`` items."""
    shore, companion_port = free_udp_port(), free_udp_port()
    extra = [a for item in sea for a in ("--set", item)] + ["--truth-hz", str(TRUTH_HZ)]
    texts: list[str] = []
    joiner = StatusTextJoiner()

    def on_text(msg: M.MAVLink_message) -> None:
        line = joiner.feed(msg)
        if line is not None and msg.get_srcComponent() == M.MAV_COMP_ID_ONBOARD_COMPUTER:
            texts.append(line)

    with tempfile.TemporaryDirectory(prefix="usv-flight-") as tmp, \
            start_sim([f"udpin:127.0.0.1:{shore}", f"udpin:127.0.0.1:{companion_port}"], speedup=speedup, seed=seed,
                      home=HOME, extra_args=extra) as _sim, \
            Connection(f"udpout:127.0.0.1:{shore}") as conn, \
            start_companion(f"udpout:127.0.0.1:{companion_port}", backend=backend, log_dir=log_dir or Path(tmp),
                            config=config, overrides=overrides) as _companion:  # fmt: skip
        vehicle = Vehicle.wait(conn, timeout_s=20)
        truth = TruePositions(conn)
        conn.subscribe(on_text, {"STATUSTEXT"})
        vehicle.missions.upload(lawnmower())
        vehicle.set_mode("MANUAL" if backend == "steering" else "GUIDED")
        vehicle.arm()
        start = time.monotonic()
        engage(conn)
        done = wait_until(lambda: any("disengaged" in t for t in texts), 400.0, interval_s=0.2)
        wall = time.monotonic() - start
        vehicle.close()
        assert done and any("mission complete" in t for t in texts), f"{name}: the companion said {texts}"
        delay = command_delay_p95_sim_s(log_dir or Path(tmp))
    return Flight(name, errors_of(truth.points), wall, delay, tuple(truth.points))


def fly_fed(fly: Callable[[float], Flight], speedups: Sequence[float] = (SPEEDUP, SPEEDUP / 4)) -> Flight:
    """``fly(speedup)`` at the first speed-up whose flight was not starved (``Flight.starved``): a loaded machine
    flies again slower, so the errors measure the controller. The last flight is returned whatever it was."""
    for speedup in speedups:
        flight = fly(speedup)
        if not flight.starved:
            return flight
    return flight


def identify_vehicle(out: Path, *, backend: str, vessel_model: str, speedup: float = 5.0,
                     extra_sim: Sequence[str] = ()) -> tuple[int, str]:  # fmt: skip
    """Run ``python -m autopilot identify-vehicle`` on a fresh simulator (calm water, ideal sensors: ``CALM``), the
    vehicle armed and in the back-end's mode by the "operator" (a shore
    connection); returns its exit code and output."""
    shore_port, companion_port = free_udp_port(), free_udp_port()
    sim_args = [a for item in (f'vessel.model="{vessel_model}"', *CALM) for a in ("--set", item)] + list(extra_sim)
    with start_sim([f"udpin:127.0.0.1:{shore_port}", f"udpin:127.0.0.1:{companion_port}"], speedup=speedup,
                   extra_args=sim_args) as _sim, Connection(f"udpout:127.0.0.1:{shore_port}") as conn:  # fmt: skip
        vehicle = Vehicle.wait(conn, timeout_s=20)
        vehicle.set_mode("MANUAL" if backend == "steering" else "GUIDED")
        vehicle.arm()
        done = subprocess.run(
            [sys.executable, "-m", "autopilot", "identify-vehicle", "--fc", f"udpout:127.0.0.1:{companion_port}",
             "--backend", backend, "--out", str(out), "--log-dir", str(out.parent / "identify-logs")],
            capture_output=True, text=True, timeout=400,
        )  # fmt: skip
        vehicle.close()
    return done.returncode, done.stdout + done.stderr
