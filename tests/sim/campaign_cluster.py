"""Inside a loopback-only namespace: a two-node Ray cluster runs a campaign through ``python -m sim campaign``.

``python tests/sim/campaign_cluster.py SPEC OUT`` (run by tests/sim/test_campaign.py through
``sim.campaign.loopback``): starts a head node and a second node with ``ray start --block``, each in its own process
group, waits (bounded) until both are alive, runs the campaign with ``--address``, stops each node by its process
group (SIGTERM, then SIGKILL after a bounded wait) and prints one JSON line: the campaign's exit code, its stderr
tail, the node ids the cluster had.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RAY = str(Path(sys.executable).with_name("ray"))
START_TIMEOUT_S = 90.0
STOP_TIMEOUT_S = 40.0  # a node drains for up to 30 s after SIGTERM


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(args: list[str], log: Path) -> subprocess.Popen:
    out = log.open("w")
    return subprocess.Popen([RAY, "start", *args, "--block"], stdin=subprocess.DEVNULL, stdout=out,
                            stderr=subprocess.STDOUT, start_new_session=True)  # fmt: skip


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, sig)


def stop(procs: list[subprocess.Popen]) -> None:
    """SIGTERM every node's process group at once, wait (bounded) for each, then SIGKILL what is left."""
    for proc in procs:
        _signal_group(proc, signal.SIGTERM)
    deadline = time.monotonic() + STOP_TIMEOUT_S
    for proc in procs:
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(max(0.1, deadline - time.monotonic()))
    for proc in procs:
        _signal_group(proc, signal.SIGKILL)  # anything of the group still left
        proc.wait(STOP_TIMEOUT_S)


def alive_nodes(address: str) -> list[str]:
    import ray

    ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:  # bounded
            nodes = [n["NodeID"] for n in ray.nodes() if n["Alive"]]
            if len(nodes) >= 2:
                return nodes
            time.sleep(0.5)
        return [n["NodeID"] for n in ray.nodes() if n["Alive"]]
    finally:
        ray.shutdown()


def main() -> int:
    spec, out = sys.argv[1], sys.argv[2]
    port = free_tcp_port()
    address = f"127.0.0.1:{port}"
    logs = Path(tempfile.mkdtemp(prefix="campaign-cluster-"))
    common = ["--node-ip-address", "127.0.0.1", "--num-cpus", "1", "--disable-usage-stats"]
    head = start(["--head", "--port", str(port), "--include-dashboard=false", *common], logs / "head.log")
    nodes: list[str] = []
    result: dict = {"address": address}
    second = None
    try:
        second = start(["--address", address, *common], logs / "second.log")
        nodes = alive_nodes(address)
        result["nodes"] = nodes
        if len(nodes) < 2:
            result["error"] = f"only {len(nodes)} node(s) alive; head log: {(logs / 'head.log').read_text()[-800:]}"
        else:
            campaign = subprocess.run(
                [sys.executable, "-m", "sim", "campaign", spec, "--out", out, "--address", address, "--no-plots"],
                stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=300,
            )  # fmt: skip
            result["exit"] = campaign.returncode
            result["stderr"] = campaign.stderr[-2000:]
            result["stdout"] = campaign.stdout[-2000:]
    finally:
        stop([p for p in (second, head) if p is not None])
        result["stopped"] = [p.poll() is not None for p in (head, second) if p is not None]
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
