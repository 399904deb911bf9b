"""MAVSDK's own mission file importers as an independent reader, run as its own process::

    python tests/gcs/mavsdk_mission_import.py qgc FILE.plan [mp FILE.waypoints ...]

For each (kind, file) pair it prints one JSON line ``{"file": ..., "items": [...]}`` with the MISSION_ITEM_INT
fields MAVSDK's ``MissionRaw.import_qgroundcontrol_mission`` (kind ``qgc``) or
``import_mission_planner_mission`` (kind ``mp``) produced, or ``{"file": ..., "error": ...}``. MAVSDK needs a
discovered ArduPilot system for its ArduPilot import rules, so the script plays one: a heartbeat sender
(MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_TYPE_SURFACE_BOAT) over UDP on 127.0.0.1. It exits within ~10 s.
"""

from __future__ import annotations

import json
import math
import socket
import sys
import threading
import time

from mavsdk.component_type import ComponentType
from mavsdk.mavsdk import Configuration, Mavsdk
from mavsdk.plugins.mission_raw.mission_raw import MissionRaw, MissionRawError
from pymavlink import mavutil

FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3", "param4", "x", "y", "z")


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _jsonable(value):
    return None if isinstance(value, float) and math.isnan(value) else value


def main(argv: list[str]) -> int:
    if len(argv) % 2 or not argv:
        print("usage: mavsdk_mission_import.py (qgc|mp) FILE [(qgc|mp) FILE ...]", file=sys.stderr)
        return 2
    port = _free_udp_port()
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    vehicle = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    stop = threading.Event()

    def heartbeat() -> None:
        while not stop.is_set():
            vehicle.mav.heartbeat_send(
                mavutil.mavlink.MAV_TYPE_SURFACE_BOAT, mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0
            )
            stop.wait(0.1)

    threading.Thread(target=heartbeat, daemon=True).start()
    try:
        system = mavsdk.first_autopilot(8.0)
        if system is None:
            print("no MAVSDK system discovered", file=sys.stderr)
            return 3
        mission_raw = MissionRaw(system)
        for kind, path in zip(argv[::2], argv[1::2], strict=True):
            try:
                if kind == "qgc":
                    data = mission_raw.import_qgroundcontrol_mission(path)
                else:
                    data = mission_raw.import_mission_planner_mission(path)
            except MissionRawError as exc:
                print(json.dumps({"file": path, "error": str(exc)}), flush=True)
                continue
            items = [{f: _jsonable(getattr(item, f)) for f in FIELDS} for item in data.mission_items]
            print(json.dumps({"file": path, "items": items}), flush=True)
    finally:
        stop.set()
        vehicle.close()
        mavsdk.destroy()
        time.sleep(0.05)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
