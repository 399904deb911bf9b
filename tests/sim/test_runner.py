"""The I/O loop's error paths and the CLI's checks of its own flags, in-process (``sim.__main__.main(argv)``).

A bug in the physics or the navigator is reported on stderr with the state that caused it, and the boat is disarmed
in HOLD with a STATUSTEXT on every link while the vehicle keeps answering; the run's exit code is then 3. Physics
that keep failing in that safe state stop the run, naming the simulated time, mode and exception.
"""

from __future__ import annotations

import socket

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

import sim.__main__ as cli
import sim.world
from sim.clock import Pacer
from sim.config import load_config
from sim.flight_controller import FlightController
from sim.modes import Mode
from sim.navigator import Activity, Navigator
from sim.params import ParamStore
from sim.routing import Router
from sim.runner import Runner
from sim.world import World
from tests.harness import free_udp_port


class BrokenWorld(World):
    """A world whose physics raise after 0.5 s of simulated time."""

    def step(self, command, dt):
        if self.time_s >= 0.5:
            raise ZeroDivisionError("hull resistance divided by zero")
        super().step(command, dt)


def _run_cli_collecting_statustext(argv: list[str]) -> tuple[int, list[tuple[int, str]]]:
    """``usv-sim`` in-process with one udpout link to a socket here; the exit code and every STATUSTEXT sent."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        gcs.bind(("127.0.0.1", 0))
        gcs.settimeout(0.2)
        code = cli.main(["--link", f"udpout:127.0.0.1:{gcs.getsockname()[1]}", *argv])
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        texts = []
        try:
            while True:
                for msg in parser.parse_buffer(gcs.recv(65536)) or []:
                    if msg.get_type() == "STATUSTEXT":
                        texts.append((msg.severity, msg.text))
        except TimeoutError:
            pass
    return code, texts


def test_physics_that_keep_raising_stop_the_run_and_say_when_and_why(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(sim.world, "World", BrokenWorld)  # the CLI imports the world when a run starts
    code, texts = _run_cli_collecting_statustext(
        ["--speedup", "50", "--params", str(tmp_path / "p.json"), "--stop-after", "5"]
    )
    err = capsys.readouterr().err
    assert code == cli.EXIT_SIMULATION == 3
    first = err.splitlines()[0]
    assert first.startswith("usv-sim: STEP ERROR #1: the boat's step raised ZeroDivisionError"), err
    assert "state: t=0.50 s simulated, mode HOLD, disarmed" in err and "in step" in err
    stop = next(line for line in err.splitlines() if line.startswith("usv-sim: error: simulation stopped at 0.5"))
    assert "mode HOLD, disarmed" in stop and "hull resistance divided by zero" in stop
    assert "traceback of the cause" in err
    assert any(sev == mavlink.MAV_SEVERITY_CRITICAL and "Internal error, disarmed in HOLD" in text
               for sev, text in texts), texts  # fmt: skip
    assert any(sev == mavlink.MAV_SEVERITY_EMERGENCY and "simulation stopped" in text for sev, text in texts), texts


class BrokenNavigator(Navigator):
    """A navigator with a bug that shows once the boat is armed and moving."""

    def update(self, meas, params=None):
        if self.activity is Activity.STATION:
            raise ZeroDivisionError("a guidance gain divided by zero")
        return super().update(meas, params)


def test_a_navigator_bug_disarms_in_hold_says_so_and_the_vehicle_keeps_running(tmp_path, capsys):
    """The step fails once: the report names the state, the boat is disarmed in HOLD with a STATUSTEXT, the loop
    goes on stepping (the simulated time advances) and answering."""
    world = World(load_config())
    sent: list = []
    fc = FlightController(world, BrokenNavigator(world.frame), ParamStore(tmp_path / "p.json"),
                          send=lambda link, msg: sent.append(msg), link_count=1)  # fmt: skip
    runner = Runner(fc, [], Router(1), Pacer(1000.0))
    assert fc.set_mode(Mode.GUIDED).result == mavlink.MAV_RESULT_ACCEPTED
    fc.armed = True
    for _ in range(20):
        runner.turn()
    assert runner.stats.step_errors == 1 and not fc.armed and fc.mode is Mode.HOLD
    assert fc.time_s > 0.5  # kept stepping after the failure
    err = capsys.readouterr().err
    assert err.startswith("usv-sim: STEP ERROR #1: the boat's step raised ZeroDivisionError: a guidance gain")
    assert "mode GUIDED, armed" in err and "activity STATION" in err
    text = "".join(m.text for m in sent if m.get_type() == "STATUSTEXT")  # chunks of 50 characters
    assert "Internal error, disarmed in HOLD: ZeroDivisionError: a guidance gain divided by zero" in text


def test_a_message_handler_bug_is_logged_with_its_sender_and_the_loop_goes_on(tmp_path, capsys):
    """Unlike a bug in the boat's step, a bug triggered by one received message only costs that message."""
    world = World(load_config())
    fc = FlightController(world, Navigator(world.frame), ParamStore(tmp_path / "p.json"), send=lambda *_: None,
                          link_count=1)  # fmt: skip
    runner = Runner(fc, [], Router(1), Pacer(10.0))

    def broken(link, msg):
        raise KeyError("no such thing")

    fc.handle = broken
    codec = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    msg = mavlink.MAVLink(None).parse_buffer(mavlink.MAVLink_param_request_list_message(1, 1).pack(codec))[0]
    runner._handle(0, msg)
    assert runner.stats.handler_errors == 1
    err = capsys.readouterr().err
    assert "usv-sim: error handling PARAM_REQUEST_LIST from 255/190" in err and "KeyError: 'no such thing'" in err
    runner.turn()  # and the loop still turns
    assert runner.stats.turns == 1


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--speedup", "0"], "--speedup"),
        (["--link", "udpin:127.0.0.1:notaport"], "notaport"),
        (["--link", "carrier-pigeon:1"], "unknown kind"),
        (["--home", "95,10"], "--home"),
        (["--set", "vessel.no_such_key=1"], "no_such_key"),
        (["--frobnicate"], "--frobnicate"),
        (["--max-requested-hz", "nan"], "--max-requested-hz 'nan': expected wall Hz in (0, 100000]"),
        (["--max-stream-hz", "0"], "--max-stream-hz '0'"),
        (["--truth-hz", "-1"], "--truth-hz '-1'"),
        (["--stop-after", "nan"], "--stop-after 'nan'"),
        (["--stop-after", "-1"], "--stop-after '-1'"),
        (["--params", "/"], "is a directory"),
        (["--mission-timeout", "0"], "--mission-timeout '0'"),
        (["--seed", "abc"], "--seed"),
        (["--config", "/no/such/config.toml"], "/no/such/config.toml"),
        (["--signing-key", "/no/such/key"], "/no/such/key"),
        (["--set", "environment.current_speed_m_s=fast"], "current_speed_m_s"),
    ],
)
def test_bad_flags_give_one_error_line_naming_the_flag_and_exit_2(args, needle, capsys):
    assert cli.main(["--link", f"udpin:127.0.0.1:{free_udp_port()}", *args]) == cli.EXIT_USAGE
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("usv-sim: error:") and needle in lines[0], lines


def test_a_reported_step_error_fails_the_test_that_ran_the_simulator():
    """The simulator survives a bug in its step, so CI must learn of it from the log: ``start_sim`` checks it."""
    import subprocess
    import sys

    from sim.process import STEP_ERROR_PREFIX, SimProcess, SimStepError, check_no_step_errors

    code = f"import sys; print({STEP_ERROR_PREFIX + ' #1: ZeroDivisionError'!r}, file=sys.stderr)"
    command = [sys.executable, "-c", code]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sim = SimProcess(process, command)
    process.wait(60)  # it has printed and exited; stop() then only joins the pipe readers
    sim.stop()
    with pytest.raises(SimStepError, match="reported a failed step"):
        check_no_step_errors(sim)
    clean = [sys.executable, "-c", "pass"]
    quiet = SimProcess(subprocess.Popen(clean, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True), clean)
    quiet.process.wait(60)
    quiet.stop()
    check_no_step_errors(quiet)  # nothing reported: no error
