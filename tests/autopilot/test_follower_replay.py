"""PathFollower.step gives the same answers as the step it was before it was made cheaper (issue 24): recorded runs
(tests/autopilot/follower_replay.py, written by the earlier step) replayed open-loop, commands, statuses and
estimates with their covariance to 1e-9."""

import numpy as np
import pytest

from autopilot.nomoto import NomotoModel
from tests.autopilot.follower_replay import (
    COVARIANCE_EVERY,
    ESTIMATOR_KEYS,
    FIXTURE,
    RUNS,
    SAME_INPUTS,
    follower_for,
    replay,
    samples_from_array,
)

TOLERANCE = 1e-9


@pytest.fixture(scope="module")
def recorded():
    with np.load(FIXTURE) as data:
        return {key: data[key] for key in data.files}


@pytest.mark.parametrize("run", RUNS)
def test_the_step_reproduces_the_recorded_run(recorded, run):
    source = SAME_INPUTS.get(run, run)
    k, t, u, radius = recorded[f"{source}/model"].tolist()
    samples = samples_from_array(recorded[f"{source}/samples"])
    applied = recorded[f"{source}/applied"]
    answers = replay(follower_for(run, NomotoModel(K=k, T=t, U=u), radius), samples, applied)
    expected = {key: recorded[f"{run}/{key}"] for key in answers if key not in ESTIMATOR_KEYS}
    expected.update({key: recorded[f"{source}/{key}"] for key in ESTIMATOR_KEYS})
    assert len(answers["command"]) == len(samples) > 1000
    assert answers["covariance"].shape[0] == -(-len(samples) // COVARIANCE_EVERY)
    for key in ("status", "fallback", "target", "finished", "events"):
        np.testing.assert_array_equal(answers[key], expected[key], err_msg=f"{run}: {key}")
    for key in ("command", "state", "variance", "covariance"):
        np.testing.assert_allclose(answers[key], expected[key], rtol=0.0, atol=TOLERANCE, err_msg=f"{run}: {key}")
    # the run exercises what the step does: waypoint switches, and MPC answers beyond the fallback
    assert expected["events"].any() and not expected["fallback"].all()
