"""Manual input of the simulated flight controller: RC_CHANNELS_OVERRIDE (ch1 steering, ch3 throttle) and
MANUAL_CONTROL (y steering, z throttle, both -1000..1000), as the -1..1 steering and throttle MANUAL flies.

Which sender may drive the boat (SYSID_MYGCS) and the RC_OVERRIDE_TIME timeout are the flight controller's.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usvcore.companion_contract import pwm_to_stick

RC_RELEASE, RC_IGNORE = 0, 0xFFFF  # RC_CHANNELS_OVERRIDE chan1..8: 0 releases the channel, UINT16_MAX leaves it


@dataclass
class RcOverride:
    steering: float = 0.0  # -1..1
    throttle: float = 0.0  # -1..1
    last_wall_s: float | None = None
    channels: tuple[int, ...] = ()


def apply_rc_override(rc: RcOverride, msg: mavlink.MAVLink_message, wall_s: float) -> None:
    """RC_CHANNELS_OVERRIDE onto ``rc``: ch1 steering, ch3 throttle; all eight channels kept for RC_CHANNELS."""
    rc.steering = override_channel(msg.chan1_raw, rc.steering)
    rc.throttle = override_channel(msg.chan3_raw, rc.throttle)
    rc.channels = tuple(getattr(msg, f"chan{i}_raw") for i in range(1, 9))
    rc.last_wall_s = wall_s


def apply_manual_control(rc: RcOverride, msg: mavlink.MAVLink_message, wall_s: float) -> None:
    """MANUAL_CONTROL onto ``rc``: y steering, z throttle (-1000..1000, clamped)."""
    rc.steering = max(-1.0, min(1.0, msg.y / 1000.0))
    rc.throttle = max(-1.0, min(1.0, msg.z / 1000.0))
    rc.last_wall_s = wall_s


def override_channel(raw: int, current: float) -> float:
    """One RC_CHANNELS_OVERRIDE channel as -1..1: released -> neutral, ignored -> unchanged, else its PWM."""
    if raw == RC_RELEASE:
        return 0.0
    return current if raw == RC_IGNORE else pwm_to_norm(raw)


def pwm_to_norm(pwm_us: int) -> float:
    return pwm_to_stick(pwm_us)


__all__ = ["RC_IGNORE", "RC_RELEASE", "RcOverride", "apply_manual_control", "apply_rc_override", "override_channel",
           "pwm_to_norm"]  # fmt: skip
