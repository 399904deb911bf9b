"""Simulated seconds per wall second for the simulator's physics alone (``sim.world.World.step``).

For each plant model (Nomoto, 3-DOF), in calm water and in a rough sea (current, gusty wind, wave drift, sensor
noise), the boat is driven through a slow rudder sweep at cruise throttle for 600 simulated seconds, at the default
physics step (RK4 at 0.05 s; tests/sim/test_world.py shows it within 2 cm of a 0.002 s reference) and at 0.02 and
0.01 s, sub-stepped inside ``World.step`` called at 10 Hz, and ``measure()`` is called at 10 Hz. No MAVLink, no
navigator. Best of three runs on this machine, as simulated seconds per wall-clock second and per CPU second of
this process (the machine is shared: the load average is printed, and the CPU column is what one free core would
give). The MAVLink simulator steps the world at its 50 Hz control period, i.e. one 0.02 s physics step per call.
"""

from __future__ import annotations

import math
import os
import time

from sim.config import SimConfig, with_overrides
from sim.navigator import Navigator
from sim.vessel import ActuatorCommand
from sim.world import World
from usvcore.mission import MissionItem

SIM_SECONDS = 600.0
CALL_DT_S = 0.1
ROUGH = {"current_speed_m_s": 0.3, "wind_speed_m_s": 6.0, "gust_std_m_s": 1.5, "wave_height_m": 0.3}
NOISY = {"gps_noise_m": 1.0, "heading_noise_deg": 1.0, "yaw_rate_noise_deg_s": 0.5}


def speed(model: str, rough: bool, physics_dt_s: float = SimConfig().physics_dt_s) -> tuple[float, float]:
    """Simulated seconds per wall-clock second and per CPU second (best of three each)."""
    cfg = with_overrides(
        SimConfig(), vessel={"model": model}, environment=ROUGH if rough else {}, sensors=NOISY if rough else {},
        physics_dt_s=physics_dt_s,
    )  # fmt: skip
    best_wall = best_cpu = math.inf
    for _ in range(3):
        world = World(cfg)
        steps = int(SIM_SECONDS / CALL_DT_S)
        t0, c0 = time.perf_counter(), time.process_time()
        for k in range(steps):
            world.step(ActuatorCommand(rudder_rad=0.3 * math.sin(0.01 * k), throttle=0.6), CALL_DT_S)
            world.measure()
        best_wall = min(best_wall, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return SIM_SECONDS / best_wall, SIM_SECONDS / max(best_cpu, 1e-9)


def navigator_us() -> float:
    """Mean microseconds per ``Navigator.update`` while flying a long square (AUTO, 3-DOF, calm)."""
    world = World(SimConfig())
    items = [MissionItem(seq=0, command=16, frame=0, x=world.frame.lat0_deg, y=world.frame.lon0_deg)]
    for seq, (n, e) in enumerate([(200.0, 0.0), (200.0, 200.0), (0.0, 200.0), (0.0, 0.0)] * 5, start=1):
        lat, lon = world.frame.to_wgs84(n, e)
        items.append(MissionItem(seq=seq, command=16, frame=3, x=lat, y=lon))
    nav = Navigator(world.frame)
    nav.start_mission(items, 1)
    spent, calls = 0.0, 0
    for _ in range(int(SIM_SECONDS / CALL_DT_S)):
        meas = world.measure()
        t0 = time.perf_counter()
        out = nav.update(meas)
        spent += time.perf_counter() - t0
        calls += 1
        world.step(out.command, CALL_DT_S)
    return 1e6 * spent / calls


def main() -> None:
    print(f"load average at start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    print(f"{'model':<8} {'sea':<6} {'physics dt':>10} {'sim s / wall s':>15} {'sim s / CPU s':>14}")
    for model in ("nomoto", "3dof"):
        for rough in (False, True):
            for dt in (SimConfig().physics_dt_s, 0.02, 0.01):
                wall, cpu = speed(model, rough, dt)
                mark = "*" if dt == SimConfig().physics_dt_s else " "
                print(f"{model:<8} {'rough' if rough else 'calm':<6} {dt:>8.2f}s{mark} {wall:>14.0f}x {cpu:>13.0f}x")
    print("* the default physics step")
    print(f"navigator: {navigator_us():.0f} us per update (AUTO, L1 + turn-rate + speed controllers)")


if __name__ == "__main__":
    main()
