"""Model predictive controller of section III-B (eq. 15-22) with the disturbance observer in the prediction.

State x = [r, psi_bar, e] (yaw rate, heading error, cross-track error), output y = C x with C = I, input the
rudder angle u. Over the prediction horizon Np the stacked outputs are (eq. 16)

    Y = F x(k) + Phi U + T D  (+ S w)

with U = [u(k) ... u(k+Nc-1)] the Nc free moves. After Nc the input is HELD at u(k+Nc-1) (the text's "u has
reached the steady state"; eq. 15 as printed zeroes it, which doubles the disturbance feed-forward:
docs/design/paper.md#inputs-after-nc-are-held),
so the last column of Phi sums A^(i-m) B over the held moves. D = d_hat [1 ... 1] is the observer's estimate held
over the horizon, T its response; S w is the response to a lateral drift term (beyond the paper, see below).

Cost (17)/(18), generalised (the D^T H D term does not depend on U and drops out):

    J = (Y - Y_d)^T Q (Y - Y_d) + r_u sum_{i<Nc} (u_i - u_ss)^2 + r_du sum_{i<Nc} (u_i - u_{i-1})^2

with u_{-1} the previous command. The paper's configuration is Y_d = 0, u_ss = 0, r_du = 0: then the
minimiser is the closed form (19), U = (Phi^T Q Phi + R)^-1 Phi^T Q (Y_d - F x - T D).

Offset-free target (beyond the paper). With an estimated yaw disturbance d_hat and lateral drift v_hat the
equilibrium that keeps e = 0 is r = 0, psi_bar = psi_ss = -asin(v_hat / U), u_ss = -T d_hat / K. Aiming Y_d at
(0, psi_ss, 0) with the drift term w = -U psi_ss in the linear prediction (so that the prediction is in equilibrium
there) and penalising rudder *change* instead of rudder removes the steady offsets of the paper's controller.

Curvature (eq. 1's kappa term, beyond the paper's straight line). Along a curved reference the heading error
moves by psi_bar' = r - kappa U (the tangent turns under the boat) and holding the path needs r = kappa U. With the
reference's curvature kappa_i over each prediction step given (``Mpc.step(..., curvature=...)``, from the turn the
path follower plans: ``autopilot.reference``), the prediction gains K_kappa kappa (the response of (r, psi_bar, e) to
psi_bar' = -kappa U, exactly discretised: psi_bar += -kappa U dt, e += -kappa U^2 dt^2 / 2 per step) and the yaw-rate
target of step i is kappa_i U: the turn is planned over the horizon, not discovered after the tangent turned.

Far from the path. The linear prediction knows no sin(psi_bar): with a long horizon and a large e it plans heading
changes of radians and the boat spins on the nonlinear kinematics. With ``cross_track_cap_m`` set (RECOMMENDED) the
MPC sees e clipped to +/- the cap, so it closes in at a bounded intercept angle, as line-of-sight guidance does.

Constrained problem (20): |u_i| <= u_max and |u_i - u_{i-1}| <= rate_max * dt, solved with OSQP. Decision vector
z = U (Nc entries); constraint rows: first Nc rows z (angle limits), next Nc rows M z (rudder changes, M the
first-difference matrix with u_{-1} moved into the bounds). The QP is set up once; each step only updates q and the
two bounds that depend on u_{-1}, warm-started. Those two bounds use the time since the previous command when
the caller gives it (telemetry-triggered steps are irregular); the prediction keeps the configured sample time.

Never outside the limits. Every returned plan is projected, move by move, onto the angle and rate limits: the QP's
answer (which differs from its projection only at solver tolerance; more than ``PROJECTION_TOLERANCE_RAD`` is
reported INACCURATE), the closed form's (SATURATED when clamped) and the fallback after a failed solve (FAILED:
the unconstrained optimum (19), projected).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from functools import cached_property

import numpy as np
import osqp
import scipy.sparse as sp

from autopilot.controller_config import ControllerConfig, SolverKind
from autopilot.nomoto import NomotoModel
from usvcore.angles import wrap_pi
from usvcore.frozen_init import dict_init

#: parameter vector layout p = [r, psi_bar, e, d_hat, w, psi_ss, u_ss, u_prev]; q = G p (see MpcProblem)
_P_R, _P_PSI, _P_E, _P_D, _P_W, _P_PSI_SS, _P_U_SS, _P_U_PREV = range(8)
_N_PARAM = 8

#: an OSQP answer that the projection onto the limits moves by more than this (rad) is reported INACCURATE, not
#: OPTIMAL: at eps 1e-7 a solved QP is within ~1e-7 of its bounds, so more means a wrong or stale problem
PROJECTION_TOLERANCE_RAD = 1e-5
#: largest crab angle the offset-free target asks for (|v_hat| / U is clipped to sin of it); beyond ~64 degrees of
#: crab the boat makes too little headway to hold the path anyway
MAX_CRAB_RATIO = 0.9

_OSQP_SOLVED = osqp.SolverStatus.OSQP_SOLVED
_OSQP_SOLVED_INACCURATE = osqp.SolverStatus.OSQP_SOLVED_INACCURATE

#: discretisations kept for speeds seen before (oldest dropped first)
_PROBLEM_CACHE_SIZE = 16

#: OSQP settings: tight enough that the unconstrained QP agrees with (19) to 1e-6; polishing is off because
#: osqp 1.x prints "Polishing not needed" from C even when verbose is False
DEFAULT_OSQP_SETTINGS: Mapping[str, object] = {
    "verbose": False,
    "warm_starting": True,
    "polishing": False,
    "eps_abs": 1e-7,
    "eps_rel": 1e-7,
    "max_iter": 4000,
    "check_termination": 10,  # warm-started steps converge in a few iterations; the default 25 wastes them
}


class MpcStatus(Enum):
    """How the command of one step was obtained."""

    OPTIMAL = "optimal"  # solved (QP to tolerance, or closed form with no limit active)
    SATURATED = "saturated"  # closed form, its plan clamped to the angle/rate limits
    INACCURATE = "inaccurate"  # OSQP stopped at a looser tolerance; its solution, projected onto the limits
    FAILED = "failed"  # OSQP failed (infeasible, iteration limit, NaN); the fallback command was used


@dict_init  # built every control step
@dataclass(frozen=True)
class MpcTarget:
    """The equilibrium the MPC aims at (all zero in the paper's configuration)."""

    heading_error_rad: float = 0.0
    rudder_rad: float = 0.0
    drift_term_m_s: float = 0.0


#: the paper's target: everything driven to zero
_NO_TARGET = MpcTarget()


@dict_init  # built every control step
@dataclass(frozen=True)
class MpcResult:
    """Result of one MPC step.

    Attributes
    ----------
    command_rad
        the rudder to apply now, always within the angle and rate limits
    status
        how it was obtained (``MpcStatus``)
    fallback
        True when the solver failed and the safe fallback command was used
    moves_rad
        the Nc planned moves u(k) ... u(k+Nc-1), within the limits
    target
        the equilibrium aimed at
    solver_status
        the solver's own status text, for logs
    iterations
        solver iterations (0 for the closed form)
    inputs_rad
        (property) the planned rudder over Np, held after Nc
    predicted
        (property) the MPC's own prediction x(k+1) ... x(k+Np) (eq. 16), shape (Np, 3), columns
        (r, psi_bar, e), from ``state``
    state
        the state the prediction starts from: psi_bar wrapped, e clipped to ``cross_track_cap_m``
    """

    command_rad: float
    status: MpcStatus
    fallback: bool
    moves_rad: np.ndarray
    target: MpcTarget
    solver_status: str
    iterations: int
    problem: MpcProblem = field(repr=False, compare=False)
    state: np.ndarray = field(repr=False, compare=False)
    disturbance: float = field(repr=False, compare=False)
    curvature: np.ndarray | None = field(default=None, repr=False, compare=False)

    @cached_property
    def inputs_rad(self) -> np.ndarray:
        np_, nc = self.problem.config.np_, self.problem.config.nc
        return np.concatenate([self.moves_rad, np.full(np_ - nc, self.moves_rad[-1])])

    @cached_property
    def predicted(self) -> np.ndarray:
        # computed on demand: the companion needs only the command every step
        return self.problem.predict(
            self.state, self.moves_rad, self.disturbance, self.target.drift_term_m_s, self.curvature
        )


def _zoh(model: NomotoModel, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact ZOH (eq. 14) of the error model with its disturbance input, plus the lateral drift input g_e = [0 0 1]^T.

    The third column of A is zero (nothing depends on e), so A g_e = 0 and the drift column is exactly dt g_e."""
    disc = model.discretize(dt)
    return disc.a, disc.b[:, 0], disc.g[:, 0], np.array([0.0, 0.0, dt])


@dataclass(frozen=True)
class MpcProblem:
    """Condensed prediction matrices and cost of eq. (16)-(18) for one model, horizon and weight set.

    Built once per (model, config); the controller only forms q = G p each step.
    """

    model: NomotoModel
    config: ControllerConfig
    f: np.ndarray  # (3 Np, 3)
    phi: np.ndarray  # (3 Np, Nc), inputs held after Nc
    t_d: np.ndarray  # (3 Np,) response to d_hat held over the horizon: T @ [1 ... 1]
    s_w: np.ndarray  # (3 Np,) response to a constant drift term
    hessian: np.ndarray  # (Nc, Nc): Phi^T Q Phi + r_u I + r_du M^T M
    g: np.ndarray  # (Nc, 8): q = g @ p
    closed_form_gain: np.ndarray  # (Nc, 8): U = -hessian^-1 q
    difference: np.ndarray  # (Nc, Nc): M, first differences with u_{-1} moved to the bounds
    k_kappa: np.ndarray  # (3 Np, Np): response to the reference curvature kappa_j held over step j
    g_kappa: np.ndarray  # (Nc, Np): q += g_kappa @ kappa (prediction and yaw-rate target kappa U)
    closed_form_kappa_gain: np.ndarray  # (Nc, Np): U += closed_form_kappa_gain @ kappa

    @classmethod
    def build(cls, model: NomotoModel, config: ControllerConfig) -> MpcProblem:
        np_, nc, dt = config.np_, config.nc, config.sample_time_s
        a, b, gd, ge = _zoh(model, dt)
        powers = [np.eye(3)]
        for _ in range(np_):
            powers.append(a @ powers[-1])
        f = np.vstack([powers[i + 1] for i in range(np_)])
        phi = np.zeros((3 * np_, nc))
        t_d = np.zeros(3 * np_)
        s_w = np.zeros(3 * np_)
        for i in range(np_):  # block row i predicts x(k+i+1)
            rows = slice(3 * i, 3 * i + 3)
            for m in range(i + 1):  # input u(k+m) acts through A^(i-m)
                column = min(m, nc - 1)  # held after Nc
                phi[rows, column] += powers[i - m] @ b
                t_d[rows] += powers[i - m] @ gd
                s_w[rows] += powers[i - m] @ ge
        weights = config.weights
        q_bar = np.tile(config.q_diag, np_)
        difference = np.eye(nc) - np.eye(nc, k=-1)
        phi_q = phi.T * q_bar  # Phi^T Q (Q diagonal)
        hessian = phi_q @ phi + weights.r_rudder * np.eye(nc) + weights.r_rate * difference.T @ difference
        psi_rows = np.zeros(3 * np_)
        psi_rows[1::3] = 1.0
        e_first = np.zeros(nc)
        e_first[0] = 1.0
        g = np.zeros((nc, _N_PARAM))
        g[:, _P_R : _P_E + 1] = phi_q @ f
        g[:, _P_D] = phi_q @ t_d
        g[:, _P_W] = phi_q @ s_w
        g[:, _P_PSI_SS] = -phi_q @ psi_rows
        g[:, _P_U_SS] = -weights.r_rudder * np.ones(nc)
        g[:, _P_U_PREV] = -weights.r_rate * difference.T @ e_first
        closed_form_gain = -np.linalg.solve(hessian, g)
        u = model.U
        gk = np.array([0.0, -u * dt, -0.5 * u * u * dt * dt])  # one step of psi_bar' = -kappa U, per unit kappa
        k_kappa = np.zeros((3 * np_, np_))
        for i in range(np_):
            for j in range(i + 1):
                k_kappa[3 * i : 3 * i + 3, j] = powers[i - j] @ gk
        r_target = np.zeros((3 * np_, np_))
        r_target[0::3, :] = np.eye(np_) * u  # the yaw rate that holds the curve: kappa_i U
        g_kappa = phi_q @ (k_kappa - r_target)
        closed_form_kappa_gain = -np.linalg.solve(hessian, g_kappa)
        return cls(model, config, f, phi, t_d, s_w, hessian, g, closed_form_gain, difference, k_kappa, g_kappa,
                   closed_form_kappa_gain)  # fmt: skip

    def predict(
        self,
        x: np.ndarray,
        inputs: np.ndarray,
        disturbance: float,
        drift_term: float,
        curvature: np.ndarray | None = None,
    ) -> np.ndarray:
        """Predicted states (Np, 3) for the Nc moves ``inputs`` (eq. 16), along a reference of ``curvature``."""
        y: np.ndarray = self.f @ x + self.phi @ inputs + self.t_d * disturbance + self.s_w * drift_term
        if curvature is not None:
            y = y + self.k_kappa @ curvature
        return y.reshape(self.config.np_, 3)


def project_moves(
    moves: np.ndarray, previous: float, limit: float, max_change: float, first_max_change: float | None = None
) -> np.ndarray:
    """Clamp a move sequence, in order, to |u_i| <= limit and |u_i - u_{i-1}| <= max_change (u_{-1} = previous);
    the first move by ``first_max_change`` if given (the time since the previous command is not a sample time).

    The result is always feasible when |previous| <= limit."""
    first = max_change if first_max_change is None else first_max_change
    return np.array(_project(moves.tolist(), previous, limit, max_change, first)[0])


def _project(
    moves: list[float], previous: float, limit: float, max_change: float, first_max_change: float
) -> tuple[list[float], float]:
    """``project_moves`` on plain floats, with the largest distance any move was shifted by (this runs every step:
    numpy scalars and min/max calls cost more than the arithmetic)."""
    last = previous
    change = first_max_change
    # the usual case first: a plan (OSQP's) already within the limits, move by move, passes unchanged; from the
    # first move that is not, the clamping below
    start = 0
    for raw in moves:
        if not (last - change <= raw <= last + change and -limit <= raw <= limit):
            break
        last = raw
        change = max_change
        start += 1
    else:
        return list(moves), 0.0
    out = moves[:start]
    shifted = 0.0
    for raw in moves[start:]:
        low, high = last - change, last + change
        change = max_change
        u = raw
        if u < low:
            u = low
        elif u > high:
            u = high
        if u > limit:
            u = limit
        elif u < -limit:
            u = -limit
        if u != raw:
            shifted = max(shifted, abs(u - raw))
        out.append(u)
        last = u
    return out, shifted


class _OsqpHandle:
    """OSQP set up once; per step only ``update(q, l, u)`` and ``solve``.

    The osqp 1.x Python wrapper spends 20-40 µs per step (a third of a 30/10 step) building result namespaces,
    re-clipping bounds to OSQP_INFTY and caching data for derivatives around the compiled solver. Our bounds are
    finite and we take no derivatives, so when the compiled object (``OSQP._solver``, private) is there with the
    methods osqp 1.x gives it, we call it directly; otherwise, or with ``private_api=False``, the public API.
    Both paths are tested to give the same answers (tests/autopilot/test_mpc.py).
    """

    _CORE_METHODS = ("update_data_vec", "solve", "info", "solution")

    def __init__(
        self, p_upper: sp.csc_matrix, a: sp.csc_matrix, lower: np.ndarray, upper: np.ndarray,
        settings: Mapping[str, object], private_api: bool = True,
    ) -> None:  # fmt: skip
        self.public = osqp.OSQP()
        self.public.setup(p_upper, np.zeros(p_upper.shape[0]), a, lower, upper, **settings)
        core = getattr(self.public, "_solver", None) if private_api else None
        usable = osqp.__version__.split(".")[0] == "1" and all(hasattr(core, n) for n in self._CORE_METHODS)
        self._core = core if usable else None
        if self._core is not None:
            # the compiled object's info and solution are views of the solver's own structs (each access builds a
            # new view): taken once, they show every later solve's answer
            self._info, self._solution = self._core.info, self._core.solution

    @property
    def uses_private_api(self) -> bool:
        return self._core is not None

    def update_vectors(self, q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        if self._core is not None:
            self._core.update_data_vec(q=q, l=lower, u=upper)
        else:
            self.public.update(q=q, l=lower, u=upper)

    def update_hessian(self, px: np.ndarray) -> None:
        self.public.update(Px=px)

    def solve(self) -> tuple[int, str, int, np.ndarray | None]:
        """(status value, status text, iterations, x)."""
        if self._core is not None:
            self._core.solve()
            info = self._info
            return info.status_val, info.status, info.iter, self._solution.x
        res = self.public.solve(raise_error=False)
        return res.info.status_val, res.info.status, res.info.iter, res.x


class Mpc:
    """The paper's MPC with the observer's estimate in the prediction; closed form (19) or OSQP (20)-(21).

    Parameters
    ----------
    model
        Nomoto model the prediction uses
    config
        horizons, weights, limits, solver
    osqp_settings
        overrides of ``DEFAULT_OSQP_SETTINGS`` (unknown names are rejected by OSQP)
    private_api
        let the OSQP handle call the compiled solver directly when it can (see ``_OsqpHandle``)

    Examples
    --------
    >>> from autopilot.config import HEU3_PAPER
    >>> from autopilot.controller_config import PAPER
    >>> mpc = Mpc(HEU3_PAPER, PAPER)
    >>> result = mpc.step(np.array([0.0, -45 / 57.3, 15.0]))
    >>> result.status, abs(result.command_rad) <= PAPER.rudder_limit_rad
    (<MpcStatus.OPTIMAL: 'optimal'>, True)
    """

    def __init__(
        self,
        model: NomotoModel,
        config: ControllerConfig,
        osqp_settings: Mapping[str, object] | None = None,
        *,
        private_api: bool = True,
    ) -> None:
        self.config = config
        self._settings = {**DEFAULT_OSQP_SETTINGS, **(osqp_settings or {})}
        self._problems: dict[float, MpcProblem] = {}
        self.problem = self._problem_for(model)
        self._private_api = private_api
        self._limit = config.rudder_limit_rad
        self._max_change = config.rudder_rate_limit_rad_s * config.sample_time_s
        self._p = np.zeros(_N_PARAM)
        self._solver: _OsqpHandle | None = None
        if config.solver is SolverKind.OSQP:
            self._setup_osqp()

    @property
    def model(self) -> NomotoModel:
        return self.problem.model

    def _problem_for(self, model: NomotoModel) -> MpcProblem:
        problem = self._problems.get(model.U)
        if problem is None or problem.model != model:
            problem = MpcProblem.build(model, self.config)
            if len(self._problems) >= _PROBLEM_CACHE_SIZE:  # bounded: a long mission sees many speeds
                del self._problems[next(iter(self._problems))]
            self._problems[model.U] = problem
        return problem

    def _hessian_upper(self) -> sp.csc_matrix:
        # full upper triangle kept as structural nonzeros so that update(Px=...) can change it later
        rows, cols, indptr = self._upper_pattern
        nc = self.config.nc
        return sp.csc_matrix((self._hessian_upper_data(), rows, indptr), shape=(nc, nc))

    @cached_property
    def _upper_pattern(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rows, columns, CSC column pointers) of the Hessian's upper triangle in CSC order (by column, then row):
        built once, as a speed change only changes the values (building the sparse matrix cost ~0.4 ms a switch)."""
        nc = self.config.nc
        rows, cols = np.triu_indices(nc)
        order = np.lexsort((rows, cols))
        rows, cols = rows[order], cols[order]
        indptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=nc))])
        return rows, cols, indptr

    def _hessian_upper_data(self) -> np.ndarray:
        rows, cols, _ = self._upper_pattern
        data: np.ndarray = self.problem.hessian[rows, cols]
        return data

    def _setup_osqp(self) -> None:
        nc = self.config.nc
        self._p_upper = self._hessian_upper()
        a = sp.vstack([sp.eye(nc), sp.csr_matrix(self.problem.difference)], format="csc")
        self._lower = np.concatenate([-self._limit * np.ones(nc), -self._max_change * np.ones(nc)])
        self._upper = -self._lower.copy()
        self._solver = _OsqpHandle(self._p_upper, a, self._lower, self._upper, self._settings, self._private_api)

    @property
    def uses_private_osqp_api(self) -> bool:
        """True when OSQP is driven through its compiled object (faster), False for the public API or no QP."""
        return self._solver is not None and self._solver.uses_private_api

    def set_speed(self, speed_m_s: float) -> bool:
        """Re-discretise for a new cruise speed if it changed by more than ``config.speed_tolerance`` (relative);
        returns True if it did."""
        if not (math.isfinite(speed_m_s) and speed_m_s >= 0.0):
            raise ValueError(f"speed must be a finite speed >= 0 m/s, got {speed_m_s!r}")
        current = self.problem.model.U
        if abs(speed_m_s - current) <= self.config.speed_tolerance * max(current, 1e-3):
            return False
        model = NomotoModel(K=self.problem.model.K, T=self.problem.model.T, U=speed_m_s)
        self.problem = self._problem_for(model)
        if self._solver is not None:
            self._solver.update_hessian(self._hessian_upper_data())
        return True

    def target(self, disturbance: float, drift_m_s: float) -> MpcTarget:
        """The offset-free equilibrium for the estimated yaw disturbance and lateral drift (zero when the
        configuration does not use the drift estimate, as in the paper)."""
        if not self.config.use_drift:
            return _NO_TARGET
        model = self.problem.model
        ratio = drift_m_s / model.U if model.U > 0.0 else 0.0
        psi_ss = -math.asin(min(max(ratio, -MAX_CRAB_RATIO), MAX_CRAB_RATIO))
        u_ss = -model.T * disturbance / model.K if model.K != 0.0 else 0.0
        return MpcTarget(heading_error_rad=psi_ss, rudder_rad=u_ss, drift_term_m_s=-model.U * psi_ss)

    def step(
        self,
        x: np.ndarray,
        disturbance: float = 0.0,
        drift_m_s: float = 0.0,
        previous_command: float = 0.0,
        dt: float | None = None,
        curvature: np.ndarray | None = None,
    ) -> MpcResult:
        """One receding-horizon step (eq. 22).

        Parameters
        ----------
        x
            measured state [r (rad/s), psi_bar (rad), e (m)]; psi_bar is wrapped to (-pi, pi] here
        disturbance
            observer estimate d_hat (ignored unless ``config.use_observer``)
        drift_m_s
            lateral drift estimate v_hat (ignored unless ``config.use_drift``)
        previous_command
            the rudder applied during the last interval (rate limit and rudder-change cost)
        dt
            seconds since ``previous_command`` was given, if not the configured sample time (telemetry arrives
            irregularly): the first move may change the rudder by at most rate limit * dt. The prediction keeps its
            configured sample time.
        curvature : the reference's curvature kappa (1/m, + = turning to starboard) over each of the Np prediction
            steps, or None for a straight reference (module docstring, "Curvature")
        """
        x = np.asarray(x, dtype=float)
        values = x.tolist() if x.shape == (3,) else []
        if len(values) != 3 or not math.isfinite(sum(values)):  # a nan or inf makes the sum one
            raise ValueError(f"state x must be 3 finite values (r, psi_bar, e), got {x!r}")
        if not (math.isfinite(disturbance) and math.isfinite(drift_m_s) and math.isfinite(previous_command)):
            raise ValueError(
                "disturbance, drift_m_s and previous_command must be finite, got "
                f"{disturbance!r}, {drift_m_s!r}, {previous_command!r}"
            )
        if dt is None:
            first_change = self._max_change
        elif math.isfinite(dt) and dt > 0.0:
            first_change = self.config.rudder_rate_limit_rad_s * dt
        else:
            raise ValueError(f"dt must be > 0 s since the previous command, got {dt!r}")
        kappa = None
        if curvature is not None:
            kappa = np.asarray(curvature, dtype=float)
            # a nan or inf makes the sum one (a Python sum of the list: a third of numpy's reduction here)
            if kappa.shape != (self.config.np_,) or not math.isfinite(sum(kappa.tolist())):
                raise ValueError(f"curvature must be {self.config.np_} finite values (one per prediction step), "
                                 f"got {curvature!r}")  # fmt: skip
        d = disturbance if self.config.use_observer else 0.0
        u_prev = min(max(previous_command, -self._limit), self._limit)
        target = self.target(d, drift_m_s)
        r, psi, e = values
        psi = wrap_pi(psi)  # a heading error of 350 degrees is -10 degrees
        cap = self.config.cross_track_cap_m
        if cap is not None:
            e = min(max(e, -cap), cap)
        p = self._p  # layout: see _P_* above
        p[:] = (r, psi, e, d, target.drift_term_m_s, target.heading_error_rad, target.rudder_rad, u_prev)
        problem = self.problem
        x = p[_P_R : _P_E + 1].copy()  # what the prediction starts from (wrapped, e capped), for ``predicted``
        limit, max_change = self._limit, self._max_change
        if self._solver is None:
            moves = problem.closed_form_gain @ p
            if kappa is not None:
                moves = moves + problem.closed_form_kappa_gain @ kappa
            projected, shifted = _project(moves.tolist(), u_prev, limit, max_change, first_change)
            status = MpcStatus.SATURATED if shifted > 1e-12 else MpcStatus.OPTIMAL
            feasible = np.array(projected)
            return MpcResult(projected[0], status, False, feasible, target, "closed form", 0, problem, x, d, kappa)
        nc = self.config.nc
        self._lower[nc] = u_prev - first_change
        self._upper[nc] = u_prev + first_change
        q = np.dot(problem.g, p)  # np.dot: a third of the @ operator's cost on arrays this small
        if kappa is not None:
            q = q + np.dot(problem.g_kappa, kappa)
        self._solver.update_vectors(q, self._lower, self._upper)
        status_val, status_text, iterations, solution = self._solver.solve()
        moves_list = [] if solution is None else solution.tolist()
        usable = len(moves_list) == nc and math.isfinite(sum(moves_list))  # a nan or inf makes the sum one
        if usable and status_val == _OSQP_SOLVED:
            status = MpcStatus.OPTIMAL
        elif usable and status_val == _OSQP_SOLVED_INACCURATE:
            status = MpcStatus.INACCURATE
        else:
            # safe fallback: the unconstrained optimum (19), projected onto the angle and rate limits
            unconstrained = problem.closed_form_gain @ p
            if kappa is not None:
                unconstrained = unconstrained + problem.closed_form_kappa_gain @ kappa
            fallback = project_moves(unconstrained, u_prev, limit, max_change, first_change)
            return MpcResult(
                float(fallback[0]), MpcStatus.FAILED, True, fallback, target, status_text, iterations, problem, x, d,
                kappa,
            )  # fmt: skip
        projected, shifted = _project(moves_list, u_prev, limit, max_change, first_change)  # tolerance-level
        if status is MpcStatus.OPTIMAL and shifted > PROJECTION_TOLERANCE_RAD:
            status = MpcStatus.INACCURATE  # "solved", yet outside its own bounds: say so, do not hide it
            status_text = f"{status_text}, moved {shifted:.2g} rad onto the limits"
        feasible = np.array(projected)
        return MpcResult(projected[0], status, False, feasible, target, status_text, iterations, problem, x, d, kappa)
