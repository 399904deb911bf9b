"""Helpers shared by the system tests: free loopback ports, bounded waiting, and the simulator as a process
(``start_sim``)."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

# The simulator as a real process lives in the library (examples and benchmarks use it too).
from sim.process import READY_PREFIX, SimProcess, SimStartError, free_tcp_port, free_udp_port, start_sim, wait_until

__all__ = [
    "READY_PREFIX", "REPO_ROOT", "SimProcess", "SimStartError", "ahead_of_the_other_tests", "free_tcp_port",
    "free_udp_port", "start_sim", "wait_until",
]  # fmt: skip

REPO_ROOT = Path(__file__).resolve().parent.parent



@contextlib.contextmanager
def ahead_of_the_other_tests(niceness: int = -5) -> Iterator[bool]:
    """Run the block, and every process it starts (they inherit it), at a higher scheduling priority where allowed.

    For the few tests whose figures measure a real-time loop (a companion stepping at 12.5 Hz of simulated time):
    beside the other pytest workers on two cores such a loop is starved and its errors measure the machine (the
    tests detect that and fly again slower). On a boat the companion has its computer to itself; here, as root (CI),
    it is given the processor first. Yields whether the priority was raised; restored afterwards."""
    before = os.getpriority(os.PRIO_PROCESS, 0)
    try:
        os.setpriority(os.PRIO_PROCESS, 0, niceness)
    except PermissionError:  # an ordinary user cannot raise it: the test's own starvation check still holds
        yield False
        return
    try:
        yield True
    finally:
        os.setpriority(os.PRIO_PROCESS, 0, before)
