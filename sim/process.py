"""The bundled simulator as a child process: start ``python -m sim``, wait for its ready line, stop it.

Used by the system tests, the benchmarks and the examples, so that each of them starts and stops the simulator
the same way (bounded waits, pipes drained by threads so they never fill, SIGTERM then SIGKILL).
"""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing is bound to right now (for a ``udpin:127.0.0.1:PORT`` link)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(predicate: Callable[[], bool], timeout_s: float, interval_s: float = 0.05) -> bool:
    """Poll ``predicate`` until it is true or ``timeout_s`` passes; return its last value."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval_s)
    return bool(predicate())


READY_PREFIX = "usv-sim: ready"
LINK_PREFIX = "usv-sim: link "


class SimStartError(RuntimeError):
    """``python -m sim`` exited or stayed silent before printing its ready line (message has its output)."""


class SimProcess:
    """A running ``python -m sim``: ``.process`` (Popen), ``.links`` (as the simulator printed them),
    ``.stdout`` / ``.stderr`` (text so far; read by background threads so the pipes never fill)."""

    def __init__(self, process: subprocess.Popen, command: list[str]) -> None:
        self.process = process
        self.command = command
        self.links: list[str] = []
        self._out: list[str] = []
        self._err: list[str] = []
        self._lock = threading.Lock()
        self._readers = [
            threading.Thread(target=self._pump, args=(process.stdout, self._out), daemon=True),
            threading.Thread(target=self._pump, args=(process.stderr, self._err), daemon=True),
        ]
        for reader in self._readers:
            reader.start()

    def _pump(self, stream, sink: list[str]) -> None:
        for line in stream:
            with self._lock:
                sink.append(line)
                if sink is self._out and line.startswith(LINK_PREFIX):
                    self.links.append(line[len(LINK_PREFIX) :].split(" ", 1)[1].strip())

    @property
    def stdout(self) -> str:
        with self._lock:
            return "".join(self._out)

    @property
    def stderr(self) -> str:
        with self._lock:
            return "".join(self._err)

    def poll(self) -> int | None:
        """The exit code, or None while the simulator runs (``Popen.poll``)."""
        return self.process.poll()

    def wait_for_output(self, text: str, timeout_s: float) -> bool:
        """Wait (bounded) until ``text`` appears on stdout; False if it did not or the process ended first."""
        return wait_until(lambda: text in self.stdout or self.process.poll() is not None, timeout_s) and (
            text in self.stdout
        )

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGTERM, wait (bounded), SIGKILL if it did not stop; return the exit code."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout_s)
        for reader in self._readers:
            reader.join(timeout_s)
        return self.process.returncode


@contextlib.contextmanager
def start_sim(
    links: Sequence[str],
    *,
    speedup: float = 1.0,
    seed: int = 0,
    extra_args: Sequence[str] = (),
    config: str | Path | None = None,
    home: tuple[float, float] | None = None,
    params: str | Path | None = None,
    ready_timeout_s: float = 30.0,
) -> Iterator[SimProcess]:
    """Run ``python -m sim`` with these links until the block ends; yields once it printed its ready line.

    Parameters are kept in a fresh temporary file unless ``params`` names one (pass the same file to two runs
    to test persistence). Raises SimStartError with the simulator's output if it exits or is not ready within
    ``ready_timeout_s`` wall seconds. On exit the process is terminated (SIGTERM, then SIGKILL) and waited for.
    """
    with tempfile.TemporaryDirectory(prefix="usv-sim-test-") as state_dir:
        command = [sys.executable, "-m", "sim", "--speedup", f"{speedup:g}", "--seed", str(seed)]
        for link in links:
            command += ["--link", link]
        command += ["--params", str(params if params is not None else Path(state_dir) / "params.json")]
        if config is not None:
            command += ["--config", str(config)]
        if home is not None:
            command += [f"--home={home[0]!r},{home[1]!r}"]  # "=": a southern latitude starts with "-"
        command += list(extra_args)
        process = subprocess.Popen(
            command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True, bufsize=1, env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )  # fmt: skip
        sim = SimProcess(process, command)
        try:
            if not sim.wait_for_output(READY_PREFIX, ready_timeout_s):
                state = f"exited with {process.poll()}" if process.poll() is not None else "not ready in time"
                raise SimStartError(
                    f"{' '.join(command)}: {state}\n--- stdout ---\n{sim.stdout}--- stderr ---\n{sim.stderr}"
                )
            yield sim
        finally:
            sim.stop()
