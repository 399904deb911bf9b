"""Simulated seconds per wall second for ``python -m sim`` with MAVLink in the loop.

The simulator runs as its own process with two ``udpin`` links on 127.0.0.1; two clients (a shore GCS and a
companion) each send a 1 Hz HEARTBEAT, ask for every stream at 10 Hz (REQUEST_DATA_STREAM ALL) and count what
arrives. The boat is armed and flies GUIDED turn-rate targets (the navigator, rate and speed loops run every
control step). Each row asks for a speed-up and lets the simulator run ``SIM_SECONDS`` of simulated time; the
achieved speed is simulated time / wall time as the simulator itself measures it. The per-stream wall-rate cap
(``--max-stream-hz``, default 50) bounds the telemetry at high speed-ups; the last row lifts it.
"""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

M = mavlink
REPO = Path(__file__).resolve().parent.parent
SIM_SECONDS = 300.0
STOPPED = re.compile(r"stopped after ([0-9.]+) s simulated in ([0-9.]+) s wall")


@dataclass
class Client:
    """A UDP MAVLink peer that keeps its streams requested and counts messages."""

    port: int
    system: int
    component: int

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.mav = mavlink.MAVLink(None, srcSystem=self.system, srcComponent=self.component)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.messages = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), ("127.0.0.1", self.port))

    def _run(self) -> None:
        next_beat = next_target = 0.0
        mask = (M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE | M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                | M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE)  # fmt: skip
        while not self.stop.is_set():
            now = time.monotonic()
            if now >= next_beat:
                next_beat = now + 1.0
                self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
                self.send(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_ALL, 10, 1))
            if self.component == M.MAV_COMP_ID_ONBOARD_COMPUTER and now >= next_target:  # the companion steers
                next_target = now + 0.2  # well inside the 1 s (wall) GUIDED target timeout
                self.send(M.MAVLink_set_attitude_target_message(0, 1, 1, mask, [1, 0, 0, 0], 0, 0, 0.1, 0.5))
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            self.messages += len(self.parser.parse_buffer(data) or ())


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(speedup: float, max_stream_hz: float = 50.0) -> tuple[float, float, float]:
    """(achieved speed-up, messages per wall second per client, wall seconds)."""
    ports = [_free_port(), _free_port()]
    with tempfile.TemporaryDirectory() as state:
        cmd = [sys.executable, "-m", "sim", "--speedup", f"{speedup:g}", "--stop-after", f"{SIM_SECONDS:g}",
               "--max-stream-hz", f"{max_stream_hz:g}", "--params", str(Path(state) / "params.json")]  # fmt: skip
        for port in ports:
            cmd += ["--link", f"udpin:127.0.0.1:{port}"]
        return _measure(cmd, ports, speedup)


def _measure(cmd: list[str], ports: list[int], speedup: float) -> tuple[float, float, float]:
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith("usv-sim: ready"):
            break
    clients = [Client(ports[0], 255, M.MAV_COMP_ID_MISSIONPLANNER), Client(ports[1], 1, M.MAV_COMP_ID_ONBOARD_COMPUTER)]
    for client in clients:
        client.thread.start()
    time.sleep(0.3)
    arm = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    guided = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 15, 0, 0, 0, 0, 0)
    clients[0].send(guided)
    clients[0].send(arm)
    started = time.monotonic()
    out, err = proc.communicate(timeout=SIM_SECONDS / min(speedup, 50.0) * 4 + 60)
    wall = time.monotonic() - started
    for client in clients:
        client.stop.set()
        client.thread.join(2.0)
        client.sock.close()
    match = STOPPED.search(out)
    if proc.returncode != 0 or match is None:
        raise RuntimeError(f"simulator failed ({proc.returncode}):\n{out}\n{err}")
    sim_s, sim_wall = float(match.group(1)), float(match.group(2))
    return sim_s / sim_wall, sum(c.messages for c in clients) / len(clients) / wall, sim_wall


def main() -> None:
    print(f"python -m sim, 2 UDP clients, GUIDED rate targets, {SIM_SECONDS:g} s simulated per row")
    print(f"{'requested':>10} {'stream cap':>10} {'achieved x':>11} {'msgs/s/client':>14} {'wall s':>7}")
    for speedup, cap in [(10.0, 50.0), (50.0, 50.0), (200.0, 50.0), (10000.0, 50.0), (10000.0, 1e6)]:
        achieved, rate, wall = run(speedup, cap)
        cap_text = f"{cap:g} Hz" if cap < 1e6 else "none"
        print(f"{speedup:>10g} {cap_text:>10} {achieved:>11.1f} {rate:>14.0f} {wall:>7.1f}", flush=True)


if __name__ == "__main__":
    main()
