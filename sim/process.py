"""The bundled simulator as a child process: start ``python -m sim``, wait for its ready line, stop it.

Used by the system tests, the benchmarks and the examples, so that each of them starts and stops the simulator
the same way (bounded waits, pipes drained by threads so they never fill, SIGTERM then SIGKILL).
"""

from __future__ import annotations

import contextlib
import os
import random
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path

from sim.cli_defaults import READY_PREFIX
from usvcore.child_process import ChildProcess

_handed_out: set[int] = set()  # ports this process was given: never the same one twice, whatever the protocol
#: where ports are picked: below Linux's ephemeral range (32768-60999), which the kernel never gives an outgoing
#: socket, so nothing can take a picked port before the test's server binds it; above Ray's worker ports (to 19999)
PICK_RANGE = (20_000, 32_768)
_rng = random.Random()  # seeded by the OS: two processes pick different ports


def pick_range(environ: Mapping[str, str] = os.environ) -> range:
    """The ports this process picks from: all of ``PICK_RANGE``, or under ``pytest -n N`` (pytest-xdist: workers
    gw0..gwN-1, inherited by their child processes) a slice of its own per worker, so workers never collide."""
    lo, hi = PICK_RANGE
    worker, count = environ.get("PYTEST_XDIST_WORKER", ""), environ.get("PYTEST_XDIST_WORKER_COUNT", "")
    if worker.startswith("gw") and worker[2:].isdigit() and count.isdigit() and int(count) > 1:
        span = (hi - lo) // int(count)
        k = int(worker[2:]) % int(count)
        return range(lo + k * span, lo + (k + 1) * span)
    return range(lo, hi)


def _free_port(kind: socket.SocketKind) -> int:
    """A port on 127.0.0.1 that nothing is bound to now and this process has not been given before (two parts of
    one test must never get the same one), from ``pick_range()``."""
    ports = pick_range()
    for _ in range(500):
        port = _rng.choice(ports)
        if port in _handed_out:
            continue
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:  # in use (or in TIME_WAIT): another
                continue
        _handed_out.add(port)
        return port
    raise OSError(f"no free loopback port in {ports.start}-{ports.stop - 1} after 500 tries")


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing is bound to right now (for a ``udpin:127.0.0.1:PORT`` link)."""
    return _free_port(socket.SOCK_DGRAM)


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now (for a server a test starts)."""
    return _free_port(socket.SOCK_STREAM)


def wait_until(predicate: Callable[[], bool], timeout_s: float, interval_s: float = 0.05) -> bool:
    """Poll ``predicate`` until it is true or ``timeout_s`` passes; return its last value."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval_s)
    return bool(predicate())


LINK_PREFIX = "usv-sim: link "
#: the first line of every report of a failed step on stderr (``sim.runner``): the vehicle was made safe and kept
#: answering, but there is a bug, so ``start_sim`` fails the block that saw it
STEP_ERROR_PREFIX = "usv-sim: STEP ERROR"


class SimStartError(RuntimeError):
    """``python -m sim`` exited or stayed silent before printing its ready line (message has its output)."""


class SimStepError(AssertionError):
    """The simulator reported a failed step (a bug) while the block ran; the message holds its stderr."""


class SimProcess(ChildProcess):
    """A running ``python -m sim``: ``.process`` (Popen), ``.links`` (as the simulator printed them),
    ``.stdout`` / ``.stderr`` (text so far; read by background threads so the pipes never fill)."""

    def __init__(self, process: subprocess.Popen[str], command: list[str]) -> None:
        self.command = command
        self.links: list[str] = []
        super().__init__(process, on_line=self._note_link)

    def _note_link(self, line: str, stream: str) -> None:
        if stream == "stdout" and line.startswith(LINK_PREFIX):
            self.links.append(line[len(LINK_PREFIX) :].split(" ", 1)[1].strip())

    @property
    def stdout(self) -> str:
        return self.output

    @property
    def stderr(self) -> str:
        return self.errors


def check_no_step_errors(sim: SimProcess) -> None:
    """SimStepError (with the simulator's stderr) if it reported a failed step: the vehicle made itself safe and
    went on answering, so only the log shows the bug."""
    if STEP_ERROR_PREFIX in sim.stderr:
        raise SimStepError(f"{' '.join(sim.command)} reported a failed step:\n{sim.stderr}")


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
    allow_step_errors: bool = False,
) -> Iterator[SimProcess]:
    """Run ``python -m sim`` with these links until the block ends; yields once it printed its ready line.

    Parameters are kept in a fresh temporary file unless ``params`` names one (pass the same file to two runs
    to test persistence). Raises SimStartError with the simulator's output if it exits or is not ready within
    ``ready_timeout_s`` wall seconds. On exit the process is terminated (SIGTERM, then SIGKILL) and waited for;
    then, unless ``allow_step_errors``, SimStepError if the simulator reported a failed step: it makes the boat safe
    and keeps answering, so only its log shows the bug, and CI must still fail on it.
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
        if not allow_step_errors:
            check_no_step_errors(sim)
