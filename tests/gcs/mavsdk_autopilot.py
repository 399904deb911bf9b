"""An independent autopilot for interoperability tests: MAVSDK (C++ core, mavsdk 4.x wheel) acting as a vehicle
with its MissionRawServer. Run as its own process::

    python tests/gcs/mavsdk_autopilot.py --connect udpin://127.0.0.1:PORT --lifetime 60

It prints ``READY`` once serving and ``MISSION <n> items`` for every upload it accepted, and exits after
``--lifetime`` seconds or when stdin closes (so a crashed test cannot leave it running).
"""

from __future__ import annotations

import argparse
import sys
import threading
import time

from mavsdk.component_type import ComponentType
from mavsdk.connection_result import ConnectionResult
from mavsdk.mavsdk import Configuration, Mavsdk
from mavsdk.plugins.mission_raw_server.mission_raw_server import MissionRawServer


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connect", required=True, help="MAVSDK connection URL, e.g. udpin://127.0.0.1:14540")
    parser.add_argument("--lifetime", type=float, default=60.0, help="exit after this many seconds")
    args = parser.parse_args(argv)

    config = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
    mavsdk = Mavsdk(config)
    result = mavsdk.add_any_connection(args.connect)
    if result != ConnectionResult.SUCCESS:
        print(f"cannot open {args.connect}: {result}", file=sys.stderr, flush=True)
        return 2
    server = MissionRawServer(mavsdk.server_component())
    server.subscribe_incoming_mission(
        lambda res, plan, _ud: print(f"MISSION {len(plan.mission_items)} items {res.name}", flush=True)
    )
    print("READY", flush=True)

    stdin_closed = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), stdin_closed.set()), daemon=True).start()
    stdin_closed.wait(args.lifetime)
    server.destroy()
    mavsdk.destroy()
    time.sleep(0.05)
    return 0


if __name__ == "__main__":
    sys.exit(main())
