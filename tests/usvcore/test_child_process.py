"""``usvcore.child_process.ChildProcess`` on real ``python -c`` children: output read while they run, bounded waits
that end early when the child exits, and a stop that escalates from SIGTERM to SIGKILL (to the group with
``group``)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest

from sim.process import wait_until
from usvcore.child_process import ChildProcess


def _start(code: str, *, stderr: int = subprocess.PIPE, new_session: bool = False) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-u", "-c", textwrap.dedent(code)], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
        stderr=stderr, text=True, bufsize=1, start_new_session=new_session,
    )  # fmt: skip


def test_collects_stdout_and_stderr_apart_and_sees_every_line_of_an_exited_child():
    child = ChildProcess(_start("import sys\nfor i in range(500): print('line', i)\nprint('oops', file=sys.stderr)"))
    try:
        assert child.wait_for_output("line 499\n", 60)
        assert child.process.wait(60) == 0
        child.join_readers(60)
        assert child.output == "".join(f"line {i}\n" for i in range(500))
        assert child.errors == "oops\n"
        assert child.lines()[:2] == ["line 0\n", "line 1\n"]
        assert child.lines("stderr") == ["oops\n"]
        assert child.poll() == 0 and child.pid == child.process.pid
    finally:
        child.stop()


def test_stderr_merged_into_output_and_on_line_sees_each_line_with_its_stream():
    seen: list[tuple[str, str]] = []
    child = ChildProcess(
        _start("import sys\nprint('a')\nprint('b', file=sys.stderr)", stderr=subprocess.STDOUT),
        on_line=lambda line, stream: seen.append((line, stream)),
    )
    assert child.process.wait(60) == 0
    child.join_readers(60)
    assert sorted(child.output.splitlines()) == ["a", "b"]
    assert child.errors == ""
    assert sorted(seen) == [("a\n", "stdout"), ("b\n", "stdout")]


def test_wait_for_output_returns_false_soon_after_the_child_exits_without_the_text():
    child = ChildProcess(_start("print('started')\nraise SystemExit(3)"))
    try:
        # a 600 s bound that must not be used up: the wait ends on the exit (the call would hang the test otherwise)
        assert not child.wait_for_output("never printed", 600)
        assert child.poll() == 3
        assert "started" in child.output
    finally:
        child.stop()


def test_wait_for_output_after_looks_only_at_newer_output_and_times_out_while_the_child_runs():
    child = ChildProcess(_start("import time\nprint('ready')\ntime.sleep(600)"))
    try:
        assert child.wait_for_output("ready", 60)
        assert not child.wait_for_output("ready", 0.5, after=len(child.output))
        assert child.poll() is None  # the False above was the timeout, not an exit
    finally:
        assert child.stop(10) == -signal.SIGTERM


def test_stop_kills_a_child_that_ignores_sigterm():
    child = ChildProcess(_start("""
        import signal, time
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        print('ignoring', flush=True)
        time.sleep(600)
    """))
    assert child.wait_for_output("ignoring", 60)
    assert child.stop(timeout_s=1.0) == -signal.SIGKILL
    assert child.readers_done()


def test_group_stop_takes_the_grandchildren_too():
    child = ChildProcess(_start("""
        import subprocess, sys, time
        grandchild = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(600)'])
        print('grandchild', grandchild.pid, flush=True)
        time.sleep(600)
    """, new_session=True), group=True)
    assert child.wait_for_output("grandchild ", 60)
    grandchild = int(child.output.split()[1])
    assert child.stop(10) == -signal.SIGTERM

    def gone() -> bool:
        try:
            os.kill(grandchild, 0)
        except ProcessLookupError:
            return True
        # a zombie until init reaps it: it still has a pid but is no longer running
        with open(f"/proc/{grandchild}/stat") as stat:
            return stat.read().split(")")[-1].split()[0] == "Z"

    assert wait_until(gone, 30)


def test_kill_and_stop_of_an_exited_child_answer_its_code():
    child = ChildProcess(_start("raise SystemExit(5)"))
    assert child.process.wait(60) == 5
    assert child.kill() == 5
    assert child.stop() == 5


def test_all_lines_interleave_both_streams_and_a_wrong_stream_name_is_a_clear_error():
    child = ChildProcess(_start("import sys\nprint('out')\nprint('err', file=sys.stderr)"))
    assert child.process.wait(60) == 0
    child.join_readers(60)
    assert sorted(child.lines("all")) == ["err\n", "out\n"]
    with pytest.raises(ValueError, match="stdout, stderr, all, not 'stdin'"):
        child.lines("stdin")
