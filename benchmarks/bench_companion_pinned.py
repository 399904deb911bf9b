"""The companion on a slow core (issue 24): ``bench_companion``'s telemetry -> command latency at real time, run
twice in one go: as it is, and with the companion pinned to one core beside a CPU-bound process pinned to the same
core (the simulator on the other cores). The aim: p99 under 10 ms for both back-ends, pinned."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from benchmarks.bench_companion import identified_configs, latency_table


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="bench-companion-pinned-") as tmp:
        root = Path(tmp)
        configs = identified_configs(root)
        for pinned in (False, True):
            print()
            print("pinned to one core beside a busy loop:" if pinned else "not pinned:")
            latency_table(root, configs, pinned=pinned)
        print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
