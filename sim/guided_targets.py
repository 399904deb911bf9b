"""GUIDED targets as ArduPilot Rover reads them: SET_ATTITUDE_TARGET (a turn rate and thrust) and
SET_POSITION_TARGET_GLOBAL_INT / _LOCAL_NED (a point to go to). Pure: message in, target or refusal out.

Local frames as Rover reads them: BODY_* are offsets in the boat's axes, LOCAL_OFFSET_NED an offset north/east,
LOCAL_NED from the origin (home at start). Whether GUIDED is active and the target is for us, and the 3 s timeout
of an attitude target (``GUIDED_ATTITUDE_TIMEOUT_S``), are the flight controller's.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.sensors import Measurement
from usvcore.geo import LocalFrame, check_lat_lon
from usvcore.mission import MAX_LOCAL_OFFSET_M

M = mavlink
#: ArduPilot Rover (mode_guided.cpp): a heading/speed or turn-rate/speed target not refreshed for 3 s stops the vehicle
GUIDED_ATTITUDE_TIMEOUT_S = 3.0
MAX_GUIDED_RANGE_M = MAX_LOCAL_OFFSET_M  # a local-frame GUIDED target further than this from home is a mistake
#: SET_POSITION_TARGET_GLOBAL_INT frames ArduPilot Rover accepts: 0/3/10 and their *_INT twins 5/6/11
_GLOBAL_TARGET_FRAMES = frozenset({M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                                   M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                   M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})  # fmt: skip
_LOCAL_TARGET_FRAMES = frozenset({M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED,
                                  M.MAV_FRAME_BODY_OFFSET_NED})  # fmt: skip


class GuidedTargetRefused(ValueError):
    """A position target the boat will not go to; the message says why (sent as a STATUSTEXT)."""


def attitude_target(msg: mavlink.MAVLink_message) -> tuple[float, float] | None:
    """SET_ATTITUDE_TARGET's (body yaw rate rad/s, thrust -1..1), ignored fields as 0; None if not finite."""
    ignore_rates = msg.type_mask & M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
    ignore_thrust = msg.type_mask & M.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
    yaw_rate = 0.0 if ignore_rates else msg.body_yaw_rate
    thrust = 0.0 if ignore_thrust else max(-1.0, min(1.0, msg.thrust))
    if not (math.isfinite(yaw_rate) and math.isfinite(thrust)):
        return None
    return yaw_rate, thrust


def position_target(
    msg: mavlink.MAVLink_message, measurement: Measurement, frame: LocalFrame
) -> tuple[float, float] | None:
    """The (lat, lon) a SET_POSITION_TARGET_* asks for; None for a velocity-only target (not simulated).

    Raises GuidedTargetRefused for a frame Rover does not take, a local target too far from home or a position
    that is not one."""
    if msg.type_mask & M.POSITION_TARGET_TYPEMASK_X_IGNORE:
        return None  # velocity-only targets are not simulated
    coordinate_frame = msg.coordinate_frame
    if msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
        if coordinate_frame not in _GLOBAL_TARGET_FRAMES:
            raise GuidedTargetRefused(f"frame {coordinate_frame} is not a global frame")
        lat, lon = msg.lat_int / 1e7, msg.lon_int / 1e7
    else:
        if coordinate_frame not in _LOCAL_TARGET_FRAMES:
            raise GuidedTargetRefused(f"frame {coordinate_frame} is not a local frame")
        north, east = msg.x, msg.y
        if coordinate_frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED):
            h = measurement.heading_rad
            north, east = north * math.cos(h) - east * math.sin(h), north * math.sin(h) + east * math.cos(h)
        if coordinate_frame != M.MAV_FRAME_LOCAL_NED:
            north, east = measurement.north_m + north, measurement.east_m + east
        if not math.hypot(north, east) <= MAX_GUIDED_RANGE_M:  # also catches NaN and inf
            raise GuidedTargetRefused(f"({north:g}, {east:g}) m is not within {MAX_GUIDED_RANGE_M:g} m of home")
        lat, lon = frame.to_wgs84(north, east)
    try:
        check_lat_lon(lat, lon)
    except ValueError as exc:
        raise GuidedTargetRefused(str(exc)) from None
    return lat, lon


__all__ = ["GUIDED_ATTITUDE_TIMEOUT_S", "MAX_GUIDED_RANGE_M", "GuidedTargetRefused", "attitude_target",
           "position_target"]  # fmt: skip
