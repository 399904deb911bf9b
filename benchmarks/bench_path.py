"""Microseconds per call of the path geometry that runs every control step, and of the WGS84 conversions.

A vessel sails (pure pursuit, 1.55 m/s, 0.08 s steps) along each path while ``PathTracker.update`` is timed,
so the calls see real positions, segment switches included. Median and 99th percentile over >= 2000 calls.
"""

from __future__ import annotations

import math
import time

import numpy as np

from autopilot.curves import fillet_corners, sample_circle
from autopilot.path import PathTracker, WaypointPath
from usvcore.geo import LocalFrame
from usvcore.segment import segment_errors

STEPS = 5000
DT = 0.08
SPEED = 1.55


def _time_tracker(path: WaypointPath) -> tuple[np.ndarray, int]:
    tracker = PathTracker(path, acceptance_radius_m=1.0, start_index=1)
    n, e, psi = path.waypoints[0].north_m, path.waypoints[0].east_m, path.segments[0].tangent_rad
    times = np.empty(STEPS)
    switches = 0
    clock = time.perf_counter_ns
    for k in range(STEPS):
        t0 = clock()
        step = tracker.update(n, e, psi)
        times[k] = clock() - t0
        switches += len(step.events)
        if step.finished:
            tracker.set_target(1)
            n, e = path.waypoints[0].north_m, path.waypoints[0].east_m
            continue
        aim = step.error.tangent_rad - math.atan2(step.error.cross_track_m, 4.0)
        psi += max(-0.05, min(0.05, math.remainder(aim - psi, 2 * math.pi)))
        n, e = n + SPEED * DT * math.cos(psi), e + SPEED * DT * math.sin(psi)
    return times / 1e3, switches


def _time_calls(call, count: int = STEPS) -> np.ndarray:
    times = np.empty(count)
    clock = time.perf_counter_ns
    for k in range(count):
        t0 = clock()
        call(k)
        times[k] = clock() - t0
    return times / 1e3


def main() -> None:
    straight = WaypointPath.from_ne([(0.0, 0.0), (2000.0, 0.0)])
    square = [(0.0, 0.0), (40.0, 0.0), (40.0, 40.0), (0.0, 40.0), (0.0, 0.0)]
    zigzag = WaypointPath.from_ne([(0.0, 0.0)] + [(10.0 * k, 8.0 * (k % 2)) for k in range(1, 200)])
    curved = WaypointPath.from_ne(fillet_corners(square, radius_m=8.0, max_chord_error_m=0.02))
    circle = WaypointPath.from_ne(sample_circle((0.0, 20.0), 20.0, math.pi, max_chord_error_m=0.01))
    rows = []
    for name, path in [("straight 2 km", straight), ("zigzag 10 m legs", zigzag),
                       ("filleted square", curved), ("circle r 20 m", circle)]:  # fmt: skip
        times, switches = _time_tracker(path)
        rows.append((f"PathTracker.update, {name} ({len(path.segments)} segments, {switches} switches)", times))
    seg = straight.segments[0]
    rows.append(("segment_errors", _time_calls(lambda k: segment_errors(seg, 10.0 + k * 1e-3, 2.0, 0.1))))
    frame = LocalFrame(47.3977, 8.5456)
    rows.append(("LocalFrame.to_ne", _time_calls(lambda k: frame.to_ne(47.3977 + k * 1e-7, 8.5456))))
    rows.append(("LocalFrame.to_wgs84", _time_calls(lambda k: frame.to_wgs84(100.0 + k * 1e-3, -50.0))))
    width = max(len(r[0]) for r in rows)
    print(f"{'call':<{width}}  {'median us':>10}  {'p99 us':>8}  {'calls':>6}")
    for name, times in rows:
        print(f"{name:<{width}}  {np.median(times):>10.2f}  {np.percentile(times, 99):>8.2f}  {times.size:>6}")


if __name__ == "__main__":
    main()
