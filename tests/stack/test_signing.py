"""MAVLink 2 signing as the stack sets it up by default: real simulator, companion and shore app processes on
loopback, and a stranger on the flight controller's shore link (a raw UDP socket with its own MAVLink codec), as
anyone in range of the radio would be."""

from __future__ import annotations

import re
import signal
import socket
import subprocess
import sys
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.connection import Connection, Message
from sim.process import free_udp_port, start_sim
from stack.parts import PROBE_SYSTEM_ID
from tests.harness import REPO_ROOT
from tests.stack.full_stack import Observer, Shore, deploy_config, first_run_token, running
from tests.stack.launcher import Launcher, free_ports_overrides
from tests.stack.test_launcher import sets
from usvcore.signing import fingerprint, load_signing_key, signing_timestamp

M = mavlink
STRANGER_ID = 42
ARM = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0)  # forced


class Stranger:
    """A MAVLink system of its own on the FC's shore address: sends what it is told, signed only with a key."""

    def __init__(self, connection: str, key: bytes | None = None) -> None:
        host, port = connection.rsplit(":", 2)[1:]
        self.address = (host, int(port))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = M.MAVLink(None, srcSystem=STRANGER_ID, srcComponent=M.MAV_COMP_ID_MISSIONPLANNER)
        if key is not None:
            self.mav.signing.secret_key, self.mav.signing.sign_outgoing = key, True
            self.mav.signing.link_id, self.mav.signing.timestamp = 3, signing_timestamp(time.time())
        self.heard = M.MAVLink(None)  # no key: reads what comes back, signed or not
        self.heard.robust_parsing = True

    def send(self, msg: Message) -> bytes:
        frame = bytes(msg.pack(self.mav))
        self.raw(frame)
        return frame

    def raw(self, frame: bytes) -> None:
        self.sock.sendto(frame, self.address)

    def acks(self) -> list[Message]:
        """Every COMMAND_ACK sent back to us so far."""
        found: list[Message] = []
        while True:
            try:
                data = self.sock.recv(65536)
            except BlockingIOError:
                return found
            for msg in self.heard.parse_buffer(data) or ():
                if msg.get_type() == "COMMAND_ACK" and msg.target_system == STRANGER_ID:
                    found.append(msg)

    def close(self) -> None:
        self.sock.close()


def _armed_after(observer: Observer, since: float, beats: int = 3, timeout_s: float = 30.0) -> list[bool]:
    """The armed flag of the FC's HEARTBEATs heard after ``since`` (time.monotonic), once ``beats`` have come."""
    snap = observer.wait(lambda s: sum(at > since for at, _mode, _armed in s["modes"]) >= beats, timeout_s,
                         f"{beats} HEARTBEATs of the FC")  # fmt: skip
    return [armed for at, _mode, armed in snap["modes"] if at > since]


def _send_between_beats(observer: Observer, send, times: int = 3) -> float:
    """Send ``times`` times, each after the FC's next HEARTBEAT; the instant of the first send."""
    first = time.monotonic()
    for _ in range(times):
        send()
        _armed_after(observer, time.monotonic(), beats=1)
    return first


def test_with_the_stacks_defaults_a_strangers_arm_and_a_replay_do_nothing_and_the_apps_commands_work(tmp_path):
    config = deploy_config(tmp_path)
    key_file = config.signing_key_path
    assert key_file is not None and key_file.parent == tmp_path, "signing is the default, the key in the state dir"
    output: list[str] = []
    with running(config, echo=output.append):
        assert oct(key_file.stat().st_mode & 0o777) == "0o600"
        key = load_signing_key(key_file)
        assert key.hex() not in "\n".join(output)
        observer = Observer(config.vehicle.shore, key_file)
        shore = Shore(config.shore_url)
        stranger, holder = Stranger(config.vehicle.shore), Stranger(config.vehicle.shore, key)
        try:
            shore.setup_admin(first_run_token("\n".join(output)))
            state = shore.wait_vehicle(lambda v: v["link"]["state"] == "connected" and v["lat_deg"] is not None, 60.0,
                                       "the shore app hears the boat")  # fmt: skip
            assert state["signed"] is True and state["armed"] is False

            # a stranger without the key: its forced arm, sent three times, is dropped unanswered
            since = _send_between_beats(observer, lambda: (stranger.send(M.MAVLink_heartbeat_message(
                M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)), stranger.send(ARM)))  # fmt: skip
            assert not any(_armed_after(observer, since)), "an unsigned arm armed the boat"
            assert stranger.acks() == [], "the FC answered an unsigned command"

            # one who has the key (another system): its signed arm works; recorded and sent again, it does not
            since = time.monotonic()
            recorded = holder.send(ARM)
            observer.wait(lambda s: any(armed for at, _m, armed in s["modes"] if at > since), 30.0,
                          "the boat armed by a signed arm")  # fmt: skip
            shore.command("disarm")  # the app's own command, signed by the app
            shore.wait_vehicle(lambda v: v["armed"] is False, 30.0, "disarmed through the app")
            since = _send_between_beats(observer, lambda: holder.raw(recorded))
            assert not any(_armed_after(observer, since)), "a replayed signed arm armed the boat"

            shore.command("arm")
            shore.wait_vehicle(lambda v: v["armed"] is True, 30.0, "armed through the app")
            shore.command("disarm")
            state = shore.wait_vehicle(lambda v: v["armed"] is False, 30.0, "disarmed through the app")
            assert state["signed"] is True
        finally:
            stranger.close()
            holder.close()
            shore.close()
            observer.close()


def test_unsigned_is_named_loudly_and_then_a_strangers_arm_does_arm_the_boat(tmp_path):
    """The other side of the test above: with ``stack.signing = false`` the same stranger arms the boat."""
    overrides = [*free_ports_overrides(tmp_path), "companion.enabled=false", "stack.signing=false"]
    launcher = Launcher("boat", *sets(overrides))
    try:
        assert launcher.wait_for("Ctrl-C stops everything", 120.0), launcher.output
        assert "stack: WARNING: MAVLink links UNSIGNED: anyone on the radio can command the boat" in launcher.output
        assert "signing     OFF: MAVLink links UNSIGNED" in launcher.output
        assert not (tmp_path / "mavlink-signing.key").exists()
        shore_at = next(item.split("=", 1)[1] for item in overrides if item.startswith("vehicle.shore="))
        observer = Observer(shore_at)
        stranger = Stranger(shore_at)
        try:
            since = time.monotonic()
            stranger.send(ARM)
            observer.wait(lambda s: any(armed for at, _m, armed in s["modes"] if at > since), 30.0,
                          "the boat armed by an unsigned arm")  # fmt: skip
        finally:
            stranger.close()
            observer.close()
        assert launcher.signal(signal.SIGINT) == 0, launcher.output
    finally:
        launcher.close()


def _heard_signed(url: str, key: bytes, timeout_s: float = 30.0) -> bool:
    """A HEARTBEAT of the FC at ``url`` whose signature ``key`` checks arrives within ``timeout_s``."""
    with Connection(url, source_system=PROBE_SYSTEM_ID, signing_key=key, accept_unsigned=True) as conn:
        return conn.wait_for(lambda m: m.get_srcComponent() == 1 and m.get_signed(), timeout_s,
                             types=["HEARTBEAT"]) is not None  # fmt: skip


def test_the_key_is_made_once_shown_by_fingerprint_and_rotate_key_restarts_the_simulator_with_a_new_one(tmp_path):
    overrides = [*free_ports_overrides(tmp_path), "companion.enabled=false"]
    shore_at = next(item.split("=", 1)[1] for item in overrides if item.startswith("vehicle.shore="))
    launcher = Launcher("boat", *sets(overrides))
    try:
        assert launcher.wait_for("Ctrl-C stops everything", 120.0), launcher.output
        key_file = tmp_path / "mavlink-signing.key"
        assert oct(key_file.stat().st_mode & 0o777) == "0o600"
        key = load_signing_key(key_file)
        shown = re.search(r"signing     MAVLink 2 signed, key fingerprint (\S+)", launcher.output)
        assert shown and shown[1] == fingerprint(key) and key.hex() not in launcher.output
        assert "made a new signing key" in launcher.output and f"--signing-key {key_file}" in launcher.output
        assert _heard_signed(shore_at, key)

        rotated = subprocess.run([sys.executable, "-m", "stack", "rotate-key", *sets(overrides)], capture_output=True,
                                 text=True, timeout=60, check=False)  # fmt: skip
        assert rotated.returncode == 0, rotated.stderr
        new_key = load_signing_key(key_file)
        assert new_key != key and oct(key_file.stat().st_mode & 0o777) == "0o600"
        assert f"fingerprint {fingerprint(new_key)}; the old one was {fingerprint(key)}" in rotated.stdout
        assert new_key.hex() not in rotated.stdout + rotated.stderr
        assert load_signing_key(tmp_path / "mavlink-signing.key.previous") == key

        assert launcher.wait_for(f"the signing key changed (fingerprint {fingerprint(new_key)}): restarting", 30.0)
        assert launcher.wait_for(f"key fingerprint {fingerprint(new_key)}", 120.0), launcher.output
        assert _heard_signed(shore_at, new_key), "the restarted simulator does not sign with the new key"
        assert launcher.signal(signal.SIGINT) == 0, launcher.output
    finally:
        launcher.close()
    again = Launcher("boat", *sets(overrides))  # the next start uses the key there, makes none
    try:
        assert again.wait_for("Ctrl-C stops everything", 120.0), again.output
        assert f"key fingerprint {fingerprint(new_key)}" in again.output and "made a new" not in again.output
    finally:
        again.close()


def test_check_fc_setup_signing_installs_the_key_on_a_flight_controller_that_had_none(tmp_path):
    params = tmp_path / "params.json"
    params.write_text('{"version": 1, "params": {"FS_GCS_ENABLE": 1, "FS_ACTION": 2}}')
    port = free_udp_port()
    url = f"udpout:127.0.0.1:{port}"
    state = ["--set", f"stack.state_dir={tmp_path / 'state'}"]

    def check_fc(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "stack", "check-fc", "--fc", url, *state, *args],
                              capture_output=True, text=True, timeout=120, check=False)  # fmt: skip

    with start_sim([f"udpin:127.0.0.1:{port}"], params=params, speedup=5.0):
        before = check_fc()
        assert before.returncode == 1 and "no signing key yet" in before.stdout
        setup = check_fc("--setup-signing")
        assert setup.returncode == 0, setup.stdout + setup.stderr
        key = load_signing_key(tmp_path / "state" / "mavlink-signing.key")
        assert "the FC took the key: its HEARTBEATs are signed with it" in setup.stdout
        assert f"ok      signing = 1: the FC signs with this deployment's key ({fingerprint(key)})" in setup.stdout
        assert key.hex() not in setup.stdout + setup.stderr
        assert _heard_signed(url, key)
        stranger = Stranger(url)
        observer = Observer(url, tmp_path / "state" / "mavlink-signing.key")
        try:
            since = _send_between_beats(observer, lambda: stranger.send(ARM))
            assert not any(_armed_after(observer, since)), "the FC still takes unsigned commands"
        finally:
            stranger.close()
            observer.close()
        again = check_fc("--setup-signing")
        assert again.returncode == 0 and "the FC already signs with this key" in again.stdout


def test_the_shore_side_of_a_real_boat_does_not_invent_a_key(tmp_path):
    rover = str(REPO_ROOT / "deploy" / "rover.example.toml")
    done = subprocess.run([sys.executable, "-m", "stack", "shore", "--config", rover, "--set",
                           f"stack.state_dir={tmp_path}"], capture_output=True, text=True, timeout=60,
                          check=False)  # fmt: skip
    assert done.returncode == 1
    missing = f"{tmp_path / 'mavlink-signing.key'}: signing key file not found: copy the boat's key file here"
    assert missing in done.stderr
    assert not (tmp_path / "mavlink-signing.key").exists()
