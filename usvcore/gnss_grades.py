"""GNSS fix grades as a receiver reports them: the vocabulary the simulated flight controller (which reports a grade)
and the estimator (which reads one back, ``autopilot.gnss_quality``) share, so the two cannot drift apart.

ArduPilot reports each receiver in GPS_RAW_INT / GPS2_RAW: ``fix_type`` (``GPS_FIX_TYPE``: 3 3-D, 4 DGPS, 5 RTK
float, 6 RTK fixed; 0-2 no usable fix) and, in the MAVLink 2 extensions, ``h_acc`` (mm), ``vel_acc`` (mm/s) and
``hdg_acc`` (degE5), horizontal RMS errors (both axes together, u-blox's hAcc / sAcc), 0 = unknown. ``GRADES`` maps a
fix type to the sensor model its position and velocity noise come from; :func:`sensor_accuracies` is the other way:
what a receiver of a model's grade reports.
"""

from __future__ import annotations

import math

from usvcore.sensors import GNSS, RTK, SensorModel

#: GPS_FIX_TYPE values
FIX_3D, FIX_DGPS, FIX_RTK_FLOAT, FIX_RTK_FIXED = 3, 4, 5, 6
#: the largest GPS_FIX_TYPE (PPP)
MAX_FIX_TYPE = 8
#: an RTK float solution (decimetres) and a DGPS / SBAS one (half a metre), between the rtk and gnss presets
RTK_FLOAT = RTK.with_(name="rtk-float", position_white_m=0.1, position_wander_m=0.2, velocity_std_m_s=0.03)
DGPS = GNSS.with_(name="dgps", position_white_m=0.2, position_wander_m=0.4, velocity_std_m_s=0.04)
#: fix type -> the grade its position and velocity noise come from (PPP, 8, as a DGPS-class solution)
GRADES: dict[int, SensorModel] = {FIX_3D: GNSS, FIX_DGPS: DGPS, FIX_RTK_FLOAT: RTK_FLOAT, FIX_RTK_FIXED: RTK,
                                  MAX_FIX_TYPE: DGPS}  # fmt: skip


def sensor_accuracies(model: SensorModel) -> tuple[int, int, int, int]:
    """(fix_type, h_acc mm, vel_acc mm/s, hdg_acc degE5) a receiver of this grade reports, as ArduPilot sends them:
    the simulator's side of ``autopilot.gnss_quality.reported_sensors`` (accuracies at least the field's resolution,
    never 0 = unknown, except ``hdg_acc`` for a grade without a GNSS heading)."""
    fix = FIX_RTK_FIXED if model.position_std_m <= RTK_FLOAT.position_std_m / 2.0 else FIX_3D
    h_acc = max(1, round(math.sqrt(2.0) * model.position_std_m * 1000.0))
    vel_acc = max(1, round(math.sqrt(2.0) * model.velocity_std_m_s * 1000.0))
    hdg_acc = max(1, round(math.degrees(model.heading_std_rad) * 1e5)) if fix == FIX_RTK_FIXED else 0
    return fix, h_acc, vel_acc, hdg_acc
