"""Simulated time versus wall time.

The vehicle's motion, its telemetry timestamps and its telemetry rates run on the *simulated* clock, which
advances ``speedup`` times faster than the wall clock. Timers that watch a peer (GCS heartbeat failsafe, RC
override timeout, mission-protocol retries) use the *wall* clock, because peers send at wall-clock rates.

``Pacer`` maps simulated time to the wall-clock instant at which it is due. When the process cannot keep up
(a slow 2-core CI box at a high speed-up) the simulated clock lags instead of trying to catch up in a burst:
the anchor slips so that at most ``max_lag_wall_s`` of backlog is ever worked off at once.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

CONTROL_DT_S = 0.02  # the flight controller's control period in simulated time (50 Hz, as Rover's fast loop)


def check_speedup(speedup: float) -> float:
    """Return ``speedup`` as a float; ValueError naming it unless it is finite and in (0, 10000]."""
    value = float(speedup)
    if not (math.isfinite(value) and 0.0 < value <= 10000.0):
        raise ValueError(f"speedup {speedup!r} must be a number in (0, 10000]")
    return value


@dataclass
class Pacer:
    """When simulated time ``t`` is due on the wall clock: ``wall0 + (t - sim0) / speedup``."""

    speedup: float
    wall: Callable[[], float] = time.monotonic
    max_lag_wall_s: float = 0.25

    def __post_init__(self) -> None:
        self.speedup = check_speedup(self.speedup)
        self._wall0 = self.wall()
        self._sim0 = 0.0

    def due_wall(self, sim_time_s: float) -> float:
        """Wall-clock instant (``wall()`` units) at which ``sim_time_s`` is due."""
        return self._wall0 + (sim_time_s - self._sim0) / self.speedup

    def sim_target(self, sim_now_s: float) -> float:
        """The simulated time the world should have reached by now; slips the anchor if far behind."""
        now = self.wall()
        lag = now - self.due_wall(sim_now_s)
        if lag > self.max_lag_wall_s:  # cannot keep up: let simulated time lag instead of bursting
            self._wall0, self._sim0 = now - self.max_lag_wall_s, sim_now_s
        return self._sim0 + (now - self._wall0) * self.speedup

    def wall_until(self, sim_time_s: float) -> float:
        """Seconds of wall time from now until ``sim_time_s`` is due (<= 0 if already due)."""
        return self.due_wall(sim_time_s) - self.wall()
