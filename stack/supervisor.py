"""Run the parts of the stack as child processes: start each in its own process group, wait (bounded) until it
answers, relay its output with its name in front, and stop them all, newest first, leaving no process behind.

Each child is the leader of a new session (``start_new_session``), so a Ctrl-C in the terminal reaches only the
launcher, which then stops the parts in order: SIGTERM to the whole group, a bounded wait, SIGKILL to the group for
whatever is still there (grandchildren included). Ports are released when the processes are gone, which ``stop``
waits for.
"""

from __future__ import annotations

import os
import subprocess
import threading
import time
from collections.abc import Callable

from stack.parts import PROBE_SYSTEM_ID, HeartbeatReady, HttpReady, OutputReady, PartSpec
from usvcore.child_process import ChildProcess

_TAIL_LINES = 40
_POLL_S = 0.1
_HTTP_POLL_S = 0.5  # an HTTP probe is a request the app logs: not more often than this
#: how long a part may take to stop after SIGTERM before its group is SIGKILLed (and again to flush its output)
PART_STOP_TIMEOUT_S = 10.0
Echo = Callable[[str], None]


class PartFailed(RuntimeError):
    """A part exited or did not answer in time; the message names it, says why and ends with its last output."""


class Part:
    """One running child process of the stack (see ``start``), in a process group of its own."""

    def __init__(self, spec: PartSpec, process: subprocess.Popen[str], echo: Echo) -> None:
        self.spec = spec
        self.process = process
        self.started_s = time.monotonic()
        self._echo = echo
        self._child = ChildProcess(process, group=True, on_line=self._relay)

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def pid(self) -> int:
        return self.process.pid

    def _relay(self, line: str, stream: str) -> None:
        text = line.rstrip("\n")
        self._echo(f"[{self.name}] {text}")

    def output(self) -> str:
        """Everything the part printed so far (stdout and stderr, interleaved as read)."""
        return "\n".join(line.rstrip("\n") for line in self._child.lines("all"))

    def drain(self, timeout_s: float = 5.0) -> None:
        """Wait (bounded) until the output of an exited part is read to its end."""
        self._child.join_readers(timeout_s)

    def tail(self) -> str:
        return "\n".join(line.rstrip("\n") for line in self._child.lines("all")[-_TAIL_LINES:])

    def poll(self) -> int | None:
        return self.process.poll()

    def stop(self, timeout_s: float = PART_STOP_TIMEOUT_S) -> int:
        """SIGTERM to the part's process group, wait (bounded), SIGKILL to the group; return the exit code."""
        return self._child.stop(timeout_s)

    def kill(self) -> None:
        """SIGKILL the whole group at once (a crash, for the tests of what the others do then)."""
        self._child.kill(10.0)


def start(spec: PartSpec, echo: Echo, env: dict[str, str] | None = None) -> Part:
    """Make the spec's directories, write its files and start it in a new session, output piped and relayed
    through ``echo``."""
    try:
        for directory in spec.dirs:
            directory.mkdir(parents=True, exist_ok=True)
        for path, text in spec.files:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(path.name + ".tmp")
            tmp.write_text(text, encoding="utf-8")
            os.replace(tmp, path)
    except OSError as exc:
        raise PartFailed(f"{spec.name}: cannot prepare {exc.filename}: {exc.strerror or exc}") from None
    process = subprocess.Popen(
        spec.command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        bufsize=1, start_new_session=True, env={**(env or os.environ), "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    return Part(spec, process, echo)


def wait_ready(part: Part, timeout_s: float, stop: threading.Event | None = None) -> None:
    """Return once ``part`` answers as its spec says; PartFailed if it exits, stays silent past ``timeout_s`` or
    ``stop`` is set first."""
    stop = stop or threading.Event()
    probe = _Probe(part)
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            code = part.poll()
            if code is not None:
                part.drain()
                raise PartFailed(f"{part.name} exited with code {code} before it answered "
                                 f"({' '.join(part.spec.argv)})\n{part.tail()}")  # fmt: skip
            if probe.ready():
                return
            if stop.is_set():
                raise PartFailed(f"stopped while waiting for {part.name}")
            if time.monotonic() >= deadline:
                raise PartFailed(f"{part.name} did not answer within {timeout_s:g} s (waited for "
                                 f"{part.spec.ready.describe()})\n{part.tail()}")  # fmt: skip
            stop.wait(_POLL_S)
    finally:
        probe.close()


class _Probe:
    """The check of one readiness rule; holds a MAVLink connection for a HEARTBEAT rule while it waits."""

    def __init__(self, part: Part) -> None:
        self.part = part
        self.rule = part.spec.ready
        self._conn = None
        self._heard = threading.Event()
        self._next_http_s = 0.0
        if isinstance(self.rule, HeartbeatReady):
            from gcs.connection import Connection
            from gcs.signing import load_signing_key

            rule = self.rule
            key = None if rule.signing_key is None else load_signing_key(rule.signing_key)
            self._conn = Connection(rule.url, source_system=PROBE_SYSTEM_ID, signing_key=key)

            def on_heartbeat(msg) -> None:
                if (msg.get_srcSystem(), msg.get_srcComponent(), msg.type) == (
                    rule.system_id, rule.component_id, rule.mav_type
                ):  # fmt: skip
                    self._heard.set()

            self._conn.subscribe(on_heartbeat, types=["HEARTBEAT"])

    def ready(self) -> bool:
        rule = self.rule
        if isinstance(rule, OutputReady):
            return rule.text in self.part.output()
        if isinstance(rule, HeartbeatReady):
            return self._heard.is_set()
        if isinstance(rule, HttpReady):
            if time.monotonic() < self._next_http_s:
                return False
            self._next_http_s = time.monotonic() + _HTTP_POLL_S
            status = http_status(rule.url)
            if status is not None and status >= 500:  # it is up (uvicorn binds after start-up) but broken
                raise PartFailed(f"{self.part.name} answers {rule.url} with HTTP {status}\n{self.part.tail()}")
            return status is not None
        raise AssertionError(f"unknown readiness rule {rule!r}")  # pragma: no cover

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()


def http_status(url: str, timeout_s: float = 2.0) -> int | None:
    """The HTTP status ``url`` answers with, or None when nothing answers there (yet)."""
    import urllib.error  # here, not at the top: http.client and email cost `python -m stack --help` 30-90 ms
    import urllib.request

    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as response:
            return int(response.status)
    except urllib.error.HTTPError as exc:
        return int(exc.code)
    except (OSError, ValueError):
        return None


class Stack:
    """Parts started in order and stopped in reverse; a context manager that always stops what it started."""

    def __init__(self, echo: Echo = print, env: dict[str, str] | None = None) -> None:
        self.parts: list[Part] = []
        self.stopped: dict[str, int] = {}  # exit codes of the parts stopped so far, by name
        self._echo = echo
        self._env = env

    def start(self, specs: list[PartSpec], timeout_s: float, stop: threading.Event | None = None) -> None:
        """Start each spec and wait until it answers before the next; PartFailed (after stopping the ones
        started) if one does not."""
        try:
            for spec in specs:
                self._echo(f"stack: starting {spec.name}: python {' '.join(spec.argv)}")
                part = start(spec, self._echo, self._env)
                self.parts.append(part)
                wait_ready(part, timeout_s, stop)
                self._echo(f"stack: {spec.name} is up (pid {part.pid})")
        except BaseException:
            self.stop()
            raise

    def part(self, name: str) -> Part:
        for part in self.parts:
            if part.name == name:
                return part
        raise KeyError(f"no part {name!r} in this stack (have {', '.join(p.name for p in self.parts)})")

    def restart(self, name: str, timeout_s: float, stop: threading.Event | None = None) -> Part:
        """Stop part ``name`` if it still runs, start it again from its spec and wait until it answers."""
        old = self.part(name)
        old.stop()
        part = start(old.spec, self._echo, self._env)
        self.parts[self.parts.index(old)] = part
        wait_ready(part, timeout_s, stop)
        self._echo(f"stack: {name} is up again (pid {part.pid})")
        return part

    def exited(self) -> Part | None:
        """The first part that is no longer running, or None."""
        return next((part for part in self.parts if part.poll() is not None), None)

    def stop(self, timeout_s: float = PART_STOP_TIMEOUT_S) -> dict[str, int]:
        """Stop every part, newest first; their exit codes by name."""
        codes: dict[str, int] = {}
        while self.parts:
            part = self.parts.pop()
            codes[part.name] = part.stop(timeout_s)
        self.stopped.update(codes)
        return codes

    def __enter__(self) -> Stack:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()


__all__ = ["PART_STOP_TIMEOUT_S", "Part", "PartFailed", "Stack", "http_status", "start", "wait_ready"]
