"""Helpers shared by the system tests: free loopback ports, bounded waiting, and the simulator as a process
(``start_sim``)."""

from __future__ import annotations

from pathlib import Path

# The simulator as a real process lives in the library (examples and benchmarks use it too).
from sim.process import READY_PREFIX, SimProcess, SimStartError, free_tcp_port, free_udp_port, start_sim, wait_until

__all__ = [
    "READY_PREFIX", "REPO_ROOT", "SimProcess", "SimStartError", "free_tcp_port", "free_udp_port", "start_sim",
    "wait_until",
]  # fmt: skip

REPO_ROOT = Path(__file__).resolve().parent.parent

