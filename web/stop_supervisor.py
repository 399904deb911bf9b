"""The app's side of the stop process (``web.stop_process``): start it, read where it listens, watch it, restart it.

``StopProcess(settings)`` starts ``python -m web.stop_process`` with the app's settings (one JSON line on its
standard input) and waits, bounded, for its ready line: the stop listener's port and, for each ``--vehicle`` link, the
UDP port on 127.0.0.1 the app reaches it through (``app_links``, what the app's ``Fleet`` opens instead of the links
themselves). A StopProcessError carries the child's own words when it cannot start (a link that cannot be opened,
the stop port taken).

A watcher thread notices when the child exits: ``down`` then says so (the live view shows it on every boat: the
vehicle links are gone with it) and the child is started again, every ``RESTART_EVERY_S``, on the same ports, so the
app's links and the page's stop listener come back by themselves. ``close()`` ends the child (SIGTERM, bounded
wait, SIGKILL). The child is not ended by the app's death: a stop stays possible while the app is gone.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading

from usvcore.child_process import ChildProcess
from web.settings import Settings
from web.stop_process import READY

READY_TIMEOUT_S = 60.0  # two loaded cores: the child imports pymavlink, SQLAlchemy and opens the links
RESTART_EVERY_S = 2.0


class StopProcessError(RuntimeError):
    """The stop process could not start; the message holds what it said."""


class StopProcess:
    """A running stop process for ``settings`` (see the module docstring)."""

    def __init__(self, settings: Settings, *, ready_timeout_s: float = READY_TIMEOUT_S) -> None:
        self._settings = settings
        self._ready_timeout_s = ready_timeout_s
        self.stop_port = settings.stop_listen_port
        self.app_ports = [0] * len(settings.vehicles)
        self.down: str | None = None
        self.restarts = 0
        self._closing = threading.Event()
        self._lock = threading.Lock()
        self._child = self._start()
        self._watcher = threading.Thread(target=self._watch, name="stop process watcher", daemon=True)
        self._watcher.start()

    @property
    def app_links(self) -> list[str]:
        return [f"udpout:127.0.0.1:{port}" for port in self.app_ports]

    @property
    def pid(self) -> int:
        return self._child.pid

    def _start(self) -> ChildProcess:
        command = [sys.executable, "-m", "web.stop_process", "--stop-port", str(self.stop_port)]
        for port in self.app_ports:
            command += ["--app-port", str(port)]
        process = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   text=True, bufsize=1, env={**os.environ, "PYTHONUNBUFFERED": "1"})  # fmt: skip
        assert process.stdin is not None
        try:
            process.stdin.write(self._settings.model_dump_json() + "\n")
            process.stdin.close()
        except OSError:
            pass  # it died at once: what it said is below
        child = ChildProcess(process, on_line=_relay)
        ready = child.wait_until(lambda lines: any(line.startswith(READY) for line in lines), self._ready_timeout_s)
        line = next((x for x in child.lines() if x.startswith(READY)), None)
        if not ready or line is None:
            child.kill()
            child.join_readers(2.0)
            said = child.output.strip() or "nothing"
            last = said.splitlines()[-1]
            refusal = last.removeprefix(_REFUSAL) if last.startswith(_REFUSAL) else None
            if refusal is not None and child.poll() in (1, 2):  # a bad link, database or key: said in one line
                raise StopProcessError(refusal)
            raise StopProcessError(f"the stop process did not start (exit {child.poll()}): {said}")
        fields = dict(word.split("=", 1) for word in line.split()[2:])
        self.stop_port = int(fields["stop_port"])
        self.app_ports = [int(p) for p in fields["app_ports"].split(",") if p]
        return child

    def _watch(self) -> None:
        while not self._closing.is_set():
            code = self._child.process.wait() if self.down is None else None
            if self._closing.is_set():
                return
            if code is not None:
                self.down = f"the stop process exited ({code}): the vehicle links and the stop listener are down"
                print(f"usv-shore: {self.down}; restarting it", file=sys.stderr, flush=True)
            if self._closing.wait(RESTART_EVERY_S):
                return
            try:
                with self._lock:
                    if self._closing.is_set():
                        return
                    self._child = self._start()
            except (StopProcessError, OSError) as exc:
                self.down = f"the stop process is down and does not restart: {exc}"[:500]
                continue
            self.restarts += 1
            self.down = None
            print("usv-shore: the stop process is back", file=sys.stderr, flush=True)

    def close(self, timeout_s: float = 5.0) -> None:
        self._closing.set()
        with self._lock:
            self._child.stop(timeout_s)
        self._watcher.join(timeout_s)


#: how the stop process starts the one line that says why it refused to start (web.stop_process)
_REFUSAL = "usv-stop: "


def _relay(line: str, _stream: str) -> None:
    """The child's lines on the app's standard error (the stack's log collects them)."""
    try:
        sys.stderr.write(line)
        sys.stderr.flush()
    except (OSError, ValueError):
        pass


__all__ = ["StopProcess", "StopProcessError"]
