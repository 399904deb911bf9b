"""How fast the command-line tools answer ``--help`` and report a bad file: each command run as a fresh process
(``python -m ...``, as a user types it), median of several runs on this machine (wall clock, includes start-up)."""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPEATS = 5


def _median_s(argv: list[str]) -> float:
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        subprocess.run([sys.executable, *argv], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                       check=False)  # fmt: skip
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        bad = Path(tmp) / "bad.waypoints"
        bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tnan\t0\t0\t1\n")
        rows = [
            ("python -m autopilot --help", ["-m", "autopilot", "--help"]),
            ("python -m gcs --help", ["-m", "gcs", "--help"]),
            ("python -m gcs upload BAD_FILE", ["-m", "gcs", "upload", str(bad)]),
            ("python -m sim --help", ["-m", "sim", "--help"]),
            ("python -m experiments --help", ["-m", "experiments", "--help"]),
            ("python -c pass (interpreter alone)", ["-c", "pass"]),
        ]
        print(f"| command | median wall s ({REPEATS} runs) |")
        print("| --- | --- |")
        for label, argv in rows:
            print(f"| `{label}` | {_median_s(argv):.2f} |")


if __name__ == "__main__":
    main()
