"""Station keeping: the companion's hold (``autopilot.station``) beside the simulator's own station keeping (its
Loiter), in-process (``experiments.station_keeping``): true distance to the point, RMS and largest, over 120 s after
20 s to settle, from an approach at cruise speed 10 m short of the point.

Rows: the issue's sea (0.2 m/s current to the east, 5 m/s wind from the north with the default gusts) and the same
current in calm air, per sensor preset (gnss, rtk); the companion with its default heading policy (into the
estimated set) and with a fixed heading into the wind (param4 = 360); seeds 1-3, mean of the seeds' RMS and the
largest of their maxima, and the RMS over the window's last 60 s (the hold once the line has turned into the set).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from experiments.station_keeping import MEASURE_S, SETTLE_S, HoldRun, fly_loiter, fly_station_keeper, station_config
from sim.config import SimConfig

SEEDS = (1, 2, 3)
SEAS = {"0.2 m/s current, 5 m/s wind": {}, "0.2 m/s current, calm air": {"wind_speed_m_s": 0.0, "gust_std_m_s": 0.0}}
CONTROLLERS: dict[str, Callable[[SimConfig], HoldRun]] = {
    "companion, into the set": fly_station_keeper,
    "companion, heading 360": lambda config: fly_station_keeper(config, heading_rad=math.radians(360.0)),
    "simulator's Loiter": fly_loiter,
}


def main() -> None:
    print(f"true distance to the point over {MEASURE_S:.0f} s after {SETTLE_S:.0f} s to settle, seeds {SEEDS}")
    print(f"{'sea':28s} {'sensors':8s} {'controller':26s} {'RMS (m)':>8s} {'max (m)':>8s} {'last 60 s':>9s}")
    for sea, environment in SEAS.items():
        for preset in ("gnss", "rtk"):
            for name, fly in CONTROLLERS.items():
                runs = [fly(station_config(preset, seed, **environment)) for seed in SEEDS]
                rms = float(np.mean([r.rms_m for r in runs]))
                late = float(np.mean([r.last_rms_m(60.0) for r in runs]))
                print(f"{sea:28s} {preset:8s} {name:26s} {rms:8.2f} {max(r.max_m for r in runs):8.2f} {late:9.2f}",
                      flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
