"""Fixtures of the companion's system tests: models identified by ``identify-vehicle`` on the simulated 3-DOF boat,
once per session, for the missions and the ratio test to fly with."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.companion.harness import identify_vehicle


@pytest.fixture(scope="session")
def identified(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """backend -> the config ``identify-vehicle`` wrote for the 3-DOF boat (steering: the boat; yaw-rate: the
    flight controller's GUIDED rate loop)."""
    configs = {}
    for backend in ("steering", "yaw-rate"):
        out = tmp_path_factory.mktemp(f"identified-{backend}") / "companion.toml"
        code, output = identify_vehicle(out, backend=backend, vessel_model="3dof")
        assert code == 0, output
        configs[backend] = out
    return configs
