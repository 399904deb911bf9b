"""The companion's system-test rig: the simulator and the companion as real processes on 127.0.0.1, a shore
connection (the gcs library, as the shore app uses it), and optionally a recording proxy on the companion's link.

::

    shore (this test, gcs) ──udp──► sim shore link        sim companion link ◄──udp── [RecordingProxy] ◄── companion
"""

from __future__ import annotations

import bisect
import contextlib
import math
import re
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

from pymavlink.dialects.v20 import ardupilotmega as M

from autopilot.companion.mission_plan import plan_mission
from autopilot.companion.process import CompanionProcess, start_companion
from benchmarks.companion_flights import identify_vehicle as _identify_vehicle
from gcs import Connection, Vehicle, load_mission
from gcs.commands import CommandResult, CommandSender, CommandTimeouts
from gcs.connection import text_field
from gcs.errors import CommandDenied
from gcs.statustext import StatusTextJoiner
from sim.process import SimProcess, free_udp_port, start_sim, wait_until
from tests.harness import REPO_ROOT, ahead_of_the_other_tests
from tests.lossy_proxy import LossyProxy
from usvcore.segment import segment_errors

MISSIONS = REPO_ROOT / "tests" / "fixtures" / "missions"
MISSION_FILES = sorted(p.name for p in MISSIONS.iterdir() if p.suffix in (".plan", ".waypoints", ".txt"))
#: the sea of the "must hold" tests: a steady 0.2 m/s cross current and waves, on the 3-DOF boat
SEA = ("environment.current_speed_m_s=0.2", "environment.wave_height_m=0.3", "vessel.model=\"3dof\"")
COMPANION = M.MAV_COMP_ID_ONBOARD_COMPUTER
_T = TypeVar("_T")


@dataclass
class Recorded:
    """One MAVLink message seen by the proxy: wall time, direction ('up': companion -> flight controller)."""

    at_s: float
    direction: str
    msg: M.MAVLink_message


class RecordingProxy(LossyProxy):
    """A lossless ``LossyProxy`` that decodes and keeps every message passing, both ways, and can inject datagrams
    towards the companion as if the flight controller had sent them."""

    def __init__(self, listen_port: int, forward_port: int, lifetime_s: float = 600.0) -> None:
        super().__init__(listen_port, forward_port, lifetime_s=lifetime_s)
        self.records: list[Recorded] = []
        self._parsers = {"up": M.MAVLink(None), "down": M.MAVLink(None)}
        for parser in self._parsers.values():
            parser.robust_parsing = True
        self._record_lock = threading.Lock()

    def _pass(self, data, out, to, stats) -> None:  # noqa: ANN001 - LossyProxy's signature
        direction = "up" if stats is self.stats.to_forward else "down"
        now = time.monotonic()
        try:
            messages = self._parsers[direction].parse_buffer(data) or []
        except M.MAVError:
            messages = []
        with self._record_lock:
            self.records.extend(Recorded(now, direction, m) for m in messages if m.get_type() != "BAD_DATA")
        super()._pass(data, out, to, stats)

    def inject_down(self, data: bytes) -> None:
        """Send raw bytes to the companion from the proxy's side (as the flight controller's link would)."""
        if self._peer_a is not None:
            self._sendto(self._listen, self._peer_a, data)

    def sent(self, types: Sequence[str], since_s: float = 0.0) -> list[Recorded]:
        with self._record_lock:
            return [r for r in self.records if r.direction == "up" and r.at_s >= since_s
                    and r.msg.get_type() in types]  # fmt: skip


#: a true position this far from the nearest leg is not following it (the approach, a recovery)
OFF_THE_LEG_M = 10.0


@dataclass(frozen=True)
class BandSample:
    """The companion's cross-track estimate and its 1-sigma against the truth at one of its values' times."""

    time_s: float  # the flight controller's (the values' time_boot_ms)
    true_m: float  # the true cross-track error, the companion's sign (+ = left)
    estimate_m: float  # xte_m
    sd_m: float  # xte_sd_m

    @property
    def sigmas(self) -> float:
        """How many of its standard deviations the estimate is from the truth."""
        return abs(self.estimate_m - self.true_m) / self.sd_m if self.sd_m > 0.0 else math.inf


class CrossTrackBand:
    """The simulator's true position (its truth stream, ``--truth-hz``: SIM_N, SIM_E from home) and the companion's
    ``xte_m`` / ``xte_sd_m`` as the shore hears them, matched by the flight controller's time_boot_ms."""

    def __init__(self, conn: Connection) -> None:
        self._truth: dict[int, dict[str, float]] = {}
        self._values: dict[int, dict[str, float]] = {}
        self._lock = threading.Lock()
        conn.subscribe(self._on_value, {"NAMED_VALUE_FLOAT"})

    def _on_value(self, msg: M.MAVLink_message) -> None:
        name = text_field(msg.name)
        into = self._truth if name in ("SIM_N", "SIM_E") else self._values if (
            name in ("xte_m", "xte_sd_m") and msg.get_srcComponent() == COMPANION) else None  # fmt: skip
        if into is not None:
            with self._lock:
                into.setdefault(int(msg.time_boot_ms), {})[name] = float(msg.value)

    def straight_leg_samples(self, mission: str, *, settle_m: float = 25.0, before_end_m: float = 30.0) -> \
            list[BandSample]:  # fmt: skip
        """The companion's values with an estimate (xte_sd_m >= 0) at times the true position was on a leg of
        ``mission`` (more than ``settle_m`` past its start, ``before_end_m`` before its end: the companion's reference
        is that leg, not a turn's arc), the truth interpolated to the value's time."""
        with self._lock:
            truth = sorted((t, v["SIM_N"], v["SIM_E"]) for t, v in self._truth.items() if len(v) == 2)
            values = sorted((t, v["xte_m"], v["xte_sd_m"]) for t, v in self._values.items() if len(v) == 2)
        legs = [s for s in plan_mission(load_mission(MISSIONS / mission).items, 1).path.segments if not s.is_degenerate]
        times = [t for t, _n, _e in truth]
        out = []
        for t, estimate, sd in values:
            k = bisect.bisect_left(times, t)
            if sd < 0.0 or k == 0 or k == len(times):
                continue
            (t0, n0, e0), (t1, n1, e1) = truth[k - 1], truth[k]
            f = (t - t0) / (t1 - t0) if t1 > t0 else 0.0
            north, east = n0 + f * (n1 - n0), e0 + f * (e1 - e0)
            errors = [(leg, segment_errors(leg, north, east, 0.0)) for leg in legs]
            on = [err for leg, err in errors if settle_m <= err.along_track_m <= leg.length_m - before_end_m]
            nearest = min(on, key=lambda err: abs(err.cross_track_m), default=None)
            if nearest is not None and abs(nearest.cross_track_m) < OFF_THE_LEG_M:
                out.append(BandSample(t / 1000.0, -nearest.cross_track_m, estimate, sd))
        return out


def engage(conn: Connection, system_id: int = 1, timeout_s: float = 30.0) -> CommandResult:
    """MAV_CMD_MISSION_START to the companion, retried while it answers TEMPORARILY_REJECTED (it has not yet
    heard the shore or a fresh position)."""
    sender = CommandSender(conn, system_id, COMPANION, timeouts=CommandTimeouts(attempts=8))
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return sender.send(M.MAV_CMD_MISSION_START, 0, 0)
        except CommandDenied as exc:
            if "TEMPORARILY_REJECTED" not in str(exc) or time.monotonic() > deadline:
                raise
            time.sleep(0.3)


@dataclass
class Rig:
    sim: SimProcess
    companion: CompanionProcess
    conn: Connection
    vehicle: Vehicle
    log_dir: Path
    companion_port: int
    proxy: RecordingProxy | None
    texts: list[tuple[float, int, str]] = field(default_factory=list)
    positions: list[tuple[int, float, float]] = field(default_factory=list)  # (time_boot_ms, lat, lon)

    def companion_texts(self) -> list[str]:
        return [t for _, c, t in list(self.texts) if c == COMPANION]

    def wait_text(self, fragment: str, timeout_s: float, *, after: int = 0) -> bool:
        return wait_until(lambda: any(fragment in t for t in self.companion_texts()[after:]), timeout_s)

    def companion_heartbeat(self, timeout_s: float = 5.0) -> M.MAVLink_message | None:
        return self.conn.wait_for(lambda m: m.get_srcComponent() == COMPANION, timeout_s, {"HEARTBEAT"})

    def engage(self, timeout_s: float = 30.0) -> CommandResult:
        return engage(self.conn, self.vehicle.system_id, timeout_s)

    def command(self, command: int, *params: float) -> CommandResult:
        return CommandSender(self.conn, self.vehicle.system_id, COMPANION).send(command, *params)

    def fly_to_end(self, timeout_s: float) -> None:
        """Wait for the companion's "mission complete" and the flight controller in HOLD."""
        done = wait_until(lambda: any("disengaged: mission complete" in t for t in self.companion_texts()), timeout_s,
                          interval_s=0.2)  # fmt: skip
        assert done, f"mission not complete in {timeout_s} s; companion said {self.companion_texts()[-8:]}\n" \
                     f"{self.companion.output[-3000:]}"  # fmt: skip
        assert wait_until(lambda: self.vehicle.state.mode == "HOLD", 10.0), f"mode {self.vehicle.state.mode}"


def identify_vehicle(out: Path, *, backend: str, vessel_model: str, speedup: float = 5.0,
                     extra_sim: Sequence[str] = ()) -> tuple[int, str]:  # fmt: skip
    """``benchmarks.companion_flights.identify_vehicle`` ahead of the other tests where allowed: its zigzags are
    flown in real time (at a speed-up), and the fit is only as good as the loop's timing (T came out 10 % long beside
    three busy workers)."""
    with ahead_of_the_other_tests():
        return _identify_vehicle(out, backend=backend, vessel_model=vessel_model, speedup=speedup,
                                 extra_sim=extra_sim)  # fmt: skip


def mission_home(name: str) -> tuple[float, float]:
    items = load_mission(MISSIONS / name).items
    return items[0].x, items[0].y


def start_side_by_side(sim: contextlib.AbstractContextManager[SimProcess], sim_stack: contextlib.ExitStack,
                       companion: contextlib.AbstractContextManager[CompanionProcess],
                       companion_stack: contextlib.ExitStack) -> \
        tuple[SimProcess, CompanionProcess]:  # fmt: skip
    """Start the simulator and the companion at once (each takes seconds to import and get ready; a companion up
    before its flight controller waits for it, as on a boat whose computers boot together), each from a thread of its
    own, at the test's own priority. Each is left on its stack once started; an error is raised after both are
    done."""

    def enter(cm: contextlib.AbstractContextManager[_T]) -> _T:
        return cm.__enter__()

    with ThreadPoolExecutor(2) as pool:
        started_sim, started_companion = pool.submit(enter, sim), pool.submit(enter, companion)
    if started_sim.exception() is None:
        sim_stack.push(sim.__exit__)
    if started_companion.exception() is None:
        companion_stack.push(companion.__exit__)
    return started_sim.result(), started_companion.result()  # raises the first one's error


@contextlib.contextmanager
def rig(tmp_path: Path, *, mission: str | None, backend: str, speedup: float = 20.0, sea: Sequence[str] = SEA,
        sim_args: Sequence[str] = (), overrides: Sequence[str] = (), config: Path | None = None, proxy: bool = False,
        arm: bool = True, seed: int = 3, home: tuple[float, float] | None = None) -> Iterator[Rig]:  # fmt: skip
    """Simulator + companion + shore; uploads ``mission``, sets the back-end's mode and arms (unless ``arm`` is
    False), and waits until the shore hears the companion."""
    shore_port, sim_companion_port = free_udp_port(), free_udp_port()
    if home is None:
        home = mission_home(mission) if mission else (45.7745, 126.678)
    extra = [arg for item in sea for arg in ("--set", item)] + list(sim_args)
    log_dir = tmp_path / "logs"
    with contextlib.ExitStack() as stack:
        # one after the other, the flight controller first: started side by side, the sensor-noise flight failed in
        # two fresh-clone runs of four (one on four workers), where it had passed in every run before
        with ahead_of_the_other_tests():  # the two real-time loops (they keep the priority they start with)
            sim = stack.enter_context(start_sim([f"udpin:127.0.0.1:{shore_port}",
                                                 f"udpin:127.0.0.1:{sim_companion_port}"],
                                                speedup=speedup, seed=seed, home=home, extra_args=extra))  # fmt: skip
        recorder: RecordingProxy | None = None
        companion_port = sim_companion_port
        if proxy:
            companion_port = free_udp_port()
            recorder = RecordingProxy(companion_port, sim_companion_port)
            stack.enter_context(recorder)
        conn = stack.enter_context(Connection(f"udpout:127.0.0.1:{shore_port}"))
        vehicle = Vehicle.wait(conn, timeout_s=20)
        stack.callback(vehicle.close)
        with ahead_of_the_other_tests():
            companion = stack.enter_context(start_companion(
                f"udpout:127.0.0.1:{companion_port}", backend=backend, log_dir=log_dir, config=config,
                overrides=overrides,
            ))  # fmt: skip
        r = Rig(sim, companion, conn, vehicle, log_dir, companion_port, recorder)
        joiner = StatusTextJoiner()

        def on_text(msg: M.MAVLink_message) -> None:
            line = joiner.feed(msg)
            if line is not None:
                r.texts.append((time.monotonic(), msg.get_srcComponent(), line))

        def on_position(msg: M.MAVLink_message) -> None:
            if msg.get_srcComponent() == M.MAV_COMP_ID_AUTOPILOT1:
                r.positions.append((msg.time_boot_ms, msg.lat / 1e7, msg.lon / 1e7))

        conn.subscribe(on_text, {"STATUSTEXT"})
        conn.subscribe(on_position, {"GLOBAL_POSITION_INT"})
        if mission is not None:
            vehicle.missions.upload(load_mission(MISSIONS / mission).items)
        if arm:
            vehicle.set_mode("MANUAL" if backend == "steering" else "GUIDED")
            vehicle.arm()
        assert r.companion_heartbeat(20.0) is not None, f"no companion HEARTBEAT\n{companion.output}"
        # the ready line says the scheduling the control loop got (real-time where allowed: usvcore.priority)
        ready = next(line for line in companion.output.splitlines() if "ready:" in line)
        assert re.search(r", (SCHED_RR \d+|nice -?\d+)$", ready), ready
        yield r

