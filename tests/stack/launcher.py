"""``python -m stack`` as a real process for the tests: free ports, a temporary state directory, output read by a
thread so the pipe never fills, and a bounded stop."""

from __future__ import annotations

import contextlib
import os
import pwd
import re
import signal
import socket
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sim.process import free_udp_port
from tests.harness import free_tcp_port
from usvcore.child_process import ChildProcess


def free_ports_overrides(state_dir: Path) -> list[str]:
    """``--set`` overrides putting every part on free loopback ports and its files under ``state_dir``."""
    return [
        f"stack.state_dir={state_dir}",
        f"vehicle.shore=udpout:127.0.0.1:{free_udp_port()}",
        f"vehicle.companion=udpout:127.0.0.1:{free_udp_port()}",
        f"shore.port={free_tcp_port()}",
        f"shore.stop_port={free_tcp_port()}",  # picked, never derived from shore.port
    ]


class Launcher(ChildProcess):
    """``python -m stack ARGS`` running (stdout and stderr together in ``output``); or, with ``command``, that
    whole command line (a service's ExecStart), as ``user`` (with its primary group and ``groups``) when given."""

    def __init__(self, *args: str, cwd: Path | None = None, command: Sequence[str] | None = None,
                 user: str | None = None, groups: Sequence[str] = ()) -> None:  # fmt: skip
        self.args = args
        argv = list(command) if command is not None else [sys.executable, "-m", "stack", *args]
        as_user: dict[str, Any] = {}
        if user is not None:
            as_user = {"user": user, "group": pwd.getpwnam(user).pw_gid, "extra_groups": list(groups)}
        super().__init__(subprocess.Popen(
            argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1,
            cwd=cwd, env={**os.environ, "PYTHONUNBUFFERED": "1"}, **as_user,
        ))  # fmt: skip

    def wait_for(self, text: str, timeout_s: float = 120.0) -> bool:
        return self.wait_for_output(text, timeout_s)

    def pids(self) -> dict[str, int]:
        """The parts' process ids, from the launcher's 'NAME is up (pid N)' lines."""
        return {name: int(pid) for name, pid in re.findall(r"stack: (\w+) is up \(pid (\d+)\)", self.output)}

    def signal(self, signum: int = signal.SIGINT, timeout_s: float = 60.0) -> int:
        self.send_signal(signum)
        try:
            return self.process.wait(timeout_s)
        finally:
            self.join_readers(timeout_s)

    def close(self) -> None:
        if self.process.poll() is None:
            self.signal(signal.SIGTERM)
        for pid in self.pids().values():  # never leave a part behind, even when a test failed
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(pid, signal.SIGKILL)


def process_gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def udp_port_free(connection: str) -> bool:
    host, port = connection.rsplit(":", 2)[1:]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((host, int(port)))
        except OSError:
            return False
    return True


def tcp_port_free(port: int) -> bool:
    """No process listens on ``port``. SO_REUSEADDR (as uvicorn binds) so that connections the stopped server closed
    itself, left in TIME_WAIT for a minute, do not count as held: a live listener still makes the bind fail."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True
