"""Closed-loop simulation pieces: plant integration, metrics, scenario validation, the CLI as a real process."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.config import HEU3, HEU3_PAPER
from autopilot.controller_config import PAPER, SolverKind
from autopilot.mpc import MpcStatus
from experiments.closed_loop import (
    MpcPilot,
    Scenario,
    SimulationResult,
    YawDisturbance,
    compute_metrics,
    paper_disturbance,
    plant_step,
    simulate,
)


def test_plant_matches_exact_yaw_rate_solution_and_nonlinear_kinematics():
    # constant rudder, no disturbance: r(t) = K delta (1 - exp(-t/T)); straight ahead e' = U sin(psi_bar)
    state = np.array([0.0, 0.3, 1.0, 0.0])
    out = plant_step(HEU3, state, 0.1, YawDisturbance(), 0.0, 0.0, 0.5, substeps=50)
    assert out[0] == pytest.approx(HEU3.K * 0.1 * (1 - math.exp(-0.5 / HEU3.T)), rel=1e-8)
    straight = plant_step(HEU3, state, 0.0, YawDisturbance(), 0.2, 0.0, 2.0, substeps=4)
    assert straight[2] == pytest.approx(1.0 + 2.0 * (HEU3.U * math.sin(0.3) + 0.2), rel=1e-12)
    assert straight[3] == pytest.approx(2.0 * HEU3.U * math.cos(0.3), rel=1e-12)


def test_paper_disturbance_is_two_sin_two_pi_0_1_t():
    d = paper_disturbance()
    assert d(2.5) == pytest.approx(2.0)  # quarter period of 10 s
    assert d(5.0) == pytest.approx(0.0, abs=1e-12)


def _synthetic(e: np.ndarray, dt: float = 1.0) -> SimulationResult:
    n = len(e) - 1
    states = np.zeros((n + 1, 3))
    states[:, 2] = e
    zeros = np.zeros(n)
    return SimulationResult("s", np.arange(n + 1) * dt, states, np.zeros(n + 1), zeros, zeros, zeros, zeros, 0)


def test_metrics_on_a_known_signal():
    e = np.array([10.0, 4.0, 0.4, -2.0, 0.6, 0.3, -0.2, 0.1, 0.0, 0.0])
    m = compute_metrics(_synthetic(e), band_m=0.5, after_s=5.0, min_dwell_s=3.0)
    assert m.first_entry_s == 2.0
    assert m.settling_time_s == 5.0  # last sample outside the band is t = 4
    assert m.overshoot_m == 2.0
    assert m.max_after_settling_m == pytest.approx(0.3)
    assert m.rms_after_m == pytest.approx(math.sqrt((0.3**2 + 0.2**2 + 0.1**2) / 5))
    assert m.rudder_rate_rms_deg_s == 0.0


def test_metrics_a_run_that_just_ends_inside_the_band_has_not_settled():
    e = np.array([3.0, 2.0, 1.0, 0.4, 0.3])
    assert math.isinf(compute_metrics(_synthetic(e), band_m=0.5, after_s=0.0, min_dwell_s=2.0).settling_time_s)
    assert compute_metrics(_synthetic(e), band_m=0.5, after_s=0.0, min_dwell_s=1.0).settling_time_s == 3.0


def test_metrics_never_settled():
    m = compute_metrics(_synthetic(np.array([3.0, 2.0, 1.0])), band_m=0.5, after_s=0.0)
    assert math.isinf(m.settling_time_s) and math.isinf(m.first_entry_s) and math.isnan(m.rms_after_settling_m)


def test_closed_form_and_osqp_fly_the_same_paper_run():
    # with the paper's weights no limit is active after the first seconds: both solvers give the same trajectory
    scenario = Scenario(plant=HEU3_PAPER, duration_s=20.0)
    a = simulate(scenario, MpcPilot(HEU3_PAPER, PAPER))
    b = simulate(scenario, MpcPilot(HEU3_PAPER, PAPER.with_(solver=SolverKind.CLOSED_FORM)))
    assert np.max(np.abs(a.cross_track_m - b.cross_track_m)) < 1e-4
    assert a.fallbacks == 0


def test_observer_in_the_loop_tracks_the_true_disturbance():
    run = simulate(Scenario(plant=HEU3_PAPER, duration_s=30.0), MpcPilot(HEU3_PAPER, PAPER))
    late = run.time_s[:-1] > 5.0
    error = run.disturbance_estimate[late] - run.disturbance_true[late]
    assert np.max(np.abs(error)) < 0.25  # amplitude 2; the lag of a 0.3 s observer at 0.63 rad/s plus the ZOH


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"duration_s": 0.0}, "duration_s must be > 0"),
        ({"sample_time_s": -1.0}, "sample_time_s must be in"),
        ({"substeps": 0}, "substeps must be an integer >= 1"),
        ({"initial_state": (0.0, 1.0)}, "initial_state must be 3 finite values"),
    ],
)
def test_bad_scenario(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Scenario(plant=HEU3, **kwargs)


def test_cli_paper_writes_figure_and_tables(tmp_path):
    out = tmp_path / "paper"
    proc = subprocess.run(
        [sys.executable, "-m", "experiments", "paper", "--out", str(out), "--duration", "61"],
        capture_output=True,
        text=True,
        timeout=600,  # about 15 s of CPU; the bound is for two loaded cores
    )
    assert proc.returncode == 0, proc.stderr
    assert "| recommended |" in proc.stdout
    png = (out / "fig6.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 50_000
    data = json.loads((out / "metrics.json").read_text())
    controllers = ["MPC + observer (paper)", "MPC, no observer", "LOS + PID", "LOS + PID on the estimate"]
    controllers.append("recommended")
    cases = ["ideal", "noisy", "noisy, physical K"]
    assert [(row["controller"], row["case"]) for row in data["rows"]] == [(c, k) for k in cases for c in controllers]
    assert data["meta"]["scenario"]["duration_s"] == 61.0
    assert [c["name"] for c in data["meta"]["cases"]] == cases
    csv_lines = (out / "metrics.csv").read_text().splitlines()
    assert csv_lines[0].startswith("controller,case,settling_s") and len(csv_lines) == 16
    assert (out / "metrics.md").read_text().count("\n") == 17


@pytest.mark.parametrize(
    "argv,message",
    [
        ([], "the following arguments are required: command"),
        (["paper"], "the following arguments are required: --out"),
        (["paper", "--out", "x", "--duration", "abc"], "argument --duration: not a number: 'abc'"),
        (["paper", "--out", "x", "--duration", "30"], "argument --duration: must be more than 60 s"),
        (["fly"], "invalid choice: 'fly'"),
    ],
)
def test_cli_bad_arguments(argv, message, capsys):
    from experiments.__main__ import main

    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_python_m_autopilot_paper_is_an_alias_of_the_experiments_command(capsys):
    from autopilot.__main__ import main

    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    assert "alias of python -m experiments paper" in " ".join(capsys.readouterr().out.split())
    for argv, message in ((["paper"], "the following arguments are required: --out"),
                          (["paper", "--out", "x", "--duration", "30"], "argument --duration: must be more than 60 s")):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        err = capsys.readouterr().err
        assert exc.value.code == 2 and message in err and "usage: python -m autopilot paper " in err, err


def test_cli_out_is_a_file(tmp_path, capsys):
    from experiments.__main__ import main

    target = tmp_path / "file"
    target.write_text("keep me")
    assert main(["paper", "--out", str(target), "--duration", "61"]) == 2
    assert "exists and is not a directory" in capsys.readouterr().err
    assert target.read_text() == "keep me"


def test_recommended_holds_the_physical_boat_offset_free_despite_model_error():
    # the companion's default boat (K in 1/s = 0.42), a cross current AND a constant yaw moment, and a controller
    # whose model is 20 % off in K and 40 % off in T: the drift filter and the observer absorb all of it
    from autopilot.controller_config import RECOMMENDED
    from autopilot.nomoto import NomotoModel

    scenario = Scenario(plant=HEU3, disturbance=YawDisturbance(bias=0.05), cross_current_m_s=0.2, duration_s=60.0)
    believed = NomotoModel(K=0.8 * HEU3.K, T=1.4 * HEU3.T, U=HEU3.U)
    run = simulate(scenario, MpcPilot(believed, RECOMMENDED))
    m = compute_metrics(run, band_m=0.5, after_s=40.0)
    assert m.settling_time_s < 20.0
    assert m.overshoot_m < 0.5
    assert m.max_after_m < 0.02
    assert run.fallbacks == 0
    assert np.max(np.abs(run.rudder_rad)) <= RECOMMENDED.rudder_limit_rad
    assert np.max(np.abs(np.diff(run.rudder_rad))) <= RECOMMENDED.rudder_rate_limit_rad_s * 0.08 + 1e-12
    assert run.drift_estimate_m_s[-1] == pytest.approx(0.2, abs=0.01)


def test_sensor_noise_is_seeded_and_reaches_only_the_controller():
    from experiments.closed_loop import SensorNoise

    noise = SensorNoise(yaw_rate_std_rad_s=0.01, heading_std_rad=0.01, cross_track_std_m=0.05, seed=4)
    scenario = Scenario(plant=HEU3_PAPER, duration_s=15.0, noise=noise)
    a = simulate(scenario, MpcPilot(HEU3_PAPER, PAPER))
    b = simulate(scenario, MpcPilot(HEU3_PAPER, PAPER))
    clean = simulate(Scenario(plant=HEU3_PAPER, duration_s=15.0), MpcPilot(HEU3_PAPER, PAPER))
    assert np.array_equal(a.states, b.states)  # reproducible
    assert not np.array_equal(a.rudder_rad, clean.rudder_rad)  # the controller saw the noise
    assert np.all(np.diff(a.along_track_m) > 0.0)  # and the boat still sails on


def test_bad_sensor_noise():
    from experiments.closed_loop import SensorNoise

    with pytest.raises(ValueError, match="cross_track_std_m must be finite and >= 0"):
        SensorNoise(cross_track_std_m=-0.1)


def test_mpc_pilot_takes_irregular_dt_and_a_measured_speed():
    from autopilot.controller_config import RECOMMENDED

    pilot = MpcPilot(HEU3, RECOMMENDED)
    rng = np.random.default_rng(2)
    x, previous = np.array([0.0, -0.3, 5.0]), 0.0
    for _ in range(50):
        dt = float(rng.uniform(0.02, 0.3))  # telemetry does not arrive on a fixed clock
        out = pilot.command(x, previous, dt, speed_m_s=2.0)
        assert abs(out.command_rad - previous) <= RECOMMENDED.rudder_rate_limit_rad_s * dt + 1e-12  # the servo's rate
        assert out.status is MpcStatus.OPTIMAL
        previous = out.command_rad
    assert pilot.mpc.model.U == 2.0  # re-discretised for the measured speed
    assert pilot.statuses[MpcStatus.OPTIMAL] == 50


def test_mpc_pilot_reset_and_new_segment():
    from autopilot.controller_config import RECOMMENDED

    pilot = MpcPilot(HEU3, RECOMMENDED)
    assert pilot.estimator is not None  # the recommended MPC sees the Kalman filter's estimate, not the measurement
    for k in range(100):  # drifting 0.1 m/s to the right while pointing along the path
        out = pilot.command(np.array([0.0, 0.0, 0.1 * 0.1 * k]), 0.0, 0.1)
    assert out.drift_estimate_m_s > 0.05 and pilot.statuses[MpcStatus.OPTIMAL] == 100
    assert out.estimate is not None and out.estimate.drift_m_s == out.drift_estimate_m_s
    disturbance = out.estimate.disturbance
    pilot.new_segment(math.pi / 2)  # a 90 degree starboard corner: the state is re-expressed on the new leg
    out = pilot.command(np.array([0.0, -math.pi / 2, -20.0]), 0.0, 0.1)
    assert abs(out.drift_estimate_m_s) < 0.02  # the drift across the old leg is along the new one
    assert out.estimate.cross_track_m == pytest.approx(-20.0, abs=0.5)  # the jump did not become a drift
    assert out.estimate.heading_error_rad == pytest.approx(-math.pi / 2, abs=0.05)
    assert out.estimate.disturbance == pytest.approx(disturbance, abs=0.05)
    pilot.reset()
    assert sum(pilot.statuses.values()) == 0 and not pilot.estimator.initialised
    with pytest.raises(ValueError, match="dt must be > 0 s since the previous measurement, got 0.0"):
        pilot.command(np.zeros(3), 0.0, 0.0)


def test_paper_configuration_keeps_the_observer_and_drift_filter_on_the_raw_measurement():
    pilot = MpcPilot(HEU3_PAPER, PAPER)
    assert pilot.estimator is None
    for _ in range(30):
        out = pilot.command(np.array([0.01, 0.0, 0.0]), 0.0, 0.08)
    assert out.estimate is None and out.disturbance_estimate == pilot.observer.estimate
    pilot.new_segment()
    assert pilot.drift.drift == 0.0


def test_mpc_pilot_follows_a_waypoint_path_with_irregular_telemetry_and_a_speed_change():
    # what the companion will do: PathTracker errors -> MpcPilot, once per telemetry sample, dt 0.05-0.15 s, the boat
    # speeding up from 1.55 to 2.2 m/s on the second leg. Plant: the physical HEU-3 in North-East coordinates
    # (plant_step on a north-going path integrates (r, psi, east, north)).
    from autopilot.controller_config import RECOMMENDED
    from autopilot.nomoto import NomotoModel
    from autopilot.path import PathTracker, WaypointPath

    path = WaypointPath.from_ne([(0.0, 0.0), (60.0, 0.0), (60.0, 60.0), (0.0, 60.0)])
    tracker = PathTracker(path, acceptance_radius_m=3.0, start_index=1)
    pilot = MpcPilot(HEU3, RECOMMENDED)
    rng = np.random.default_rng(5)
    state = np.array([0.0, 0.3, 4.0, -5.0])  # r, psi, east, north: 4 m off the first leg
    t, previous, speed = 0.0, 0.0, HEU3.U
    errors: list[tuple[int, float, float, float]] = []  # (leg, time on the leg, |e|, |drift estimate|)
    leg_start = 0.0
    for _ in range(3000):  # bounded: about 180 m at 1.5-2.2 m/s needs ~1000 samples
        step = tracker.update(state[3], state[2], state[1])
        if step.events:
            leg_start = t
        if step.finished:
            break
        if step.target_index >= 2:
            speed = 2.2
        dt = float(rng.uniform(0.05, 0.15))
        out = pilot.track(step, state[0], previous, dt, speed_m_s=speed)  # restarts the drift filter on a switch
        assert out.status is MpcStatus.OPTIMAL
        assert abs(out.command_rad - previous) <= RECOMMENDED.rudder_rate_limit_rad_s * dt + 1e-12
        errors.append((step.target_index, t - leg_start, abs(step.error.cross_track_m), abs(out.drift_estimate_m_s)))
        plant = NomotoModel(K=HEU3.K, T=HEU3.T, U=speed)
        state = plant_step(plant, state, out.command_rad, YawDisturbance(), 0.0, t, dt, 2)
        t, previous = t + dt, out.command_rad
    assert tracker.finished, f"stopped at waypoint {tracker.target_index} after {t:.0f} s"
    assert pilot.mpc.model.U == 2.2
    for leg in (1, 2, 3):  # 90 degree corners at 2.2 m/s overshoot ~7 m (no turn anticipation), settled by 15 s
        settled = [e for i, s_leg, e, _ in errors if i == leg and s_leg > 15.0]
        assert settled and max(settled) < 0.3, f"leg {leg}: max |e| {max(settled, default=math.nan):.2f} m"
        # no current: the drift estimate stays small (without new_segment the corner's jump in e reads as 0.06 m/s)
        assert max(v for i, s_leg, _, v in errors if i == leg and s_leg > 5.0) < 0.03


def _corner_overshoots(turn_radius_m: float) -> tuple[list[float], list[str], float]:
    """MpcPilot (recommended) + PathTracker on the physical HEU-3 at 2.2 m/s round a north-east-south path with two
    90 degree starboard corners. Returns per corner the largest excursion past the new leg (to its left, e < 0),
    the switch reasons, and the largest |e| more than 15 s after a switch."""
    from autopilot.controller_config import RECOMMENDED
    from autopilot.nomoto import NomotoModel
    from autopilot.path import PathTracker, WaypointPath

    path = WaypointPath.from_ne([(0.0, 0.0), (60.0, 0.0), (60.0, 60.0), (0.0, 60.0)])
    tracker = PathTracker(path, acceptance_radius_m=3.0, start_index=1, turn_radius_m=turn_radius_m)
    pilot = MpcPilot(HEU3, RECOMMENDED)
    plant = NomotoModel(K=HEU3.K, T=HEU3.T, U=2.2)
    state, t, previous, dt = np.zeros(4), 0.0, 0.0, 0.1  # r, psi, east, north: on the first leg
    overshoot, reasons, switched, settled = {2: 0.0, 3: 0.0}, [], 0.0, 0.0
    for _ in range(1500):  # bounded: 180 m at 2.2 m/s is ~820 samples
        step = tracker.update(state[3], state[2], state[1])
        reasons += [ev.reason.name for ev in step.events]
        if step.finished:
            break
        switched = t if step.events else switched
        if t - switched > 15.0:
            settled = max(settled, abs(step.error.cross_track_m))
        if step.target_index in overshoot:
            overshoot[step.target_index] = max(overshoot[step.target_index], -step.error.cross_track_m)
        out = pilot.track(step, state[0], previous, dt, speed_m_s=2.2)
        state = plant_step(plant, state, out.command_rad, YawDisturbance(), 0.0, t, dt, 2)
        t, previous = t + dt, out.command_rad
    assert tracker.finished, f"stopped at waypoint {tracker.target_index} after {t:.0f} s"
    return [overshoot[2], overshoot[3]], reasons, settled


def test_turn_anticipation_cuts_the_corner_overshoot_of_mpc_and_path_tracker():
    # the turning circle at the MPC's full rudder (it saturates in a 90 degree corner): R = U / (K delta_max) = 8.5 m
    from autopilot.controller_config import RECOMMENDED

    radius = 2.2 / (HEU3.K * RECOMMENDED.rudder_limit_rad)
    assert 8.0 < radius < 9.0
    before, reasons_before, _ = _corner_overshoots(0.0)
    after, reasons_after, settled = _corner_overshoots(radius)
    assert reasons_before == ["ACCEPTANCE_RADIUS"] * 3
    assert reasons_after == ["WHEEL_OVER", "WHEEL_OVER", "ACCEPTANCE_RADIUS"]  # the final waypoint is not anticipated
    for corner, (b, a) in enumerate(zip(before, after, strict=True), start=1):
        assert b > 6.0, f"corner {corner}: {b:.2f} m without anticipation"  # measured 7.5 m
        assert a < 0.35 * b, f"corner {corner}: {b:.2f} m -> {a:.2f} m"  # measured 1.8 m
    assert settled < 0.3  # and it still settles on every leg


def test_cli_out_cannot_be_created(tmp_path, capsys):
    from experiments.__main__ import main

    blocker = tmp_path / "file"
    blocker.write_text("keep me")
    assert main(["paper", "--out", str(blocker / "sub"), "--duration", "61"]) == 2
    assert f"cannot create --out {blocker / 'sub'}: Not a directory" in capsys.readouterr().err
    assert blocker.read_text() == "keep me"


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-1.0, 1.0), st.floats(-math.pi + 1e-6, math.pi - 1e-6), st.floats(-100, 100), st.integers(-3, 3),
    st.floats(-0.6, 0.6),
)  # fmt: skip
def test_baseline_and_drift_filter_ignore_whole_turns_of_heading_error(r, psi, e, turns, previous):
    from autopilot.baseline import LosPidController
    from autopilot.controller_config import LOS_PID_BASELINE
    from autopilot.drift import DriftEstimator

    shifted = psi + 2.0 * math.pi * turns
    a, b = LosPidController(HEU3, LOS_PID_BASELINE), LosPidController(HEU3, LOS_PID_BASELINE)
    assert a.step(r, shifted, e, previous, 0.08) == pytest.approx(b.step(r, psi, e, previous, 0.08), abs=1e-9)
    f, g = DriftEstimator(0.02, 0.05), DriftEstimator(0.02, 0.05)
    for filt, heading in ((f, shifted), (g, psi)):
        filt.update(e, 0.0, 1.5, 0.1)
        filt.update(e + 0.1, heading, 1.5, 0.1)
    assert f.drift == pytest.approx(g.drift, abs=1e-9)
