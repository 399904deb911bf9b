"""The companion as a child process (tests, benchmarks, examples): start ``python -m autopilot run``, wait for its
ready line, read its output, stop it (SIGTERM, then SIGKILL), all with bounded waits."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

from usvcore.child_process import ChildProcess

PROG = "usv-autopilot"
#: the line ``python -m autopilot run`` prints once it listens (tests, benchmarks and the launcher wait for it)
READY_PREFIX = f"{PROG}: ready"


class CompanionStartError(RuntimeError):
    """``python -m autopilot run`` exited or stayed silent before its ready line (the message has its output)."""


class CompanionProcess(ChildProcess):
    """A running companion: ``.process`` (Popen), ``.output`` (stdout and stderr so far, read by a thread)."""

    def __init__(self, process: subprocess.Popen[str], command: list[str]) -> None:
        self.command = command
        super().__init__(process)


@contextlib.contextmanager
def start_companion(fc_url: str, *, backend: str = "steering", log_dir: str | Path,
                    config: str | Path | None = None, overrides: Sequence[str] = (),
                    ready_timeout_s: float = 60.0, realtime: bool = False) -> Iterator[CompanionProcess]:  # fmt: skip
    """Run ``python -m autopilot run --fc fc_url`` until the block ends; yields once it printed its ready line.
    ``realtime``: ``--realtime``, as on the boat (a benchmark of the companion at real time)."""
    command = [sys.executable, "-m", "autopilot", "run", "--fc", fc_url, "--backend", backend,
               "--log-dir", str(log_dir), *(["--realtime"] if realtime else [])]  # fmt: skip
    if config is not None:
        command += ["--config", str(config)]
    for item in overrides:
        command += ["--set", item]
    process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True, bufsize=1, env={**os.environ, "PYTHONUNBUFFERED": "1"})  # fmt: skip
    companion = CompanionProcess(process, command)
    try:
        if not companion.wait_for_output(READY_PREFIX, ready_timeout_s):
            state = f"exited with {process.poll()}" if process.poll() is not None else "not ready in time"
            raise CompanionStartError(f"{' '.join(command)}: {state}\n{companion.output}")
        yield companion
    finally:
        companion.stop()
