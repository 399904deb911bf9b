"""The estimator's process noise and priors (``autopilot.estimator.PathEstimator`` takes them; the measurement
noise comes from the sensor model): checked when made, the one description of what each means."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace


@dataclass(frozen=True)
class EstimatorTuning:
    """Process noise and priors of the filter (the measurement noise comes from the sensor model).

    The defaults were chosen on the paper's scenario with 0.5 m / 1 deg / 0.5 deg/s white noise (literal and
    physical K) and on the 3-DOF boat's lawnmower with an ordinary GNSS and a 0.2 m/s current (drift walk
    0.001-0.03, rudder-equivalent walk 0.01-0.05, sideslip 0.1-0.2 m/s): a slow drift walk is what keeps the
    position noise out of the crab-angle target; the lateral ground velocity still finds a new current in about
    20 s and re-learns it within seconds after a corner (its across-track part is unknown there).

    Parameters
    ----------
    drift_walk_m_s_sqrt_s
        random walk of the lateral drift v
    rudder_equivalent_walk_rad_sqrt_s
        random walk of the yaw disturbance in rudder-equivalent units (d T / K)
    yaw_rate_model_std
        white yaw acceleration the Nomoto model misses, rad/s^2 per sqrt(Hz)
    cross_track_model_std
        white lateral velocity the model misses (sway in turns), m/s per sqrt(Hz)
    initial_drift_std_m_s, initial_rudder_equivalent_std_rad
        prior standard deviations of v and d (d in
        rudder-equivalent units)
    sideslip_std_m_s, sideslip_time_s
        stationary standard deviation and correlation time of the sideslip s; a
        standard deviation of 0 removes it (a plant whose course is its heading, such as the paper's kinematics)
    precise_position_std_m, precise_sideslip_std_m_s
        with a position noise (per axis) at most ``precise_position_std_m`` (an RTK fix, ideal sensors) the
        sideslip's standard deviation is at most ``precise_sideslip_std_m_s``. A hull holding a rudder angle sways
        steadily; with a wide sideslip prior that steady sway stays in the quickly varying sideslip, which the MPC's
        offset-free target does not see (only the drift), and the boat holds a few centimetres off the line (4-7 cm
        on the 3-DOF boat with RTK, benchmarks/bench_grades.py). A narrow prior hands it to the drift. With a coarser
        position the wide prior stays: there the sideslip keeps the position noise out of the drift and the rudder.
    """

    drift_walk_m_s_sqrt_s: float = 0.001
    rudder_equivalent_walk_rad_sqrt_s: float = 0.02
    yaw_rate_model_std: float = 0.002
    cross_track_model_std: float = 0.01
    initial_drift_std_m_s: float = 0.3
    initial_rudder_equivalent_std_rad: float = 0.05
    sideslip_std_m_s: float = 0.2
    sideslip_time_s: float = 1.0
    precise_position_std_m: float = 0.1
    precise_sideslip_std_m_s: float = 0.05

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            bad = isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value)
            if bad or value < 0.0 or (value == 0.0 and name != "sideslip_std_m_s"):
                allowed = ">= 0" if name == "sideslip_std_m_s" else "> 0"
                raise ValueError(f"estimator tuning {name} must be finite and {allowed}, got {value!r}")

    def with_(self, **changes: float) -> EstimatorTuning:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def sideslip_std_for(self, position_std_m: float) -> float:
        """The sideslip's stationary standard deviation with this position noise (per axis, m)."""
        if position_std_m <= self.precise_position_std_m:
            return min(self.sideslip_std_m_s, self.precise_sideslip_std_m_s)
        return self.sideslip_std_m_s
