"""The companion against the simulator's AUTO per sensor grade (issue 22): ideal, rtk, gnss and phone sensors
(the simulator's ``sensors.preset``, the companion's noise from what the flight controller reports), each
back-end, on tuning seeds and on held-out seeds that no tuning looked at, reported apart.

The flights are those of ``benchmarks.companion_flights`` (real simulator and companion processes on 127.0.0.1, the
lawnmower of 150 m legs across a 0.2 m/s current, 0.3 m waves, the 3-DOF boat, models from ``identify-vehicle``),
with the whole sensor preset (wander included), and the ratio test's sea (``gnss-white``: the ordinary GNSS's
white noise without its wander) beside them. Errors on the simulator's
true position, straight legs two ways: the whole straight (10 m after a waypoint, outside the corners, to 10 m
before the next) and its steady part (from ``STEADY_SETTLE_M`` after the turn). Over several seeds the RMS is
pooled over all samples. A flight whose companion was starved (``companion_flights.fly_fed``) is flown again
slower; one that stays starved is marked.
"""

from __future__ import annotations

import functools
import math
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from benchmarks.companion_flights import (
    RATIO_SEA,
    Flight,
    errors_of,
    fly_auto,
    fly_companion,
    fly_fed,
    identify_vehicle,
)  # fmt: skip

GRADES = ("ideal", "rtk", "gnss", "phone")
#: the ordinary-GNSS white noise without its wander (the ratio test's sea, ``companion_flights.RATIO_SEA``)
GNSS_WHITE = "gnss-white"
BACKENDS = ("steering", "yaw-rate")
#: the seeds tuning was done on, and the ones it never saw (issue 22: reported separately)
TUNING_SEEDS = (11, 12)
HELD_OUT_SEEDS = (23, 37)
#: the whole straight starts where the corner zone (10 m around a waypoint) ends; the steady part 25 m after it
WHOLE_SETTLE_M = 10.0
STEADY_SETTLE_M = 25.0
#: simulated speed-up, then the slower one for a starved companion
SPEEDUPS = (5.0, 2.0)


def grade_sea(grade: str) -> tuple[str, ...]:
    """The simulator's ``--set`` items of the benchmark's sea with the ``grade`` sensor preset (or ``GNSS_WHITE``)."""
    if grade == GNSS_WHITE:
        return RATIO_SEA
    if grade not in GRADES:
        raise ValueError(f"unknown sensor grade {grade!r}; known: {', '.join((*GRADES, GNSS_WHITE))}")
    return ("environment.current_speed_m_s=0.2", "environment.current_to_deg=90.0", "environment.wave_height_m=0.3",
            'vessel.model="3dof"', f'sensors.preset="{grade}"')  # fmt: skip


@dataclass(frozen=True)
class Pooled:
    """Straight-leg RMS (m) over several flights' samples, whole and steady; how many flights were starved."""

    whole_rms_m: float
    steady_rms_m: float
    flights: int
    starved: int


def pooled(flights: Sequence[Flight]) -> Pooled:
    def rms(settle_m: float) -> float:
        squares = samples = 0.0
        for flight in flights:
            e = errors_of(flight.track, settle_m)
            if e.straight_samples:
                squares += e.straight_rms_m**2 * e.straight_samples
                samples += e.straight_samples
        return math.sqrt(squares / samples) if samples else math.nan

    return Pooled(rms(WHOLE_SETTLE_M), rms(STEADY_SETTLE_M), len(flights), sum(f.starved for f in flights))


def fly_seeds(fly: Callable[[float, int], Flight], seeds: Sequence[int]) -> list[Flight]:
    """``fly(speedup, seed)`` on each seed (again slower when starved)."""
    return [fly_fed(functools.partial(_at_seed, fly, seed), SPEEDUPS) for seed in seeds]


def _at_seed(fly: Callable[[float, int], Flight], seed: int, speedup: float) -> Flight:
    return fly(speedup, seed)


def legs_ahead(mpc: Sequence[Flight], auto: Sequence[Flight]) -> tuple[int, int]:
    """(legs whose steady-part RMS is below AUTO's on the same seed, legs measured by both), over flights paired by
    seed: "ahead on the steady part of every leg" is ``ahead == measured``."""
    ahead = measured = 0
    for ours, theirs in zip(mpc, auto, strict=True):
        legs = (errors_of(flight.track, STEADY_SETTLE_M).leg_rms_m for flight in (ours, theirs))
        for a, b in zip(*legs, strict=True):
            if not (math.isnan(a) or math.isnan(b)):
                measured += 1
                ahead += a < b
    return ahead, measured


def auto_flier(grade: str) -> Callable[[float, int], Flight]:
    return lambda speedup, seed: fly_auto(speedup, seed, grade_sea(grade))


def companion_flier(grade: str, backend: str, config: Path,
                    overrides: Sequence[str] = ()) -> Callable[[float, int], Flight]:  # fmt: skip
    return lambda speedup, seed: fly_companion(f"MPC {backend} {grade}", backend, config, overrides, speedup, seed,
                                               sea=grade_sea(grade))  # fmt: skip


def identified_configs(root: Path) -> dict[str, Path]:
    """Both back-ends' models identified on the 3-DOF boat (``identify-vehicle``), as companion config files."""
    configs = {}
    for backend in BACKENDS:
        out = root / f"{backend}.toml"
        code, output = identify_vehicle(out, backend=backend, vessel_model="3dof")
        if code != 0:
            raise SystemExit(f"identify-vehicle {backend} failed:\n{output}")
        configs[backend] = out
        print(next(line for line in output.splitlines() if "identified" in line), flush=True)
    return configs


def _cell(flights: Sequence[Flight], auto: Sequence[Flight] | None) -> str:
    value = pooled(flights)
    text = f"{value.whole_rms_m:.3f} / {value.steady_rms_m:.3f}"
    if auto is not None:
        theirs = pooled(auto)
        ahead, measured = legs_ahead(flights, auto)
        text += (f" ({value.whole_rms_m / theirs.whole_rms_m:.2f}x / {value.steady_rms_m / theirs.steady_rms_m:.2f}x;"
                 f" ahead on {ahead}/{measured} legs)")  # fmt: skip
    if value.starved:
        text += f" [{value.starved} of {value.flights} starved]"
    return text


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="bench-grades-") as tmp:
        configs = identified_configs(Path(tmp))
        print()
        print(f"tuning seeds {', '.join(map(str, TUNING_SEEDS))}; held-out seeds {', '.join(map(str, HELD_OUT_SEEDS))};"
              f" straight-leg RMS (m), whole / steady (from {STEADY_SETTLE_M:g} m after the turn), the ratios to "
              "AUTO, and the legs whose steady part is ahead of AUTO's on the same seed")  # fmt: skip
        print()
        print("| sensors | controller | back-end | tuning seeds | held-out seeds |")
        print("| --- | --- | --- | --- | --- |")
        for grade in (*GRADES, GNSS_WHITE):
            auto = [fly_seeds(auto_flier(grade), seeds) for seeds in (TUNING_SEEDS, HELD_OUT_SEEDS)]
            print(f"| {grade} | AUTO (simulator's L1) | - | {_cell(auto[0], None)} | {_cell(auto[1], None)} |",
                  flush=True)  # fmt: skip
            for backend in BACKENDS:
                fly = companion_flier(grade, backend, configs[backend])
                mpc = [fly_seeds(fly, seeds) for seeds in (TUNING_SEEDS, HELD_OUT_SEEDS)]
                print(f"| {grade} | MPC + estimator | {backend} | {_cell(mpc[0], auto[0])} | "
                      f"{_cell(mpc[1], auto[1])} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
