"""Angle helpers. Radians inside the project; angles are wrapped to (-pi, pi]."""

from __future__ import annotations

import math
from typing import overload

import numpy as np

_PI = math.pi
_TWO_PI = 2.0 * math.pi  # module constants: wrap_pi runs several times a control step


@overload
def wrap_pi(angle: float) -> float: ...
@overload
def wrap_pi(angle: np.ndarray) -> np.ndarray: ...


def wrap_pi(angle: float | np.ndarray) -> float | np.ndarray:
    """Wrap an angle (float or numpy array, radians) to (-pi, pi]."""
    if isinstance(angle, np.ndarray):
        shifted = np.mod(angle + np.pi, 2.0 * np.pi) - np.pi
        return np.where(shifted == -np.pi, np.pi, shifted)
    wrapped = math.fmod(angle + _PI, _TWO_PI)
    if wrapped <= 0.0:
        wrapped += _TWO_PI
    return wrapped - _PI
