"""A process's CPU priority, raised at start where the system allows it (root, or CAP_SYS_NICE as the service
units grant): the shore's stop process (a lower niceness) and the companion's control loop (round-robin real-time
scheduling) then wait less for a processor behind other work on a loaded computer (``stack.service`` writes the
units); elsewhere a process keeps what it was given, and says so.

Both are per thread on Linux and a new thread takes its creator's: call these before any thread starts."""

from __future__ import annotations

import contextlib
import os


def raise_priority(nice: int) -> int:
    """Lower this process's niceness to ``nice`` where allowed (never raise it); the niceness in force."""
    if os.getpriority(os.PRIO_PROCESS, 0) > nice:
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, 0, nice)
    return os.getpriority(os.PRIO_PROCESS, 0)


def take_realtime(priority: int) -> bool:
    """Round-robin real-time scheduling (SCHED_RR) at ``priority`` (1-99) where allowed; True if taken.

    A woken real-time thread runs at once, ahead of every ordinary one, instead of waiting for the running one's
    time slice to end. The kernel's real-time throttling (``sched_rt_runtime_us``: 95 % of each second by default)
    still leaves ordinary work a share should such a thread spin."""
    if not 1 <= priority <= 99:
        raise ValueError(f"real-time priority {priority}: expected 1-99")
    try:
        os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(priority))
    except (OSError, AttributeError):  # not permitted; AttributeError: no such scheduling on this system
        return False
    return True


def describe() -> str:
    """This thread's scheduling, as a ready line states it: ``SCHED_RR 10`` or ``nice -5``."""
    with contextlib.suppress(OSError, AttributeError):
        if os.sched_getscheduler(0) == os.SCHED_RR:
            return f"SCHED_RR {os.sched_getparam(0).sched_priority}"
    return f"nice {os.getpriority(os.PRIO_PROCESS, 0)}"


__all__ = ["describe", "raise_priority", "take_realtime"]
