"""Angle helpers. Radians inside the project; angles are wrapped to (-pi, pi]."""

from __future__ import annotations

import math
from typing import overload

import numpy as np


@overload
def wrap_pi(angle: float) -> float: ...
@overload
def wrap_pi(angle: np.ndarray) -> np.ndarray: ...


def wrap_pi(angle: float | np.ndarray) -> float | np.ndarray:
    """Wrap an angle (float or numpy array, radians) to (-pi, pi]."""
    if isinstance(angle, np.ndarray):
        shifted = np.mod(angle + np.pi, 2.0 * np.pi) - np.pi
        return np.where(shifted == -np.pi, np.pi, shifted)
    wrapped = math.fmod(angle + math.pi, 2.0 * math.pi)
    if wrapped <= 0.0:
        wrapped += 2.0 * math.pi
    return wrapped - math.pi
