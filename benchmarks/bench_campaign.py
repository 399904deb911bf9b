"""Campaign throughput: runs per minute serially and on Ray, Ray's overhead per task, and the comparison table.

1. In-process fidelity, ``examples/campaigns/sea_sweep.toml`` (36 runs): serially in this process, then on Ray
   with all local cores (``python -m experiments campaign``), and each controller's speed as simulated seconds per
   wall second of its runs (the run's own time, from the journal).
2. SITL fidelity, ``examples/campaigns/sitl.toml`` (8 runs of ``python -m sim`` at 20x, AUTO and the MPC
   companion): serially and on Ray.
3. Ray's overhead per task: no-op tasks on a local Ray (throughput of 2,000 and the round trip of one), and per
   campaign task (wall time x CPUs - the runs' own time, per run).
4. ``examples/campaigns/comparison.toml`` (210 runs) on Ray: its summary is the README's comparison table.

Ray always runs inside a loopback-only network namespace (``experiments.campaign.loopback``), as the tests do; "Ray
start" (a new local cluster, seconds) is printed apart from the runs' time. The machine is shared: the load is printed.
"""

from __future__ import annotations

import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from experiments.campaign.driver import run_campaign
from experiments.campaign.loopback import loopback_command, loopback_missing
from experiments.campaign.results import read_journal
from experiments.campaign.spec import load_spec

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples" / "campaigns"
_DONE = re.compile(r"(\d+) runs \((\d+) already done, (\d+) run now, (\d+) failed\) in ([\d.]+) s "
                   r"\(\+([\d.]+) s starting Ray\)")  # fmt: skip


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO)}


def _ray_cli(spec: Path, out: Path, *extra: str) -> tuple[float, float]:
    """Run the campaign on a local Ray in a loopback namespace; (runs' wall s, Ray start s)."""
    argv = [sys.executable, "-m", "experiments", "campaign", str(spec), "--out", str(out), "--quiet", "--no-plots",
            *extra]
    done = subprocess.run(loopback_command(argv), capture_output=True, text=True, timeout=3600, env=_env(), cwd=REPO)
    match = _DONE.search(done.stdout)
    if done.returncode != 0 or match is None:
        raise RuntimeError(f"campaign failed ({done.returncode}):\n{done.stdout}\n{done.stderr[-3000:]}")
    return float(match.group(5)), float(match.group(6))


def _serial(spec_path: Path, out: Path, fidelity: str = "in-process") -> float:
    spec = load_spec(spec_path, fidelity)
    started = time.perf_counter()
    run_campaign(spec, out, use_ray=False, fmt="csv", plots=False, progress=None)
    return time.perf_counter() - started


def _per_controller_speed(out: Path) -> dict[str, tuple[float, float]]:
    """Per controller: simulated seconds per wall second and per CPU second of its runs."""
    sim_s: dict[str, float] = defaultdict(float)
    wall_s: dict[str, float] = defaultdict(float)
    cpu_s: dict[str, float] = defaultdict(float)
    for entry in read_journal(out).values():
        row = entry["row"]
        if row["status"] == "ok":
            sim_s[row["controller"]] += row["sim_time_s"]
            wall_s[row["controller"]] += entry["wall_s"]
            cpu_s[row["controller"]] += entry["cpu_s"]
    return {c: (sim_s[c] / wall_s[c], sim_s[c] / cpu_s[c]) for c in sim_s}


def _task_overhead(out: Path, wall_s: float, cpus: int) -> float:
    """Per campaign task: (wall time x CPUs - the runs' own time) / runs, in ms."""
    entries = list(read_journal(out).values())
    own = sum(e["wall_s"] for e in entries)
    return 1000.0 * (wall_s * cpus - own) / len(entries)


def _noop_overhead() -> dict[str, float]:
    """Inside the namespace: no-op task throughput and single round trip on a fresh local Ray."""
    import ray

    ray.init(address="local", num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False)
    try:

        @ray.remote(num_cpus=1)
        def noop() -> None:
            return None

        ray.get([noop.remote() for _ in range(200)])  # warm the workers
        n = 2000
        started = time.perf_counter()
        ray.get([noop.remote() for _ in range(n)])
        batch_us = 1e6 * (time.perf_counter() - started) / n
        trips = []
        for _ in range(200):
            t0 = time.perf_counter()
            ray.get(noop.remote())
            trips.append(1e6 * (time.perf_counter() - t0))
        return {"batch_us": batch_us, "round_trip_median_us": statistics.median(trips),
                "round_trip_p95_us": sorted(trips)[int(0.95 * len(trips))]}  # fmt: skip
    finally:
        ray.shutdown()


def main() -> None:
    missing = loopback_missing()
    if missing:
        raise SystemExit(f"bench_campaign needs a loopback-only namespace for Ray: {missing}")
    cpus = os.cpu_count() or 1
    print(f"load average at start: {os.getloadavg()[0]:.1f} on {cpus} CPUs")
    tmp = Path(tempfile.mkdtemp(prefix="bench-campaign-"))

    print("\n| fidelity | campaign | runs | serial runs/min | Ray runs/min (all cores) | Ray / serial "
          "| Ray start (s) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    speeds: dict[str, tuple[float, float]] = {}
    overheads: list[tuple[str, float]] = []
    for fidelity, name in (("in-process", "sea_sweep"), ("sitl", "sitl")):
        spec_path = EXAMPLES / f"{name}.toml"
        n = len(load_spec(spec_path, fidelity).runs)
        serial_s = _serial(spec_path, tmp / f"{name}-serial", fidelity)
        if fidelity == "in-process":
            speeds = _per_controller_speed(tmp / f"{name}-serial")
        ray_s, start_s = _ray_cli(spec_path, tmp / f"{name}-ray", "--fidelity", fidelity)
        overheads.append((fidelity, _task_overhead(tmp / f"{name}-ray", ray_s, cpus)))
        print(f"| {fidelity} | {name}.toml | {n} | {60 * n / serial_s:.0f} | {60 * n / ray_s:.0f} | "
              f"{serial_s / ray_s:.2f}x | {start_s:.1f} |", flush=True)  # fmt: skip

    print("\nin-process speed of one run (simulated s per wall s and per CPU s of its runs, serial; the CPU column is")
    print("what one free core gives):\n| controller | x real time (wall) | x real time (CPU) |\n| --- | --- | --- |")
    for controller, (wall_x, cpu_x) in sorted(speeds.items(), key=lambda kv: -kv[1][1]):
        print(f"| {controller} | {wall_x:.0f}x | {cpu_x:.0f}x |")

    inner = [sys.executable, "-c", "import json, benchmarks.bench_campaign as b; print(json.dumps(b._noop_overhead()))"]
    done = subprocess.run(loopback_command(inner), capture_output=True, text=True, timeout=600, env=_env(), cwd=REPO)
    if done.returncode != 0:
        raise RuntimeError(f"no-op Ray tasks failed:\n{done.stderr[-3000:]}")
    noop = json.loads(done.stdout.strip().splitlines()[-1])
    print("\nRay overhead per task:")
    print(f"- no-op tasks, 2,000 in flight on {cpus} CPUs: {noop['batch_us']:.0f} us each; one task's round trip "
          f"median {noop['round_trip_median_us']:.0f} us, p95 {noop['round_trip_p95_us']:.0f} us")  # fmt: skip
    for fidelity, ms in overheads:
        print(f"- campaign tasks ({fidelity}): {ms:.1f} ms per run (wall x CPUs - the runs' own time)")

    spec_path = EXAMPLES / "comparison.toml"
    n = len(load_spec(spec_path).runs)
    out = tmp / "comparison"
    ray_s, start_s = _ray_cli(spec_path, out)
    print(f"\ncomparison.toml: {n} runs on Ray in {ray_s:.0f} s ({60 * n / ray_s:.0f} runs/min, +{start_s:.1f} s "
          "Ray start):\n")  # fmt: skip
    print((out / "summary.md").read_text().split("\n", 3)[3])
