"""Station keeping: the companion's hold (``autopilot.station``) beside the simulator's own station keeping (its
Loiter), in-process (``experiments.station_keeping``): true distance to the point, RMS and largest, over 120 s after
20 s to settle, from an approach at cruise speed 10 m short of the point.

Rows: the issue's sea (0.2 m/s current to the east, 5 m/s wind from the north with the default gusts) and the same
current in calm air, per sensor preset (gnss, rtk); the companion with its default heading policy (into the
estimated set) and with a fixed heading into the wind (param4 = 360); the seeds the hold was tuned on (1-3) and
held-out seeds (11-13) apart, mean of the seeds' RMS and the largest of their maxima, and the RMS over the window's
last 60 s (the hold once the line has turned into the set). Beside them the receiver's wander (RMS over the window,
mean of the seeds): the floor of any hold on those sensors, since no filter averages it away.

First the static balance of each sea (``experiments.hold_statics``): the heading at which the still boat has no
force across its hull, and the rudder moment that heading needs against what full rudder gives at the thrust that
stems the sea (at the mean wind and one gust standard deviation above it).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from experiments.hold_statics import lateral_balance
from experiments.station_keeping import MEASURE_S, SETTLE_S, HoldRun, fly_loiter, fly_station_keeper, station_config
from sim.config import SimConfig

SEED_SETS = {"tuned 1-3": (1, 2, 3), "held out 11-13": (11, 12, 13)}
SEAS = {"0.2 m/s current, 5 m/s wind": {}, "0.2 m/s current, calm air": {"wind_speed_m_s": 0.0, "gust_std_m_s": 0.0}}
CONTROLLERS: dict[str, Callable[[SimConfig], HoldRun]] = {
    "companion, into the set": fly_station_keeper,
    "companion, heading 360": lambda config: fly_station_keeper(config, heading_rad=math.radians(360.0)),
    "simulator's Loiter": fly_loiter,
}


def statics() -> None:
    for sea, environment in SEAS.items():
        config = station_config("rtk", 1, **environment)
        winds = [None] if config.environment.wind_speed_m_s == 0.0 else \
            [None, config.environment.wind_speed_m_s + config.environment.gust_std_m_s]  # fmt: skip
        for wind in winds:
            b = lateral_balance(config, wind_speed_m_s=wind)
            label = "mean wind" if wind is None else f"wind {wind:.1f} m/s"
            print(f"statics {sea:28s} {label:14s} heading {math.degrees(b.heading_rad):5.1f} deg,"
                  f" thrust {b.thrust_n:4.2f} N, rudder moment needed {abs(b.moment_needed_n_m):4.2f} N m,"
                  f" full rudder gives {b.rudder_moment_max_n_m:4.2f} N m"
                  f" (margin {b.rudder_margin_n_m:+.2f})")  # fmt: skip


def main() -> None:
    statics()
    print(f"true distance to the point over {MEASURE_S:.0f} s after {SETTLE_S:.0f} s to settle")
    print(f"{'sea':28s} {'sensors':8s} {'seeds':15s} {'controller':26s} {'RMS (m)':>8s} {'max (m)':>8s} "
          f"{'last 60 s':>9s} {'wander':>7s}")  # fmt: skip
    for sea, environment in SEAS.items():
        for preset in ("gnss", "rtk"):
            for seeds_name, seeds in SEED_SETS.items():
                for name, fly in CONTROLLERS.items():
                    runs = [fly(station_config(preset, seed, **environment)) for seed in seeds]
                    rms = float(np.mean([r.rms_m for r in runs]))
                    late = float(np.mean([r.last_rms_m(60.0) for r in runs]))
                    wander = float(np.mean([r.wander_rms_m for r in runs]))
                    print(f"{sea:28s} {preset:8s} {seeds_name:15s} {name:26s} {rms:8.2f} "
                          f"{max(r.max_m for r in runs):8.2f} {late:9.2f} {wander:7.2f}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
