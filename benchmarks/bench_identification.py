"""K/T identification accuracy: the output-error fit against the paper's method (eq. 23-27), by heading noise.

Simulated +/-15 degree zigzags (60 s, 10 Hz, rate-limited rudder) and 15 degree turning circles of two known
Nomoto boats, several seeds per row. Errors are mean absolute relative errors over the seeds; "refused" counts the
logs an estimator declined (IdentificationError) instead of answering; the last column is what the paper's
averages come to with its plausibility checks switched off (and how many gave T <= 0). The fit time is wall time
per fit.
"""

from __future__ import annotations

import contextlib
import math
import time

import numpy as np

from autopilot.config import HEU3, RUDDER_RATE_LIMIT_RAD_S
from autopilot.identification import fit_nomoto, paper_method
from autopilot.maneuver_log import IdentificationError
from autopilot.maneuver_simulation import simulate_turning_circle, simulate_zigzag
from autopilot.nomoto import NomotoModel

BOATS = [("HEU-3 K=0.422 T=0.407", HEU3), ("K=0.2 T=3", NomotoModel(K=0.2, T=3.0, U=1.5))]
NOISE_DEG = [0.0, 0.1, 0.5, 1.0, 2.0]
SEEDS = range(5)


def _errors(results, boat):
    if not results:
        return "-", "-"
    k = np.mean([abs(r.K / boat.K - 1) for r in results]) * 100
    t = np.mean([abs(r.T / boat.T - 1) for r in results]) * 100
    return f"{k:.2f}", f"{t:.2f}"


def main() -> None:
    header = ("boat", "noise deg", "fit K err %", "fit T err %", "fit refused", "fit ms",
              "paper K err %", "paper T err %", "paper refused", "unchecked paper T err %")  # fmt: skip
    rows = []
    for name, boat in BOATS:
        for noise in NOISE_DEG:
            fits, papers, unchecked, fit_refused, paper_refused, fit_time = [], [], [], 0, 0, 0.0
            for seed in SEEDS:
                zigzag = simulate_zigzag(boat, noise_deg=noise, yaw_rate_noise_deg_s=0.0, seed=seed)
                turning = simulate_turning_circle(boat, noise_deg=noise, yaw_rate_noise_deg_s=0.0, seed=seed)
                t0 = time.perf_counter()
                try:
                    fits.append(fit_nomoto(zigzag))
                except IdentificationError:
                    fit_refused += 1
                fit_time += time.perf_counter() - t0
                try:
                    papers.append(paper_method(zigzag, turning_log=turning))
                except IdentificationError:
                    paper_refused += 1
                # what the averages come to with the plausibility checks off (T <= 0 is still refused)
                with contextlib.suppress(IdentificationError):
                    unchecked.append(paper_method(zigzag, turning_log=turning, max_relative_std=math.inf,
                                                  max_model_error_rad=math.inf))  # fmt: skip
            n = len(SEEDS)
            rows.append((name, f"{noise:g}", *_errors(fits, boat), f"{fit_refused}/{n}", f"{1e3 * fit_time / n:.0f}",
                         *_errors(papers, boat), f"{paper_refused}/{n}",
                         f"{_errors(unchecked, boat)[1]} ({n - len(unchecked)} T<=0)"))  # fmt: skip
    widths = [max(len(str(c)) for c in col) for col in zip(header, *rows, strict=True)]
    for row in (header, *rows):
        print("  ".join(f"{c:>{w}}" if i else f"{c:<{w}}" for i, (c, w) in enumerate(zip(row, widths, strict=True))))
    rate = math.degrees(RUDDER_RATE_LIMIT_RAD_S)
    print(f"(zigzag: 60 s at 10 Hz, rudder rate {rate:.0f} deg/s; {len(SEEDS)} seeds per row)")


if __name__ == "__main__":
    main()
