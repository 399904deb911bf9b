"""Mission uploads over the simulator's SiK radio model (sim/radio_model.py: 57.6 kbit/s serial, 252-byte packets,
2 KB buffers, 120 ms more each way, loss in bursts of 3 packets), the simulator's telemetry on the same radio at the
rates the shore app's stream governor asks for (gcs.stream_rates), as the app would run it.

For 100, 300 and 700 items at 0, 10 and 25 % packet loss: the upload with its verifying read-back (the app's
"uploaded, verified"), each part's time and resends, and the link's frame loss as the app measures it
(gcs.link_quality). The client fits its timeouts to the link's TIMESYNC round trip, as the app's does. One run each
(a 700-item upload at 25 % takes minutes); wall-clock figures on a shared 2-core machine.
Run one row: ``python -m benchmarks.bench_radio ITEMS LOSS`` (e.g. ``300 0.1``).
"""

from __future__ import annotations

import sys
import time

from gcs.connection import Connection
from gcs.errors import MissionError
from gcs.link_monitor import LinkMonitor
from gcs.mission_transfer import MissionClient
from gcs.stream_rates import StreamGovernor
from sim.process import free_udp_port, start_sim
from tests.gcs.sim_fixtures import HOME, square_mission

SIZES = (100, 300, 700)
LOSSES = (0.0, 0.1, 0.25)
LATENCY_MS = 120
TELEMETRY_HZ = 5  # the shore app's default


def run(size: int, loss: float, seed: int) -> str:
    port = free_udp_port()
    radio = f"radio=sik:latency_ms={LATENCY_MS},loss={loss},burst=3,seed={seed}"
    with start_sim([f"udpin:127.0.0.1:{port},{radio}"], home=HOME), Connection(f"udpout:127.0.0.1:{port}") as conn:
        monitor = LinkMonitor(conn)
        governor = StreamGovernor(conn, monitor, TELEMETRY_HZ)
        try:
            conn.wait_vehicle(1, 30.0)
            governor.add(1)
            time.sleep(3.0)  # the streams running and the radio's first status in before the upload starts
            client = MissionClient(conn, 1, link_rtt_s=lambda: monitor.round_trip_s(1))  # as the app does
            started = time.monotonic()
            try:
                report = client.upload(square_mission(size), verify=True)
                verified = "verified" if report.verified else "NOT verified"
                split = f"{report.upload_s:.1f} + {report.elapsed_s - report.upload_s:.1f}"
                resends = f"{report.resends} ({report.sent_ahead} ahead) | {report.readback_resends}"
                outcome = f"{verified} | {split} | {resends}"
            except MissionError as exc:
                outcome = f"failed: {exc} | - | - | -"
            elapsed = time.monotonic() - started
            q = monitor.quality(1)
            frames = q.frames_received + q.frames_lost
            lost = "-" if frames == 0 else f"{100.0 * q.frames_lost / frames:.0f}"
            return f"| {size:>5} | {loss * 100:>4.0f} % | {elapsed:8.1f} | {outcome} | {lost:>4} % |"
        finally:
            monitor.close()


def one_row(size: int, loss: float) -> None:
    """One row of the table, with the seed the table's row has."""
    print(run(size, loss, seed=7 + (SIZES.index(size) if size in SIZES else 0)), flush=True)


def main() -> None:
    print(__doc__.splitlines()[0])
    print("| items | packet loss | upload + verify (s) | outcome | upload + read-back (s) | upload resends (items "
          "sent ahead) | read-back re-requests | frames lost over the run (app) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for loss in LOSSES:
        for index, size in enumerate(SIZES):
            print(run(size, loss, seed=7 + index), flush=True)


if __name__ == "__main__":
    if len(sys.argv) == 3:
        one_row(int(sys.argv[1]), float(sys.argv[2]))
    else:
        main()
