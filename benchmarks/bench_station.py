"""Station keeping: the companion's hold (``autopilot.station``) beside the simulator's own Loiter, in-process
(``experiments.station_keeping``): true distance to the point, RMS and largest, over 120 s after 20 s to settle.

Rows: the issue's sea (0.2 m/s current to the east, 5 m/s wind from the north with gusts) and the same current in
calm air, per sensor preset (gnss, rtk), seeds 1-3, mean of the seeds' RMS and the largest of their maxima.
"""

from __future__ import annotations

import numpy as np

from experiments.station_keeping import MEASURE_S, SETTLE_S, fly_loiter, fly_station_keeper, station_config

SEEDS = (1, 2, 3)
SEAS = {"0.2 m/s current, 5 m/s wind": {}, "0.2 m/s current, no wind": {"wind_speed_m_s": 0.0, "gust_std_m_s": 0.0}}


def main() -> None:
    print(f"true distance to the point over {MEASURE_S:.0f} s after {SETTLE_S:.0f} s to settle, seeds {SEEDS}")
    print(f"{'sea':28s} {'sensors':8s} {'companion RMS / max (m)':>24s} {'simulator Loiter RMS / max (m)':>31s}")
    for sea, environment in SEAS.items():
        for preset in ("gnss", "rtk"):
            ours, loiter = [], []
            for seed in SEEDS:
                config = station_config(preset, seed, **environment)
                ours.append(fly_station_keeper(config))
                loiter.append(fly_loiter(config))
            a = f"{np.mean([r.rms_m for r in ours]):.2f} / {max(r.max_m for r in ours):.2f}"
            b = f"{np.mean([r.rms_m for r in loiter]):.2f} / {max(r.max_m for r in loiter):.2f}"
            print(f"{sea:28s} {preset:8s} {a:>24s} {b:>31s}", flush=True)


if __name__ == "__main__":
    main()
