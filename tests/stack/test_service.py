"""The systemd units (``python -m stack install-service``): one template, the checked-in examples equal to it,
``systemd-analyze verify`` clean, bad input refused with exit 2, and the unit's ExecStart starting the boat side
against the simulator and stopping on the unit's KillSignal."""

from __future__ import annotations

import contextlib
import os
import pwd
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from gcs import Connection
from gcs.statustext import StatusTextJoiner
from sim.process import free_udp_port, start_sim, wait_until
from stack.config import DEFAULT_CONFIG_PATH, load_config
from stack.service import SERIAL_GROUP, UnitError, device_unit, render_unit, unit_settings
from tests.harness import REPO_ROOT
from tests.stack.launcher import Launcher

DEPLOY = DEFAULT_CONFIG_PATH.parent
ROVER = DEPLOY / "rover.example.toml"
#: the install the checked-in units in deploy/systemd/ are written for (README's real-boat guide)
EXAMPLE = {"python": "/opt/usv/.venv/bin/python", "config_path": "/opt/usv/deploy/my-boat.toml",
           "working_dir": "/opt/usv", "user": "usv", "group": "usv"}  # fmt: skip
ANALYZE = shutil.which("systemd-analyze")


def example_unit(side: str) -> str:
    return render_unit(unit_settings(load_config(ROVER), side, **EXAMPLE))


def directives(text: str) -> dict[str, list[str]]:
    found: dict[str, list[str]] = {}
    for line in text.splitlines():
        if "=" in line and not line.startswith("#"):
            key, value = line.split("=", 1)
            found.setdefault(key, []).append(value)
    return found


def stack_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "stack", *args], capture_output=True, text=True, timeout=60,
                          stdin=subprocess.DEVNULL, cwd=cwd, check=False)  # fmt: skip


@pytest.mark.parametrize("side", ["boat", "shore"])
def test_the_checked_in_units_are_the_template_rendered_for_the_example_install(side):
    path = DEPLOY / "systemd" / f"usv-{side}.service"
    assert path.read_text() == example_unit(side), f"regenerate: {sys.executable} -m tests.stack.test_service"


def test_the_boat_unit_waits_for_the_fc_wire_and_restarts_with_a_limit():
    d = directives(example_unit("boat"))
    assert d["ExecStart"] == ["/opt/usv/.venv/bin/python -m stack boat --config /opt/usv/deploy/my-boat.toml"]
    assert d["BindsTo"] == ["dev-ttyAMA0.device"]  # rover.example.toml: companion = "/dev/ttyAMA0,921600"
    assert d["After"] == ["network-online.target dev-ttyAMA0.device"] and d["Wants"] == ["network-online.target"]
    assert d["WantedBy"] == ["multi-user.target dev-ttyAMA0.device"]
    assert (d["User"], d["Group"], d["SupplementaryGroups"]) == (["usv"], ["usv"], ["dialout"])
    assert d["Restart"] == ["on-failure"] and d["RestartPreventExitStatus"] == ["2"]
    assert int(d["RestartSec"][0]) > 0 and int(d["StartLimitBurst"][0]) > 1 and int(d["StartLimitIntervalSec"][0]) > 0
    assert d["ReadWritePaths"] == ["/opt/usv/out/stack"] and d["ProtectSystem"] == ["strict"]
    assert d["KillMode"] == ["mixed"] and d["KillSignal"] == ["SIGTERM"]
    assert "PrivateDevices" not in d  # the serial device must stay visible
    assert "RestartSteps" not in d  # systemd 254+; Debian 12 has 252
    # the companion's real-time scheduling (usvcore.priority.take_realtime), and no other capability
    assert d["AmbientCapabilities"] == ["CAP_SYS_NICE"] and d["CapabilityBoundingSet"] == ["CAP_SYS_NICE"]


def test_the_shore_unit_follows_its_radio_and_writes_its_database_directory(tmp_path):
    d = directives(example_unit("shore"))
    assert d["BindsTo"] == ["dev-ttyUSB0.device"] and d["ExecStart"][0].endswith("-m stack shore --config "
                                                                                 "/opt/usv/deploy/my-boat.toml")
    # the stop process's higher CPU priority (usvcore.priority.raise_priority), and no other capability
    assert d["AmbientCapabilities"] == ["CAP_SYS_NICE"] and d["CapabilityBoundingSet"] == ["CAP_SYS_NICE"]
    config = load_config(ROVER, ["shore.db=/srv/usv/shore.db", "vehicle.shore=udpin:0.0.0.0:14550"])
    d = directives(render_unit(unit_settings(config, "shore", **EXAMPLE)))
    assert d["ReadWritePaths"] == ["/opt/usv/out/stack /srv/usv"]
    assert "BindsTo" not in d and d["PrivateDevices"] == ["yes"] and d["After"] == ["network-online.target"]


def test_the_stop_timeout_covers_every_part_stopping_in_turn():
    boat_sim = unit_settings(load_config(DEFAULT_CONFIG_PATH), "boat", **EXAMPLE)  # simulator + companion
    boat = unit_settings(load_config(ROVER), "boat", **EXAMPLE)  # companion only
    assert boat_sim.parts == 2 and boat.parts == 1
    assert boat_sim.stop_timeout_s > boat.stop_timeout_s >= 20  # SIGTERM wait + output join, per part


def test_bad_settings_are_named():
    config = load_config(ROVER)
    cases = {
        "side 'both'": {"side": "both"},
        "a unit file path must be absolute": {"side": "boat", "config_path": "/opt/my boat.toml"},
        "private /tmp": {"side": "boat", "working_dir": "/tmp/usv"},
        "is not a name systemd accepts": {"side": "boat", "user": "Bad User"},
    }
    for fragment, change in cases.items():
        with pytest.raises(UnitError, match=fragment.replace("(", r"\(")):
            unit_settings(config, **{**EXAMPLE, **change})
    with pytest.raises(UnitError, match="nothing to start"):
        unit_settings(load_config(ROVER, ["companion.enabled=false"]), "boat", **EXAMPLE)


@pytest.mark.parametrize("path", ["/dev/ttyAMA0", "/dev/serial/by-id/usb-FTDI_FT232R_A1-if00-port0", "/dev/tty.x"])
def test_device_units_are_named_as_systemd_escapes_them(path):
    if shutil.which("systemd-escape") is None:
        pytest.skip("systemd-escape is not installed (Debian package systemd)")
    expected = subprocess.run(["systemd-escape", "--path", "--suffix=device", path], capture_output=True, text=True,
                              check=True, timeout=30).stdout.strip()  # fmt: skip
    assert device_unit(path) == expected


def verify(paths: list[Path]) -> subprocess.CompletedProcess[str]:
    assert ANALYZE is not None
    # --man=no: the units name no man pages; the example user and device need not exist on this machine
    return subprocess.run([ANALYZE, "verify", "--man=no", *map(str, paths)], capture_output=True, text=True,
                          timeout=120, check=False)  # fmt: skip


@pytest.mark.skipif(ANALYZE is None, reason="systemd-analyze is not installed (apt-get install -y systemd)")
def test_the_units_pass_systemd_analyze_verify(tmp_path):
    checked_in = sorted((DEPLOY / "systemd").glob("*.service"))
    assert [p.name for p in checked_in] == ["usv-boat.service", "usv-shore.service"]
    here = []  # verify checks that ExecStart's program exists: the example's /opt/usv venv is not on this machine
    for path in checked_in:
        here.append(tmp_path / path.name)
        here[-1].write_text(path.read_text().replace(EXAMPLE["python"], sys.executable))
    result = verify(here)
    assert result.returncode == 0 and not (result.stdout + result.stderr).strip(), result.stdout + result.stderr
    broken = tmp_path / "usv-broken.service"  # the check can fail: a typo is caught
    broken.write_text(here[0].read_text().replace("Restart=on-failure", "Restart=on-failiure"))
    result = verify([broken])
    assert "on-failiure" in result.stdout + result.stderr, result.stdout + result.stderr


def _test_user() -> Iterator[str]:
    """A user to run the service as: a fresh unprivileged one when running as root, else whoever runs the tests."""
    if os.getuid() != 0:
        yield pwd.getpwuid(os.getuid()).pw_name
        return
    if shutil.which("useradd") is None:
        pytest.skip("running as root without useradd: no unprivileged user to run the service as")
    name = f"usvt{os.getpid() % 100000}"
    subprocess.run(["useradd", "--no-create-home", "--shell", "/usr/sbin/nologin", "--groups", SERIAL_GROUP, name],
                   check=True, timeout=60, capture_output=True)  # fmt: skip
    try:
        yield name
    finally:
        subprocess.run(["userdel", name], check=False, timeout=60, capture_output=True)


@pytest.fixture
def test_user() -> Iterator[str]:
    yield from _test_user()


@pytest.fixture
def install_dir(test_user) -> Iterator[Path]:
    """A directory outside /tmp (the service's /tmp is private) the test user can read, with a state directory
    it owns."""
    base = REPO_ROOT / "out"
    if str(base.resolve()).startswith(("/tmp/", "/var/tmp/")):  # a checkout under /tmp (a CI clone may be)
        base = Path.home() / ".cache" / "usv-service-tests"
    base.mkdir(parents=True, exist_ok=True)
    root = Path(tempfile.mkdtemp(prefix="service-", dir=base))
    try:
        root.chmod(0o755)
        (root / "state").mkdir()
        entry = pwd.getpwnam(test_user)
        if os.getuid() == 0:
            os.chown(root / "state", entry.pw_uid, entry.pw_gid)
        yield root
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_install_service_refuses_bad_input_with_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[shore]\nport = 0\n")
    user = "root" if os.getuid() != 0 else "nobody-such-user-here"
    cases = [
        (["install-service", "both"], "install-service 'both': expected one of boat, shore"),
        (["install-service"], "install-service None: expected one of boat, shore"),
        (["install-service", "boat", "--config", str(bad)], "shore.port = 0 is out of range"),
        (["install-service", "boat", "--config", str(tmp_path / "none.toml")], "cannot read deployment config"),
        (["install-service", "boat", "--user", "nobody-such-user-here"], "--user 'nobody-such-user-here': no such"),
        (["install-service", "boat", "--set", "shore.port=8080"], "takes no --set"),
        (["boat", "--user", user], "for install-service only"),
    ]
    if os.getuid() == 0:
        cases.append((["install-service", "boat"], "you run this as root: the service runs as an unprivileged user"))
    else:
        cases.append((["install-service", "boat", "--user", "root"], "--user 'root' is root"))
    for args, fragment in cases:
        result = stack_cli(*args, "--out", str(tmp_path / "out"))
        assert result.returncode == 2, (args, result.stdout, result.stderr)
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("stack: error: ") and fragment in lines[0], (args, lines)
    assert not (tmp_path / "out").exists()  # nothing written


def _unit_command(unit: Path) -> tuple[list[str], Path]:
    d = directives(unit.read_text())
    assert "%" not in d["ExecStart"][0] and "$" not in d["ExecStart"][0]  # nothing systemd would expand
    return shlex.split(d["ExecStart"][0]), Path(d["WorkingDirectory"][0])


@contextlib.contextmanager
def _shore_texts(port: int) -> Iterator[list[str]]:
    """The STATUSTEXT lines the shore side of the simulator hears from the companion (component 191)."""
    texts: list[str] = []
    joiner = StatusTextJoiner()

    def on_text(msg) -> None:  # noqa: ANN001 - a pymavlink message
        line = joiner.feed(msg)
        if line is not None and msg.get_srcComponent() == 191:
            texts.append(line)

    with Connection(f"udpout:127.0.0.1:{port}") as conn:
        conn.subscribe(on_text, {"STATUSTEXT"})
        yield texts


def _runs_as(user: str) -> str | None:
    """Why ``user`` cannot run this interpreter (e.g. it lives under a mode-700 /root), or None."""
    if os.getuid() != 0:
        return None
    try:
        probe = subprocess.run([sys.executable, "-c", "import stack"], user=user, capture_output=True, text=True,
                               timeout=60, check=False, cwd="/")  # fmt: skip
    except OSError as exc:  # e.g. the interpreter under /root, mode 700
        return f"{sys.executable} cannot be run by an unprivileged user here: {exc}"
    return None if probe.returncode == 0 else f"{sys.executable} is not usable by {user}: {probe.stderr.strip()}"


@pytest.mark.parametrize("as_unit_user", [True, False], ids=["as-the-units-user", "as-root"])
def test_the_units_command_line_starts_the_boat_side_against_the_simulator(install_dir, test_user, as_unit_user):
    """install-service for a boat whose FC is the simulator (over UDP, as a boat on its network): the unit's
    ExecStart, run in its WorkingDirectory as the unit's user (and, under root, also as root: the same command line
    where an unprivileged user cannot reach this machine's interpreter), starts the companion, which announces itself
    disengaged through the FC; SIGTERM (the unit's KillSignal, to the launcher only: KillMode=mixed) stops it with
    exit 0 well within TimeoutStopSec."""
    if as_unit_user:
        why = _runs_as(test_user)
        if why is not None:
            pytest.skip(why)
    elif os.getuid() != 0:
        pytest.skip("not root: the unit's user is whoever runs the tests (the other case)")
    runner = test_user if as_unit_user else pwd.getpwuid(os.getuid()).pw_name
    shore_port, companion_port = free_udp_port(), free_udp_port()
    config = install_dir / "boat.toml"
    # the simulator this test starts is unsigned: so is this boat side (signing has its own tests)
    config.write_text(f'[stack]\nstate_dir = "state"\nsigning = false\n[sim]\nenabled = false\n[vehicle]\n'
                      f'companion = "udpout:127.0.0.1:{companion_port}"\nshore = "udpout:127.0.0.1:{shore_port}"\n')
    config.chmod(0o644)
    written = stack_cli("install-service", "boat", "--user", test_user, "--config", str(config), "--out",
                        str(install_dir / "units"), cwd=install_dir)  # fmt: skip
    assert written.returncode == 0, written.stdout + written.stderr
    unit = install_dir / "units" / "usv-boat.service"
    assert f"sudo cp {unit} /etc/systemd/system/" in written.stdout and "systemctl enable --now usv-boat" in \
        written.stdout  # fmt: skip
    d = directives(unit.read_text())
    assert d["ReadWritePaths"] == [str(install_dir / "state")] and d["User"] == [test_user]
    if ANALYZE is not None:
        result = verify([unit])
        assert result.returncode == 0 and not (result.stdout + result.stderr).strip(), result.stdout + result.stderr
    command, cwd = _unit_command(unit)
    assert cwd == install_dir and command[0] == os.path.abspath(sys.executable)
    groups = [SERIAL_GROUP] if os.getuid() == 0 else []  # SupplementaryGroups (only root may set groups)
    links = [f"udpin:127.0.0.1:{shore_port}", f"udpin:127.0.0.1:{companion_port}"]
    with start_sim(links, speedup=5) as _sim, _shore_texts(shore_port) as texts:
        launcher = Launcher(command=command, cwd=cwd, user=runner if os.getuid() == 0 else None, groups=groups)
        try:
            assert launcher.wait_for("stack: ready", 120.0), launcher.output
            said = wait_until(lambda: any("started: standby, not steering" in t for t in texts), 60.0)
            assert said, (texts, launcher.output)
            logs = install_dir / "state" / "companion"
            assert logs.is_dir() and logs.stat().st_uid == pwd.getpwnam(runner).pw_uid
            code = launcher.signal(signal.SIGTERM, timeout_s=float(d["TimeoutStopSec"][0]))
            assert code == 0, launcher.output
            assert "stack: stopped companion (exit 0)" in launcher.output, launcher.output
        finally:
            launcher.close()


def _write_examples() -> None:
    for side in ("boat", "shore"):
        (DEPLOY / "systemd" / f"usv-{side}.service").write_text(example_unit(side))


if __name__ == "__main__":  # regenerate deploy/systemd/ from the template
    _write_examples()

