"""``python -m stack check-fc`` against the simulator as a real process (it serves the parameter protocol)."""

from __future__ import annotations

import json
import subprocess
import sys

from sim.process import free_udp_port, start_sim

#: these simulators run unsigned: the parameter rules are what is checked here (tests/stack/test_signing.py: keys)
UNSIGNED = ("--set", "stack.signing=false")


def check_fc(*args: str, timeout_s: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "stack", "check-fc", *args], capture_output=True, text=True,
                          timeout=timeout_s, stdin=subprocess.DEVNULL, check=False)  # fmt: skip


def test_the_simulators_defaults_lack_the_gcs_failsafe(tmp_path):
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], params=tmp_path / "params.json"):
        done = check_fc("--fc", f"udpout:127.0.0.1:{port}", *UNSIGNED)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "error   FS_GCS_ENABLE = 0: GCS failsafe off" in done.stdout
    assert "ok      SYSID_MYGCS = 255" in done.stdout and "1 error(s)" in done.stdout


def test_the_deployments_parameters_pass_and_a_wrong_one_is_named(tmp_path):
    params = tmp_path / "params.json"
    params.write_text(json.dumps({"version": 1, "params": {"FS_GCS_ENABLE": 1, "FS_ACTION": 2,
                                                           "RC_OVERRIDE_TIME": -1}}))  # fmt: skip
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], params=params):
        good = check_fc("--fc", f"udpout:127.0.0.1:{port}", *UNSIGNED)
        steering = check_fc("--fc", f"udpout:127.0.0.1:{port}", *UNSIGNED, "--set", "companion.backend=steering")
    assert good.returncode == 0, good.stdout + good.stderr
    assert "0 error(s)" in good.stdout and "FS_ACTION = 2: the failsafe switches to Hold" in good.stdout
    assert "warning signing = 0: MAVLink links UNSIGNED: anyone on the radio can command the boat" in good.stdout
    assert steering.returncode == 1
    assert "error   RC_OVERRIDE_TIME = -1: overrides never time out" in steering.stdout


def test_no_flight_controller_and_bad_flags_are_said_plainly():
    silent = check_fc("--fc", f"udpout:127.0.0.1:{free_udp_port()}", "--timeout", "1", *UNSIGNED)
    assert silent.returncode == 1 and "no HEARTBEAT from vehicle 1" in silent.stderr
    bad = check_fc("--fc", "nowhere")
    assert bad.returncode == 2 and "stack: error: --fc = 'nowhere' is not a connection" in bad.stderr
    bad = check_fc("--timeout", "-1")
    assert bad.returncode == 2 and "--timeout -1.0: expected seconds" in bad.stderr
