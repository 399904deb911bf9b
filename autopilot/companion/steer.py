"""The one place the companion gets its control step from: the seam ``autopilot.follower`` (NavSample, PathFollower,
FollowerStep), or, until that module exists, ``autopilot.companion.interim_follower`` with the same names."""

from __future__ import annotations

try:
    from autopilot.follower import FollowerStep, NavSample, PathFollower
except ImportError:  # the estimator's seam has not landed: the stand-in with the same names
    from autopilot.companion.interim_follower import FollowerStep, NavSample, PathFollower  # type: ignore[assignment]

__all__ = ["FollowerStep", "NavSample", "PathFollower"]
