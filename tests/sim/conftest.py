"""Fixtures of the simulator tests."""

from __future__ import annotations

import pytest

from tests.sim.fc_bench import Bench


@pytest.fixture
def bench(tmp_path) -> Bench:
    """A flight controller on two links with a recording ``send`` and a fake wall clock (tests.sim.fc_bench)."""
    return Bench(tmp_path)
