"""Ground-control link figures against the simulator process over real UDP on 127.0.0.1.

1. Mission upload + verifying download of 100 and 500 items, on loopback and through the lossy proxy
   (20% of datagrams dropped in each direction, 2% duplicated, 2% reordered; seeded).
2. Fetching the whole parameter table (PARAM_REQUEST_LIST, missing values re-requested), same two links.
3. Emergency stop latency (call -> both COMMAND_ACKs, and call -> forced-disarm ACK) while the simulator streams
   its telemetry and a state tracker folds it in.

Aims from the issue: 500 items under 2 s on loopback; stop under 50 ms. Wall-clock figures on this machine (2 shared
cores), so they vary with load; the median is the figure to read.
"""

from __future__ import annotations

import random
import statistics
import threading
import time

from gcs.connection import Connection
from gcs.estop import EmergencyStop
from gcs.mission_transfer import MissionClient
from gcs.params import ParamClient
from gcs.state import StateTracker
from tests.gcs.sim_fixtures import HOME, square_mission
from tests.harness import free_udp_port, start_sim
from tests.lossy_proxy import LinkImpairment, LossyProxy

SIZES = (100, 500)
REPEATS = {"loopback": 5, "20% loss": 2}
LOSS = LinkImpairment(drop=0.2, duplicate=0.02, reorder=0.02)
STOPS = 200
STOPS_DURING_UPLOAD = 20
STOPS_CONFIRMED = 10  # each waits for a 1 Hz HEARTBEAT


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    index = min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))
    return ordered[index]


def bench_uploads(url: str, link_name: str) -> list[str]:
    rows = []
    with Connection(url) as conn:
        conn.wait_vehicle(1, 10.0)
        client = MissionClient(conn, 1)
        for size in SIZES:
            items = square_mission(size)
            times, resends, ok = [], [], 0
            for _ in range(REPEATS[link_name]):
                started = time.monotonic()
                report = client.upload(items, verify=True)
                times.append(time.monotonic() - started)
                resends.append(report.resends)
                ok += report.verified
            rows.append(
                f"| {link_name:<9} | {size:>5} | {ok}/{len(times)} | {statistics.median(times):8.2f} | "
                f"{max(times):8.2f} | {statistics.median(resends):7.0f} |"
            )
    return rows


def bench_estop(url: str) -> list[str]:
    full, disarm = [], []
    with Connection(url) as conn:
        conn.wait_vehicle(1, 10.0)
        tracker = StateTracker(conn, 1)  # telemetry is being folded in while we stop
        stop = EmergencyStop(conn, 1, confirm_timeout_s=0)  # call -> ACK; the HEARTBEAT check is timed below
        for _ in range(STOPS):
            started = time.monotonic()
            report = stop()
            full.append(time.monotonic() - started)
            if not report.complete:
                raise RuntimeError(report.summary())
            disarm.append(report.disarm.latency_s or float("nan"))
            time.sleep(0.005)
        confirmed = []
        confirming = EmergencyStop(conn, 1)
        phases = random.Random(3)
        for _ in range(STOPS_CONFIRMED):
            time.sleep(phases.uniform(0.0, 1.0))  # not phase-locked to the 1 Hz HEARTBEAT
            started = time.monotonic()
            report = confirming()
            if report.disarm_confirmed is not True:
                raise RuntimeError(report.summary())
            confirmed.append(time.monotonic() - started)
        streamed = conn.messages_received
        tracker.close()
    during = stops_during_uploads(url)
    rows = []
    for name, values in (
        ("disarm + HOLD ACKed", full),
        ("forced disarm ACKed", disarm),
        ("mid 500-item upload", during),
        ("HEARTBEAT disarmed", confirmed),
    ):
        ms = [v * 1000 for v in values]
        rows.append(f"| {name:<20} | {len(ms):>5} | {statistics.median(ms):9.2f} | {percentile(ms, 99):7.2f} | "
                    f"{max(ms):7.2f} |")  # fmt: skip
    rows.append(f"(telemetry messages received during the stops: {streamed})")
    return rows


def _recorder(done: list[int]):
    return lambda items_done, _total: done.append(items_done)


def stops_during_uploads(url: str) -> list[float]:
    """Stop latency (call -> both ACKs) with a 500-item upload in flight on the same link, each time mid-way."""
    latencies = []
    items = square_mission(500)
    with Connection(url) as conn:
        conn.wait_vehicle(1, 10.0)
        client, stop = MissionClient(conn, 1), EmergencyStop(conn, 1, confirm_timeout_s=0)
        for _ in range(STOPS_DURING_UPLOAD):
            progress: list[int] = []
            ended: list[float] = []

            def upload(progress=progress, ended=ended) -> None:
                client.upload(items, progress=_recorder(progress))
                ended.append(time.monotonic())

            uploader = threading.Thread(target=upload)
            uploader.start()
            deadline = time.monotonic() + 10.0
            while (not progress or progress[-1] < 100) and time.monotonic() < deadline:
                time.sleep(0.002)
            started = time.monotonic()
            report = stop()
            acked = time.monotonic()
            latencies.append(acked - started)
            uploader.join(30.0)
            if not report.complete or not ended or ended[0] <= acked:
                raise RuntimeError(f"stop during upload: {report.summary()}; acknowledged after the upload ended or "
                                   f"the upload failed (progress {progress[-1:]})")
    return latencies


def bench_params(url: str, link_name: str, repeats: int = 3) -> str:
    with Connection(url) as conn:
        conn.wait_vehicle(1, 10.0)
        client = ParamClient(conn, 1)
        times, count = [], 0
        for _ in range(repeats):
            started = time.monotonic()
            count = len(client.fetch_all())
            times.append(time.monotonic() - started)
    return f"| {link_name:<9} | {count:>6} | {statistics.median(times):8.2f} | {max(times):8.2f} |"


def main() -> None:
    sim_port, proxy_port = free_udp_port(), free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{sim_port}"], speedup=1.0, home=HOME):
        print(__doc__.split("\n\n")[0].strip())
        print()
        print("| link      | items | ok  | median s |    max s | resends |")
        print("|-----------|-------|-----|----------|----------|---------|")
        for row in bench_uploads(f"udpout:127.0.0.1:{sim_port}", "loopback"):
            print(row, flush=True)
        with LossyProxy(proxy_port, sim_port, LOSS, seed=7, lifetime_s=600.0) as proxy:
            for row in bench_uploads(f"udpout:127.0.0.1:{proxy_port}", "20% loss"):
                print(row, flush=True)
            stats = proxy.stats
            params_lossy = bench_params(f"udpout:127.0.0.1:{proxy_port}", "20% loss")
        a, b = stats.to_forward, stats.to_listen
        print(
            f"(proxy: shore->boat {a.dropped}/{a.received} dropped, {a.duplicated} duplicated, {a.reordered} reordered;"
            f" boat->shore {b.dropped}/{b.received} dropped, {b.duplicated} duplicated, {b.reordered} reordered)"
        )
        print()
        print("| link      | params | median s |    max s |")
        print("|-----------|--------|----------|----------|")
        print(bench_params(f"udpout:127.0.0.1:{sim_port}", "loopback"))
        print(params_lossy)
        print()
        print("| emergency stop       | stops | median ms |  p99 ms |  max ms |")
        print("|----------------------|-------|-----------|---------|---------|")
        for row in bench_estop(f"udpout:127.0.0.1:{sim_port}"):
            print(row, flush=True)


if __name__ == "__main__":
    main()
