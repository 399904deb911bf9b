"""Fixtures of the companion's system tests: models identified by ``identify-vehicle`` on the simulated 3-DOF boat,
once per test run, for the missions and the ratio test to fly with."""

from __future__ import annotations

import fcntl
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from tests.companion.harness import identify_vehicle

BACKENDS = ("steering", "yaw-rate")


def _identify(out: Path, backend: str) -> Path:
    code, output = identify_vehicle(out, backend=backend, vessel_model="3dof")
    assert code == 0, output
    return out


@pytest.fixture(scope="session")
def identified(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """backend -> the config ``identify-vehicle`` wrote for the 3-DOF boat (steering: the boat; yaw-rate: the
    flight controller's GUIDED rate loop). Both back-ends are identified side by side (two simulators), once per
    run: the xdist workers share the result through their common temporary directory, under a file lock, so the
    second worker to ask waits for the first instead of flying the same identification again."""
    base = tmp_path_factory.getbasetemp()
    shared = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "identified"
    shared.mkdir(exist_ok=True)
    configs = {backend: shared / backend / "companion.toml" for backend in BACKENDS}
    with open(shared / "lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes, also if this worker dies
        if not (shared / "done").exists():
            for out in configs.values():
                out.parent.mkdir(exist_ok=True)
            with ThreadPoolExecutor(len(BACKENDS)) as pool:  # each ahead of the other tests (the harness)
                list(pool.map(_identify, configs.values(), configs))
            (shared / "done").touch()
    return configs
