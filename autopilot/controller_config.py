"""Named controller configurations: one source of truth for horizons, weights, limits and estimator tuning.

``PAPER`` is the paper's Fig. 6 controller (Np 3, Nc 1, Q = R = 5, all three states driven to zero, rudder
angle penalised, observer only). ``RECOMMENDED`` is the project's default: a longer horizon, the rudder *change*
penalised instead of the rudder itself, the lateral drift estimate and an offset-free target
(docs/design/paper.md#what-the-paper-cannot-do).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Any

import numpy as np

from autopilot.baseline import LosPidConfig
from autopilot.config import RUDDER_LIMIT_RAD, RUDDER_RATE_LIMIT_RAD_S
from autopilot.estimator_tuning import EstimatorTuning


class SolverKind(Enum):
    """Which solver the MPC uses."""

    CLOSED_FORM = "closed-form"  # eq. (19), unconstrained, command saturated afterwards
    OSQP = "osqp"  # constrained QP (20)-(21): rudder angle and rudder rate limits


@dataclass(frozen=True)
class MpcWeights:
    """Weights of the cost (17), generalised.

    Parameters
    ----------
    q
        per-output weights on (r, psi_bar, e), the diagonal of Q (C = I)
    r_rudder
        R of eq. (17), on the rudder angle (minus its offset-free target, if one is used)
    r_rate
        weight on the rudder change u(k+i) - u(k+i-1) (not in the paper; penalises activity, not offset)
    """

    q: tuple[float, float, float] = (5.0, 5.0, 5.0)
    r_rudder: float = 5.0
    r_rate: float = 0.0

    def __post_init__(self) -> None:
        if len(self.q) != 3:
            raise ValueError(f"q needs one weight per output (r, psi_bar, e), got {len(self.q)} values")
        for name, value in (("q", min(self.q)), ("r_rudder", self.r_rudder), ("r_rate", self.r_rate)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"weight {name} must be finite and >= 0, got {value!r}")
        if self.r_rudder == 0.0 and self.r_rate == 0.0:
            raise ValueError("at least one of r_rudder and r_rate must be > 0 (the QP would be singular)")


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the observer, drift estimator and MPC need besides the boat model.

    Parameters
    ----------
    name
        label for tables and figures
    sample_time_s
        MPC discretisation step (the paper: 0.08 s)
    np_, nc
        prediction and control horizon, 1 <= nc <= np_ (eq. 15); inputs are held after nc
    weights
        cost weights
    rudder_limit_rad, rudder_rate_limit_rad_s
        actuator limits enforced by the QP and by every fallback
    solver
        closed form (19) or OSQP
    observer_convergence_s
        time for the disturbance-observer error to fall to 2 % (sets l1, eq. 12)
    use_observer
        feed the observer's estimate into the prediction (the T·D term of eq. 16)
    use_drift
        estimate the lateral drift of the cross-track error and aim at the offset-free target
    drift_process_std, drift_measurement_std_m
        drift Kalman filter tuning (m/s per sqrt(s), m)
    cross_track_cap_m
        if set, the cross-track error the MPC sees is clipped to +/- this value. The linear
        prediction knows no sin(psi_bar): far from the path a long horizon asks for heading changes of radians and
        the boat spins. Capping e is the MPC's analogue of the atan in line-of-sight guidance.
    speed_tolerance
        relative change of the measured speed beyond which the prediction is re-discretised for it
        (``Mpc.set_speed``); smaller changes keep the current matrices
    estimator : if set, the Kalman filter of ``autopilot.estimator`` (with this tuning) is what the MPC sees: the
        filtered (r, psi_bar, e), its yaw disturbance and lateral drift, instead of the raw measurement with the
        observer (10) and the drift filter (None: the paper's arrangement, kept to reproduce Fig. 6)
    """

    name: str
    sample_time_s: float = 0.08
    np_: int = 3
    nc: int = 1
    weights: MpcWeights = field(default_factory=MpcWeights)
    rudder_limit_rad: float = RUDDER_LIMIT_RAD
    rudder_rate_limit_rad_s: float = RUDDER_RATE_LIMIT_RAD_S
    solver: SolverKind = SolverKind.OSQP
    observer_convergence_s: float = 4.0
    use_observer: bool = True
    use_drift: bool = False
    drift_process_std: float = 0.02
    drift_measurement_std_m: float = 0.05
    cross_track_cap_m: float | None = None
    speed_tolerance: float = 0.05
    estimator: EstimatorTuning | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sample_time_s) and self.sample_time_s > 0.0):
            raise ValueError(f"sample_time_s must be > 0, got {self.sample_time_s!r}")
        if not (isinstance(self.np_, int) and self.np_ >= 1):
            raise ValueError(f"prediction horizon np_ must be an integer >= 1, got {self.np_!r}")
        if not (isinstance(self.nc, int) and 1 <= self.nc <= self.np_):
            raise ValueError(f"control horizon nc must be an integer with 1 <= nc <= np_ = {self.np_}, got {self.nc!r}")
        for name in ("rudder_limit_rad", "rudder_rate_limit_rad_s", "observer_convergence_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        if self.cross_track_cap_m is not None and not (
            math.isfinite(self.cross_track_cap_m) and self.cross_track_cap_m > 0.0
        ):
            raise ValueError(f"cross_track_cap_m must be None or finite and > 0, got {self.cross_track_cap_m!r}")
        if not (math.isfinite(self.speed_tolerance) and 0.0 <= self.speed_tolerance < 1.0):
            raise ValueError(f"speed_tolerance must be a fraction in [0, 1), got {self.speed_tolerance!r}")
        for name in ("drift_process_std", "drift_measurement_std_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")

    @property
    def q_diag(self) -> np.ndarray:
        return np.asarray(self.weights.q, dtype=float)

    def with_(self, **changes: Any) -> ControllerConfig:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


#: The paper's Fig. 6 controller: Np 3, Nc 1, Q = R = 5 on all three states, rudder penalised, observer only.
#: The paper gives no observer gain; 0.3 s (l1 = 13 1/s, about four samples) reproduces Fig. 6
#: (docs/design/paper.md#the-observer-eq-10-12).
PAPER = ControllerConfig(
    name="paper", np_=3, nc=1, weights=MpcWeights(q=(5.0, 5.0, 5.0), r_rudder=5.0), observer_convergence_s=0.3
)

#: The project's default: longer horizon (2.4 s), rudder change penalised (not the rudder, so no offset), the
#: Kalman filter of autopilot.estimator between the measurements and the MPC (lateral drift, yaw disturbance, gyro
#: bias), offset-free target, e capped at 2 m for the linear prediction. Chosen on the Fig. 6 scenario from a small
#: grid (q on r 0.2-5, q on psi_bar 5-100, q on e 5-20, cap 1-4 m, r_rate 1-20, observer 0.3-2 s): it settles from
#: 15 m in about 11 s without overshoot. r_rate was raised from 20 to 40 with the estimator (grid 20-100 on the
#: noisy Fig. 6 scenario and the 3-DOF lawnmower): the physical-K boat's rudder travel under 0.5 m / 1 deg /
#: 0.5 deg/s noise falls from 310 to 260 deg/min at the same accuracy. It also holds the physical HEU-3 model
#: (K = 0.42 1/s).
RECOMMENDED = ControllerConfig(
    name="recommended",
    np_=30,
    nc=10,
    weights=MpcWeights(q=(1.0, 5.0, 5.0), r_rudder=0.0, r_rate=40.0),
    observer_convergence_s=0.3,
    use_drift=True,
    cross_track_cap_m=2.0,
    estimator=EstimatorTuning(),
)

#: The LOS + PID baseline, tuned by a grid search on the Fig. 6 scenario (lookahead 1.5-8 m, heading poles 1-8 rad/s,
#: integral ratio 0.1-0.5): about one boat length of lookahead and the fastest heading loop that stays well damped
#: at 0.08 s sampling (8 rad/s already oscillates).
LOS_PID_BASELINE = LosPidConfig(
    lookahead_m=2.0,
    natural_frequency_rad_s=6.0,
    damping=0.9,
    integral_ratio=0.5,
    rudder_limit_rad=RUDDER_LIMIT_RAD,
    rudder_rate_limit_rad_s=RUDDER_RATE_LIMIT_RAD_S,
)
