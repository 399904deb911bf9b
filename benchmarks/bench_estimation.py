"""Path following with real sensors: accuracy and rudder travel per sensor preset and controller, and the cost of the
companion's whole control step with the estimator.

Tables:

1. The paper's Fig. 6 scenario (Nomoto kinematics, 120 s, metrics after 60 s) without noise and with 0.5 m / 1 deg /
   0.5 deg/s white noise at every 0.08 s sample, on the literal-K and the physical-K boat (disturbance scaled by K).
2. The 3-DOF boat (sim.vessel) on a lawnmower (four 80 m legs 25 m apart, six 90 degree corners) in a 0.2 m/s
   current, per sensor preset of autopilot.sensors as the simulated flight controller reports them (10 Hz
   telemetry), for the recommended follower (estimator + MPC with planned corners; K, T and the turning radius
   identified on the simulated boat) and for the LOS + PID baseline on the raw measurements. Distances are the
   boat's true distance to the polyline; seeds 1-3.
3. Microseconds per PathFollower.step (estimator + tracker + reference + MPC) replaying the samples of an
   ordinary-GNSS lawnmower run, per horizon, wall clock and this thread's CPU time, the estimator alone beside it.
"""

from __future__ import annotations

import gc
import os
import time
from dataclasses import replace

import numpy as np

from autopilot.baseline import LosPidController
from autopilot.closed_loop import LosPidPilot, MpcPilot, Pilot, SensorNoise, compute_metrics, sensor_model, simulate
from autopilot.config import HEU3, HEU3_PAPER
from autopilot.controller_config import LOS_PID_BASELINE, RECOMMENDED
from autopilot.follower import NavSample, PathFollower
from autopilot.identification import fit_nomoto
from autopilot.nomoto import NomotoModel
from autopilot.paper import NOISE, fig6_scenario
from autopilot.path import WaypointPath
from autopilot.sensors import SENSOR_PRESETS
from sim.config import CALM_SEA, SimConfig, with_overrides
from sim.maneuvers import turning_circle, zigzag
from sim.path_following import PathRun, fly_baseline, fly_follower

LAWNMOWER = WaypointPath.from_ne(
    [(0.0, 0.0), (80.0, 0.0), (80.0, 25.0), (0.0, 25.0), (0.0, 50.0), (80.0, 50.0), (80.0, 75.0), (0.0, 75.0)]
)
SEA = {"current_speed_m_s": 0.2, "current_to_deg": 45.0}
SEEDS = (1, 2, 3)
HORIZONS = [(3, 1), (30, 10), (100, 30)]


def paper_table() -> None:
    print("Fig. 6 scenario, metrics after 60 s (RMS, max of |e|; rudder travel over the whole 120 s run)")
    print("| boat | noise | controller | RMS (m) | max (m) | rudder travel (deg/min) |")
    print("| --- | --- | --- | --- | --- | --- |")
    cases = [("literal K", HEU3_PAPER, SensorNoise()), ("literal K", HEU3_PAPER, NOISE), ("physical K", HEU3, NOISE)]
    for boat, plant, noise in cases:
        sensors = sensor_model(noise, RECOMMENDED.sample_time_s)
        pilots: list[tuple[str, Pilot]] = [
            ("recommended (estimator + MPC)", MpcPilot(plant, RECOMMENDED, sensors=sensors)),
            ("LOS + PID, raw", LosPidPilot(plant, LOS_PID_BASELINE)),
            ("LOS + PID on the estimate", LosPidPilot(plant, LOS_PID_BASELINE, sensors=sensors)),
        ]
        label = "none" if sensors.is_ideal else "0.5 m / 1 deg / 0.5 deg/s"
        for name, pilot in pilots:
            m = compute_metrics(simulate(fig6_scenario(120.0, plant, noise), pilot))
            print(f"| {boat} | {label} | {name} | {m.rms_after_m:.3f} | {m.max_after_m:.3f} | "
                  f"{60.0 * m.rudder_travel_deg_per_s:.0f} |", flush=True)  # fmt: skip


def identified() -> tuple[NomotoModel, float]:
    calm = with_overrides(SimConfig(), environment=CALM_SEA, sensors={"preset": "ideal"})
    model = fit_nomoto(zigzag(calm)).model(calm.vessel.cruise_speed_m_s)
    radius = turning_circle(calm, rudder_deg=0.6 * calm.vessel.rudder_limit_deg).diameter_m / 2.0
    return model, radius


def _world(preset: str, seed: int) -> SimConfig:
    return replace(with_overrides(SimConfig(), sensors={"preset": preset}, environment=SEA), seed=seed)


def lawnmower_table(model: NomotoModel, radius: float) -> None:
    print(f"3-DOF lawnmower, 0.2 m/s current; identified K = {model.K:.3f} 1/s, T = {model.T:.3f} s, "
          f"turning radius {radius:.1f} m at 60 % rudder; mean over seeds {SEEDS} (max: the worst seed)")  # fmt: skip
    print("| sensors | controller | finished | RMS (m) | max (m) | rudder travel (deg/min) | time (s) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for preset in SENSOR_PRESETS:
        for name in ("recommended follower", "LOS + PID, raw"):
            runs: list[PathRun] = []
            for seed in SEEDS:
                world = _world(preset, seed)
                if name == "recommended follower":
                    sensors = SENSOR_PRESETS[preset]
                    runs.append(fly_follower(world, PathFollower(LAWNMOWER, model, RECOMMENDED, sensors, radius,
                                                                 start_index=1)))  # fmt: skip
                else:
                    runs.append(fly_baseline(world, LAWNMOWER, LosPidController(model, LOS_PID_BASELINE)))
            finished = sum(r.finished for r in runs)
            print(f"| {preset} | {name} | {finished}/{len(runs)} | {np.mean([r.rms_m() for r in runs]):.2f} | "
                  f"{max(r.max_m() for r in runs):.2f} | {np.mean([r.rudder_travel_deg_per_min for r in runs]):.0f} | "
                  f"{np.mean([r.time_s[-1] for r in runs]):.0f} |", flush=True)  # fmt: skip


def recorded_samples(model: NomotoModel, radius: float) -> tuple[list[NavSample], list[float]]:
    """The samples and applied commands of one ordinary-GNSS lawnmower run, for replay."""
    import sim.path_following as pf

    samples: list[NavSample] = []
    original = pf.sample_of

    def record(meas, path, world):  # type: ignore[no-untyped-def]
        sample = original(meas, path, world)
        samples.append(sample)
        return sample

    pf.sample_of = record
    try:
        follower = PathFollower(LAWNMOWER, model, RECOMMENDED, SENSOR_PRESETS["gnss"], radius, start_index=1)
        run = fly_follower(_world("gnss", 1), follower)
    finally:
        pf.sample_of = original
    return samples, [0.0, *run.command[:-1].tolist()]


def step_cost(model: NomotoModel, radius: float) -> None:
    samples, commands = recorded_samples(model, radius)
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"PathFollower.step replaying {len(samples)} samples of an ordinary-GNSS lawnmower run; {os.cpu_count()} "
          f"CPUs, load average {load} (p99 on a shared machine includes preemption)")  # fmt: skip
    print("| Np/Nc | median µs | p99 µs | CPU median µs | CPU p99 µs | estimator alone median µs |")
    print("| --- | --- | --- | --- | --- | --- |")
    clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    for np_, nc in HORIZONS:
        config = RECOMMENDED.with_(np_=np_, nc=nc)
        follower = PathFollower(LAWNMOWER, model, config, SENSOR_PRESETS["gnss"], radius, start_index=1)
        for speed in (model.U * 1.05**k for k in range(-3, 4)):  # the speeds this run visits, built before timing
            follower.mpc.set_speed(speed)
        follower.mpc.set_speed(model.U)
        wall, cpu = np.empty(len(samples)), np.empty(len(samples))
        gc.collect()
        gc.disable()  # as a real-time loop would run (gc.freeze, collect while idle)
        try:
            for i, (sample, command) in enumerate(zip(samples, commands, strict=True)):
                c0, t0 = cpu_clock(), clock()
                follower.step(sample, command)
                wall[i], cpu[i] = (clock() - t0) / 1e3, (cpu_clock() - c0) / 1e3
        finally:
            gc.enable()
        estimator = follower.estimator
        estimator.reset()
        est_times = []
        first = samples[0]
        estimator.initialise(first.time_s, 0.0, 0.0)
        for sample, command in zip(samples[1:], commands[1:], strict=True):
            t0 = clock()
            estimator.predict(sample.time_s, command, 0.0)
            estimator.update_cross_track(0.1)
            estimator.update_heading_error(0.01)
            estimator.update_yaw_rate(0.0)
            estimator.update_lateral_velocity(0.05)
            estimator.estimate()
            est_times.append((clock() - t0) / 1e3)
        print(f"| {np_}/{nc} | {np.median(wall):.0f} | {np.percentile(wall, 99):.0f} | {np.median(cpu):.0f} | "
              f"{np.percentile(cpu, 99):.0f} | {np.median(est_times):.0f} |", flush=True)  # fmt: skip


def main() -> None:
    paper_table()
    print()
    model, radius = identified()
    lawnmower_table(model, radius)
    print()
    step_cost(model, radius)


if __name__ == "__main__":
    main()
