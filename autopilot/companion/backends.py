"""The two actuation back-ends: what the MPC's command becomes on the wire (pure: numbers in, MAVLink messages out).

``steering`` (the paper's case): the command is a rudder angle (rad), sent as RC_CHANNELS_OVERRIDE on the steering
channel with the throttle on its channel. ArduPilot Rover honours RC override only from its GCS system id
(SYSID_MYGCS) and, for a boat driven by a companion, only in MANUAL; a channel value 0 releases it, UINT16_MAX
leaves it alone; an override not refreshed for RC_OVERRIDE_TIME (3 s) times out. Full stick (PWM 1100 / 1900 around
the 1500 trim, RCn_MIN / MAX / TRIM defaults) is the full rudder, so the rudder limit of the configuration must be
the boat's full deflection.

``yaw-rate``: the command is a yaw rate (rad/s), sent in GUIDED as SET_ATTITUDE_TARGET with the body-yaw-rate
field used and ``thrust`` = target speed / the flight controller's default speed (WP_SPEED, or CRUISE_SPEED when
it is 0), as ArduPilot Rover reads it (``handle_set_attitude_target``: THROTTLE_IGNORE drops the message; a target
not refreshed for 3 s stops the vehicle). The MPC then steers the flight controller's closed rate loop.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usvcore.companion_contract import BACKEND_CUSTOM_MODE, BACKEND_FC_MODE, stick_to_pwm

RC_RELEASE, RC_IGNORE = 0, 0xFFFF
#: SET_ATTITUDE_TARGET fields the yaw-rate back-end leaves unused: roll and pitch rates and the attitude quaternion
YAW_RATE_TYPE_MASK = (
    mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
)


class Backend(enum.Enum):
    """The actuation back-end; ``custom_mode`` is what the companion's HEARTBEAT carries (the MAVLink contract)."""

    STEERING = "steering"
    YAW_RATE = "yaw-rate"

    @property
    def custom_mode(self) -> int:
        return BACKEND_CUSTOM_MODE[self.value]

    @property
    def fc_mode(self) -> str:
        """The flight-controller mode this back-end needs (Rover mode name)."""
        return BACKEND_FC_MODE[self.value]

    @property
    def command_unit(self) -> str:
        return "rudder deg" if self is Backend.STEERING else "yaw rate deg/s"


def pwm(norm: float) -> int:
    """-1..1 -> PWM 1100..1900 us around the 1500 trim (clamped): the contract's (``usvcore.companion_contract``)."""
    return stick_to_pwm(norm)


@dataclass(frozen=True)
class SteeringOutput:
    """RC_CHANNELS_OVERRIDE for one step: rudder (rad) on ``steering_channel``, throttle (-1..1) on
    ``throttle_channel``; ``rudder_limit_rad`` is full stick."""

    steering_channel: int
    throttle_channel: int
    rudder_limit_rad: float

    def override(self, target_system: int, rudder_rad: float, throttle: float) -> mavlink.MAVLink_message:
        channels = [RC_IGNORE] * 8
        channels[self.steering_channel - 1] = pwm(rudder_rad / self.rudder_limit_rad)
        channels[self.throttle_channel - 1] = pwm(throttle)
        return mavlink.MAVLink_rc_channels_override_message(target_system, mavlink.MAV_COMP_ID_AUTOPILOT1, *channels)

    def release(self, target_system: int) -> mavlink.MAVLink_message:
        """Give the steering and throttle channels back to the radio (value 0), leave the others alone."""
        channels = [RC_IGNORE] * 8
        channels[self.steering_channel - 1] = RC_RELEASE
        channels[self.throttle_channel - 1] = RC_RELEASE
        return mavlink.MAVLink_rc_channels_override_message(target_system, mavlink.MAV_COMP_ID_AUTOPILOT1, *channels)


def throttle_for(target_speed_m_s: float, speed_m_s: float | None, cruise_speed_m_s: float, cruise_throttle: float,
                 speed_gain: float) -> float:  # fmt: skip
    """Steering back-end throttle (-1..1... forward only, 0..1): ArduPilot's CRUISE_THROTTLE at CRUISE_SPEED scaled
    to the target speed, plus ``speed_gain`` per m/s of measured speed error."""
    throttle = cruise_throttle * target_speed_m_s / max(cruise_speed_m_s, 0.1)
    if speed_m_s is not None and math.isfinite(speed_m_s):
        throttle += speed_gain * (target_speed_m_s - speed_m_s)
    return max(0.0, min(1.0, throttle))


def yaw_rate_target(target_system: int, time_boot_ms: int, yaw_rate_rad_s: float, thrust: float
                    ) -> mavlink.MAVLink_message:  # fmt: skip
    """SET_ATTITUDE_TARGET: body yaw rate (rad/s) and thrust (-1..1, a fraction of the FC's default speed)."""
    if not (math.isfinite(yaw_rate_rad_s) and math.isfinite(thrust)):
        raise ValueError(f"yaw rate and thrust must be finite, got {yaw_rate_rad_s!r}, {thrust!r}")
    return mavlink.MAVLink_set_attitude_target_message(
        time_boot_ms & 0xFFFFFFFF, target_system, mavlink.MAV_COMP_ID_AUTOPILOT1, YAW_RATE_TYPE_MASK,
        [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, float(yaw_rate_rad_s), max(-1.0, min(1.0, float(thrust))),
    )  # fmt: skip


def thrust_for(target_speed_m_s: float, default_speed_m_s: float) -> float:
    """Thrust as ArduPilot Rover reads SET_ATTITUDE_TARGET: target speed = thrust * default speed."""
    return max(-1.0, min(1.0, target_speed_m_s / max(default_speed_m_s, 0.1)))


def station_throttle(speed_m_s: float, cruise_speed_m_s: float, cruise_throttle: float) -> float:
    """Steering back-end throttle (-1..1) at a hold: ArduPilot's CRUISE_THROTTLE at CRUISE_SPEED scaled to the speed
    through the water asked for, astern too. No ground-speed feedback: holding, the boat makes way through the water
    while standing still over ground (the hold's along-line set absorbs what the scaling gets wrong)."""
    if not math.isfinite(speed_m_s):
        raise ValueError(f"speed must be finite, got {speed_m_s!r}")
    return max(-1.0, min(1.0, cruise_throttle * speed_m_s / max(cruise_speed_m_s, 0.1)))
