"""Path following with real sensors: accuracy and rudder travel per sensor preset and controller, and the cost of the
companion's whole control step with the estimator.

Tables:

1. The paper's Fig. 6 scenario (Nomoto kinematics, 120 s, metrics after 60 s) without noise and with 0.5 m / 1 deg /
   0.5 deg/s white noise at every 0.08 s sample, on the literal-K and the physical-K boat (disturbance scaled by K).
2. The 3-DOF boat (sim.vessel) on a lawnmower (four 80 m legs 25 m apart, six 90 degree corners) in a 0.2 m/s
   current, per sensor preset of usvcore.sensors as the simulated flight controller reports them (10 Hz
   telemetry), for the recommended follower (estimator + MPC with planned corners; K, T and the turning radius
   identified on the simulated boat) and for the LOS + PID baseline on the raw measurements. Distances are the
   boat's true distance to the polyline; seeds 1-3.
3. Without ground velocity (the sideslip held) against with it: the companion's whole step on the noisy Fig. 6
   scenario (0.05 m/s velocity noise when it is given), seeds 0-4.
4. A fix change mid-run (rtk -> gnss at 60 s -> rtk at 120 s, ``sensors.schedule``) on a 400 m straight in a
   0.2 m/s current: the follower's noise from the receiver's report against the gnss and rtk presets, RMS of the
   true distance per phase and the largest rudder rate within 15 s of each change, seeds 1-3.
5. Microseconds per PathFollower.step (estimator + tracker + reference + MPC) replaying the samples of an
   ordinary-GNSS lawnmower run, per horizon, wall clock and this thread's CPU time, and its ratio to a reference MPC
   step timed in the same run, interleaved with the follower's steps (so both see the same load); the estimator
   alone beside it, with its ratio to the reference alone (alternating runs of both). The reference is an
   independent OSQP MPC in the shape of OSQP's documented MPC example (states and inputs as decision variables, the
   dynamics as equality constraints, the rudder angle and rate limits as bounds, the initial state updated in
   ``l``/``u`` each step, the public API), on the same model, horizon and state; its CPU p99 shows what the
   machine's load does to a p99.
"""

from __future__ import annotations

import gc
import os
import time
from dataclasses import replace

import numpy as np
import osqp
import scipy.sparse as sp

from autopilot.baseline import LosPidController
from autopilot.config import HEU3, HEU3_PAPER
from autopilot.controller_config import LOS_PID_BASELINE, RECOMMENDED, ControllerConfig
from autopilot.follower import NavSample, PathFollower
from autopilot.identification import fit_nomoto
from autopilot.nomoto import NomotoModel
from autopilot.path import WaypointPath
from experiments.closed_loop import LosPidPilot, MpcPilot, Pilot, SensorNoise, compute_metrics, sensor_model, simulate
from experiments.maneuvers import turning_circle, zigzag
from experiments.paper import NOISE, fig6_scenario
from experiments.path_following import PathRun, fly_baseline, fly_follower
from sim.config import CALM_SEA, SimConfig, with_overrides
from usvcore.sensors import SENSOR_PRESETS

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


def sideslip_table() -> None:
    from experiments.closed_loop import north_path, simulate_follower

    print("Noisy Fig. 6 scenario through PathFollower, metrics after 60 s; mean over seeds 0-4")
    print("| boat | ground velocity | RMS (m) | rudder travel (deg/min) | travel ratio |")
    print("| --- | --- | --- | --- | --- |")
    for boat, plant in (("literal K", HEU3_PAPER), ("physical K", HEU3)):
        rows = {}
        for velocity in (True, False):
            rms, travel = [], []
            for seed in range(5):
                noise = replace(NOISE, seed=seed)
                sensors = sensor_model(noise, RECOMMENDED.sample_time_s).with_(velocity_std_m_s=0.05)
                follower = PathFollower(north_path(), plant, RECOMMENDED, sensors, 0.0, start_index=1)
                m = compute_metrics(simulate_follower(fig6_scenario(120.0, plant, noise), follower,
                                                      ground_velocity=velocity))  # fmt: skip
                rms.append(m.rms_after_m)
                travel.append(60.0 * m.rudder_travel_deg_per_s)
            rows[velocity] = (float(np.mean(rms)), float(np.mean(travel)))
        for velocity in (True, False):
            rms_m, travel_m = rows[velocity]
            print(f"| {boat} | {'yes' if velocity else 'no (sideslip held)'} | {rms_m:.3f} | {travel_m:.0f} | "
                  f"{travel_m / rows[True][1]:.2f} |", flush=True)  # fmt: skip


def fix_change_table(model: NomotoModel, radius: float) -> None:
    straight = WaypointPath.from_ne([(0.0, 0.0), (400.0, 0.0)])
    print("RTK lost at 60 s and regained at 120 s, 400 m straight, 0.2 m/s current; mean RMS over seeds 1-3, "
          "max rudder rate over the seeds (limit 40 deg/s)")
    print("| estimator noise | RMS 20-60 s rtk (m) | RMS 60-120 s gnss (m) | RMS 125-180 s rtk (m) | "
          "max rate 55-75 s (deg/s) | max rate 115-135 s (deg/s) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for label, preset, reported in (("reported (GPS_RAW_INT)", "gnss", True), ("gnss preset", "gnss", False),
                                    ("rtk preset", "rtk", False)):  # fmt: skip
        phases, rates = [], []
        for seed in SEEDS:
            world = replace(with_overrides(SimConfig(), sensors={"preset": "rtk", "schedule": "60:gnss, 120:rtk"},
                                           environment=SEA), seed=seed)  # fmt: skip
            follower = PathFollower(straight, model, RECOMMENDED, SENSOR_PRESETS[preset], radius, start_index=1)
            run = fly_follower(world, follower, max_time_s=180.0, reported_noise=reported)
            t, d = run.time_s, run.distance_m
            rate = np.degrees(np.abs(np.diff(run.command)) / np.diff(t))
            phases.append([np.sqrt(np.mean(d[(t >= a) & (t < b)] ** 2)) for a, b in ((20, 60), (60, 120), (125, 180))])
            rates.append([rate[(t[1:] >= a) & (t[1:] < b)].max() for a, b in ((55, 75), (115, 135))])
        p, r = np.mean(phases, axis=0), np.max(rates, axis=0)
        print(f"| {label} | {p[0]:.3f} | {p[1]:.2f} | {p[2]:.3f} | {r[0]:.1f} | {r[1]:.1f} |", flush=True)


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
    import experiments.path_following as pf

    samples: list[NavSample] = []
    original = pf.sample_of

    def record(meas, path, world):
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


class ReferenceMpc:
    """OSQP's documented MPC example (``docs/examples/mpc.rst``) on the error model (r, psi_bar, e): decision
    vector z = (x_0 ... x_Np, u_0 ... u_Np-1), cost sum (x - x_r)' Q (x - x_r) + r_du (u_i - u_i-1)^2, dynamics
    x_k+1 = A x_k + B u_k as equalities, |u| <= u_max and |u_i - u_i-1| <= rate dt as bounds, u held after Nc.
    Each step updates the initial state's equality bounds and the first rate bound, then solves warm-started, with
    the example's settings (OSQP's default tolerances; ours are 1e-7)."""

    def __init__(self, model: NomotoModel, config: ControllerConfig) -> None:
        np_, nc, dt = config.np_, config.nc, config.sample_time_s
        disc = model.discretize(dt)
        nx, n_states = 3, 3 * (np_ + 1)
        self.n_states, self.np_ = n_states, np_
        q = sp.diags(np.tile(config.q_diag, np_ + 1))
        first_difference = sp.eye(np_) - sp.eye(np_, k=-1)
        r = config.weights.r_rate * (first_difference.T @ first_difference)
        p = sp.block_diag([q, r + 1e-6 * sp.eye(np_)], format="csc")
        ax = sp.kron(sp.eye(np_ + 1), -sp.eye(nx)) + sp.kron(sp.eye(np_ + 1, k=-1), sp.csc_matrix(disc.a))
        bu = sp.kron(sp.vstack([sp.csc_matrix((1, np_)), sp.eye(np_)]), sp.csc_matrix(disc.b))
        dynamics = sp.hstack([ax, bu])
        angle = sp.hstack([sp.csc_matrix((np_, n_states)), sp.eye(np_)])
        rate = sp.hstack([sp.csc_matrix((np_, n_states)), first_difference])
        hold = sp.hstack([sp.csc_matrix((np_ - nc, n_states + nc - 1)),
                          -np.ones((np_ - nc, 1)), sp.eye(np_ - nc)])  # fmt: skip
        a = sp.vstack([dynamics, angle, rate, hold], format="csc")
        limit, change = config.rudder_limit_rad, config.rudder_rate_limit_rad_s * dt
        self.lower = np.concatenate([np.zeros(n_states), -limit * np.ones(np_), -change * np.ones(np_),
                                     np.zeros(np_ - nc)])  # fmt: skip
        self.upper = np.concatenate([np.zeros(n_states), limit * np.ones(np_), change * np.ones(np_),
                                     np.zeros(np_ - nc)])  # fmt: skip
        self.rate_row = n_states + np_
        self.change = change
        self.solver = osqp.OSQP()
        # the example's settings: OSQP's defaults, warm-started (no polishing: osqp 1.x prints from C otherwise)
        self.solver.setup(p, np.zeros(n_states + np_), a, self.lower, self.upper, verbose=False, warm_starting=True,
                          polishing=False)  # fmt: skip

    def step(self, x0: np.ndarray, previous: float) -> float:
        self.lower[:3] = self.upper[:3] = -x0
        self.lower[self.rate_row] = previous - self.change
        self.upper[self.rate_row] = previous + self.change
        self.solver.update(l=self.lower, u=self.upper)
        result = self.solver.solve(raise_error=False)
        return float(result.x[self.n_states])


def step_cost(model: NomotoModel, radius: float) -> None:
    samples, commands = recorded_samples(model, radius)
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"PathFollower.step replaying {len(samples)} samples of an ordinary-GNSS lawnmower run; {os.cpu_count()} "
          f"CPUs, load average {load} (p99 on a shared machine includes preemption); reference = OSQP's MPC example "
          "shape on the same model and horizon, timed interleaved with the step; the estimator alone in runs of "
          f"{ALONE_CHUNK} samples alternating with the reference's")  # fmt: skip
    print("| Np/Nc | median µs | p99 µs | CPU median µs | CPU p99 µs | estimator alone median µs | "
          "reference median µs | reference CPU p99 µs | step / reference | estimator alone / reference alone |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    for np_, nc in HORIZONS:
        config = RECOMMENDED.with_(np_=np_, nc=nc)
        follower = PathFollower(LAWNMOWER, model, config, SENSOR_PRESETS["gnss"], radius, start_index=1)
        for speed in (model.U * 1.05**k for k in range(-3, 4)):  # the speeds this run visits, built before timing
            follower.mpc.set_speed(speed)
        follower.mpc.set_speed(model.U)
        reference = ReferenceMpc(model, config)
        n = len(samples)
        wall, cpu, ref_wall, ref_cpu = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        states = []
        gc.collect()
        gc.disable()  # as a real-time loop would run (gc.freeze, collect while idle)
        try:
            for i, (sample, command) in enumerate(zip(samples, commands, strict=True)):
                c0, t0 = cpu_clock(), clock()
                step = follower.step(sample, command)
                wall[i], cpu[i] = (clock() - t0) / 1e3, (cpu_clock() - c0) / 1e3
                est = step.estimate
                x0 = np.array([est.yaw_rate_rad_s, est.heading_error_rad, min(max(est.cross_track_m, -2.0), 2.0)])
                states.append(x0)
                c0, t0 = cpu_clock(), clock()
                reference.step(x0, command)
                ref_wall[i], ref_cpu[i] = (clock() - t0) / 1e3, (cpu_clock() - c0) / 1e3
        finally:
            gc.enable()
        est_times, ref_alone = estimator_cost(follower, samples, commands, reference, states)
        median, ref_median = float(np.median(wall)), float(np.median(ref_wall))
        est_median = float(np.median(est_times))
        print(f"| {np_}/{nc} | {median:.0f} | {np.percentile(wall, 99):.0f} | {np.median(cpu):.0f} | "
              f"{np.percentile(cpu, 99):.0f} | {est_median:.1f} | {ref_median:.0f} | "
              f"{np.percentile(ref_cpu, 99):.0f} | {median / ref_median:.2f}x | "
              f"{est_median / float(np.median(ref_alone)):.2f}x |", flush=True)  # fmt: skip


#: samples per run of the estimator alone (and of the reference alone between them)
ALONE_CHUNK = 250


def estimator_cost(follower: PathFollower, samples: list[NavSample], commands: list[float], reference: ReferenceMpc,
                   states: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Microseconds per sample of the estimator alone (prediction, the four measurement updates, the estimate) and
    of the reference alone on the states it was given, in alternating runs of ``ALONE_CHUNK`` samples."""
    clock = time.perf_counter_ns
    estimator = follower.estimator
    estimator.reset()
    first = samples[0]
    estimator.initialise(first.time_s, 0.0, 0.0)
    times, ref_times = np.empty(len(samples) - 1), np.empty(len(samples) - 1)
    gc.disable()
    try:
        for start in range(1, len(samples), ALONE_CHUNK):
            stop = min(start + ALONE_CHUNK, len(samples))
            for i in range(start, stop):
                t0 = clock()
                estimator.predict(samples[i].time_s, commands[i], 0.0)
                estimator.update_measurements(cross_track_m=0.1, heading_error_rad=0.01, gyro_rad_s=0.0,
                                              lateral_velocity_m_s=0.05)  # fmt: skip
                estimator.estimate()
                times[i - 1] = (clock() - t0) / 1e3
            for i in range(start, stop):
                t0 = clock()
                reference.step(states[i], commands[i])
                ref_times[i - 1] = (clock() - t0) / 1e3
    finally:
        gc.enable()
    return times, ref_times


def main() -> None:
    paper_table()
    print()
    sideslip_table()
    print()
    model, radius = identified()
    lawnmower_table(model, radius)
    print()
    fix_change_table(model, radius)
    print()
    step_cost(model, radius)


def step_only() -> None:
    """Only the step-cost table (``python -m benchmarks.bench_estimation step``)."""
    step_cost(*identified())


if __name__ == "__main__":
    import sys

    if sys.argv[1:] == ["step"]:
        step_only()
    elif sys.argv[1:] == ["sensors"]:  # only tables 3 and 4
        sideslip_table()
        print()
        fix_change_table(*identified())
    else:
        main()
