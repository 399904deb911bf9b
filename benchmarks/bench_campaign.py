"""Campaign throughput: runs per minute serially and on Ray, Ray's overhead per task, memory, the comparison table.

1. In-process fidelity, ``examples/campaigns/sea_sweep.toml`` (36 runs): serially (``python -m experiments
   campaign --serial``, a process of its own, as a user runs it), then on Ray with all local cores, and each
   controller's speed as simulated seconds per wall second and per CPU second of its runs (the run's own time,
   from the journal), against the aims (issue 24: 1,000x per CPU second for mpc-recommended, 3,000x for the L1
   follower ``auto``; Ray at least 1.8x serial on 2 cores).
2. SITL fidelity, ``examples/campaigns/sitl.toml`` (8 runs of ``python -m sim`` at 20x, AUTO and the MPC
   companion): serially and on Ray.
3. Ray's overhead per task: no-op tasks on a local Ray (throughput of 2,000 and the round trip of one), and per
   campaign task (wall time x CPUs - the runs' own time; in-process runs go several to a task,
   ``experiments.campaign.driver.batch_size``).
4. Memory: the driver's peak resident set (``ru_maxrss``) over a 2,000-run campaign (``MEMORY_SPEC``: short runs
   of the two cheapest controllers, so it takes a minute), serially and on Ray; the aim is under 500 MB.
5. ``examples/campaigns/comparison.toml`` (210 runs) on Ray: its summary is the README's comparison table, and every
   run is checked bit for bit against the held numbers (``tests/experiments/campaign_golden``).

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

from experiments.campaign.driver import batch_size
from experiments.campaign.loopback import loopback_command, loopback_missing
from experiments.campaign.results import read_journal
from experiments.campaign.spec import load_spec
from tests.experiments.campaign_golden import check_spec, differences, load_golden

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples" / "campaigns"
_DONE = re.compile(r"(\d+) runs \((\d+) already done, (\d+) run now, (\d+) failed\) in ([\d.]+) s "
                   r"\(\+([\d.]+) s starting Ray\)")  # fmt: skip
_MAXRSS = re.compile(r"^MAXRSS_KB (\d+)$", re.M)
#: the campaign command, with the process's peak resident set printed at the end
_MEASURED = (
    "import resource, sys; from experiments.__main__ import main; code = main(sys.argv[1:]); "
    "print('MAXRSS_KB', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, flush=True); sys.exit(code)"
)
#: 2,000 runs (500 seeds x 2 currents x 2 controllers), 5 simulated seconds each: what the driver holds, not the runs
MEMORY_SPEC = """
[campaign]
name = "memory"
seeds = 500
controllers = ["los-pid", "auto"]
max_duration_s = 5

[[mission]]
name = "short"
lawnmower = { legs = 2, length_m = 30.0, spacing_m = 20.0 }

[sea]
current_speed_m_s = [0.0, 0.3]
wind_speed_m_s = 4.0
gust_std_m_s = 1.0
wind_from_deg = { uniform = [0.0, 360.0] }
"""
AIMS_X_CPU = {"mpc-recommended": 1000.0, "auto": 3000.0}  # issue 24: x real time per CPU second
AIM_RAY_RATIO = 1.8
AIM_DRIVER_MB = 500.0


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO)}


def _cli(spec: Path, out: Path, *extra: str, ray: bool = True, plots: bool = False) -> tuple[float, float, float]:
    """The campaign command (on a local Ray in a loopback namespace, or ``--serial``): (runs' wall s, Ray start s,
    the driver's peak resident MB)."""
    argv = [sys.executable, "-c", _MEASURED, "campaign", str(spec), "--out", str(out), "--quiet", *extra,
            *(() if plots else ("--no-plots",)), *(() if ray else ("--serial",))]  # fmt: skip
    done = subprocess.run(loopback_command(argv) if ray else argv, capture_output=True, text=True, timeout=3600,
                          env=_env(), cwd=REPO)  # fmt: skip
    match, rss = _DONE.search(done.stdout), _MAXRSS.search(done.stdout)
    if done.returncode != 0 or match is None or rss is None:
        raise RuntimeError(f"campaign failed ({done.returncode}):\n{done.stdout}\n{done.stderr[-3000:]}")
    return float(match.group(5)), float(match.group(6)), int(rss.group(1)) / 1024.0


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
    """Per run: (wall time x CPUs - the runs' own time) / runs, in ms."""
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


def _met(ok: bool) -> str:
    return "met" if ok else "NOT met"


def main() -> None:
    missing = loopback_missing()
    if missing:
        raise SystemExit(f"bench_campaign needs a loopback-only namespace for Ray: {missing}")
    cpus = os.cpu_count() or 1
    print(f"load average at start: {os.getloadavg()[0]:.1f} on {cpus} CPUs")
    tmp = Path(tempfile.mkdtemp(prefix="bench-campaign-"))

    print("\n| fidelity | campaign | runs | runs per Ray task | serial runs/min | Ray runs/min (all cores) "
          "| Ray / serial | Ray start (s) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    speeds: dict[str, tuple[float, float]] = {}
    overheads: list[tuple[str, int, float]] = []
    ratios: dict[str, float] = {}
    for fidelity, name in (("in-process", "sea_sweep"), ("sitl", "sitl")):
        spec_path = EXAMPLES / f"{name}.toml"
        n = len(load_spec(spec_path, fidelity).runs)
        size = batch_size(n, cpus, fidelity)
        serial_s, _, _ = _cli(spec_path, tmp / f"{name}-serial", "--fidelity", fidelity, ray=False)
        if fidelity == "in-process":
            speeds = _per_controller_speed(tmp / f"{name}-serial")
        ray_s, start_s, _ = _cli(spec_path, tmp / f"{name}-ray", "--fidelity", fidelity)
        overheads.append((fidelity, size, _task_overhead(tmp / f"{name}-ray", ray_s, cpus)))
        ratios[fidelity] = serial_s / ray_s
        print(f"| {fidelity} | {name}.toml | {n} | {size} | {60 * n / serial_s:.0f} | {60 * n / ray_s:.0f} | "
              f"{serial_s / ray_s:.2f}x | {start_s:.1f} |", flush=True)  # fmt: skip

    print("\nin-process speed of one run (simulated s per wall s and per CPU s of its runs, serial; the CPU column is")
    print("what one free core gives):\n| controller | x real time (wall) | x real time (CPU) | aim (CPU) |")
    print("| --- | --- | --- | --- |")
    for controller, (wall_x, cpu_x) in sorted(speeds.items(), key=lambda kv: -kv[1][1]):
        aim = AIMS_X_CPU.get(controller)
        verdict = f"{aim:,.0f}x: {_met(cpu_x >= aim)}" if aim else "-"
        print(f"| {controller} | {wall_x:.0f}x | {cpu_x:.0f}x | {verdict} |")
    print(f"\nRay / serial on {cpus} CPUs, in-process: {ratios['in-process']:.2f}x (aim {AIM_RAY_RATIO}x: "
          f"{_met(ratios['in-process'] >= AIM_RAY_RATIO)})")  # fmt: skip

    inner = [sys.executable, "-c", "import json, benchmarks.bench_campaign as b; print(json.dumps(b._noop_overhead()))"]
    done = subprocess.run(loopback_command(inner), capture_output=True, text=True, timeout=600, env=_env(), cwd=REPO)
    if done.returncode != 0:
        raise RuntimeError(f"no-op Ray tasks failed:\n{done.stderr[-3000:]}")
    noop = json.loads(done.stdout.strip().splitlines()[-1])
    print("\nRay overhead per task:")
    print(f"- no-op tasks, 2,000 in flight on {cpus} CPUs: {noop['batch_us']:.0f} us each; one task's round trip "
          f"median {noop['round_trip_median_us']:.0f} us, p95 {noop['round_trip_p95_us']:.0f} us")  # fmt: skip
    for fidelity, size, ms in overheads:
        print(f"- campaign tasks ({fidelity}, {size} run(s) a task): {ms:.1f} ms per run, {ms * size:.1f} ms per task "
              "(wall x CPUs - the runs' own time: Ray's cost, CPUs left idle, the machine's other load)")  # fmt: skip

    spec_path = tmp / "memory.toml"
    spec_path.write_text(MEMORY_SPEC)
    n = len(load_spec(spec_path).runs)
    print(f"\nmemory: the driver's peak resident set over a {n:,}-run campaign (short los-pid and auto runs; Parquet,")
    print("summary and plots written at the end, as by default):")
    for label, ray in (("serial (the runs in the driver)", False), (f"Ray on {cpus} CPUs", True)):
        wall_s, _, mb = _cli(spec_path, tmp / f"memory-{'ray' if ray else 'serial'}", ray=ray, plots=True)
        print(f"- {label}: {mb:.0f} MB peak ({n / wall_s * 60:.0f} runs/min; aim under {AIM_DRIVER_MB:.0f} MB: "
              f"{_met(mb < AIM_DRIVER_MB)})", flush=True)  # fmt: skip

    spec_path = EXAMPLES / "comparison.toml"
    spec = load_spec(spec_path)
    n = len(spec.runs)
    out = tmp / "comparison"
    ray_s, start_s, _ = _cli(spec_path, out)
    golden = load_golden()
    rows = {k: e["row"] for k, e in read_journal(out).items()}
    problems = [p for p in (check_spec(spec, golden),) if p] + differences(rows, golden)
    print(f"\ncomparison.toml: {n} runs on Ray in {ray_s:.0f} s ({60 * n / ray_s:.0f} runs/min, +{start_s:.1f} s "
          f"Ray start); {len(rows)} runs against the held numbers: "
          f"{'bit-identical' if not problems else f'{len(problems)} DIFFERENCES'}\n")  # fmt: skip
    for line in problems[:20]:
        print(f"  {line}")
    print((out / "summary.md").read_text().split("\n", 3)[3])
