"""The one place the companion gets its control step from: the estimator's seam ``autopilot.follower`` (NavSample,
PathFollower, FollowerStep; the MPC never sees a raw measurement) and its sensor-noise presets."""

from __future__ import annotations

from autopilot.follower import FollowerStep, NavSample, PathFollower
from usvcore.sensors import SENSOR_PRESETS, SensorModel, sensor_preset

__all__ = ["SENSOR_PRESETS", "FollowerStep", "NavSample", "PathFollower", "SensorModel", "sensor_preset"]
