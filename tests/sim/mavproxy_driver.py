"""Drive a real MAVProxy 1.8 process from a test, and read the QGC WPL 110 files it writes.

How MAVProxy 1.8.75 is scripted here (found by reading its ``mavproxy.py``): ``--daemon`` and
``--non-interactive`` only run the ``--cmd`` strings once at start-up, before any vehicle is connected, so they
cannot wait for a transfer to finish. Without them MAVProxy's input loop reads its commands from stdin with
``input()``, which works from a pipe: we write one command per line and wait, bounded, for the line MAVProxy
prints when the command is done (``Saved 6 waypoints to ...``). ``--no-state`` keeps it from writing logs,
``--default-modules`` loads only what the tests use (start-up is then about a second), and ``--out`` forwards
everything MAVProxy receives from the vehicle to a UDP port where the test can watch the raw MAVLink.
"""

from __future__ import annotations

import contextlib
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from usvcore.child_process import ChildProcess

MAVPROXY = Path(sys.executable).with_name("mavproxy.py")
MODULES = "wp,mode,arm,param,cmdlong,misc"
_NUM = r"-?[\d.]+(?:e[-+]?\d+)?|-?nan|-?inf"
#: how ``wp list`` prints an item (mission_item_protocol.show_and_save): params with one decimal only
_LIST_LINE = (
    rf"(?P<cmd>\d+) (?P<frame>\d+) (?P<x>{_NUM}) (?P<y>{_NUM}) (?P<z>{_NUM}) p1=(?P<p1>{_NUM}) p2=(?P<p2>{_NUM}) "
    rf"p3=(?P<p3>{_NUM}) p4=(?P<p4>{_NUM}) cur=(?P<cur>\d+) auto=(?P<auto>\d+)$"
)


class MavProxyError(AssertionError):
    """MAVProxy did not print what was expected in time (the message carries its recent output)."""


class MavProxy:
    """One MAVProxy process with stdin/stdout pipes and a reader thread collecting its output lines."""

    def __init__(self, master: str, workdir: Path, out: str | None = None, source_system: int = 255) -> None:
        args = [str(MAVPROXY), "--master", master, "--no-state", "--default-modules", MODULES]
        args += ["--source-system", str(source_system)]
        if out is not None:
            args += ["--out", out]
        self._cursor = 0
        self.proc = subprocess.Popen(
            args, cwd=workdir, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        self._child = ChildProcess(self.proc)

    @property
    def lines(self) -> list[str]:
        """MAVProxy's output lines so far, without their newlines."""
        return [line.rstrip("\n") for line in self._child.lines()]

    def command(self, text: str) -> None:
        """Type one command line into MAVProxy."""
        if self.proc.poll() is not None:
            raise MavProxyError(f"MAVProxy exited ({self.proc.returncode}) before {text!r}:\n{self.tail()}")
        assert self.proc.stdin is not None
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout_s: float) -> re.Match[str]:
        """Wait for an output line (after the previous match) matching ``pattern``; return the match."""
        regex = re.compile(pattern)
        found: list[re.Match[str]] = []

        def matched(lines: list[str]) -> bool:
            for index in range(self._cursor, len(lines)):
                match = regex.search(lines[index].rstrip("\n"))
                if match:
                    self._cursor = index + 1
                    found.append(match)
                    return True
            return False

        if not self._child.wait_until(matched, timeout_s):
            raise MavProxyError(f"no line matching {pattern!r} within {timeout_s} s:\n{self.tail()}")
        return found[0]

    def run(self, text: str, pattern: str, timeout_s: float = 10.0) -> re.Match[str]:
        """``command(text)`` then ``expect(pattern)``."""
        self.command(text)
        return self.expect(pattern, timeout_s)

    def list_mission(self, count: int, timeout_s: float = 10.0) -> list[WplRow]:
        """``wp list``: MAVProxy downloads the mission and prints one line per item; return them as rows."""
        self.run("wp list", rf"Requesting {count} waypoints", timeout_s)
        rows = []
        for index in range(count):
            m = self.expect(_LIST_LINE, timeout_s)
            rows.append(
                WplRow(
                    index=index,
                    current=int(m["cur"]),
                    frame=int(m["frame"]),
                    command=int(m["cmd"]),
                    params=(float(m["p1"]), float(m["p2"]), float(m["p3"]), float(m["p4"])),
                    x=float(m["x"]),
                    y=float(m["y"]),
                    z=float(m["z"]),
                    autocontinue=int(m["auto"]),
                )  # fmt: skip
            )
        return rows

    def tail(self, n: int = 40) -> str:
        return "\n".join(self.lines[-n:])

    def close(self, timeout_s: float = 3.0) -> None:
        """Stop MAVProxy (bounded): end of input on stdin makes its input loop set the stop event, and it exits
        within a fraction of a second (its ``exit`` is not a command in 1.8.75, and it takes SIGTERM slowly);
        SIGKILL if it has not gone after ``timeout_s``."""
        if self.proc.stdin is not None:
            with contextlib.suppress(BrokenPipeError):
                self.proc.stdin.close()
        try:
            self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self._child.kill(timeout_s)
        self._child.join_readers(timeout_s)
        if self.proc.stdout is not None:
            self.proc.stdout.close()


# --- QGC WPL 110 rows, for comparing what MAVProxy saved with the original file ---------------------------------
@dataclass(frozen=True)
class WplRow:
    """One row of a QGC WPL 110 file: index, current, frame, command, param1..4, x (lat), y (lon), z, autocontinue."""

    index: int
    current: int
    frame: int
    command: int
    params: tuple[float, float, float, float]
    x: float
    y: float
    z: float
    autocontinue: int


def read_wpl(path: Path) -> list[WplRow]:
    """Parse a QGC WPL 110 file; ValueError naming the file and line if a row is malformed."""
    lines = path.read_text().splitlines()
    if not lines or not lines[0].startswith("QGC WPL 110"):
        raise ValueError(f"{path}:1: not a QGC WPL 110 file (first line {lines[:1]!r})")
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = line.split()
        if len(fields) != 12:
            raise ValueError(f"{path}:{number}: expected 12 tab-separated fields, got {len(fields)}")
        values = [float(f) for f in fields]
        rows.append(
            WplRow(
                index=int(values[0]),
                current=int(values[1]),
                frame=int(values[2]),
                command=int(values[3]),
                params=(values[4], values[5], values[6], values[7]),
                x=values[8],
                y=values[9],
                z=values[10],
                autocontinue=int(values[11]),
            )  # fmt: skip
        )
    return rows
