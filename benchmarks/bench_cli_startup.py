"""How fast every command-line tool answers ``--help`` and reports one typical bad input: each command run as a fresh
process, as a user types it (``python -m ...`` and the console scripts of ``[project.scripts]``), median of several
runs on this machine (wall clock, includes the interpreter's start-up). The aim is under 0.5 s each (issue 24).

Compiled bytecode is kept, as ``make`` keeps it (``docs/guide/dependencies.md#compiled-bytecode``): one unmeasured
run of each command first writes the ``.pyc`` files, so the figures are a user's second run, not the first."""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPEATS = 5
AIM_S = 0.5
ROOT = Path(__file__).resolve().parents[1]


def _env() -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _medians_s(argv: list[str], cwd: Path) -> tuple[float, float]:
    """(wall, CPU) medians of REPEATS runs: the CPU time (user + system) is what the load of a shared machine
    barely moves, the wall time what a user waits."""
    env = _env()
    subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, cwd=cwd, timeout=120,
                   check=False)  # fmt: skip  # the warm-up: writes the .pyc files
    walls, cpus = [], []
    for _ in range(REPEATS):
        cpu, start = _children_cpu_s(), time.perf_counter()
        subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, cwd=cwd, timeout=120,
                       check=False)  # fmt: skip
        walls.append(time.perf_counter() - start)
        cpus.append(_children_cpu_s() - cpu)
    return statistics.median(walls), statistics.median(cpus)


def _script(name: str) -> str:
    """The console script ``name`` of this venv (next to its python), or the bare name on the PATH."""
    beside = Path(sys.executable).with_name(name)
    return str(beside) if beside.exists() else name


def commands(tmp: Path) -> list[tuple[str, list[str], str, list[str]]]:
    """(label, --help argv, bad-input label, bad-input argv) for every CLI the project has."""
    bad_mission = tmp / "bad.waypoints"
    bad_mission.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tnan\t0\t0\t1\n")
    companion = tmp / "companion.toml"
    companion.write_text("[timeouts]\nfc_heartbeat_s = -1\n")
    shore = tmp / "shore.toml"
    shore.write_text("port = 99999\n")
    deploy = tmp / "deploy.toml"
    deploy.write_text("[sim]\nspeedup = -1\n")
    campaign = tmp / "campaign.toml"
    campaign.write_text("seeds = -3\n")
    py = sys.executable
    rows: list[tuple[str, list[str], str, list[str]]] = [
        ("python -m sim", [py, "-m", "sim"], "--speedup -1", ["--speedup", "-1"]),
        ("usv-sim", [_script("usv-sim")], "--link nonsense", ["--link", "nonsense"]),
        ("python -m gcs", [py, "-m", "gcs"], "upload BAD_FILE", ["upload", str(bad_mission)]),
        ("usv-gcs", [_script("usv-gcs")], "upload BAD_FILE", ["upload", str(bad_mission)]),
        ("python -m autopilot", [py, "-m", "autopilot"], "run --config BAD.toml",
         ["run", "--fc", "udpout:127.0.0.1:9", "--config", str(companion)]),
        ("usv-autopilot", [_script("usv-autopilot")], "identify NO_SUCH.csv", ["identify", str(tmp / "none.csv")]),
        ("python -m web", [py, "-m", "web"], "--config BAD.toml", ["--config", str(shore)]),
        ("usv-shore", [_script("usv-shore")], "--port nonsense", ["--port", "nonsense"]),
        ("python -m stack", [py, "-m", "stack"], "up --config BAD.toml", ["up", "--config", str(deploy)]),
        ("python -m experiments", [py, "-m", "experiments"], "campaign BAD.toml",
         ["campaign", str(campaign), "--out", str(tmp / "out")]),
        ("python -m benchmarks", [py, "-m", "benchmarks"], "no_such", ["no_such"]),
    ]
    return [(label, [*base, "--help"], bad_label, [*base, *bad]) for label, base, bad_label, bad in rows]


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        cwd = Path(tmp)
        print(f"| command | `--help` wall s | CPU s | bad input | wall s | CPU s | wall under {AIM_S} s |")
        print("| --- | --- | --- | --- | --- | --- | --- |")
        for label, help_argv, bad_label, bad_argv in commands(cwd):
            (help_wall, help_cpu), (bad_wall, bad_cpu) = _medians_s(help_argv, cwd), _medians_s(bad_argv, cwd)
            met = "yes" if max(help_wall, bad_wall) < AIM_S else "no"
            print(f"| `{label}` | {help_wall:.2f} | {help_cpu:.2f} | `{bad_label}` | {bad_wall:.2f} | {bad_cpu:.2f} "
                  f"| {met} |", flush=True)  # fmt: skip
        wall, cpu = _medians_s([sys.executable, "-c", "pass"], cwd)
        print(f"| `python -c pass` (interpreter alone) | {wall:.2f} | {cpu:.2f} | | | | |")
        print(f"medians; load average {os.getloadavg()[0]:.1f} at the end ({REPEATS} runs each, after one warm-up)")


if __name__ == "__main__":
    main()
