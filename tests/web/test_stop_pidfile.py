"""``web.stop_pidfile``: only a stop process is ever ended through the pid file (a stale file naming a pid that
another program now has, a garbled file, our own pid: nothing is signalled)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from sim.process import wait_until
from web.stop_pidfile import end_previous, pid_file, write_pid


def test_the_file_sits_beside_the_database():
    assert pid_file(Path("/srv/usv/shore.sqlite3")) == Path("/srv/usv/shore.sqlite3.stop-process.pid")


def test_nothing_is_ended_for_a_missing_garbled_or_foreign_pid(tmp_path: Path):
    path = tmp_path / "x.pid"
    assert end_previous(path) is None  # no file
    path.write_text("not a pid\n")
    assert end_previous(path) is None
    write_pid(path, os.getpid())
    assert end_previous(path) is None  # ourselves
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        write_pid(path, other.pid)
        assert end_previous(path, wait_s=0.5) is None  # a pid another program holds now
        assert other.poll() is None, "not signalled"
    finally:
        other.kill()
        other.wait(10)


def test_a_stop_process_is_ended(tmp_path: Path):
    """A process whose command line names the module (a stand-in: ``-c`` code, then ``web.stop_process``)."""
    path = tmp_path / "x.pid"
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)", "-m", "web.stop_process"])
    try:
        cmdline = Path(f"/proc/{child.pid}/cmdline")
        assert wait_until(lambda: b"web.stop_process" in cmdline.read_bytes(), 30.0), "the child started"
        write_pid(path, child.pid)
        assert end_previous(path, wait_s=10.0) == child.pid
        assert child.wait(10) != 0
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(10)
