"""Emergency stop through the stop process (``web.stop_process``) while the app is under issue 20's whole load.

Real processes on 127.0.0.1: ``python -m sim`` (speed-up 2), ``python -m web`` under ``ulimit -n 1024`` with the stop
process it starts (which owns the simulator's shore link and routes it to the app). Each stop: the boat armed (MANUAL)
through a simulator link of the benchmark's own, then ``POST /api/vehicles/1/estop`` to the stop listener, timed from
the request to its answer (sent at the forced disarm's COMMAND_ACK), then that press's attempt read to its end
(HEARTBEAT-confirmed disarm, HOLD acknowledged).

Load (``tests/web/stop_load.py``, in a process of its own, so it does not share the timing client's interpreter
lock): a 100 MB multipart body streaming to the app again and again, 1,100 idle sockets to
its port, 100 concurrent logins, 50 WebSocket clients on ``/api/live``, a 300-waypoint mission upload again and again.

Aim from the issue: a stop answered within 100 ms median and 300 ms p99 whatever the app is doing. Wall-clock figures
on this machine (2 cores shared with other work, and the load generator runs on them too): read the median.
"""

from __future__ import annotations

import contextlib
import statistics
import tempfile
import time
from pathlib import Path

from sim.process import free_udp_port, start_sim
from tests.web.shore import ADMIN_PASSWORD, login, start_shore, wait_for
from tests.web.stop_load import BODY_LIMIT_CONFIG, LoadProcess, StopCycle, StopResult, percentile

HOME = (45.7745, 126.678)
STOPS_ALONE = 10
STOPS_LOADED = 30


def row(label: str, results: list[StopResult]) -> None:
    rtts = [r.rtt_ms for r in results]
    acks = [r.answer["ack_latency_ms"] for r in results if r.answer["ack_latency_ms"] is not None]
    confirmed = sum(bool(r.final["disarm_confirmed"]) and r.heartbeat_disarmed and r.heartbeat_hold for r in results)
    print(f"| {label} | {len(rtts)} ({sum(r.armed_before for r in results)} armed) | {confirmed} | "
          f"{statistics.median(rtts):.1f} | {percentile(rtts, 99):.1f} | {max(rtts):.1f} | "
          f"{statistics.median(acks):.1f} | {percentile(acks, 99):.1f} |")  # fmt: skip


def main() -> None:
    shore_port, arm_port = free_udp_port(), free_udp_port()
    with tempfile.TemporaryDirectory(prefix="bench-stop-") as tmp:
        config = Path(tmp) / "shore.toml"
        config.write_text(BODY_LIMIT_CONFIG)
        with start_sim([f"udpin:127.0.0.1:{shore_port}", f"udpin:127.0.0.1:{arm_port}"], speedup=2.0, home=HOME), \
                start_shore(Path(tmp) / "shore.sqlite3", [f"udpout:127.0.0.1:{shore_port}"], fd_limit=(1024, 1024),
                            extra=["--config", str(config)]) as shore, \
                contextlib.closing(login(shore.url)) as api:  # fmt: skip
            wait_for(lambda: api.get("/api/vehicles").json() != [], 60.0, "the simulator")
            token = api.post("/api/auth/tokens", json={"name": "bench"}).json()["token"]
            wps = [{"lat": HOME[0] + 1e-5 * i, "lon": HOME[1], "speed_m_s": None} for i in range(300)]
            mission_id = api.post("/api/missions", json={"name": "bench", "document": {"home": None,
                                                                                       "waypoints": wps}}).json()["id"]
            cycle = StopCycle(f"udpout:127.0.0.1:{arm_port}", shore.stop_url, token)
            try:
                print("Emergency stop through the stop listener: request -> answer (at the forced disarm's ACK)")
                print("| load | stops | HEARTBEAT-confirmed disarmed + HOLD | median ms | p99 ms | max ms | "
                      "stop process's request -> ACK median ms | p99 ms |")  # fmt: skip
                print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
                row("none", [cycle.stop() for _ in range(STOPS_ALONE)])
                load = LoadProcess(shore.url, token, ADMIN_PASSWORD, mission_id).start()
                try:
                    wait_for(lambda: load.refresh().idle_open >= 1000 and load.counts.body_bytes > 10_000_000, 180.0,
                             "the load to build up")  # fmt: skip
                    started = time.monotonic()
                    loaded = [cycle.stop() for _ in range(STOPS_LOADED)]
                    seconds = time.monotonic() - started
                finally:
                    load.close()
                counts = load.counts
                row("100 MB body + 1,100 idle sockets (ulimit -n 1024) + 100 logins + 50 WebSockets + upload",
                    loaded)  # fmt: skip
                print(f"(over {seconds:.0f} s of load: {counts.summary()})")
            finally:
                cycle.close()


if __name__ == "__main__":
    main()
