"""The one in-process closed loop on the simulated boat (``sim.world``), shared by path following, the zigzag and the
campaigns' in-process runs: no MAVLink, no wall clock, so a seeded world gives the same numbers on any machine.

(``experiments.closed_loop`` is another plant, the paper's error kinematics with its literal K, not the world.)
"""

from __future__ import annotations

from collections.abc import Callable

from sim.sensors import Measurement
from sim.vessel import ActuatorCommand
from sim.world import World


def fly_world(world: World, control: Callable[[Measurement], ActuatorCommand | None], period_s: float,
              max_steps: int) -> bool:
    """Each period read the world's sensors and give the reading to ``control``, which may log ``world.state``
    (still the state of that reading) and answers the command held over the period, or None when it is done; at
    most ``max_steps`` readings. True when ``control`` said it was done (the world is not stepped after that
    reading)."""
    for _ in range(max_steps):  # bounded
        command = control(world.measure())
        if command is None:
            return True
        world.step(command, period_s)
    return False
