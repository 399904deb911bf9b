"""Microseconds per control step: path geometry + disturbance observer + drift filter + MPC.

(The companion's whole step with the Kalman filter, ``autopilot.follower.PathFollower.step``, is timed by
``bench_estimation``; this one keeps the paper's estimators to compare the solvers.)

The loop is closed on the paper's Fig. 6 scenario (nonlinear kinematics, literal K) along a straight 2 km path,
so the QP sees realistic states, with the rudder-rate limit active during the first turn. Only the controller's
work is timed (the plant integration is not). For each Np/Nc: the closed form (19) (saturated), OSQP with rudder
angle and rate limits (set up once, vectors updated, warm-started), and the same constrained problem written the
way a newcomer would with cvxpy (states as variables, problem rebuilt and solved every step), timed on fewer steps,
as a ratio to our OSQP median. The cvxpy answers are also compared with ours. "public API" repeats the OSQP run
with the osqp wrapper's public ``update``/``solve`` instead of its compiled object (``autopilot.mpc._OsqpHandle``),
to show what the private shortcut buys.

Times are given twice: wall clock (what a control loop sees, including preemption by other processes on a shared
machine) and this thread's CPU time (the controller's own cost). The garbage collector is paused while timing, as
a real-time loop would arrange (``gc.freeze()``, collecting while idle).
"""

from __future__ import annotations

import gc
import os
import time
from dataclasses import dataclass

import numpy as np

from autopilot.config import HEU3_PAPER
from autopilot.controller_config import RECOMMENDED, ControllerConfig, SolverKind
from autopilot.drift import DriftEstimator
from autopilot.mpc import Mpc
from autopilot.observer import DisturbanceObserver
from autopilot.path import PathTracker, WaypointPath
from experiments.closed_loop import Scenario, plant_step

HORIZONS = [(3, 1), (30, 10), (100, 30)]
STEPS = 2500  # 200 s at 0.08 s
CVXPY_STEPS = 3000  # divided by Np: the newcomer's rebuild costs about a second per step at Np = 100


@dataclass(frozen=True)
class Timing:
    median_us: float
    p99_us: float
    cpu_median_us: float
    cpu_p99_us: float
    mpc_median_us: float
    steps: int
    fallbacks: int
    commands: np.ndarray
    states: np.ndarray  # (steps, 3) MPC inputs, for replay by cvxpy
    disturbances: np.ndarray
    drifts: np.ndarray
    previous: np.ndarray


def run_closed_loop(config: ControllerConfig, steps: int, private_api: bool = True) -> Timing:
    model = HEU3_PAPER
    scenario = Scenario(plant=model, duration_s=steps * config.sample_time_s)
    tracker = PathTracker(WaypointPath.from_ne([(0.0, 0.0), (2000.0, 0.0)]), start_index=1)
    observer = DisturbanceObserver(model, config.observer_convergence_s)
    drift = DriftEstimator(config.drift_process_std, config.drift_measurement_std_m)
    mpc = Mpc(model, config, private_api=private_api)
    dt = config.sample_time_s
    plant = np.array([*scenario.initial_state, 0.0])  # r, psi_bar, e, s; path runs north: north = s, east = e
    total = np.empty(steps)
    cpu = np.empty(steps)
    mpc_only = np.empty(steps)
    commands, states = np.empty(steps), np.empty((steps, 3))
    dists, drifts, prevs = np.empty(steps), np.empty(steps), np.empty(steps)
    previous, fallbacks = 0.0, 0
    clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns  # wall clock, and this thread's CPU time
    gc.collect()
    gc.disable()  # as a real-time loop would run (gc.freeze, collect when idle): no collector pauses in p99
    try:
        for k in range(steps):
            r, psi, e, s = plant.tolist()
            c0, t0 = cpu_clock(), clock()
            geometry = tracker.update(s, e, psi).error  # heading = psi_bar on a north-going path
            d_hat = observer.update(r, previous, dt).disturbance
            v_hat = drift.update(geometry.cross_track_m, geometry.heading_error_rad, model.U, dt).drift_m_s
            x = np.array([r, geometry.heading_error_rad, geometry.cross_track_m])
            t1 = clock()
            result = mpc.step(x, d_hat, v_hat, previous, dt)
            t2, c2 = clock(), cpu_clock()
            total[k], mpc_only[k], cpu[k] = (t2 - t0) / 1e3, (t2 - t1) / 1e3, (c2 - c0) / 1e3
            commands[k], states[k], dists[k], drifts[k], prevs[k] = result.command_rad, x, d_hat, v_hat, previous
            fallbacks += int(result.fallback)
            plant = plant_step(model, plant, result.command_rad, scenario.disturbance, 0.0, k * dt, dt, 2)
            previous = result.command_rad
    finally:
        gc.enable()
    return Timing(
        median_us=float(np.median(total)),
        p99_us=float(np.percentile(total, 99)),
        cpu_median_us=float(np.median(cpu)),
        cpu_p99_us=float(np.percentile(cpu, 99)),
        mpc_median_us=float(np.median(mpc_only)),
        steps=steps,
        fallbacks=fallbacks,
        commands=commands,
        states=states,
        disturbances=dists,
        drifts=drifts,
        previous=prevs,
    )


def cvxpy_newcomer(config: ControllerConfig, timing: Timing, steps: int) -> tuple[float, float]:
    """Median µs per step and max |command difference| of a per-step cvxpy build + solve on the same inputs."""
    import cvxpy as cp

    model = HEU3_PAPER
    disc = model.discretize(config.sample_time_s)
    mpc = Mpc(model, config.with_(solver=SolverKind.CLOSED_FORM))  # only for the offset-free target
    a, b, g = disc.a, disc.b[:, 0], disc.g[:, 0]
    e_drift = np.array([0.0, 0.0, config.sample_time_s])  # the drift input's ZOH column is exactly [0, 0, dt]
    q = config.q_diag
    w = config.weights
    limit, max_change = config.rudder_limit_rad, config.rudder_rate_limit_rad_s * config.sample_time_s
    times, diffs = [], []
    for k in range(steps):
        x0, d, v, u_prev = timing.states[k].copy(), timing.disturbances[k], timing.drifts[k], timing.previous[k]
        if config.cross_track_cap_m is not None:
            x0[2] = min(max(x0[2], -config.cross_track_cap_m), config.cross_track_cap_m)
        target = mpc.target(d if config.use_observer else 0.0, v if config.use_drift else 0.0)
        y_d = np.array([0.0, target.heading_error_rad, 0.0])
        start = time.perf_counter_ns()
        x = cp.Variable((3, config.np_ + 1))
        u = cp.Variable(config.np_)
        cost = 0
        constraints = [x[:, 0] == x0]
        for i in range(config.np_):
            constraints.append(x[:, i + 1] == a @ x[:, i] + b * u[i] + g * d + e_drift * target.drift_term_m_s)
            cost += cp.sum(cp.multiply(q, cp.square(x[:, i + 1] - y_d)))
            if i >= config.nc:
                constraints.append(u[i] == u[config.nc - 1])
        for i in range(config.nc):
            previous = u_prev if i == 0 else u[i - 1]
            cost += w.r_rudder * cp.square(u[i] - target.rudder_rad) + w.r_rate * cp.square(u[i] - previous)
            constraints += [cp.abs(u[i]) <= limit, cp.abs(u[i] - previous) <= max_change]
        problem = cp.Problem(cp.Minimize(cost), constraints)
        problem.solve(solver=cp.OSQP, eps_abs=1e-7, eps_rel=1e-7)
        times.append((time.perf_counter_ns() - start) / 1e3)
        if u.value is None:
            raise RuntimeError(f"cvxpy found no solution at step {k}: {problem.status}")
        diffs.append(abs(float(u.value[0]) - timing.commands[k]))
    return float(np.median(times)), float(max(diffs))


def main() -> None:
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"control step = path geometry + observer + drift filter + MPC; {STEPS} closed-loop steps per row")
    print(f"{os.cpu_count()} CPUs, load average {load} (p99 on a shared machine includes preemption by other work)")
    print(
        "| Np/Nc | solver | median µs | p99 µs | CPU median µs | CPU p99 µs | MPC alone median µs | fallbacks |"
        " public API median µs | cvxpy median µs | cvxpy / ours | max abs(u - u_cvxpy) (rad) |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for np_, nc in HORIZONS:
        base = RECOMMENDED.with_(np_=np_, nc=nc)
        for solver in (SolverKind.CLOSED_FORM, SolverKind.OSQP):
            config = base.with_(solver=solver)
            timing = run_closed_loop(config, STEPS)
            public = cvx = ratio = agree = "-"
            if solver is SolverKind.OSQP:
                public = f"{run_closed_loop(config, STEPS, private_api=False).median_us:.1f}"
                cvx_median, max_diff = cvxpy_newcomer(config, timing, min(150, CVXPY_STEPS // np_))
                cvx, ratio, agree = f"{cvx_median:.0f}", f"{cvx_median / timing.median_us:.0f}x", f"{max_diff:.1e}"
            print(
                f"| {np_}/{nc} | {solver.value} | {timing.median_us:.1f} | {timing.p99_us:.1f} | "
                f"{timing.cpu_median_us:.1f} | {timing.cpu_p99_us:.1f} | "
                f"{timing.mpc_median_us:.1f} | {timing.fallbacks} | {public} | {cvx} | {ratio} | {agree} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
