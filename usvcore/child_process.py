"""A child process whose output is collected while it runs, with bounded waits for a line and a bounded stop.

One implementation for every place that starts a part of the project as a child (the simulator, the companion,
the stack launcher and the tests' helpers): a daemon thread per piped stream reads it line by line, so a pipe never
fills and blocks the child; ``wait_for_output`` waits, bounded, for a text and gives up early when the child exits;
``stop`` sends SIGTERM, waits (bounded), sends SIGKILL if it has to and joins the readers. With ``group`` the
signals go to the child's whole process group (start it with ``start_new_session=True``), so grandchildren go too.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from typing import IO

#: how long ``wait_for_output`` sleeps between two looks when no line arrives (it wakes at once on a new line)
_WAKE_S = 0.2
#: once the child has exited, how long ``wait_until`` still waits for its last lines (a grandchild holding the pipe
#: open would otherwise keep it waiting for the whole timeout)
_DRAIN_S = 1.0


class ChildProcess:
    """A running child process (a ``subprocess.Popen`` opened in text mode) and what it printed so far.

    Parameters
    ----------
    process
        The child, started with ``stdout=PIPE`` (and ``stderr=PIPE`` or ``STDOUT``) and ``text=True``; streams that
        are not pipes are not read.
    group
        Signal the child's process group instead of the child alone (the child must lead its own group:
        ``start_new_session=True``); ``stop`` then also kills whatever the child left behind in its group.
    on_line
        Called with each line (newline included) and the name of its stream (``"stdout"`` or ``"stderr"``), from the
        reader thread after the line was stored; it must not block for long.

    Attributes
    ----------
    process
        The ``subprocess.Popen`` passed in.
    """

    def __init__(
        self, process: subprocess.Popen[str], *, group: bool = False, on_line: Callable[[str, str], None] | None = None
    ) -> None:
        self.process = process
        self._group = group
        self._on_line = on_line
        self._lines: dict[str, list[str]] = {"stdout": [], "stderr": [], "all": []}
        self._changed = threading.Condition()
        self._readers = [
            threading.Thread(target=self._pump, args=(stream, name), name=f"child-{process.pid}-{name}", daemon=True)
            for name, stream in (("stdout", process.stdout), ("stderr", process.stderr))
            if stream is not None
        ]
        for reader in self._readers:
            reader.start()

    def _pump(self, stream: IO[str], name: str) -> None:
        try:
            for line in stream:
                with self._changed:
                    self._lines[name].append(line)
                    self._lines["all"].append(line)
                    self._changed.notify_all()
                if self._on_line is not None:
                    self._on_line(line, name)
        except ValueError:  # the stream was closed under the reader (after ``stop``): nothing more to read
            pass
        finally:
            with self._changed:
                self._changed.notify_all()

    @property
    def pid(self) -> int:
        """The child's process id."""
        return self.process.pid

    @property
    def output(self) -> str:
        """What the child wrote to stdout so far (stderr too, if it was started with ``stderr=STDOUT``)."""
        with self._changed:
            return "".join(self._lines["stdout"])

    @property
    def errors(self) -> str:
        """What the child wrote to stderr so far (empty unless stderr is a pipe of its own)."""
        with self._changed:
            return "".join(self._lines["stderr"])

    def lines(self, stream: str = "stdout") -> list[str]:
        """A copy of the lines read so far from ``stream``, newlines included: ``"stdout"``, ``"stderr"`` or ``"all"``
        (both, interleaved in the order they were read)."""
        if stream not in self._lines:
            raise ValueError(f"stream must be one of {', '.join(self._lines)}, not {stream!r}")
        with self._changed:
            return list(self._lines[stream])

    def poll(self) -> int | None:
        """The exit code, or None while the child runs (``Popen.poll``)."""
        return self.process.poll()

    def readers_done(self) -> bool:
        """True once every reader reached the end of its stream (the child and all it started closed the pipes)."""
        return not any(reader.is_alive() for reader in self._readers)

    def wait_for_output(self, text: str, timeout_s: float, *, after: int = 0) -> bool:
        """Wait (bounded) until ``text`` appears in ``output`` after its character ``after``.

        Parameters
        ----------
        text
            What to look for (a plain substring; it may span lines).
        timeout_s
            The most to wait, in wall seconds.
        after
            Look only at ``output[after:]`` (pass ``len(output)`` taken earlier to wait for a new occurrence).

        Returns
        -------
        bool
            True if it appeared; False if ``timeout_s`` passed or the child exited and its output was read to the end
            without it.
        """
        return self.wait_until(lambda lines: text in "".join(lines)[after:], timeout_s)

    def wait_until(self, predicate: Callable[[list[str]], bool], timeout_s: float) -> bool:
        """Wait (bounded) until ``predicate`` is true of the stdout lines read so far.

        Parameters
        ----------
        predicate
            Called with the list of lines (newlines included) each time one arrives, with the lock held: it must
            neither keep nor change the list, nor block.
        timeout_s
            The most to wait, in wall seconds.

        Returns
        -------
        bool
            True once the predicate was; False if ``timeout_s`` passed, or the child exited and its output was read
            to the end (or ``_DRAIN_S`` passed, if something it started holds the pipe open) without it.
        """
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while True:
                if predicate(self._lines["stdout"]):
                    return True
                now = time.monotonic()
                if now >= deadline:
                    return False
                if self.process.poll() is not None:
                    deadline = min(deadline, now + _DRAIN_S)
                    if self.readers_done():
                        return bool(predicate(self._lines["stdout"]))
                self._changed.wait(min(deadline - now, _WAKE_S))

    def send_signal(self, signum: int) -> None:
        """Send ``signum`` to the child (to its group with ``group``) if it is still there."""
        if self._group:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.process.pid, signum)
        elif self.process.poll() is None:
            self.process.send_signal(signum)

    def join_readers(self, timeout_s: float) -> None:
        """Wait (bounded, ``timeout_s`` per reader) until the output is read to its end."""
        for reader in self._readers:
            reader.join(timeout_s)

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGTERM, wait (bounded by ``timeout_s``), SIGKILL if the child did not stop, join the readers.

        With ``group`` the signals go to the whole group, SIGTERM even when the child itself has already exited,
        and a last SIGKILL takes whatever is left in it. Returns the exit code.
        """
        if self._group or self.process.poll() is None:
            self.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.kill(timeout_s)
        if self._group:
            self.send_signal(signal.SIGKILL)  # anything the child left behind in its group
        self.join_readers(timeout_s)
        return self.process.returncode

    def kill(self, timeout_s: float = 10.0) -> int:
        """SIGKILL (to the group with ``group``) and wait (bounded) for the child; return its exit code."""
        if self._group:
            self.send_signal(signal.SIGKILL)
        elif self.process.poll() is None:
            self.process.kill()
        return self.process.wait(timeout_s)
