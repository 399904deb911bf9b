"""The companion's MAVLink contract: what the companion, the shore app, the launcher and the simulator agree on.

The companion is component ``COMPONENT_ID`` (MAV_COMP_ID_ONBOARD_COMPUTER) of the flight controller's system; its
HEARTBEAT is type ONBOARD_CONTROLLER, autopilot INVALID, ``system_status`` ACTIVE while it steers (STANDBY else) and
``custom_mode`` the back-end's number (``BACKEND_CUSTOM_MODE``); a back-end engages only with the flight controller
in its mode (``BACKEND_FC_MODE``). While engaged it sends the NAMED_VALUE_FLOATs ``TELEMETRY_NAMES``; its
STATUSTEXTs start with ``STATUSTEXT_PREFIX``. The steering back-end's RC override and the simulator's servo outputs
use ArduPilot's default PWM range (RCn_MIN / TRIM / MAX). The shore app and the launcher read this module; the
companion writes what it says.

Plain numbers, no pymavlink import: the launcher's start-up reads it (tests/usvcore check them against pymavlink).
"""

from __future__ import annotations

import math

COMPONENT_ID = 191  # MAV_COMP_ID_ONBOARD_COMPUTER
HEARTBEAT_TYPE = 18  # MAV_TYPE_ONBOARD_CONTROLLER
#: the companion HEARTBEAT's custom_mode per back-end, and back
BACKEND_CUSTOM_MODE = {"steering": 1, "yaw-rate": 2}
#: the companion's actuation back-ends by name (``autopilot.companion.backends``)
BACKENDS = tuple(BACKEND_CUSTOM_MODE)
BACKEND_OF_CUSTOM_MODE = {mode: backend for backend, mode in BACKEND_CUSTOM_MODE.items()}
#: the flight-controller mode (Rover mode name, ``usvcore.rover_modes``) each back-end needs before it engages
BACKEND_FC_MODE = {"steering": "MANUAL", "yaw-rate": "GUIDED"}
#: NAMED_VALUE_FLOAT names sent while engaged (at most 10 characters each), all at the same rate
TELEMETRY_NAMES = ("xte_m", "xte_sd_m", "hdg_err_d", "yaw_dist", "drift_m_s", "cmd_d", "hold_m", "hold_s")
#: of those, the cross-track error the crew sees: the estimator's (not a raw fix; + = left of the reference), and
#: beside it the estimate's 1-sigma uncertainty (m), ``XTE_SD_NONE`` while the estimator has no estimate yet
XTE = "xte_m"
XTE_SD = "xte_sd_m"
XTE_SD_NONE = -1.0
#: a larger uncertainty than this (m) is no estimate worth steering on: the shore refuses it (``xte_sd_m``)
XTE_SD_MAX_M = 1000.0
#: of those, the station hold's: the estimated distance to the point held (m) and the seconds left of it (-1: until
#: continued or the mission is changed); both -1 while not holding
HOLD_TELEMETRY = ("hold_m", "hold_s")
STATUSTEXT_PREFIX = "companion: "
#: ArduPilot's default RC range (us): full stick is full deflection
PWM_MIN, PWM_TRIM, PWM_MAX = 1100, 1500, 1900


def stick_to_pwm(norm: float) -> int:
    """-1..1 -> PWM 1100..1900 us around the 1500 trim (clamped); ValueError for a value that is not a number."""
    if not math.isfinite(norm):
        raise ValueError(f"stick value must be finite, got {norm!r}")
    return int(round(PWM_TRIM + max(-1.0, min(1.0, norm)) * (PWM_MAX - PWM_TRIM)))


def xte_sd_m(value: float) -> float | None:
    """A received ``xte_sd_m`` as metres, None for ``XTE_SD_NONE``; ValueError naming what is wrong for a value
    that is no standard deviation (not a number, negative, above ``XTE_SD_MAX_M``)."""
    if value == XTE_SD_NONE:
        return None
    if not math.isfinite(value) or not 0.0 <= value <= XTE_SD_MAX_M:
        raise ValueError(f"{XTE_SD} {value!r} is no standard deviation (0 to {XTE_SD_MAX_M:g} m, or "
                         f"{XTE_SD_NONE:g}: none)")
    return float(value)


def pwm_to_stick(pwm_us: float) -> float:
    """PWM us -> -1..1 around the trim (clamped): the inverse of :func:`stick_to_pwm`."""
    return max(-1.0, min(1.0, (pwm_us - PWM_TRIM) / (PWM_MAX - PWM_TRIM)))

__all__ = ["BACKEND_CUSTOM_MODE", "BACKEND_FC_MODE", "BACKEND_OF_CUSTOM_MODE", "COMPONENT_ID", "HEARTBEAT_TYPE",
           "HOLD_TELEMETRY", "PWM_MAX", "PWM_MIN", "PWM_TRIM", "STATUSTEXT_PREFIX", "TELEMETRY_NAMES", "XTE", "XTE_SD",
           "XTE_SD_MAX_M", "XTE_SD_NONE", "pwm_to_stick", "stick_to_pwm", "xte_sd_m"]  # fmt: skip
