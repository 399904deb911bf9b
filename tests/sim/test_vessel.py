"""sim.vessel: actuators in the plant, the Nomoto model against the paper's, the 3-DOF model's turning."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.identification import fit_nomoto
from experiments.maneuvers import turning_circle, zigzag
from sim.config import CALM_SEA, ConfigError, SimConfig, VesselConfig, with_overrides
from sim.vessel import CALM, ActuatorCommand, Disturbance, VesselState, dynamics, make_model

DT = 0.02
MODELS = ["nomoto", "3dof"]


def cruise_state(model) -> tuple[VesselState, float]:
    throttle = model.steady_throttle(model.cfg.cruise_speed_m_s)
    return VesselState(u_m_s=model.cfg.cruise_speed_m_s, prop=throttle), throttle


def run(model, state, command, seconds, disturbance=CALM):
    for _ in range(int(round(seconds / DT))):
        state = dynamics(state, command, disturbance, DT, model)
    return state


@pytest.mark.parametrize("name", MODELS)
def test_rudder_servo_limits_angle_and_rate_in_the_plant(name):
    model = make_model(VesselConfig(model=name))
    state = VesselState()
    state = dynamics(state, ActuatorCommand(rudder_rad=1.5, throttle=0.0), CALM, 0.1, model)
    assert state.rudder_rad == pytest.approx(math.radians(40.0) * 0.1)  # rate limit: 40 deg/s
    state = run(model, state, ActuatorCommand(rudder_rad=1.5), 2.0)
    assert state.rudder_rad == pytest.approx(math.radians(35.0))  # angle limit, commanded 86 deg
    state = run(model, state, ActuatorCommand(rudder_rad=-1.5), 0.5)
    assert state.rudder_rad == pytest.approx(math.radians(35.0 - 20.0))


@pytest.mark.parametrize("name", MODELS)
def test_propeller_lag_and_full_throttle_speed(name):
    cfg = VesselConfig(model=name)
    model = make_model(cfg)
    state = dynamics(VesselState(), ActuatorCommand(0.0, 1.0), CALM, cfg.prop_time_constant_s, model)
    assert state.prop == pytest.approx(1.0 - math.exp(-1.0))
    state = run(model, state, ActuatorCommand(0.0, 2.0), 60.0)  # throttle clipped to 1
    assert state.u_m_s == pytest.approx(cfg.max_speed_m_s, rel=1e-3)
    assert abs(state.heading_rad) < 1e-12 and abs(state.v_m_s) < 1e-12
    state = run(model, state, ActuatorCommand(0.0, model.steady_throttle(cfg.cruise_speed_m_s)), 60.0)
    assert state.u_m_s == pytest.approx(cfg.cruise_speed_m_s, rel=1e-3)


def test_nomoto_model_matches_the_papers_first_order_response():
    cfg = VesselConfig(model="nomoto", rudder_rate_deg_s=1000.0)
    model = make_model(cfg)
    state, throttle = cruise_state(model)
    delta = math.radians(5.0)
    state = dynamics(state, ActuatorCommand(delta, throttle), CALM, DT, model)  # rudder is there within one step
    t = cfg.T_s - DT
    state = run(model, state, ActuatorCommand(delta, throttle), t)
    steady = cfg.K_1_s * delta
    assert state.r_rad_s == pytest.approx(steady * (1.0 - math.exp(-1.0)), rel=0.03)
    state = run(model, state, ActuatorCommand(delta, throttle), 10 * cfg.T_s)
    assert state.r_rad_s == pytest.approx(steady, rel=1e-3)


@pytest.mark.parametrize("name", MODELS)
def test_turns_are_mirror_symmetric(name):
    model = make_model(VesselConfig(model=name))
    start, throttle = cruise_state(model)
    right = run(model, start, ActuatorCommand(0.2, throttle), 20.0)
    left = run(model, start, ActuatorCommand(-0.2, throttle), 20.0)
    assert right.r_rad_s > 0.0
    assert (left.north_m, left.east_m, left.r_rad_s) == pytest.approx((right.north_m, -right.east_m, -right.r_rad_s))


#: the boat alone: calm water and perfect sensors (the defaults are a light sea and an ordinary GNSS)
CALM_WATER = with_overrides(SimConfig(), environment=CALM_SEA, sensors={"preset": "ideal"})


def test_three_dof_model_identifies_near_the_physical_heu3_nomoto_indices():
    result = fit_nomoto(zigzag(CALM_WATER))
    # HEU3 (physical reading of the paper): K = 0.42 1/s, T = 0.41 s; the 3-DOF boat is near, not equal
    assert 0.35 < result.K < 0.7  # measured 0.52
    assert 0.25 < result.T < 0.7  # measured 0.46


def test_nomoto_zigzag_identifies_its_own_indices_even_with_sensor_noise():
    noisy = with_overrides(CALM_WATER, vessel={"model": "nomoto"}, sensors={"heading_noise_deg": 0.5,
                                                                              "yaw_rate_noise_deg_s": 0.2})  # fmt: skip
    result = fit_nomoto(zigzag(noisy, duration_s=60.0))
    cfg = noisy.vessel
    assert abs(result.K - cfg.K_1_s) < 0.05 * cfg.K_1_s
    assert abs(result.T - cfg.T_s) < 0.2 * cfg.T_s


def test_three_dof_turning_circle_at_15_degrees_is_10_to_20_m_and_tighter_at_full_rudder():
    d15 = turning_circle(CALM_WATER, rudder_deg=15.0)
    assert 10.0 < d15.diameter_m < 21.0  # Fig. 4 of the paper; measured 20.0 m
    assert d15.speed_m_s < 1.55  # speed lost in the turn
    assert d15.diameter_m == pytest.approx(2.0 * d15.speed_m_s / d15.yaw_rate_rad_s, rel=0.05)
    assert turning_circle(CALM_WATER, rudder_deg=35.0).diameter_m < 0.6 * d15.diameter_m
    nomoto = turning_circle(with_overrides(CALM_WATER, vessel={"model": "nomoto"}), rudder_deg=15.0)
    assert nomoto.diameter_m == pytest.approx(2.0 * 1.55 / (0.4217 * math.radians(15.0)), rel=0.05)  # 28 m
    with pytest.raises(ValueError, match="not a full circle"):
        turning_circle(CALM_WATER, rudder_deg=0.0, max_record_s=20.0)


@pytest.mark.parametrize("name", MODELS)
def test_current_moves_the_hull_over_ground_and_forces_push_it(name):
    model = make_model(VesselConfig(model=name))
    drift = run(
        model, VesselState(), ActuatorCommand(), 10.0, Disturbance(current_north_m_s=0.2, current_east_m_s=-0.1)
    )
    assert (drift.north_m, drift.east_m) == pytest.approx((2.0, -1.0))
    assert drift.u_m_s == 0.0 and drift.heading_rad == 0.0  # no force from the current itself
    pushed = run(model, VesselState(), ActuatorCommand(), 10.0, Disturbance(force_sway_n=20.0, moment_yaw_n_m=1.0))
    assert pushed.v_m_s > 0.05 and pushed.east_m > 0.5
    assert pushed.r_rad_s > 0.0


def test_impossible_surge_damping_is_a_config_error():
    with pytest.raises(ConfigError, match="surge_linear_damping_n_s_m = 30.0 is too large"):
        VesselConfig(surge_linear_damping_n_s_m=30.0)


@settings(max_examples=60, deadline=None)
@given(
    name=st.sampled_from(MODELS),
    rudders=st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=30),
    throttle=st.floats(-2.0, 2.0),
    dt=st.floats(0.001, 0.1),
)
def test_actuator_limits_and_wrapped_heading_hold_for_any_command(name, rudders, throttle, dt):
    cfg = VesselConfig(model=name)
    model = make_model(cfg)
    state, _ = cruise_state(model)
    for rudder in rudders:
        before = state.rudder_rad
        state = dynamics(state, ActuatorCommand(rudder, throttle), CALM, dt, model)
        assert abs(state.rudder_rad) <= cfg.rudder_limit_rad + 1e-12
        assert abs(state.rudder_rad - before) <= cfg.rudder_rate_rad_s * dt + 1e-12
        assert -1.0 <= state.prop <= 1.0
        assert -math.pi < state.heading_rad <= math.pi
        assert all(math.isfinite(v) for v in (state.north_m, state.east_m, state.u_m_s, state.v_m_s, state.r_rad_s))


def derivatives(model, state: VesselState, command: ActuatorCommand, h: float = 1e-6) -> tuple[float, float, float]:
    """(u', v', r') of the plant at ``state`` by a tiny step (the actuators stay where they are)."""
    after = dynamics(state, command, CALM, h, model)
    return (after.u_m_s - state.u_m_s) / h, (after.v_m_s - state.v_m_s) / h, (after.r_rad_s - state.r_rad_s) / h


@pytest.mark.parametrize(("u", "v", "r", "delta_deg"), [(1.5, 0.1, 0.2, 20.0), (1.0, 0.5, 0.0, 35.0)])
def test_three_dof_rudder_is_a_lifting_foil_in_the_local_inflow(u, v, r, delta_deg):
    """The module docstring's rudder: alpha = delta + atan2(v + x_r r, u), L = 1/2 rho A C_La alpha (u^2 + v_r^2),
    tau = [-L sin delta, -L cos delta, -x_r L cos delta], with the hull terms of the 3-DOF equations; the second
    case is beyond the stall angle, where the lift coefficient is held."""
    cfg = VesselConfig()
    model = make_model(cfg)
    delta = math.radians(delta_deg)
    state = VesselState(u_m_s=u, v_m_s=v, r_rad_s=r, rudder_rad=delta)  # prop 0: no thrust, no slipstream
    vr = v + cfg.rudder_x_m * r
    alpha = min(delta + math.atan2(vr, u), math.radians(cfg.rudder_stall_deg))
    lift = 0.5 * 1025.0 * cfg.rudder_area_m2 * cfg.rudder_lift_slope_1_rad * alpha * (u * u + vr * vr)
    m, xa, ya = cfg.mass_kg, cfg.added_mass_surge_kg, cfg.added_mass_sway_kg
    s = u / cfg.cruise_speed_m_s
    xuu = (cfg.max_thrust_n - cfg.surge_linear_damping_n_s_m * cfg.max_speed_m_s) / cfg.max_speed_m_s**2
    u_dot = (-lift * math.sin(delta) + (m + ya) * v * r - cfg.surge_linear_damping_n_s_m * u - xuu * u * u) / (m + xa)
    y_rud = -lift * math.cos(delta)
    v_dot = (
        y_rud - (m + xa) * u * r - s * (cfg.sway_damping_n_s_m * v + cfg.sway_yaw_damping_n_s * r)
        - cfg.sway_quadratic_damping_n_s2_m2 * v * v
    ) / (m + ya)  # fmt: skip
    r_dot = (
        cfg.rudder_x_m * y_rud - (ya - xa) * u * v - s * (cfg.yaw_sway_damping_n_s * v + cfg.yaw_damping_n_m_s * r)
        - cfg.yaw_quadratic_damping_n_m_s2 * r * r
    ) / (cfg.inertia_kg_m2 + cfg.added_inertia_yaw_kg_m2)  # fmt: skip
    assert derivatives(model, state, ActuatorCommand(delta, 0.0)) == pytest.approx((u_dot, v_dot, r_dot), rel=1e-4)


@pytest.mark.parametrize("name", MODELS)
def test_astern_the_propeller_gives_half_thrust(name):
    cfg = VesselConfig(model=name)
    model = make_model(cfg)
    u_dot, _, _ = derivatives(model, VesselState(prop=-1.0), ActuatorCommand(0.0, -1.0))
    assert u_dot == pytest.approx(-0.5 * cfg.max_thrust_n / (cfg.mass_kg + cfg.added_mass_surge_kg), rel=1e-4)


def test_nomoto_gain_grows_and_time_constant_shrinks_with_speed_and_astern_the_gain_is_at_its_floor():
    """K = K0 U / U0 and T = T0 U0 / U (constant K', T'); astern the rudder has no flow, K stays at 10 % of K0."""
    cfg = VesselConfig(model="nomoto", rudder_rate_deg_s=1000.0)
    model = make_model(cfg)
    delta = math.radians(3.0)
    fast = run(model, VesselState(u_m_s=cfg.max_speed_m_s, prop=1.0), ActuatorCommand(delta, 1.0), 20.0)
    assert fast.u_m_s == pytest.approx(cfg.max_speed_m_s, rel=1e-3)
    assert fast.r_rad_s == pytest.approx(cfg.K_1_s * fast.u_m_s / cfg.cruise_speed_m_s * delta, rel=1e-3)
    # the time constant: one T after a rudder step at speed U the rate is at 1 - 1/e of its steady value
    start = VesselState(u_m_s=cfg.max_speed_m_s, prop=1.0, rudder_rad=delta)
    t_fast = cfg.T_s * cfg.cruise_speed_m_s / cfg.max_speed_m_s
    one_t = run(model, start, ActuatorCommand(delta, 1.0), round(t_fast / DT) * DT)
    assert one_t.r_rad_s == pytest.approx(fast.r_rad_s * (1.0 - math.exp(-1.0)), rel=0.03)
    astern = run(model, VesselState(prop=-1.0), ActuatorCommand(delta, -1.0), 60.0)
    assert astern.u_m_s < -0.5
    assert astern.r_rad_s == pytest.approx(0.1 * cfg.K_1_s * delta, rel=1e-3)
