"""Shore app figures: real ``python -m sim`` and ``python -m web`` processes over UDP and HTTP on 127.0.0.1.

1. WebSocket fan-out: 1 and 50 clients on ``/api/live`` for ``SECONDS`` each, the flight controller asked for 10 Hz
   telemetry. Lag = client receive time - the time the app's MAVLink receive thread got the newest message the
   frame carries (``rx_wall``, same machine clock), counted once per new telemetry per client. Also frames per
   second per client and the app's CPU (utime + stime from /proc, % of one core).
2. Emergency stop: ``POST /api/vehicles/1/estop`` -> its answer, which comes when the forced disarm's COMMAND_ACK
   arrived (client-side round trip, and the app's own request -> ACK time), alone and with 50 clients streaming and
   a 500-waypoint upload running; through the app's endpoint and through the stop's own listener (``stop_port``).

Aims from the issue: lag under 50 ms median with 50 clients; stop under 100 ms median. Wall-clock figures on this
machine (2 cores shared with other work): read the median; the benchmark client itself (50 sockets in one asyncio
loop) competes with the app for the same cores.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import statistics
import tempfile
import threading
import time
from contextlib import closing
from pathlib import Path

import httpx

from sim.process import free_udp_port, start_sim
from tests.web.shore import login, start_shore

HOME = (45.7745, 126.678)
SECONDS = 15.0
CLIENTS = (1, 50)
STOPS = 15


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))]


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def memory_mb(pid: int) -> tuple[float, float]:
    """(VmRSS, VmHWM) of process ``pid`` in MB: resident now, and the peak resident since it started."""
    status = dict(line.split(":", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines() if ":" in line)
    return int(status["VmRSS"].split()[0]) / 1024, int(status["VmHWM"].split()[0]) / 1024


def children(pid: int) -> list[int]:
    """The processes ``pid`` started (its stop process), from /proc."""
    found: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        with contextlib.suppress(OSError):
            found += [int(child) for child in (task / "children").read_text().split()]
    return found


async def stream_clients(url: str, token: str, count: int, seconds: float) -> tuple[list[float], list[int]]:
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    lags: list[float] = []
    frames = [0] * count
    uri = url.replace("http://", "ws://") + f"/api/live?token={token}"

    async def one(index: int) -> None:
        last_rx = None
        async with connect(uri, max_size=2**24) as ws:
            deadline = time.monotonic() + seconds
            while (left := deadline - time.monotonic()) > 0:
                try:
                    text = await asyncio.wait_for(ws.recv(), timeout=left)
                except (TimeoutError, ConnectionClosed):  # the time is up, or the app stopped at the end
                    break
                now = time.time()
                frame = json.loads(text)
                if frame["type"] != "state" or not frame["vehicles"]:
                    continue
                frames[index] += 1
                rx = frame["vehicles"][0]["rx_wall"]
                if rx is not None and rx != last_rx:
                    last_rx = rx
                    lags.append(now - rx)

    await asyncio.gather(*(one(i) for i in range(count)))
    return lags, frames


def stop_once(api: httpx.Client, post: httpx.Client) -> tuple[float, float | None]:
    started = time.perf_counter()
    r = post.post("/api/vehicles/1/estop")
    rtt = time.perf_counter() - started
    r.raise_for_status()
    attempt = r.json()
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and not api.get("/api/vehicles/1/estop").json()["done"]:
        time.sleep(0.05)  # the HEARTBEAT check ends the stop (up to a second); the next stop waits for it
    return rtt, attempt["ack_latency_ms"]


def stops(api: httpx.Client, post: httpx.Client, count: int) -> tuple[list[float], list[float]]:
    """``count`` stops sent through ``post`` (the app, or the stop's own listener), each waited to its end."""
    rtts, acks = [], []
    for _ in range(count):
        rtt, ack = stop_once(api, post)
        rtts.append(rtt * 1000.0)
        if ack is not None:
            acks.append(ack)
    return rtts, acks


def keep_uploading(api: httpx.Client, mission_id: int, stop: threading.Event, counter: list[int]) -> None:
    while not stop.is_set():
        r = api.post("/api/vehicles/1/upload", json={"mission_id": mission_id})
        if r.status_code == 202:
            counter[0] += 1
        while not stop.is_set() and api.get("/api/vehicles/1/upload").json()["state"] == "running":
            time.sleep(0.05)


def main() -> None:
    port = free_udp_port()
    with tempfile.TemporaryDirectory(prefix="bench-web-") as tmp:
        config = Path(tmp) / "shore.toml"
        config.write_text("telemetry_hz = 10\n")
        with start_sim([f"udpin:127.0.0.1:{port}"], speedup=1.0, home=HOME) as _sim, \
                start_shore(Path(tmp) / "shore.sqlite3", [f"udpout:127.0.0.1:{port}"],
                            extra=["--config", str(config)]) as shore, \
                closing(login(shore.url)) as api:  # fmt: skip
            deadline = time.monotonic() + 30
            while not api.get("/api/vehicles").json() and time.monotonic() < deadline:
                time.sleep(0.1)
            token = api.post("/api/auth/tokens", json={"name": "bench"}).json()["token"]
            pid = shore.process.pid
            print("WebSocket fan-out (telemetry -> client lag; 10 Hz telemetry asked of the simulator)")
            print(f"| clients | frames/s per client | lag median ms | lag p99 ms | app CPU % of a core | "
                  f"app RSS MB at the end | over {SECONDS:g} s |")
            print("| ---: | ---: | ---: | ---: | ---: | ---: | --- |")
            print(f"(the app's resident memory before any client: {memory_mb(pid)[0]:.0f} MB)")
            for count in CLIENTS:
                cpu0, t0 = cpu_seconds(pid), time.monotonic()
                lags, frames = asyncio.run(stream_clients(shore.url, token, count, SECONDS))
                cpu = (cpu_seconds(pid) - cpu0) / (time.monotonic() - t0) * 100.0
                ms = [x * 1000.0 for x in lags]
                rss = memory_mb(pid)[0]
                print(f"| {count} | {statistics.mean(frames) / SECONDS:.1f} | {statistics.median(ms):.1f} | "
                      f"{percentile(ms, 99):.1f} | {cpu:.0f} | {rss:.0f} | {len(ms)} lag samples |")  # fmt: skip

            print()
            print("Emergency stop: POST /api/vehicles/1/estop -> answer at the forced disarm's COMMAND_ACK")
            print("| load | stops | HTTP round trip median ms | p99 ms | app request -> ACK median ms | p99 ms |")
            print("| --- | ---: | ---: | ---: | ---: | ---: |")

            def row(label: str, rtts: list[float], acks: list[float]) -> None:
                print(f"| {label} | {len(rtts)} | {statistics.median(rtts):.1f} | {percentile(rtts, 99):.1f} | "
                      f"{statistics.median(acks):.1f} | {percentile(acks, 99):.1f} |")  # fmt: skip

            listener = httpx.Client(base_url=shore.stop_url, headers={"Authorization": f"Bearer {token}"}, timeout=30)
            row("alone, app endpoint", *stops(api, api, STOPS))
            row("alone, stop listener", *stops(api, listener, STOPS))
            wps = [{"lat": HOME[0] + 1e-5 * i, "lon": HOME[1], "speed_m_s": None} for i in range(500)]
            mission_id = api.post("/api/missions", json={"name": "bench", "document": {"home": None,
                                                                                       "waypoints": wps}}).json()["id"]
            stop_streaming = threading.Event()
            uploads = [0]
            uploader = threading.Thread(target=keep_uploading, args=(login(shore.url), mission_id, stop_streaming,
                                                                     uploads), daemon=True)  # fmt: skip
            streamer = threading.Thread(target=lambda: asyncio.run(stream_clients(shore.url, token, 50, 30.0)),
                                        daemon=True)  # fmt: skip
            streamer.start()
            uploader.start()
            time.sleep(2.0)
            loaded_app = stops(api, api, STOPS)
            loaded_listener = stops(api, listener, STOPS)
            busy = api.get("/api/vehicles/1/upload").json()
            stop_streaming.set()
            row(f"50 clients + 500-item uploads ({uploads[0]} started), app endpoint", *loaded_app)
            row("same load, stop listener", *loaded_listener)
            print(f"(last upload at the end: {busy['state']}, {busy['sent']}/{busy['total']} items)")
            rss, peak = memory_mb(pid)
            print(f"\nMemory of the app process (aim: under 300 MB with 50 clients): {rss:.0f} MB resident after the "
                  f"loaded stops, {peak:.0f} MB at its peak (VmHWM), over 1 and 50 clients, the stops and the "
                  f"50 clients + uploads")  # fmt: skip
            for child in children(pid):
                child_rss, child_peak = memory_mb(child)
                print(f"its child process {child} (the stop process): {child_rss:.0f} MB resident, "
                      f"{child_peak:.0f} MB peak")  # fmt: skip
            uploader.join(30)
            streamer.join(60)


if __name__ == "__main__":
    main()
