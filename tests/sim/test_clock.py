"""Pacing simulated time against a (fake) wall clock."""

from __future__ import annotations

import pytest

from sim.clock import Pacer, check_speedup


class FakeWall:
    def __init__(self) -> None:
        self.now = 50.0

    def __call__(self) -> float:
        return self.now


def test_simulated_time_runs_speedup_times_faster():
    wall = FakeWall()
    pacer = Pacer(10.0, wall=wall)
    assert pacer.sim_target(0.0) == 0.0
    wall.now += 0.1
    assert pacer.sim_target(0.0) == pytest.approx(1.0)
    assert pacer.wall_until(2.0) == pytest.approx(0.1)
    assert pacer.wall_until(0.5) < 0


def test_a_slow_loop_makes_simulated_time_lag_instead_of_bursting():
    wall = FakeWall()
    pacer = Pacer(100.0, wall=wall, max_lag_wall_s=0.25)
    wall.now += 5.0  # the loop stalled for 5 s of wall time with the world still at t = 0
    target = pacer.sim_target(0.0)
    assert target == pytest.approx(0.25 * 100.0), "at most max_lag_wall_s of backlog is worked off"
    wall.now += 0.01
    assert pacer.sim_target(target) == pytest.approx(target + 1.0)


@pytest.mark.parametrize("bad", [0, -1, float("nan"), float("inf"), 1e6])
def test_speedup_must_be_positive_and_bounded(bad):
    with pytest.raises(ValueError, match="speedup"):
        check_speedup(bad)
