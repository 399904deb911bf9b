"""The issue's "must hold" claims on the paper's Fig. 6 scenario (nonlinear kinematics, literal K = 24.1592)."""

import pytest

from autopilot.config import HEU3_PAPER
from autopilot.controller_config import LOS_PID_BASELINE, PAPER, RECOMMENDED
from experiments.closed_loop import LosPidPilot, MpcPilot, compute_metrics, simulate
from experiments.paper import constant_yaw_scenario, cross_current_scenario, fig6_scenario


def _fig6(pilot):
    run = simulate(fig6_scenario(120.0), pilot)
    assert run.fallbacks == 0
    return compute_metrics(run, band_m=0.5, after_s=60.0)


@pytest.fixture(scope="module")
def fig6():
    return {
        "paper": _fig6(MpcPilot(HEU3_PAPER, PAPER)),
        "no observer": _fig6(MpcPilot(HEU3_PAPER, PAPER.with_(use_observer=False))),
        "recommended": _fig6(MpcPilot(HEU3_PAPER, RECOMMENDED)),
        "los": _fig6(LosPidPilot(HEU3_PAPER, LOS_PID_BASELINE)),
    }


def test_paper_config_settles_at_about_60_s(fig6):
    m = fig6["paper"]
    assert m.settling_time_s == pytest.approx(60.0, rel=0.15)
    # docs/design/paper.md#fig-6-with-the-papers-settings: first within 0.5 m after about 12 s, overshoot about -4.8 m
    assert m.first_entry_s == pytest.approx(12.0, rel=0.15)
    assert m.overshoot_m == pytest.approx(4.8, rel=0.15)


def test_observer_cuts_rms_at_least_threefold(fig6):
    assert fig6["no observer"].rms_after_m >= 3.0 * fig6["paper"].rms_after_m


def test_recommended_settles_fast_without_overshoot_and_beats_the_baseline(fig6):
    m = fig6["recommended"]
    assert m.settling_time_s <= 20.0
    assert m.overshoot_m <= 0.5
    assert m.rms_after_m <= 0.10
    assert m.rms_after_m < fig6["los"].rms_after_m
    assert fig6["los"].settling_time_s < 60.0  # the baseline is a reasonable one, not a straw man


def test_cross_current_recommended_holds_the_path_paper_observer_does_not():
    recommended = compute_metrics(simulate(cross_current_scenario(90.0), MpcPilot(HEU3_PAPER, RECOMMENDED)))
    paper = compute_metrics(simulate(cross_current_scenario(90.0), MpcPilot(HEU3_PAPER, PAPER)))
    assert recommended.steady_error_m < 0.1
    assert recommended.max_after_m < 0.1
    assert 0.7 < paper.steady_error_m < 1.5  # "about a metre": the yaw-only observer cannot see a cross current


def test_constant_yaw_disturbance_recommended_below_5_cm():
    m = compute_metrics(simulate(constant_yaw_scenario(90.0), MpcPilot(HEU3_PAPER, RECOMMENDED)))
    assert m.steady_error_m < 0.05
    assert m.max_after_m < 0.05
