"""The one in-process closed loop of the experiments: no MAVLink, no wall clock, so a seeded run gives the same
numbers on any machine. It flies any plant that can be read and stepped (``Plant``): the simulated boat
(``sim.world.World``: path following, the zigzag, the campaigns' in-process runs) and the paper's error kinematics
behind Fig. 6 (``experiments.closed_loop.KinematicsPlant``: the paper study, the follower on that plant).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, TypeVar

Reading = TypeVar("Reading", covariant=True)
Command = TypeVar("Command", contravariant=True)
R = TypeVar("R")
C = TypeVar("C")


class Plant(Protocol[Reading, Command]):
    """What the loop flies: read it now, then hold a command over a period."""

    def measure(self) -> Reading: ...

    def step(self, command: Command, dt: float, /) -> None: ...


def fly_world(world: Plant[R, C], control: Callable[[R], C | None], period_s: float, max_steps: int) -> bool:
    """Each period read the plant and give the reading to ``control``, which may log the plant's state (still the
    state of that reading) and answers the command held over the period, or None when it is done; at most
    ``max_steps`` readings. True when ``control`` said it was done (the plant is not stepped after that reading)."""
    for _ in range(max_steps):  # bounded
        command = control(world.measure())
        if command is None:
            return True
        world.step(command, period_s)
    return False
