"""The examples run as a user runs them: real processes, real MAVLink over UDP on 127.0.0.1."""

import re
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def run_example(*args: str, timeout_s: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(EXAMPLES / "fly_mission.py"), *args],
        capture_output=True, text=True, timeout=timeout_s, check=False, stdin=subprocess.DEVNULL,
    )  # fmt: skip


def test_fly_mission_flies_the_square_to_completion_on_the_simulator():
    done = run_example("--speedup", "100", "--timeout", "90")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "uploaded 6 items" in done.stdout and "(verified: True)" in done.stdout
    assert "heading for item 5 of 5" in done.stdout
    found = re.search(r"cross-track error RMS ([\d.]+) m, max ([\d.]+) m over (\d+) samples", done.stdout)
    assert found, done.stdout
    rms, worst, samples = float(found[1]), float(found[2]), int(found[3])
    assert 0 < rms < 3.0 and rms <= worst < 15.0 and samples > 20


def test_fly_mission_refuses_a_broken_file_before_starting_anything(tmp_path):
    broken = tmp_path / "broken.waypoints"
    broken.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t95.0\t8.5\t0\t1\n")
    done = run_example(str(broken))
    assert done.returncode == 1
    assert done.stderr.startswith("fly_mission: ") and "broken.waypoints:2" in done.stderr
    assert "latitude" in done.stderr
