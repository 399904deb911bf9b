"""An independent vehicle for interoperability tests: MAVSDK (C++ core in the mavsdk 4.x wheel) acting as an
autopilot with its MissionRawServer (missions) and ActionServer (arm/disarm). Run as its own process::

    python tests/gcs/mavsdk_vehicle.py --connect udpin://127.0.0.1:PORT [--refuse-arming] [--lifetime 60]

It prints ``READY`` once serving, ``MISSION <n> items <result>`` for every upload it accepted and ``ARM <bool>``
for every arm/disarm request, and exits after ``--lifetime`` seconds or when stdin closes (so a crashed test cannot
leave it running). Tests start it with ``spawn()``.
"""

from __future__ import annotations

import argparse
import contextlib
import select
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

READY_TIMEOUT_S = 15.0


@contextlib.contextmanager
def spawn(port: int, *options: str, lifetime_s: float = 120.0) -> Iterator[subprocess.Popen]:
    """Run this script serving ``udpin://127.0.0.1:port`` until the block ends; yields the process once READY."""
    command = [sys.executable, str(Path(__file__).resolve()), "--connect", f"udpin://127.0.0.1:{port}",
               "--lifetime", str(lifetime_s), *options]  # fmt: skip
    process = subprocess.Popen(
        command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
    )
    assert process.stdout is not None and process.stdin is not None  # both PIPE
    try:
        ready = select.select([process.stdout], [], [], READY_TIMEOUT_S)[0] and process.stdout.readline() == "READY\n"
        assert ready, f"MAVSDK vehicle did not start within {READY_TIMEOUT_S} s"
        yield process
    finally:
        process.stdin.close()  # it exits when its stdin closes
        try:
            process.wait(10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(5)


def main(argv: list[str] | None = None) -> int:
    from mavsdk.component_type import ComponentType
    from mavsdk.connection_result import ConnectionResult
    from mavsdk.mavsdk import Configuration, Mavsdk
    from mavsdk.plugins.action_server.action_server import ActionServer
    from mavsdk.plugins.mission_raw_server.mission_raw_server import MissionRawServer

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connect", required=True, help="MAVSDK connection URL, e.g. udpin://127.0.0.1:14540")
    parser.add_argument("--refuse-arming", action="store_true", help="answer arm requests with a refusal")
    parser.add_argument("--lifetime", type=float, default=60.0, help="exit after this many seconds")
    args = parser.parse_args(argv)

    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
    result = mavsdk.add_any_connection(args.connect)
    if result != ConnectionResult.SUCCESS:
        print(f"cannot open {args.connect}: {result}", file=sys.stderr, flush=True)
        return 2
    missions = MissionRawServer(mavsdk.server_component())
    missions.subscribe_incoming_mission(
        lambda res, plan, _ud: print(f"MISSION {len(plan.mission_items)} items {res.name}", flush=True)
    )
    action = ActionServer(mavsdk.server_component())
    action.set_armable(not args.refuse_arming, not args.refuse_arming)
    action.set_disarmable(True, True)
    action.subscribe_arm_disarm(lambda _res, arm, _ud: print(f"ARM {arm.arm}", flush=True))
    print("READY", flush=True)

    stdin_closed = threading.Event()
    def wait_for_stdin_eof() -> None:
        sys.stdin.read()
        stdin_closed.set()

    threading.Thread(target=wait_for_stdin_eof, daemon=True).start()
    stdin_closed.wait(args.lifetime)
    action.destroy()
    missions.destroy()
    mavsdk.destroy()
    time.sleep(0.05)
    return 0


if __name__ == "__main__":
    sys.exit(main())
