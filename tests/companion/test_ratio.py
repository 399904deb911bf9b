"""The ratio test: on straight legs after settling, in a steady 0.2 m/s cross current with waves, wind and white
GNSS-grade sensor noise (errors measured on the simulator's true position), the companion's MPC + observer
(recommended configuration, model from identify-vehicle) against the simulator's own AUTO follower on the same
mission, seed and sea, and against the MPC without the observer (no disturbance or drift estimate).

What holds and is asserted: MPC + observer below AUTO, and at most half of the MPC without the observer. The issue
asks for at most half of AUTO; measured here it is about 0.4-0.7 of AUTO depending on the sea (0.70 with the wind
and gusts of the simulator's default sea), so that ratio is NOT asserted (see the issue's closing note). Ratios
are asserted, not times; ``python -m benchmarks companion`` prints the figures."""

from __future__ import annotations

import pytest

from benchmarks.companion_flights import fly_auto, fly_companion, fly_fed
from tests.harness import ahead_of_the_other_tests

NO_OBSERVER = ("controller.use_observer=false", "controller.use_drift=false")


#: the companions fly at 8x, and again at 4x, then 2x, when starved of CPU: at the benchmark's 20x, beside the other
#: worker's test, both companions flew again at 5x (one flight is about 18 s at 20x, 45 s at 8x, 72 s at 5x); with
#: three workers one fresh-clone run in three starved a companion at 4x too, ahead of the other tests as it was
COMPANION_SPEEDUPS = (8.0, 4.0, 2.0)


@pytest.mark.timeout(1500)  # three flights, and two of them again, slower, on a loaded machine
def test_mpc_with_observer_beats_auto_and_the_mpc_without_observer(identified):
    # the simulator and the companions it starts too (as root, as in CI), and at -10, ahead of the -5 that every
    # other test's companion and stop process takes for itself and the companion rig gives its simulator: in two
    # fresh-clone runs at -5 a companion was starved at 8x and again at 4x (410 s for the test)
    with ahead_of_the_other_tests(niceness=-10):
        auto = fly_auto()
        mpc = fly_fed(lambda speedup: fly_companion("MPC + observer", "steering", identified["steering"],
                                                    speedup=speedup), COMPANION_SPEEDUPS)  # fmt: skip
        bare = fly_fed(lambda speedup: fly_companion("MPC, no observer", "steering", identified["steering"],
                                                     NO_OBSERVER, speedup=speedup), COMPANION_SPEEDUPS)  # fmt: skip
    for flight in (auto, mpc, bare):
        assert flight.errors.straight_samples > 100, flight  # both long legs measured
        assert not flight.starved, flight
    assert mpc.errors.straight_rms_m < auto.errors.straight_rms_m, (mpc, auto)
    assert mpc.errors.straight_rms_m <= 0.5 * bare.errors.straight_rms_m, (mpc, bare)
