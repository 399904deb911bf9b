"""The companion autopilot against the simulator (real processes on 127.0.0.1): telemetry -> command latency, CPU
share at the paper's 12.5 Hz, and the cross-track table of the ratio test per controller and back-end.

1. Both back-ends' models are identified on the simulated 3-DOF boat (``identify-vehicle``, calm water).
2. Cross-track: the lawnmower of ``benchmarks.companion_flights`` (150 m legs across a 0.2 m/s current, 0.3 m
   waves, seed 11, 20x) flown by the simulator's AUTO follower and by the companion per back-end, with the MPC +
   observer (recommended configuration, identified model) and without the observer (no disturbance or drift
   estimate). RMS / max |cross-track error| on straight legs (30 m after a waypoint to 10 m before the next) and
   within 10 m of a corner, from the shore's 10 Hz GLOBAL_POSITION_INT.
3. Latency and CPU: the same mission at real time (speed-up 1), the companion engaged for ``REAL_TIME_S`` wall
   seconds at 12.5 Hz; latency is what the companion logs per step (the receive thread's arrival time of the
   sample's last message -> the command written to the socket); CPU is the companion process's user + system time
   over the window (/proc), as a share of one core.
"""

from __future__ import annotations

import contextlib
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from autopilot.companion.log import read_log
from autopilot.companion.process import start_companion
from benchmarks.companion_flights import (
    HOME,
    RATIO_SEA,
    engage,
    fly_auto,
    fly_companion,
    identify_vehicle,
    lawnmower,
)  # fmt: skip
from gcs import Connection, Vehicle
from sim.process import free_udp_port, start_sim

REAL_TIME_S = 30.0
NO_OBSERVER = ("controller.use_observer=false", "controller.use_drift=false")


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def pin(pid: int, cores: set[int]) -> None:
    """Every thread of process ``pid`` on ``cores`` (a process's affinity is per thread: the ones it starts later
    inherit their starter's)."""
    for task in Path(f"/proc/{pid}/task").iterdir():
        with contextlib.suppress(ProcessLookupError):  # a thread that ended meanwhile
            os.sched_setaffinity(int(task.name), cores)


@contextlib.contextmanager
def busy_loop(core: int) -> Iterator[None]:
    """A CPU-bound process pinned to ``core`` until the block ends."""
    job = subprocess.Popen([sys.executable, "-c", "while True: pass"], stdin=subprocess.DEVNULL)
    try:
        pin(job.pid, {core})
        yield
    finally:
        job.kill()
        job.wait(10)


def real_time(backend: str, config: Path, log_dir: Path, *, pinned: bool = False) -> tuple[list[float], float, int]:
    """Latencies (ms), CPU share of one core and steps over ``REAL_TIME_S`` of engaged flight at speed-up 1.

    ``pinned``: the companion on one core (this machine's last) with a CPU-bound process on the same core, the
    simulator (the flight controller, another computer on a boat) on the others."""
    shore, companion_port = free_udp_port(), free_udp_port()
    extra = [a for item in RATIO_SEA for a in ("--set", item)]
    cores = sorted(os.sched_getaffinity(0))
    core, others = cores[-1], set(cores[:-1] or cores)
    with start_sim([f"udpin:127.0.0.1:{shore}", f"udpin:127.0.0.1:{companion_port}"], speedup=1.0, home=HOME,
                   extra_args=extra) as sim, Connection(f"udpout:127.0.0.1:{shore}") as conn, \
            start_companion(f"udpout:127.0.0.1:{companion_port}", backend=backend, log_dir=log_dir,
                            config=config, realtime=True) as companion, \
            busy_loop(core) if pinned else contextlib.nullcontext():  # fmt: skip
        if pinned:
            pin(companion.pid, {core})
            pin(sim.pid, others)
        vehicle = Vehicle.wait(conn, timeout_s=20)
        vehicle.missions.upload(lawnmower())
        vehicle.set_mode("MANUAL" if backend == "steering" else "GUIDED")
        vehicle.arm()
        engage(conn)
        time.sleep(2.0)  # past the first steps (estimator start)
        cpu0, wall0 = _cpu_s(companion.pid), time.monotonic()
        time.sleep(REAL_TIME_S)
        cpu1, wall1 = _cpu_s(companion.pid), time.monotonic()
        vehicle.close()
    (log,) = log_dir.glob("engagement-*.csv")
    columns, _ = read_log(log)
    latencies = [float(v) for v in columns["latency_ms"]]
    return latencies, (cpu1 - cpu0) / (wall1 - wall0), len(latencies)


def identified_configs(root: Path) -> dict[str, Path]:
    """Each back-end's config, its model identified on the simulated 3-DOF boat (``identify-vehicle``)."""
    configs = {}
    for backend in ("steering", "yaw-rate"):
        out = root / f"{backend}.toml"
        code, output = identify_vehicle(out, backend=backend, vessel_model="3dof")
        if code != 0:
            raise SystemExit(f"identify-vehicle {backend} failed:\n{output}")
        configs[backend] = out
        print(next(line for line in output.splitlines() if "identified" in line))
    return configs


def latency_table(root: Path, configs: dict[str, Path], *, pinned: bool) -> None:
    print("| back-end | steps | latency median (ms) | latency p99 (ms) | CPU, share of one core at 12.5 Hz |")
    print("| --- | --- | --- | --- | --- |")
    for backend in ("steering", "yaw-rate"):
        log_dir = root / f"real-time-{backend}{'-pinned' if pinned else ''}"
        latencies, cpu, steps = real_time(backend, configs[backend], log_dir, pinned=pinned)
        print(f"| {backend} | {steps} | {statistics.median(latencies):.2f} | {_percentile(latencies, 0.99):.2f} | "
              f"{100 * cpu:.1f} % |", flush=True)  # fmt: skip


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="bench-companion-") as tmp:
        root = Path(tmp)
        configs = identified_configs(root)
        print()
        print("| controller | back-end | straight RMS (m) | straight max (m) | corner RMS (m) | corner max (m) |")
        print("| --- | --- | --- | --- | --- | --- |")
        rows = [("AUTO (simulator's L1 + rate loop)", "-", fly_auto())]
        for backend in ("steering", "yaw-rate"):
            rows.append(("MPC + observer (recommended)", backend, fly_companion("mpc", backend, configs[backend])))
            rows.append(("MPC, no observer", backend,
                         fly_companion("bare", backend, configs[backend], NO_OBSERVER)))  # fmt: skip
        for name, backend, flight in rows:
            e = flight.errors
            print(f"| {name} | {backend} | {e.straight_rms_m:.3f} | {e.straight_max_m:.3f} | {e.corner_rms_m:.3f} | "
                  f"{e.corner_max_m:.3f} |")  # fmt: skip
        print()
        latency_table(root, configs, pinned=False)


if __name__ == "__main__":
    main()
