"""Inside a loopback-only namespace: a two-node Ray cluster runs a campaign (``python -m experiments campaign``).

``python tests/experiments/campaign_cluster.py SPEC OUT REFUSED_OUT`` (run by tests/experiments/test_campaign.py
through ``experiments.campaign.loopback``): makes a token with ``ray get-auth-token --generate`` in the head's own
temporary HOME, copies it to the second node's HOME and to a file the driver's ``RAY_AUTH_TOKEN_PATH`` names (three
machines, as far as Ray can tell; nothing read from or written to the real ~/.ray), starts a head node and, once it
is up, a second node with ``ray start --block``, each in its own process group, waits (bounded) until both are
alive, runs the campaign with ``--address``, then the campaign again from a driver with no token and from one with a
wrong token (into REFUSED_OUT), stops each node by its process group (SIGTERM, then SIGKILL after a bounded wait) and
prints one JSON line: each campaign's exit code and stderr tail, the node ids the cluster had.

The nodes start no log monitor (the campaign's drivers take no worker logs: ``log_to_driver=False``) and do not drain
on SIGTERM (``DRAIN_ENV``): a node's process group gets SIGTERM all at once, its GCS goes first, and the drain then
waited out its whole 30 s for a GCS that was gone (docs/design/ray.md#loopback-only); there is nothing to drain here.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from experiments.campaign.ray_token import MODE_ENV, TOKEN_ENV, TOKEN_PATH_ENV
from sim.process import free_tcp_port

RAY = str(Path(sys.executable).with_name("ray"))
START_TIMEOUT_S = 90.0
STOP_TIMEOUT_S = 40.0  # bounds each node's stop after SIGTERM (seconds without the drain, 30 s more with it)
#: Ray's drain on SIGTERM (time for Serve proxies to quiesce) off: "0 disables draining (immediate teardown)"
DRAIN_ENV = {"RAY_GRACEFUL_SHUTDOWN_DRAIN_TIMEOUT_S": "0"}


def machine_env(home: Path, **token: str) -> dict[str, str]:
    """This process's environment as a machine whose home is ``home``, with no Ray token setting but ``token``."""
    env = {k: v for k, v in os.environ.items() if k not in (TOKEN_ENV, TOKEN_PATH_ENV, MODE_ENV)}
    return {**env, "HOME": str(home), **token}


def fresh_home(root: Path, name: str) -> Path:
    home = root / name
    home.mkdir()
    return home


def generate_token(home: Path) -> str:
    """``ray get-auth-token --generate`` on the head machine: prints the token it wrote to ~/.ray/auth_token."""
    done = subprocess.run([RAY, "get-auth-token", "--generate"], env=machine_env(home), stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=60, check=True)  # fmt: skip
    token = done.stdout.strip()
    assert token and (home / ".ray" / "auth_token").read_text().strip() == token, done
    return token


def write_token(path: Path, token: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(token)
    path.chmod(0o600)
    return path


def start(args: list[str], log: Path, env: dict[str, str]) -> subprocess.Popen:
    out = log.open("w")
    return subprocess.Popen([RAY, "start", *args, "--block"], stdin=subprocess.DEVNULL, stdout=out,
                            stderr=subprocess.STDOUT, start_new_session=True, env=env)  # fmt: skip


def campaign(args: list[str], env: dict[str, str]) -> dict:
    done = subprocess.run([sys.executable, "-m", "experiments", "campaign", *args], stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=300, env=env)  # fmt: skip
    return {"exit": done.returncode, "stderr": done.stderr[-2000:], "stdout": done.stdout[-2000:]}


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


def wait_started(node: subprocess.Popen, log: Path) -> bool:
    """Wait (bounded) until ``ray start`` says its node is up; False if it exited or took too long. Ray gives a node's
    raylet 30 s to register: the head alone on the CPU first, the second node and the driver only then."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline and node.poll() is None:  # bounded
        if "Ray runtime started." in log.read_text(errors="replace"):
            return True
        time.sleep(0.2)
    return False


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
    spec, out, refused_out = sys.argv[1], sys.argv[2], sys.argv[3]
    port = free_tcp_port()
    address = f"127.0.0.1:{port}"
    logs = Path(tempfile.mkdtemp(prefix="campaign-cluster-"))
    head_home, second_home, driver_home, bare_home = (fresh_home(logs, n) for n in ("head", "second", "driver", "bare"))
    token = generate_token(head_home)
    write_token(second_home / ".ray" / "auth_token", token)  # copied to the second machine
    driver = machine_env(driver_home, **{TOKEN_PATH_ENV: str(write_token(logs / "driver-token", token))})
    os.environ.clear()
    os.environ.update(driver)  # this process joins the cluster too (alive_nodes), as the driver machine
    common = ["--node-ip-address", "127.0.0.1", "--num-cpus", "1", "--disable-usage-stats",
              "--include-log-monitor=false"]  # fmt: skip
    head = start(["--head", "--port", str(port), "--include-dashboard=false", *common], logs / "head.log",
                 machine_env(head_home, **DRAIN_ENV))  # fmt: skip
    nodes: list[str] = []
    result: dict = {"address": address}
    second = None
    try:
        if wait_started(head, logs / "head.log"):
            second = start(["--address", address, *common], logs / "second.log", machine_env(second_home, **DRAIN_ENV))
            nodes = alive_nodes(address)
        result["nodes"] = nodes
        if len(nodes) < 2:
            result["error"] = f"only {len(nodes)} node(s) alive; head log: {(logs / 'head.log').read_text()[-800:]}"
        else:
            result.update(campaign([spec, "--out", out, "--address", address, "--no-plots"], driver))
            wrong = write_token(logs / "wrong-token", secrets.token_hex(32))
            join = ["--address", address, "--no-plots"]
            result["no_token"] = campaign([spec, "--out", f"{refused_out}/none", *join], machine_env(bare_home))
            result["wrong_token"] = campaign([spec, "--out", f"{refused_out}/wrong", *join],
                                             machine_env(bare_home, **{TOKEN_PATH_ENV: str(wrong)}))  # fmt: skip
            result["wrong_token_path"] = str(wrong)
            result["bare_home"] = sorted(p.name for p in bare_home.iterdir())  # a refused driver wrote no token
    finally:
        stop([p for p in (second, head) if p is not None])
        result["stopped"] = [p.poll() is not None for p in (head, second) if p is not None]
        if "error" in result:
            result["logs"] = str(logs)  # kept to read
        else:
            shutil.rmtree(logs, ignore_errors=True)  # the nodes' logs and the token files
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
