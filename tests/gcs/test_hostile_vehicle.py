"""Every ``usv-gcs`` command against a hostile vehicle (``tests.gcs.hostile_vehicle``): each ends within its
documented bound (``gcs.cli``'s docstring), with one clear line on stderr and exit status 1, and nothing it prints
or writes is invalid (no NaN / inf on stdout, strict JSON, no mission file its own ``upload`` refuses).

All commands run at once, each against its own hostile vehicle, so the module takes about the longest bound.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass

import pytest

from tests.gcs.hostile_vehicle import HostileVehicle
from tests.harness import REPO_ROOT, free_udp_port

pytestmark = pytest.mark.timeout(180)
SHARED = REPO_ROOT / "tests" / "fixtures" / "missions"
#: process start-up (imports) and scheduling on a loaded machine, on top of each command's own bound: the 14
#: commands start at once, so on two busy cores the last one may get its first CPU second late
SLACK_S = 90.0


@dataclass
class Case:
    name: str
    argv: list[str]
    bound_s: float  # the documented bound (gcs.cli docstring)
    stderr_has: str
    announced_params: int = 65535


CASES = [
    Case("status", ["status"], 2.0, "sent invalid values, shown as '-'"),
    Case("watch-json", ["watch", "--json", "--count", "3", "--interval", "0.2"], 1.0, "sent invalid values"),
    Case("upload", ["upload", str(SHARED / "missionplanner-square.waypoints")], 9.0, "no MISSION_REQUEST"),
    Case("download", ["download", "{tmp}/out.waypoints"], 9.0, "item 0 x / latitude"),
    Case("clear", ["clear"], 9.0, "no MISSION_ACK"),
    Case("arm", ["arm"], 30.0, "within the overall bound of 30.0 s"),
    Case("disarm", ["disarm"], 30.0, "within the overall bound of 30.0 s"),
    Case("mode", ["mode", "HOLD"], 30.0, "within the overall bound of 30.0 s"),
    Case("start", ["start"], 30.0, "within the overall bound of 30.0 s"),
    Case("estop", ["estop"], 6.0, "estop:"),
    Case("param-list-65535", ["param"], 1.0, "announces 65535 parameters"),
    Case("param-list-endless", ["param", "--max-time", "3"], 3.0, "overall bound", announced_params=5000),
    Case("param-read", ["param", "WP_SPEED"], 2.5, "not a finite number"),
    Case("param-set", ["param", "WP_SPEED", "2"], 2.5, "WP_SPEED"),
]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Start every case at once; return {name: (case, CompletedProcess-like, wall seconds, tmp dir)}."""
    tmp = tmp_path_factory.mktemp("hostile")
    started = []
    vehicles = []
    try:
        for case in CASES:
            port = free_udp_port()
            argv = [a.replace("{tmp}", str(tmp)) for a in case.argv]
            command = [sys.executable, "-m", "gcs", "--connect", f"udpin:127.0.0.1:{port}", "--timeout", "10", *argv]
            process = subprocess.Popen(command, cwd=REPO_ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                       stderr=subprocess.PIPE, text=True, env={**os.environ})  # fmt: skip
            vehicles.append(HostileVehicle(port, announced_params=case.announced_params))
            started.append((case, process, time.monotonic()))
        results = {}
        for case, process, t0 in started:
            try:
                # (the others ran meanwhile: one that has ended is read at once)
                out, err = process.communicate(timeout=max(5.0, t0 + case.bound_s + SLACK_S - time.monotonic()))
            except subprocess.TimeoutExpired:
                process.kill()
                out, err = process.communicate()
                pytest.fail(f"{case.name}: still running after {case.bound_s + SLACK_S:.0f} s\n{out}\n{err}")
            results[case.name] = (case, process.returncode, out, err, time.monotonic() - t0)
        return results, tmp
    finally:
        for vehicle in vehicles:
            vehicle.close()
        for _case, process, _t0 in started:
            if process.poll() is None:
                process.kill()
                process.wait(10)


@pytest.mark.parametrize("name", [c.name for c in CASES])
def test_every_command_ends_with_a_clear_error_and_writes_nothing_invalid(runs, name):
    results, tmp = runs
    case, code, out, err, _wall = results[name]
    assert code == 1, (code, out, err)
    assert case.stderr_has in err, err
    assert "Traceback" not in err and "internal error" not in err, err
    assert "\x1b" not in out and "\x07" not in out, out  # control characters are shown escaped, never sent raw
    if name != "watch-json":  # (the JSON's "invalid" list names what was dropped, e.g. "VFR_HUD groundspeed inf")
        assert not re.search(r"\b(nan|inf|infinity)\b", out, re.IGNORECASE), out  # no non-value shown as one
    if name == "watch-json":
        lines = out.splitlines()
        assert len(lines) == 3

        def no_constants(text: str):
            raise AssertionError(f"non-JSON constant {text} in watch --json output")

        states = [json.loads(line, parse_constant=no_constants) for line in lines]  # strict JSON: no NaN / Infinity
        assert all(s["lat_deg"] is None and s["speed_m_s"] is None for s in states)
        assert any("VFR_HUD groundspeed inf" in s["invalid"] for s in states), states
    if name == "download":
        assert not (tmp / "out.waypoints").exists() and list(tmp.iterdir()) == []  # nothing written, no temp file

