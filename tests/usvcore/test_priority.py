"""``usvcore.priority.raise_priority``: lowers the niceness where allowed, never raises it (in a child process, so the
test run keeps its own)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests.harness import REPO_ROOT

PROBE = """
import os, sys
from usvcore.priority import raise_priority
start = os.getpriority(os.PRIO_PROCESS, 0)
print(start, raise_priority(int(sys.argv[1]) if sys.argv[1] != "start" else start))
"""


def run(target: str) -> tuple[int, int]:
    out = subprocess.run([sys.executable, "-c", PROBE, target], cwd=REPO_ROOT, capture_output=True, text=True,
                         timeout=60, check=True)  # fmt: skip
    start, now = map(int, out.stdout.split())
    return start, now


def test_a_higher_niceness_is_never_taken():
    start, now = run("19")
    assert now == start < 19


def test_a_lower_niceness_is_taken_where_the_system_allows():
    start, now = run(str(os.getpriority(os.PRIO_PROCESS, 0) - 1))
    may = os.geteuid() == 0  # root may; an ordinary user without CAP_SYS_NICE keeps what it was given
    assert now == (start - 1 if may else start), (start, now)


REALTIME = """
import os
from usvcore.priority import describe, take_realtime
print(take_realtime(10), describe(), sep=";")
"""


def test_realtime_scheduling_is_taken_where_allowed_and_stated():
    out = subprocess.run([sys.executable, "-c", REALTIME], cwd=REPO_ROOT, capture_output=True, text=True, timeout=60,
                         check=True)  # fmt: skip
    taken, described = out.stdout.strip().split(";")
    if taken == "True":
        assert described == "SCHED_RR 10"
    else:  # not permitted here: the process keeps its ordinary scheduling and says its niceness
        assert os.geteuid() != 0 and described.startswith("nice "), out.stdout


def test_a_realtime_priority_outside_1_99_is_refused():
    from usvcore.priority import take_realtime

    with pytest.raises(ValueError, match="real-time priority 0: expected 1-99"):
        take_realtime(0)
