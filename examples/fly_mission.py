"""Fly a mission file on the bundled simulator with the ground-control library, end to end over MAVLink/UDP.

    python examples/fly_mission.py [MISSION] [--speedup 20] [--set environment.current_speed_m_s=0.2]

Starts ``python -m sim`` at the mission's home, uploads the mission (verified by download), switches to AUTO,
arms, follows the vehicle's progress until it says "Mission complete", disarms, and prints a summary. The boat
is steered by the flight controller's own waypoint follower (the baseline the companion's MPC is to beat).
Exit status: 0 when the mission completed, 1 when it did not (with the reason), 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from gcs.connection import Connection
from gcs.errors import GcsError
from gcs.mission_files import load_mission
from gcs.vehicle import Vehicle
from sim.process import SimStartError, free_udp_port, start_sim

DEFAULT_MISSION = (
    Path(__file__).resolve().parent.parent / "tests" / "fixtures" / "missions" / "missionplanner-square.waypoints"
)


def fly(mission_path: Path, *, speedup: float, overrides: list[str], timeout_s: float, out=sys.stdout) -> int:
    plan = load_mission(mission_path)  # a bad file fails here, before anything starts
    for warning in plan.warnings:
        print(f"warning: {warning}", file=out)
    if plan.home is None:
        raise GcsError(f"{mission_path}: the mission has no home position to start the simulator at")
    port = free_udp_port()
    extra = [arg for override in overrides for arg in ("--set", override)]
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=speedup, home=(plan.home.lat_deg, plan.home.lon_deg),
                   extra_args=extra) as sim, Connection(f"udpout:127.0.0.1:{port}") as conn:  # fmt: skip
        boat = Vehicle.wait(conn, timeout_s=10)
        report = boat.missions.upload(list(plan.items))
        print(f"uploaded {report.items} items in {report.elapsed_s:.2f} s (verified: {report.verified})", file=out)
        boat.set_mode("AUTO")
        boat.arm()
        last_seq = len(plan.items) - 1
        started, seen_seq, xte = time.monotonic(), -1, []
        while time.monotonic() - started < timeout_s:
            state = boat.state
            if state.mission_seq is not None and state.mission_seq != seen_seq:
                seen_seq = state.mission_seq
                print(f"  heading for item {seen_seq} of {last_seq}", file=out)
            if state.cross_track_error_m is not None:
                xte.append(state.cross_track_error_m)
            if any(m.text == "Mission complete" for m in state.messages):
                break
            if sim.poll() is not None:
                print(f"the simulator stopped (exit {sim.poll()}):\n{sim.stderr}", file=out)
                return 1
            time.sleep(0.05)
        else:
            print(f"not complete after {timeout_s:g} s wall: last item {seen_seq} of {last_seq}", file=out)
            boat.emergency_stop()
            return 1
        wall = time.monotonic() - started
        boat.disarm()
        rms = math.sqrt(sum(e * e for e in xte) / len(xte)) if xte else float("nan")
        worst = max((abs(e) for e in xte), default=float("nan"))
        print(f"mission complete: {wall:.1f} s wall ({wall * speedup:.0f} s simulated at {speedup:g}x); "
              f"cross-track error RMS {rms:.2f} m, max {worst:.2f} m over {len(xte)} samples", file=out)  # fmt: skip
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mission", nargs="?", type=Path, default=DEFAULT_MISSION, help="QGC WPL 110 or .plan file")
    parser.add_argument("--speedup", type=float, default=20.0, help="simulated seconds per wall second (default 20)")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="simulator config override, e.g. environment.current_speed_m_s=0.2 (repeatable)",
    )
    parser.add_argument("--timeout", type=float, default=300.0, help="wall seconds to wait for completion")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.speedup) and args.speedup > 0) or not (math.isfinite(args.timeout) and args.timeout > 0):
        parser.error("--speedup and --timeout must be positive numbers")
    try:
        return fly(args.mission, speedup=args.speedup, overrides=args.set, timeout_s=args.timeout)
    except (GcsError, SimStartError, OSError) as exc:
        print(f"fly_mission: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
