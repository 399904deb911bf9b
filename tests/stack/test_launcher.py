"""``python -m stack`` as a user runs it: parts started in order and answering, then stopped cleanly on Ctrl-C or
SIGTERM, with no process left and no port held; a part that cannot start is named."""

from __future__ import annotations

import re
import signal
import subprocess
import sys

import httpx
import pytest

from sim.process import free_udp_port, start_sim
from tests.harness import REPO_ROOT, free_tcp_port
from tests.stack.full_stack import Shore
from tests.stack.launcher import Launcher, free_ports_overrides, process_gone, tcp_port_free, udp_port_free
from usvcore.signing import write_new_key


def sets(overrides: list[str]) -> list[str]:
    args: list[str] = []
    for item in overrides:
        args += ["--set", item]
    return args


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_boat_side_alone_starts_the_simulator_and_stops_it_cleanly(tmp_path, signum):
    overrides = free_ports_overrides(tmp_path) + ["companion.enabled=false", "sim.speedup=5"]
    launcher = Launcher("boat", *sets(overrides))
    try:
        assert launcher.wait_for("stack: ready"), launcher.output
        assert "vehicle     simulator, system 1, 3dof boat, speed-up 5" in launcher.output
        assert (tmp_path / "sim-params.json").read_text().count("FS_GCS_ENABLE") == 1
        check = subprocess.run([sys.executable, "-m", "stack", "check-fc", *sets(overrides)], capture_output=True,
                               text=True, timeout=60, stdin=subprocess.DEVNULL, check=False)  # fmt: skip
        assert check.returncode == 0 and "0 error(s)" in check.stdout, check.stdout + check.stderr  # as deployed
        pids = launcher.pids()
        assert set(pids) == {"sim"}
        code = launcher.signal(signum)
        assert code == 0, launcher.output
        assert "stack: stopped sim (exit 0)" in launcher.output and "usv-sim: stopped after" in launcher.output
        assert process_gone(pids["sim"])
        shore = next(o.split("=", 1)[1] for o in overrides if o.startswith("vehicle.shore="))
        companion = next(o.split("=", 1)[1] for o in overrides if o.startswith("vehicle.companion="))
        assert udp_port_free(shore) and udp_port_free(companion)
    finally:
        launcher.close()


def test_a_part_that_fails_to_start_stops_the_stack_with_its_reason(tmp_path):
    overrides = free_ports_overrides(tmp_path) + ["companion.enabled=false", "sim.settings.vessel.mass_kg=-1"]
    launcher = Launcher("boat", *sets(overrides))
    try:
        code = launcher.process.wait(120)
        assert code == 1, launcher.output
        assert "stack: error: sim exited with code 2 before it answered" in launcher.output
        assert "vessel.mass_kg" in launcher.output  # the simulator's own error line, relayed
    finally:
        launcher.close()


def test_a_state_directory_that_cannot_be_made_is_named(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    launcher = Launcher("shore", *sets([*free_ports_overrides(blocker / "state"), "stack.signing=false"]))
    assert launcher.process.wait(60) == 1
    launcher.close()
    assert f"stack: error: shore: cannot prepare {blocker / 'state'}: Not a directory" in launcher.output
    signed = Launcher("shore", *sets(free_ports_overrides(blocker / "state")))  # the key is made there first
    assert signed.process.wait(60) == 1
    signed.close()
    assert (f"stack: error: {blocker / 'state' / 'mavlink-signing.key'}: cannot make the signing key file "
            f"({blocker / 'state'}: Not a directory)") in signed.output


def test_bad_config_is_one_line_and_exit_2(tmp_path):
    launcher = Launcher("--set", "shore.port=99999")
    assert launcher.process.wait(60) == 2
    launcher.close()
    assert launcher.output.strip() == ("stack: error: override 'shore.port=99999': shore.port = 99999 is out of "
                                       "range: allowed [1, 65535]")  # fmt: skip


def test_the_readmes_first_command_serves_the_app_with_the_boat_and_companion_connected(tmp_path):
    """What `make run` runs (python -m stack with deploy/sim.toml), on free ports: the printed address answers,
    the printed first-run token logs in, the vehicle and the companion are connected; Ctrl-C leaves nothing."""
    overrides = free_ports_overrides(tmp_path)
    launcher = Launcher(*sets(overrides))
    try:
        assert launcher.wait_for("Ctrl-C stops everything", timeout_s=180.0), launcher.output
        url = re.search(r"shore app   (http://127\.0\.0\.1:\d+)   <- open this in a browser", launcher.output)
        token = re.search(r"login       usv-shore: no user yet\. First-run token \(shown once\): (\S+)",
                          launcher.output)  # fmt: skip
        assert url and token, launcher.output
        page = httpx.get(url[1] + "/", timeout=30.0)
        assert page.status_code == 200 and "text/html" in page.headers["content-type"]
        shore = Shore(url[1])
        try:
            shore.setup_admin(token[1])
            state = shore.wait_vehicle(lambda v: v["link"]["state"] == "connected" and v["lat_deg"] is not None and
                                       v["companion"]["present"], 60.0, "vehicle and companion connected")  # fmt: skip
            assert state["system_id"] == 1 and state["companion"]["backend"] == "yaw-rate"
        finally:
            shore.close()
        pids = launcher.pids()
        assert set(pids) == {"sim", "companion", "shore"}
        assert launcher.signal(signal.SIGINT) == 0, launcher.output
        # uvicorn shuts down on SIGTERM, then re-raises it: SIGTERM is the shore app's clean exit
        assert re.search(r"stack: stopped shore \((exit 0|SIGTERM)\), companion \(exit 0\), sim \(exit 0\)",
                         launcher.output), launcher.output
        assert all(process_gone(pid) for pid in pids.values())
        ports = dict(item.split("=", 1) for item in overrides)
        assert udp_port_free(ports["vehicle.shore"]) and udp_port_free(ports["vehicle.companion"])
        assert tcp_port_free(int(ports["shore.port"])) and tcp_port_free(int(ports["shore.stop_port"]))
    finally:
        launcher.close()


def test_boat_and_shore_sides_started_apart_against_a_flight_controller(tmp_path):
    """The real-boat deployment (deploy/rover.example.toml), its addresses pointed at a simulator started on its
    own with the deployment's signing key: `stack boat` starts only the companion, `stack shore` only the shore app,
    each given the key file (as copied to both machines), and they meet through the FC, signed."""
    fc_shore, fc_companion = free_udp_port(), free_udp_port()
    rover = str(REPO_ROOT / "deploy" / "rover.example.toml")
    port = free_tcp_port()
    key = tmp_path / "boat.key"
    write_new_key(key)
    with start_sim([f"udpin:127.0.0.1:{fc_shore}", f"udpin:127.0.0.1:{fc_companion}"], speedup=5.0,
                   extra_args=["--signing-key", str(key)]):  # fmt: skip
        boat = Launcher("boat", "--config", rover, *sets([f"stack.state_dir={tmp_path / 'boat'}",
                                                          f"stack.signing_key={key}",
                                                          f"vehicle.companion=udpout:127.0.0.1:{fc_companion}"]))
        shore_side = Launcher("shore", "--config", rover, *sets([
            f"stack.state_dir={tmp_path / 'shore'}", f"stack.signing_key={key}",
            f"vehicle.shore=udpout:127.0.0.1:{fc_shore}", "shore.host=127.0.0.1", f"shore.port={port}",
            f"shore.stop_port={free_tcp_port()}"]))  # fmt: skip
        try:
            assert boat.wait_for("Ctrl-C stops everything", 120.0), boat.output
            assert shore_side.wait_for("Ctrl-C stops everything", 120.0), shore_side.output
            assert set(boat.pids()) == {"companion"} and set(shore_side.pids()) == {"shore"}
            assert "vehicle     flight controller, system 1" in boat.output
            token = re.search(r"First-run token \(shown once\): (\S+)", shore_side.output)
            assert token, shore_side.output
            shore = Shore(f"http://127.0.0.1:{port}")
            try:
                shore.setup_admin(token[1])
                state = shore.wait_vehicle(
                    lambda v: v["link"]["state"] == "connected" and v["companion"]["present"], 60.0,
                    "the shore app sees the boat and its companion")  # fmt: skip
                assert state["signed"] is True
            finally:
                shore.close()
            assert boat.signal(signal.SIGTERM) == 0 and shore_side.signal(signal.SIGTERM) == 0
        finally:
            boat.close()
            shore_side.close()
