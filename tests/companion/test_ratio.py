"""The ratio test: on straight legs after settling, in a steady 0.2 m/s cross current with waves, the companion's
MPC + observer (recommended configuration, model from identify-vehicle) holds the RMS cross-track error at most half
of the simulator's own AUTO follower's on the same mission, seed and sea, and clearly below the MPC without the
observer (no disturbance or drift estimate). Ratios are asserted, not times; ``python -m benchmarks companion``
prints the figures."""

from __future__ import annotations

from tests.companion.ratio import fly_auto, fly_companion

NO_OBSERVER = ("controller.use_observer=false", "controller.use_drift=false")


def test_mpc_with_observer_beats_auto_and_the_mpc_without_observer(identified):
    auto = fly_auto()
    mpc = fly_companion("MPC + observer", "steering", identified["steering"])
    bare = fly_companion("MPC, no observer", "steering", identified["steering"], NO_OBSERVER)
    for flight in (auto, mpc, bare):
        assert flight.errors.straight_samples > 500, flight  # both long legs measured
    assert mpc.errors.straight_rms_m <= 0.5 * auto.errors.straight_rms_m, (mpc, auto)
    assert mpc.errors.straight_rms_m <= 0.5 * bare.errors.straight_rms_m, (mpc, bare)
