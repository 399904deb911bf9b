"""Which stop process belongs to a database: ``<db>.stop-process.pid``.

The stop process outlives the app on purpose (a stop stays possible while the app is gone). An app started again
by hand would then find the old one holding the stop port and the vehicle links; so the stop process writes its
pid here once it is ready, and an app starting its own first ends the one a previous app left (SIGTERM, a bounded
wait, SIGKILL), if that pid is still a ``web.stop_process``.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
from pathlib import Path

MODULE = "web.stop_process"
END_WAIT_S = 10.0


def pid_file(db: Path) -> Path:
    return db.with_name(db.name + ".stop-process.pid")


def write_pid(path: Path, pid: int) -> None:
    """Best effort (a read-only folder must not keep the stop process from running)."""
    with contextlib.suppress(OSError):
        tmp = path.with_name(f".{path.name}.{pid}.tmp")
        tmp.write_text(f"{pid}\n", encoding="ascii")
        os.replace(tmp, path)


def _is_stop_process(pid: int) -> bool:
    try:
        words = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return False  # gone (or not Linux: nothing to end)
    return MODULE.encode() in words


def end_previous(path: Path, *, wait_s: float = END_WAIT_S) -> int | None:
    """End the stop process ``path`` names, if it is one and not ours; return its pid, or None if there was none."""
    try:
        pid = int(path.read_text(encoding="ascii").strip())
    except (OSError, ValueError):
        return None
    if pid == os.getpid() or not _is_stop_process(pid):
        return None
    for sig, wait in ((signal.SIGTERM, wait_s), (signal.SIGKILL, wait_s)):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, sig)
        deadline = time.monotonic() + wait
        while _is_stop_process(pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        if not _is_stop_process(pid):
            return pid
    return pid


__all__ = ["end_previous", "pid_file", "write_pid"]
