"""An independent vehicle for command interoperability tests: MAVSDK's ActionServer (C++ core in the mavsdk 4.x
wheel) acting as an autopilot that may be armed and disarmed. Run as its own process::

    python tests/gcs/mavsdk_action_vehicle.py --connect udpin://127.0.0.1:PORT [--refuse-arming] --lifetime 30

Prints ``READY`` once serving and ``ARM <bool>`` for every arm/disarm request MAVSDK passed on; exits after
``--lifetime`` seconds or when stdin closes (a crashed test cannot leave it running).
"""

from __future__ import annotations

import argparse
import sys
import threading
import time

from mavsdk.component_type import ComponentType
from mavsdk.connection_result import ConnectionResult
from mavsdk.mavsdk import Configuration, Mavsdk
from mavsdk.plugins.action_server.action_server import ActionServer


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connect", required=True, help="MAVSDK connection URL, e.g. udpin://127.0.0.1:14540")
    parser.add_argument("--refuse-arming", action="store_true", help="answer arm requests with a refusal")
    parser.add_argument("--lifetime", type=float, default=30.0, help="exit after this many seconds")
    args = parser.parse_args(argv)

    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
    result = mavsdk.add_any_connection(args.connect)
    if result != ConnectionResult.SUCCESS:
        print(f"cannot open {args.connect}: {result}", file=sys.stderr, flush=True)
        return 2
    server = ActionServer(mavsdk.server_component())
    server.set_armable(not args.refuse_arming, not args.refuse_arming)
    server.set_disarmable(True, True)
    server.subscribe_arm_disarm(lambda _res, arm, _ud: print(f"ARM {arm.arm}", flush=True))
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
