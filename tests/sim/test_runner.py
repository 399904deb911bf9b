"""The I/O loop's error paths and the CLI's checks of its own flags, in-process (``sim.__main__.main(argv)``).

A bug in the physics or the navigator stops the run loudly and clearly: a STATUSTEXT on every link, one error line
naming the simulated time, mode and exception, the cause's traceback, and exit code 3.
"""

from __future__ import annotations

import socket

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

import sim.__main__ as cli
from sim.clock import Pacer
from sim.config import load_config
from sim.flight_controller import FlightController
from sim.navigator import Navigator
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


def test_an_exception_in_the_boat_step_stops_the_run_and_says_when_and_why(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(cli, "World", BrokenWorld)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        gcs.bind(("127.0.0.1", 0))
        gcs.settimeout(0.2)
        code = cli.main(["--link", f"udpout:127.0.0.1:{gcs.getsockname()[1]}", "--speedup", "50",
                         "--params", str(tmp_path / "p.json"), "--stop-after", "5"])  # fmt: skip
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
    err = capsys.readouterr().err
    assert code == cli.EXIT_SIMULATION == 3
    first = err.splitlines()[0]
    assert first.startswith("usv-sim: error: simulation stopped at 0.5") and "mode HOLD, disarmed" in first, err
    assert "ZeroDivisionError: hull resistance divided by zero" in first
    assert "traceback of the cause" in err and "in step" in err
    assert any(sev == mavlink.MAV_SEVERITY_EMERGENCY and "simulation stopped" in text for sev, text in texts), texts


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
