"""The simulated flight controller's EKF_STATUS_REPORT, filled as ArduPilot's EKF3 fills it (pure).

EKF3 sends its filter-status flags and, in the fields named "variance", the square roots of its innovation test
ratios (docs/design/ardupilot.md#ekf-status-report): for the horizontal position

    ratio = |innovation| / (gate * sqrt(var_N + var_E)),   var = P + R,   R = max(reported accuracy, EK3_POSNE_M_NSE)^2

with the gate EK3_POS_I_GATE = 5 standard deviations; the velocity's likewise (EK3_VEL_I_GATE, EK3_VELNE_M_NSE).
Below 1 the fix passes, above 1 the EKF rejects it. The simulator has no EKF of its own (the reported position is
the true one plus the receiver's error, ``sim.sensors``); its innovation is the change of that error from one fix
to the next (what an EKF that dead-reckons well between fixes sees: the new fix's white error against the last
one's, the wander's step, the jump when the receiver changes grade) and P is taken as 0. Rover's defaults:
EK3_POSNE_M_NSE = EK3_VELNE_M_NSE = 0.5, both gates 500 (%).
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usvcore.gnss_grades import FIX_3D

M = mavlink
#: EK3_POS_I_GATE / EK3_VEL_I_GATE (500 %: 5 standard deviations)
POS_GATE = VEL_GATE = 5.0
#: EK3_POSNE_M_NSE (m) and EK3_VELNE_M_NSE (m/s), Rover's defaults: the floors of the receiver's accuracies
POSNE_NOISE_M = 0.5
VELNE_NOISE_M_S = 0.5
#: the flags of a boat's EKF with a 3-D fix (attitude, velocity, relative and absolute position, height)
FLAGS_FIX = (M.EKF_ATTITUDE | M.EKF_VELOCITY_HORIZ | M.EKF_VELOCITY_VERT | M.EKF_POS_HORIZ_REL | M.EKF_POS_HORIZ_ABS
             | M.EKF_POS_VERT_ABS | M.EKF_PRED_POS_HORIZ_REL | M.EKF_PRED_POS_HORIZ_ABS)  # fmt: skip
#: without a fix: attitude and (baro) height only, no horizontal position
FLAGS_NO_FIX = M.EKF_ATTITUDE | M.EKF_VELOCITY_VERT | M.EKF_POS_VERT_ABS


def innovation_ratio(innovation_m: float, accuracy_m: float, floor_m: float, gate: float) -> float:
    """sqrt of EKF3's test ratio for a horizontal innovation of magnitude ``innovation_m`` (both axes), the
    receiver's ``accuracy_m`` floored at the EKF's noise parameter, P = 0."""
    r = max(accuracy_m, floor_m)
    return abs(innovation_m) / (gate * math.sqrt(2.0) * r)


def ekf_status_report(fix_type: int, h_acc_mm: int, vel_acc_mm_s: int, position_innovation_m: float,
                      velocity_innovation_m_s: float) -> mavlink.MAVLink_ekf_status_report_message:  # fmt: skip
    """EKF_STATUS_REPORT for the receiver's report (``sim.sensors``: fix type, accuracies, 0 = unknown) and the last
    fix's horizontal innovations; without a 3-D fix no absolute position and no ratios (nothing is fused)."""
    if fix_type < FIX_3D:
        return M.MAVLink_ekf_status_report_message(FLAGS_NO_FIX, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    pos = innovation_ratio(position_innovation_m, h_acc_mm / 1000.0, POSNE_NOISE_M, POS_GATE)
    vel = innovation_ratio(velocity_innovation_m_s, vel_acc_mm_s / 1000.0, VELNE_NOISE_M_S, VEL_GATE)
    return M.MAVLink_ekf_status_report_message(FLAGS_FIX, vel, pos, 0.0, 0.0, 0.0, 0.0)
