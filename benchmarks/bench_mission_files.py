"""Mission file and telemetry log throughput: parse and write QGC WPL 110 / .plan missions of 100 to 5000 items,
refuse an over-size file, and log MAVLink messages to a .tlog.

Missions are generated waypoint / DO_CHANGE_SPEED mixes around one point; each figure is the median of several
runs on this machine (wall clock, single thread).
"""

from __future__ import annotations

import functools
import io
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import MissionFileError
from gcs.files.model import Home, MissionFormat, MissionPlan
from gcs.mission_files import MAX_MISSION_FILE_BYTES, dump_mission, load_mission, parse_mission
from gcs.tlog import TlogWriter, read_tlog
from usvcore.mission import MissionItem

SIZES = (100, 500, 5000)
REPEATS = 5


def mission(count: int) -> MissionPlan:
    home = Home(45.7745123, 126.6781234, 12.5)
    items = [
        MissionItem(0, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL, x=home.lat_deg, y=home.lon_deg, z=12.5)
    ]
    for seq in range(1, count):
        if seq % 10 == 0:
            items.append(
                MissionItem(seq, mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_FRAME_MISSION, param1=1, param2=2.5)
            )
        else:
            lat = home.lat_deg + 1e-5 * (seq % 97)
            lon = home.lon_deg + 1e-5 * (seq // 97)
            items.append(
                MissionItem(seq, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, x=lat, y=lon)
            )
    return MissionPlan(items=tuple(items), home=home)


def median_ms(action: Callable[[], object], repeats: int = REPEATS) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        action()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e3


def main() -> None:
    print("| items | format | file size | parse ms | write ms | parse us/item |")
    print("| ---: | --- | ---: | ---: | ---: | ---: |")
    for count in SIZES:
        plan = mission(count)
        for fmt in MissionFormat:
            text = dump_mission(plan, fmt)
            parse = median_ms(functools.partial(parse_mission, text, fmt=fmt))
            write = median_ms(functools.partial(dump_mission, plan, fmt))
            print(
                f"| {count} | {fmt.value} | {len(text.encode()) / 1e3:.0f} kB | {parse:.1f} | {write:.1f} |"
                f" {parse * 1e3 / count:.0f} |"
            )

    with tempfile.TemporaryDirectory() as tmp:
        huge = Path(tmp) / "huge.waypoints"
        with huge.open("wb") as f:
            f.truncate(50 * 1000 * 1000)

        def refuse() -> None:
            try:
                load_mission(huge)
            except MissionFileError:
                return
            raise AssertionError("a 50 MB file was accepted")

        print(
            f"\nrefusing a 50 MB file (limit {MAX_MISSION_FILE_BYTES / 1e6:.0f} MB): {median_ms(refuse) * 1e3:.0f} us"
        )

        sender = mavlink.MAVLink(io.BytesIO(), srcSystem=1, srcComponent=1)
        parser = mavlink.MAVLink(io.BytesIO())
        packet = mavlink.MAVLink_global_position_int_message(1, 457745123, 1266781234, 0, 0, 10, 20, 0, 9000).pack(
            sender
        )
        message = parser.parse_buffer(packet)[0]
        count = 20_000
        path = Path(tmp) / "bench.tlog"

        def log_all() -> None:
            with TlogWriter(path) as log:
                for _ in range(count):
                    log.write(message)

        write_ms = median_ms(log_all, repeats=3)
        read_ms = median_ms(lambda: sum(1 for _ in read_tlog(path)), repeats=1)
        print(
            f"tlog: {count} GLOBAL_POSITION_INT written in {write_ms:.0f} ms "
            f"({count / write_ms:.0f} k msg/s); replayed with pymavlink in {read_ms:.0f} ms"
        )


if __name__ == "__main__":
    main()
