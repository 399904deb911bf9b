"""MPC (eq. 15-22): prediction matrices, closed form vs OSQP, limits (property test), fallback, bad input."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from autopilot.config import HEU3, HEU3_PAPER
from autopilot.controller_config import PAPER, RECOMMENDED, ControllerConfig, MpcWeights, SolverKind
from autopilot.mpc import Mpc, MpcProblem, MpcStatus, project_moves
from autopilot.nomoto import NomotoModel

LIMITED = RECOMMENDED.with_(rudder_limit_rad=math.radians(10.0), rudder_rate_limit_rad_s=math.radians(20.0))


def test_prediction_matches_stepping_the_discrete_model_with_inputs_held():
    cfg = ControllerConfig(name="t", np_=7, nc=3)
    problem = MpcProblem.build(HEU3, cfg)
    disc = HEU3.discretize(cfg.sample_time_s)
    x0 = np.array([0.05, -0.3, 4.0])
    moves = np.array([0.1, -0.05, 0.02])
    d = 0.4
    expected, x = [], x0
    for i in range(cfg.np_):
        x = disc.step(x, moves[min(i, cfg.nc - 1)], d)  # held after Nc, not zeroed
        expected.append(x)
    assert np.allclose(problem.predict(x0, moves, d, 0.0), np.array(expected), atol=1e-12)


def test_drift_term_enters_the_cross_track_error_only():
    problem = MpcProblem.build(HEU3, ControllerConfig(name="t", np_=5, nc=2))
    pred = problem.predict(np.zeros(3), np.zeros(2), 0.0, 0.3)
    assert np.allclose(pred[:, :2], 0.0)
    assert np.allclose(pred[:, 2], 0.3 * 0.08 * np.arange(1, 6))


@pytest.mark.parametrize("base", [PAPER, RECOMMENDED.with_(cross_track_cap_m=None)])
@pytest.mark.parametrize("np_,nc", [(3, 1), (30, 10), (12, 12)])
def test_closed_form_and_osqp_agree_when_no_constraint_is_active(base, np_, nc):
    cfg = base.with_(np_=np_, nc=nc, rudder_limit_rad=1.5, rudder_rate_limit_rad_s=100.0)
    qp = Mpc(HEU3_PAPER, cfg.with_(solver=SolverKind.OSQP))
    cf = Mpc(HEU3_PAPER, cfg.with_(solver=SolverKind.CLOSED_FORM))
    rng = np.random.default_rng(7)
    for _ in range(20):
        x = rng.normal([0.0, 0.0, 0.0], [0.005, 0.01, 0.05])
        d, v, u_prev = rng.normal(0, 0.05), rng.normal(0, 0.05), rng.normal(0, 0.005)
        a, b = qp.step(x, d, v, u_prev), cf.step(x, d, v, u_prev)
        assert a.status is MpcStatus.OPTIMAL and b.status is MpcStatus.OPTIMAL
        assert np.max(np.abs(b.inputs_rad)) < 1.0  # really unconstrained
        assert a.command_rad == pytest.approx(b.command_rad, abs=1e-6)
        assert np.allclose(a.inputs_rad, b.inputs_rad, atol=1e-6)


def test_closed_form_is_equation_19_for_the_paper_configuration():
    problem = MpcProblem.build(HEU3_PAPER, PAPER)
    x, d = np.array([0.01, -0.2, 3.0]), 0.5
    q_bar = np.diag(np.tile(PAPER.q_diag, PAPER.np_))
    phi, f, t_d = problem.phi, problem.f, problem.t_d
    u19 = np.linalg.solve(phi.T @ q_bar @ phi + 5.0 * np.eye(1), phi.T @ q_bar @ (-f @ x - t_d * d))
    mpc = Mpc(HEU3_PAPER, PAPER.with_(solver=SolverKind.CLOSED_FORM, rudder_limit_rad=1.5))
    assert mpc.step(x, d).command_rad == pytest.approx(float(u19[0]), abs=1e-12)


states = st.tuples(st.floats(-3, 3), st.floats(-math.pi, math.pi), st.floats(-200, 200))


@settings(max_examples=150, deadline=None)
@given(states, st.floats(-5, 5), st.floats(-1, 1), st.floats(-1, 1))
def test_qp_never_violates_limits(x, d, v, u_prev):
    mpc = _limited_qp()
    result = mpc.step(np.array(x), d, v, u_prev)
    limit, max_change = LIMITED.rudder_limit_rad, LIMITED.rudder_rate_limit_rad_s * LIMITED.sample_time_s
    prev = min(max(u_prev, -limit), limit)
    assert np.all(np.abs(result.inputs_rad) <= limit + 1e-12)
    changes = np.diff(np.concatenate([[prev], result.inputs_rad]))
    assert np.all(np.abs(changes) <= max_change + 1e-12)
    assert result.status in (MpcStatus.OPTIMAL, MpcStatus.INACCURATE, MpcStatus.FAILED)
    assert result.fallback == (result.status is MpcStatus.FAILED)


_QP_CACHE: dict[SolverKind, Mpc] = {}


def _limited_qp(solver: SolverKind = SolverKind.OSQP) -> Mpc:
    # one solver reused across examples, as in the companion: set up once, vectors updated
    if solver not in _QP_CACHE:
        _QP_CACHE[solver] = Mpc(HEU3_PAPER, LIMITED.with_(solver=solver))
    return _QP_CACHE[solver]


@settings(max_examples=100, deadline=None)
@given(states, st.floats(-5, 5), st.floats(-1, 1), st.floats(-1, 1))
def test_closed_form_never_violates_limits(x, d, v, u_prev):
    result = _limited_qp(SolverKind.CLOSED_FORM).step(np.array(x), d, v, u_prev)
    limit, max_change = LIMITED.rudder_limit_rad, LIMITED.rudder_rate_limit_rad_s * LIMITED.sample_time_s
    changes = np.diff(np.concatenate([[min(max(u_prev, -limit), limit)], result.inputs_rad]))
    assert np.all(np.abs(result.inputs_rad) <= limit) and np.all(np.abs(changes) <= max_change + 1e-12)
    assert result.status in (MpcStatus.OPTIMAL, MpcStatus.SATURATED) and not result.fallback


def test_active_limits_are_honoured_and_optimal():
    mpc = Mpc(HEU3_PAPER, LIMITED)
    result = mpc.step(np.array([0.0, 0.0, 50.0]), previous_command=0.0)
    assert result.status is MpcStatus.OPTIMAL
    assert result.command_rad == pytest.approx(-LIMITED.rudder_rate_limit_rad_s * LIMITED.sample_time_s, abs=1e-6)


def test_closed_form_saturates_and_says_so():
    mpc = Mpc(HEU3_PAPER, LIMITED.with_(solver=SolverKind.CLOSED_FORM))
    result = mpc.step(np.array([0.0, 0.0, 50.0]), previous_command=0.0)
    assert result.status is MpcStatus.SATURATED
    assert abs(result.command_rad) <= LIMITED.rudder_rate_limit_rad_s * LIMITED.sample_time_s + 1e-12


def test_failed_solve_is_reported_and_falls_back_within_limits():
    # one ADMM iteration cannot reach the tolerance: OSQP reports "maximum iterations reached"
    mpc = Mpc(HEU3_PAPER, LIMITED, osqp_settings={"max_iter": 1, "check_termination": 1})
    result = mpc.step(np.array([0.2, 0.5, -8.0]), disturbance=0.3, previous_command=0.05)
    assert result.status is MpcStatus.FAILED and result.fallback
    assert "maximum iterations" in result.solver_status
    max_change = LIMITED.rudder_rate_limit_rad_s * LIMITED.sample_time_s
    assert abs(result.command_rad - 0.05) <= max_change + 1e-12
    assert np.all(np.abs(result.inputs_rad) <= LIMITED.rudder_limit_rad)
    # the fallback is the unconstrained optimum projected onto the limits, not an arbitrary value
    cf = Mpc(HEU3_PAPER, LIMITED.with_(solver=SolverKind.CLOSED_FORM))
    assert result.command_rad == pytest.approx(cf.step(np.array([0.2, 0.5, -8.0]), 0.3, 0.0, 0.05).command_rad)


def test_project_moves_is_feasible():
    out = project_moves(np.array([1.0, -1.0, 0.0, 0.5]), previous=0.0, limit=0.3, max_change=0.2)
    assert np.allclose(out, [0.2, 0.0, 0.0, 0.2])


def test_offset_free_target():
    mpc = Mpc(HEU3, RECOMMENDED)
    target = mpc.target(disturbance=0.5, drift_m_s=0.2)
    assert target.heading_error_rad == pytest.approx(-math.asin(0.2 / HEU3.U))
    assert target.rudder_rad == pytest.approx(-HEU3.T * 0.5 / HEU3.K)
    # in equilibrium at the target the continuous model has r' = 0 and e' = 0
    assert HEU3.yaw_acceleration(0.0, target.rudder_rad, 0.5) == pytest.approx(0.0, abs=1e-12)
    assert HEU3.U * math.sin(target.heading_error_rad) + 0.2 == pytest.approx(0.0, abs=1e-12)
    assert Mpc(HEU3, PAPER).target(0.5, 0.2).heading_error_rad == 0.0  # the paper aims at zero


def test_speed_change_rediscretises_and_keeps_solvers_consistent():
    cfg = RECOMMENDED.with_(rudder_limit_rad=1.5, rudder_rate_limit_rad_s=100.0, cross_track_cap_m=None)
    qp = Mpc(HEU3, cfg)
    assert not qp.set_speed(HEU3.U * 1.02)  # within 5 %: keep the discretisation
    assert Mpc(HEU3, cfg.with_(speed_tolerance=0.01)).set_speed(HEU3.U * 1.02)  # unless the config says 1 %
    assert qp.set_speed(3.0)
    assert qp.model.U == 3.0
    cf = Mpc(HEU3.__class__(K=HEU3.K, T=HEU3.T, U=3.0), cfg.with_(solver=SolverKind.CLOSED_FORM))
    x = np.array([0.001, 0.01, 0.05])
    assert qp.step(x).command_rad == pytest.approx(cf.step(x).command_rad, abs=1e-6)


@pytest.mark.parametrize(
    "changes,message",
    [
        ({"np_": 0}, "prediction horizon np_ must be an integer >= 1"),
        ({"np_": 3, "nc": 4}, "control horizon nc must be an integer with 1 <= nc <= np_ = 3"),
        ({"sample_time_s": 0.0}, "sample_time_s must be > 0"),
        ({"rudder_limit_rad": -0.1}, "rudder_limit_rad must be finite and > 0"),
        ({"cross_track_cap_m": 0.0}, "cross_track_cap_m must be None or finite and > 0"),
        ({"speed_tolerance": 1.0}, r"speed_tolerance must be a fraction in \[0, 1\), got 1.0"),
    ],
)
def test_bad_configuration(changes, message):
    with pytest.raises(ValueError, match=message):
        PAPER.with_(**changes)


def test_bad_weights():
    with pytest.raises(ValueError, match="q needs one weight per output"):
        MpcWeights(q=(1.0, 2.0))
    with pytest.raises(ValueError, match="weight r_rate must be finite and >= 0"):
        MpcWeights(r_rate=-1.0)
    with pytest.raises(ValueError, match="at least one of r_rudder and r_rate must be > 0"):
        MpcWeights(r_rudder=0.0, r_rate=0.0)


@pytest.mark.parametrize(
    "args,message",
    [
        ((np.zeros(2),), "state x must be 3 finite values"),
        ((np.array([0.0, math.nan, 0.0]),), "state x must be 3 finite values"),
        ((np.zeros(3), math.inf), "disturbance, drift_m_s and previous_command must be finite, got inf, 0.0, 0.0"),
        ((np.zeros(3), 0.0, 0.0, math.nan), "previous_command must be finite, got 0.0, 0.0, nan"),
    ],
)
def test_bad_step_input(args, message):
    with pytest.raises(ValueError, match=message):
        Mpc(HEU3, PAPER).step(*args)


def test_inaccurate_solve_is_reported_and_used_within_limits():
    # 15 iterations at a loose tolerance: OSQP stops with "solved inaccurate"; the solution is used, projected
    cfg = RECOMMENDED.with_(rudder_limit_rad=0.17)
    settings = {"max_iter": 15, "check_termination": 1, "eps_abs": 1e-4, "eps_rel": 1e-4}
    result = Mpc(HEU3_PAPER, cfg, osqp_settings=settings).step(np.array([0.2, 0.5, -1.0]), 0.3, 0.0, 0.05)
    assert result.status is MpcStatus.INACCURATE and not result.fallback
    assert result.solver_status == "solved inaccurate"
    assert abs(result.command_rad) <= 0.17
    assert abs(result.command_rad - 0.05) <= cfg.rudder_rate_limit_rad_s * cfg.sample_time_s + 1e-12


def test_unknown_osqp_setting_is_rejected_by_name():
    with pytest.raises((TypeError, ValueError), match="not_a_setting"):
        Mpc(HEU3, PAPER, osqp_settings={"not_a_setting": 1})


def test_docstring_examples():
    import doctest

    import autopilot.mpc
    import autopilot.observer

    for module in (autopilot.mpc, autopilot.observer):
        failures, tried = doctest.testmod(module)
        assert tried > 0 and failures == 0, module.__name__


def _cost(mpc: Mpc, x: np.ndarray, d: float, v: float, u_prev: float, moves: np.ndarray) -> float:
    """Cost (17), generalised, evaluated from the prediction (eq. 16) and the weights alone."""
    cfg, problem = mpc.config, mpc.problem
    target = mpc.target(d, v)
    y_d = np.array([0.0, target.heading_error_rad, 0.0])
    pred = problem.predict(x, moves, d, target.drift_term_m_s)
    changes = np.diff(np.concatenate([[u_prev], moves]))
    w = cfg.weights
    return float(
        np.sum(cfg.q_diag * (pred - y_d) ** 2)
        + w.r_rudder * np.sum((moves - target.rudder_rad) ** 2)
        + w.r_rate * np.sum(changes**2)
    )


def _reference_solve(mpc: Mpc, x: np.ndarray, d: float, v: float, u_prev: float) -> tuple[np.ndarray, float]:
    """The constrained optimum by SLSQP on the cost written from the prediction: (moves, cost)."""
    from scipy.optimize import minimize

    cfg = mpc.config
    limit, max_change = cfg.rudder_limit_rad, cfg.rudder_rate_limit_rad_s * cfg.sample_time_s

    def margins(u):  # >= 0 inside the angle and rate limits, written without abs (smooth)
        du = np.diff(np.concatenate([[u_prev], u]))
        return np.concatenate([limit - u, limit + u, max_change - du, max_change + du])

    start = np.full(cfg.nc, u_prev)
    scale = _cost(mpc, x, d, v, u_prev, start)  # SLSQP wants a cost of order 1
    ref = minimize(
        lambda u: _cost(mpc, x, d, v, u_prev, u) / scale, start, method="SLSQP",
        constraints=[{"type": "ineq", "fun": margins}], options={"ftol": 1e-15, "maxiter": 1000},
    )  # fmt: skip
    assert np.all(margins(ref.x) >= -1e-9)  # SLSQP may stop with "positive directional derivative" at the optimum
    return ref.x, ref.fun * scale


@pytest.mark.parametrize("seed", range(3))
def test_qp_is_the_constrained_optimum_when_limits_are_active(seed):
    # OSQP must find the moves an independent solver finds with the limits as constraints; projecting a wrongly
    # bounded QP's answer onto the limits would be feasible, but not optimal
    cfg = LIMITED.with_(np_=12, nc=4, cross_track_cap_m=None)
    mpc = Mpc(HEU3_PAPER, cfg)
    limit, max_change = cfg.rudder_limit_rad, cfg.rudder_rate_limit_rad_s * cfg.sample_time_s
    rng = np.random.default_rng(seed)
    active = 0
    for _ in range(8):
        x = rng.normal(0.0, [0.1, 0.5, 3.0])
        d, v, u_prev = rng.normal(0, 0.3), rng.normal(0, 0.2), rng.uniform(-limit, limit)
        result = mpc.step(x, d, v, u_prev)
        assert result.status is MpcStatus.OPTIMAL
        ref_moves, ref_cost = _reference_solve(mpc, x, d, v, u_prev)
        assert _cost(mpc, x, d, v, u_prev, result.moves_rad) <= ref_cost * (1 + 1e-6) + 1e-9
        assert np.allclose(result.moves_rad, ref_moves, atol=1e-4)
        changes = np.diff(np.concatenate([[u_prev], ref_moves]))
        active += int(np.any(np.abs(ref_moves) > limit - 1e-6) or np.any(np.abs(changes) > max_change - 1e-6))
    assert active >= 4  # the limits really were active in most draws


_FAILING: dict[str, Mpc] = {}


@settings(max_examples=60, deadline=None)
@given(states, st.floats(-5, 5), st.floats(-1, 1), st.floats(-1, 1), st.floats(0.001, 1.0))
def test_fallback_never_violates_limits(x, d, v, u_prev, dt):
    # every solve fails here (a solver answering "primal infeasible" with NaNs): the fallback must respect the limits
    if "mpc" not in _FAILING:
        import osqp

        mpc = Mpc(HEU3_PAPER, LIMITED)
        nan = np.full(LIMITED.nc, math.nan)
        mpc._solver.solve = lambda: (osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE, "primal infeasible", 3, nan)
        _FAILING["mpc"] = mpc
    result = _FAILING["mpc"].step(np.array(x), d, v, u_prev, dt=dt)
    assert result.status is MpcStatus.FAILED and result.fallback and result.solver_status == "primal infeasible"
    limit, max_change = LIMITED.rudder_limit_rad, LIMITED.rudder_rate_limit_rad_s * LIMITED.sample_time_s
    prev = min(max(u_prev, -limit), limit)
    assert np.all(np.abs(result.moves_rad) <= limit)
    assert abs(result.command_rad - prev) <= LIMITED.rudder_rate_limit_rad_s * dt + 1e-12
    assert np.all(np.abs(np.diff(result.moves_rad)) <= max_change + 1e-12)


@pytest.mark.parametrize("solver", list(SolverKind))
@pytest.mark.parametrize("dt", [0.02, 0.08, 0.3])
def test_first_move_is_rate_limited_by_the_time_since_the_previous_command(solver, dt):
    mpc = Mpc(HEU3_PAPER, RECOMMENDED.with_(solver=solver))
    result = mpc.step(np.array([0.0, 0.0, 50.0]), previous_command=0.1, dt=dt)
    assert result.command_rad == pytest.approx(0.1 - RECOMMENDED.rudder_rate_limit_rad_s * dt, abs=1e-6)
    later = np.abs(np.diff(result.moves_rad))
    assert np.all(later <= RECOMMENDED.rudder_rate_limit_rad_s * RECOMMENDED.sample_time_s + 1e-9)


@pytest.mark.parametrize("dt", [0.0, -0.1, math.nan])
def test_bad_dt_is_refused(dt):
    with pytest.raises(ValueError, match="dt must be > 0 s since the previous command"):
        Mpc(HEU3, PAPER).step(np.zeros(3), dt=dt)


@settings(max_examples=60, deadline=None)
@given(states, st.integers(-3, 3))
def test_heading_error_is_wrapped_whole_turns_do_not_matter(x, turns):
    assume(abs(x[1]) < math.pi - 1e-6)  # at +/-pi (pointing backwards) either turn is right, and rounding picks one
    mpc = _limited_qp(SolverKind.CLOSED_FORM)
    shifted = np.array([x[0], x[1] + 2.0 * math.pi * turns, x[2]])
    assert mpc.step(shifted, 0.1, 0.0, 0.0).command_rad == pytest.approx(
        mpc.step(np.array(x), 0.1, 0.0, 0.0).command_rad, abs=1e-9
    )


def test_private_and_public_osqp_paths_give_the_same_commands():
    fast = Mpc(HEU3_PAPER, LIMITED)
    public = Mpc(HEU3_PAPER, LIMITED, private_api=False)
    assert fast.uses_private_osqp_api and not public.uses_private_osqp_api
    assert not Mpc(HEU3_PAPER, LIMITED.with_(solver=SolverKind.CLOSED_FORM)).uses_private_osqp_api
    rng = np.random.default_rng(3)
    previous = 0.0
    for i in range(40):  # a sequence, so that warm starts matter as in the loop
        if i == 20:  # a new speed: the Hessian's values change in the set-up solver
            assert fast.set_speed(1.3 * HEU3_PAPER.U) and public.set_speed(1.3 * HEU3_PAPER.U)
        x = rng.normal(0.0, [0.05, 0.3, 2.0])
        a, b = fast.step(x, 0.2, 0.05, previous), public.step(x, 0.2, 0.05, previous)
        assert (a.status, a.iterations, a.solver_status) == (b.status, b.iterations, b.solver_status)
        assert np.allclose(a.moves_rad, b.moves_rad, atol=1e-12, rtol=0.0)
        previous = a.command_rad


@pytest.mark.parametrize("version,methods", [("2.0.0", None), (None, ("update_data_vec", "solve_fast"))])
def test_an_osqp_with_another_private_solver_goes_through_the_public_api(monkeypatch, version, methods):
    import osqp

    import autopilot.mpc

    if version is not None:  # a future osqp, whose compiled object may have changed meaning
        monkeypatch.setattr(osqp, "__version__", version)
    if methods is not None:  # a compiled object without the methods we call
        monkeypatch.setattr(autopilot.mpc._OsqpHandle, "_CORE_METHODS", methods)
    mpc = Mpc(HEU3_PAPER, LIMITED)
    assert not mpc.uses_private_osqp_api
    x = np.array([0.01, 0.2, -3.0])
    assert mpc.step(x, 0.1).command_rad == pytest.approx(Mpc(HEU3_PAPER, LIMITED).step(x, 0.1).command_rad, abs=1e-12)


def test_updated_qp_equals_a_fresh_one():
    # set up once, then only vectors (and the Hessian values on a speed change) updated: after a long run the
    # solver must answer as one built from scratch for the same problem (qpmpc's test_update_constraint_vector)
    cfg = RECOMMENDED.with_(np_=20, nc=6, rudder_rate_limit_rad_s=math.radians(20.0))
    used = Mpc(HEU3, cfg)
    solver = used._solver
    rng = np.random.default_rng(11)
    previous = 0.0
    for k in range(200):
        if k == 100:
            assert used.set_speed(2.5)
        previous = used.step(rng.normal(0.0, [0.05, 0.4, 3.0]), 0.1, 0.05, previous).command_rad
    assert used._solver is solver  # never set up again
    fresh = Mpc(NomotoModel(K=HEU3.K, T=HEU3.T, U=2.5), cfg)
    for x in ([0.02, -0.6, 6.0], [0.01, -0.1, 0.5]):  # the rate limit active, and not
        a, b = used.step(np.array(x), 0.2, 0.1, previous), fresh.step(np.array(x), 0.2, 0.1, previous)
        assert a.status is b.status is MpcStatus.OPTIMAL
        assert np.allclose(a.moves_rad, b.moves_rad, atol=1e-6)


def test_a_solved_qp_outside_the_limits_is_reported_inaccurate_and_projected():
    # a QP whose bounds went wrong (here: widened behind the controller's back) "solves", but its answer breaks the
    # real limits: the step says so instead of passing the projection off as optimal
    mpc = Mpc(HEU3_PAPER, LIMITED)
    update = mpc._solver.update_vectors
    mpc._solver.update_vectors = lambda q, lower, upper: update(q, lower - 1.0, upper + 1.0)
    result = mpc.step(np.array([0.0, 0.0, 50.0]), previous_command=0.0)
    assert result.status is MpcStatus.INACCURATE and not result.fallback
    assert "rad onto the limits" in result.solver_status
    max_change = LIMITED.rudder_rate_limit_rad_s * LIMITED.sample_time_s
    assert result.command_rad == pytest.approx(-max_change)
