"""Recorded PathFollower runs for the replay test (tests/autopilot/test_follower_replay.py).

Each run is the samples a follower was given, the commands the actuator held, and what ``PathFollower.step``
answered (command, status, fallback, the estimate with its covariance, target waypoint, finished, events). The
fixture was written by the step as it was before it was made cheaper (issue 24); the test replays the samples
open-loop through today's step and asserts the same answers.

Runs:

- ``square``: the Nomoto HEU-3 on a 60 m square (tests/autopilot/test_follower.py's ``fly``), ordinary GNSS,
  irregular samples with every field dropped at 20 %, a cross current and a gyro bias; a telemetry gap longer than
  ``MAX_SAMPLE_GAP_S`` is cut in (the estimator restarts), OSQP;
- ``square-closed-form``: the same samples with the closed-form MPC;
- ``lawnmower``: the 3-DOF boat of ``sim`` on the benchmark's lawnmower in a 0.2 m/s current at 10 Hz telemetry
  (waypoint switches at the wheel-over point, planned fillets, a measured speed that moves the MPC's grid).

Regenerate (only when the step's numbers are meant to change): ``python -m tests.autopilot.follower_replay``.
"""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

import numpy as np

from autopilot.controller_config import RECOMMENDED, SolverKind
from autopilot.follower import MAX_SAMPLE_GAP_S, FollowerStep, NavSample, PathFollower
from autopilot.mpc import MpcStatus
from autopilot.nomoto import NomotoModel
from autopilot.path import WaypointPath
from usvcore.sensors import GNSS

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "follower_replay.npz"
RUNS = ("square", "square-closed-form", "lawnmower")
SAMPLE_FIELDS = tuple(f.name for f in fields(NavSample))
STATUSES = tuple(MpcStatus)
SQUARE = [(0.0, 0.0), (60.0, 0.0), (60.0, 60.0), (0.0, 60.0)]
LAWNMOWER = [(0.0, 0.0), (80.0, 0.0), (80.0, 25.0), (0.0, 25.0), (0.0, 50.0), (80.0, 50.0), (80.0, 75.0), (0.0, 75.0)]
_UPPER = np.triu_indices(7)
#: runs that replay another run's samples and applied commands (their estimates are that run's)
SAME_INPUTS = {"square-closed-form": "square"}
ESTIMATOR_KEYS = ("state", "variance", "covariance", "target", "finished", "events")
#: the full covariance is kept at every this many steps (its diagonal at every step)
COVARIANCE_EVERY = 10
#: the lawnmower run is cut to its first this many samples (three legs, two planned corners)
LAWNMOWER_SAMPLES = 1200


def follower_for(run: str, model: NomotoModel, radius_m: float) -> PathFollower:
    """A fresh follower as the run was recorded with."""
    if run.startswith("square"):
        config = RECOMMENDED if run == "square" else RECOMMENDED.with_(solver=SolverKind.CLOSED_FORM)
        return PathFollower(WaypointPath.from_ne(SQUARE), model, config, GNSS, start_index=1, acceptance_radius_m=3.0)
    return PathFollower(WaypointPath.from_ne(LAWNMOWER), model, RECOMMENDED, GNSS, radius_m, start_index=1)


def samples_to_array(samples: list[NavSample]) -> np.ndarray:
    return np.array([[math.nan if getattr(s, f) is None else getattr(s, f) for f in SAMPLE_FIELDS] for s in samples])


def samples_from_array(rows: np.ndarray) -> list[NavSample]:
    samples = []
    for row in rows.tolist():
        time_s, *rest = row
        samples.append(NavSample(time_s, *(None if math.isnan(v) else v for v in rest)))
    return samples


def replay(follower: PathFollower, samples: list[NavSample], applied: np.ndarray) -> dict[str, np.ndarray]:
    """Step ``follower`` through the samples with the recorded applied commands; its answers as arrays."""
    out: dict[str, list] = {k: [] for k in ("command", "status", "fallback", "state", "variance", "covariance",
                                            "target", "finished", "events")}  # fmt: skip
    for i, (sample, command) in enumerate(zip(samples, applied.tolist(), strict=True)):
        step = follower.step(sample, command)
        out["command"].append(step.command)
        out["status"].append(STATUSES.index(step.status))
        out["fallback"].append(step.fallback)
        out["state"].append([*step.estimate.state, step.estimate.time_s, float(step.estimate.initialised)])
        out["variance"].append(np.diag(step.estimate.covariance))
        if i % COVARIANCE_EVERY == 0:  # the whole matrix on some steps only: it is most of the file's size
            out["covariance"].append(step.estimate.covariance[_UPPER])
        out["target"].append(step.target_index)
        out["finished"].append(step.finished)
        out["events"].append(sum((ev.index + 1) * 10 ** (2 * i) for i, ev in enumerate(step.events)))
    return {k: np.array(v) for k, v in out.items()}


def _square_samples() -> tuple[list[NavSample], np.ndarray, NomotoModel]:
    from autopilot.config import HEU3
    from tests.autopilot.test_follower import fly

    recorder = _Recorder()
    fly(recorder.wrap(follower_for("square", HEU3, 0.0)), GNSS, drop_probability=0.2, cross_current_east_m_s=0.3,
        gyro_bias_rad_s=0.01)  # fmt: skip
    samples, applied = recorder.samples, np.array(recorder.applied)
    cut = len(samples) // 2  # a telemetry gap: everything after it comes later
    gap = MAX_SAMPLE_GAP_S + 1.0
    samples = samples[:cut] + [NavSample(**{**{f: getattr(s, f) for f in SAMPLE_FIELDS}, "time_s": s.time_s + gap})
                               for s in samples[cut:]]  # fmt: skip
    return samples, applied, HEU3


class _Recorder:
    """Wraps a follower's step to keep what it was given."""

    def __init__(self) -> None:
        self.samples: list[NavSample] = []
        self.applied: list[float] = []

    def wrap(self, follower: PathFollower) -> PathFollower:
        original = follower.step

        def step(sample: NavSample, applied_command: float) -> FollowerStep:
            self.samples.append(sample)
            self.applied.append(applied_command)
            return original(sample, applied_command)

        follower.step = step  # type: ignore[method-assign]  # recording wraps this one follower's step
        return follower


def _lawnmower_samples() -> tuple[list[NavSample], np.ndarray, NomotoModel, float]:
    from benchmarks.bench_estimation import identified, recorded_samples

    model, radius = identified()
    samples, applied = recorded_samples(model, radius)
    return samples[:LAWNMOWER_SAMPLES], np.array(applied[:LAWNMOWER_SAMPLES]), model, radius


def record() -> None:
    arrays: dict[str, np.ndarray] = {}
    square, square_applied, heu3 = _square_samples()
    lawn, lawn_applied, model, radius = _lawnmower_samples()
    inputs = {
        "square": (square, square_applied, heu3, 0.0),
        "square-closed-form": (square, square_applied, heu3, 0.0),
        "lawnmower": (lawn, lawn_applied, model, radius),
    }
    for run, (samples, applied, boat, radius_m) in inputs.items():
        answers = replay(follower_for(run, boat, radius_m), samples, applied)
        if run in SAME_INPUTS:  # the estimator saw what it saw in the other run: keep only the MPC's answers
            other = SAME_INPUTS[run]
            assert all(np.array_equal(answers[k], arrays[f"{other}/{k}"]) for k in ESTIMATOR_KEYS), run
            answers = {k: v for k, v in answers.items() if k not in ESTIMATOR_KEYS}
        else:
            arrays[f"{run}/samples"] = samples_to_array(samples)
            arrays[f"{run}/applied"] = applied
            arrays[f"{run}/model"] = np.array([boat.K, boat.T, boat.U, radius_m])
        for key, value in answers.items():
            arrays[f"{run}/{key}"] = value
    np.savez_compressed(FIXTURE, allow_pickle=False, **arrays)
    print(f"wrote {FIXTURE} ({FIXTURE.stat().st_size / 1e3:.0f} kB): "
          + ", ".join(f"{run} {len(inputs[run][0])} samples" for run in RUNS))  # fmt: skip


if __name__ == "__main__":
    record()
