"""Simulated seconds per wall second for ``python -m sim`` with MAVLink in the loop.

The simulator runs as its own process with two ``udpin`` links on 127.0.0.1; two clients (a shore GCS and a
companion) each send a 1 Hz HEARTBEAT, ask for every stream at 10 Hz (REQUEST_DATA_STREAM ALL) and count what
arrives. The boat is armed and flies GUIDED turn-rate targets (the navigator, rate and speed loops run every
control step). Each row asks for a speed-up and lets the simulator run ``SIM_SECONDS`` of simulated time; the
achieved speed is simulated time / wall time as the simulator itself measures it. The per-stream wall-rate cap
(``--max-stream-hz``, default 50) bounds the group streams at high speed-ups; the last row of the first table lifts
it. The second table is the companion's case: streams it asked for by SET_MESSAGE_INTERVAL keep their simulated rate
(up to ``--max-requested-hz``, default 1000 wall Hz).
"""

from __future__ import annotations

import collections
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

from sim.process import READY_PREFIX, free_udp_port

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
    intervals_us: dict[int, int] | None = None  # SET_MESSAGE_INTERVAL once instead of REQUEST_DATA_STREAM ALL

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.mav = mavlink.MAVLink(None, srcSystem=self.system, srcComponent=self.component)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.messages = 0
        self.counts: collections.Counter[str] = collections.Counter()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), ("127.0.0.1", self.port))

    def _run(self) -> None:
        next_beat = next_target = 0.0
        for msg_id, interval_us in (self.intervals_us or {}).items():
            self.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, interval_us,
                                                     0, 0, 0, 0, 0))  # fmt: skip
        mask = (M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE | M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                | M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE)  # fmt: skip
        while not self.stop.is_set():
            now = time.monotonic()
            if now >= next_beat:
                next_beat = now + 1.0
                self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
                if self.intervals_us is None:  # (it would reset per-message intervals, as ArduPilot's does)
                    self.send(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_ALL, 10, 1))
            if self.component == M.MAV_COMP_ID_ONBOARD_COMPUTER and now >= next_target:  # the companion steers
                next_target = now + 0.2  # well inside the 1 s (wall) GUIDED target timeout
                self.send(M.MAVLink_set_attitude_target_message(0, 1, 1, mask, [1, 0, 0, 0], 0, 0, 0.1, 0.5))
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            msgs = self.parser.parse_buffer(data) or ()
            self.messages += len(msgs)
            self.counts.update(m.get_type() for m in msgs)


@dataclass(frozen=True)
class Row:
    achieved_speedup: float
    msgs_per_wall_s_per_client: float
    wall_s: float
    sim_s: float
    companion_counts: collections.Counter[str]


def run(speedup: float, max_stream_hz: float = 50.0, companion_hz: float | None = None) -> Row:
    """One run; with ``companion_hz`` the companion asks ATTITUDE and GLOBAL_POSITION_INT at that simulated rate
    by SET_MESSAGE_INTERVAL (the next issue's MPC runs on every fresh sample)."""
    ports = [free_udp_port(), free_udp_port()]
    with tempfile.TemporaryDirectory() as state:
        cmd = [sys.executable, "-m", "sim", "--speedup", f"{speedup:g}", "--stop-after", f"{SIM_SECONDS:g}",
               "--max-stream-hz", f"{max_stream_hz:g}", "--params", str(Path(state) / "params.json")]  # fmt: skip
        for port in ports:
            cmd += ["--link", f"udpin:127.0.0.1:{port}"]
        intervals = None
        if companion_hz is not None:
            us = round(1e6 / companion_hz)
            intervals = {M.MAVLINK_MSG_ID_ATTITUDE: us, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: us}
        return _measure(cmd, ports, speedup, intervals)


def _measure(cmd: list[str], ports: list[int], speedup: float, intervals: dict[int, int] | None) -> Row:
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith(READY_PREFIX):
            break
    clients = [Client(ports[0], 255, M.MAV_COMP_ID_MISSIONPLANNER),
               Client(ports[1], 1, M.MAV_COMP_ID_ONBOARD_COMPUTER, intervals)]  # fmt: skip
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
    rate = sum(c.messages for c in clients) / len(clients) / wall
    return Row(sim_s / sim_wall, rate, sim_wall, sim_s, clients[1].counts)


def main() -> None:
    print(f"python -m sim, 2 UDP clients, GUIDED rate targets, {SIM_SECONDS:g} s simulated per row")
    print(f"{'requested':>10} {'stream cap':>10} {'achieved x':>11} {'msgs/s/client':>14} {'wall s':>7}")
    for speedup, cap in [(10.0, 50.0), (50.0, 50.0), (200.0, 50.0), (10000.0, 50.0), (10000.0, 1e5)]:
        row = run(speedup, cap)
        cap_text = f"{cap:g} Hz" if cap < 1e5 else "none"
        print(f"{speedup:>10g} {cap_text:>10} {row.achieved_speedup:>11.1f} {row.msgs_per_wall_s_per_client:>14.0f} "
              f"{row.wall_s:>7.1f}", flush=True)  # fmt: skip
    print()
    print("companion asks ATTITUDE + GLOBAL_POSITION_INT at 12.5 Hz simulated (SET_MESSAGE_INTERVAL 80000 us);")
    print("received per simulated second (the group streams of both links stay capped at 50 Hz wall)")
    print(f"{'requested':>10} {'achieved x':>11} {'ATTITUDE/sim s':>15} {'GPI/sim s':>10} {'wall s':>7}")
    for speedup in (20.0, 50.0, 100.0):
        row = run(speedup, companion_hz=12.5)
        att, gpi = (row.companion_counts[name] / row.sim_s for name in ("ATTITUDE", "GLOBAL_POSITION_INT"))
        print(f"{speedup:>10g} {row.achieved_speedup:>11.1f} {att:>15.2f} {gpi:>10.2f} {row.wall_s:>7.1f}", flush=True)


if __name__ == "__main__":
    main()
