"""The companion as a child process (tests, benchmarks, examples): start ``python -m autopilot run``, wait for its
ready line, read its output, stop it (SIGTERM, then SIGKILL), all with bounded waits."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

READY_PREFIX = "usv-autopilot: ready"


class CompanionStartError(RuntimeError):
    """``python -m autopilot run`` exited or stayed silent before its ready line (the message has its output)."""


class CompanionProcess:
    """A running companion: ``.process`` (Popen), ``.output`` (stdout and stderr so far, read by a thread)."""

    def __init__(self, process: subprocess.Popen[str], command: list[str]) -> None:
        self.process = process
        self.command = command
        self._lines: list[str] = []
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._pump, daemon=True)
        self._reader.start()

    def _pump(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            with self._lock:
                self._lines.append(line)

    @property
    def output(self) -> str:
        with self._lock:
            return "".join(self._lines)

    @property
    def pid(self) -> int:
        return self.process.pid

    def wait_for_output(self, text: str, timeout_s: float, *, after: int = 0) -> bool:
        """Wait (bounded) until ``text`` appears in the output after character ``after``; False on timeout or exit."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.output[after:]:
                return True
            if self.process.poll() is not None:
                time.sleep(0.1)  # let the reader drain the last lines
                return text in self.output[after:]
            time.sleep(0.02)
        return text in self.output[after:]

    def stop(self, timeout_s: float = 10.0) -> int:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout_s)
        self._reader.join(timeout_s)
        return self.process.returncode


@contextlib.contextmanager
def start_companion(fc_url: str, *, backend: str = "steering", log_dir: str | Path,
                    config: str | Path | None = None, overrides: Sequence[str] = (),
                    ready_timeout_s: float = 60.0) -> Iterator[CompanionProcess]:  # fmt: skip
    """Run ``python -m autopilot run --fc fc_url`` until the block ends; yields once it printed its ready line."""
    command = [sys.executable, "-m", "autopilot", "run", "--fc", fc_url, "--backend", backend,
               "--log-dir", str(log_dir)]  # fmt: skip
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
