"""The one guard in front of every engagement (pure): may the companion take control now, and if not, why.

Modelled on ArduPilot Rover's ``ready_for_external_control`` (GUIDED and armed, checked in one place before any
external setpoint): every engagement, from any ground station, goes through :func:`engage_refusal`, and every
refusal carries the MAV_RESULT for the COMMAND_ACK and the reason for the STATUSTEXT
("companion: not engaged: <reason>").
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.companion.backends import Backend


@dataclass(frozen=True)
class FcView:
    """What the companion knows about the flight controller when an engagement is asked for.

    ``mode`` is the Rover mode name of its last HEARTBEAT (None: none heard); ages are wall seconds (None: never).
    """

    heartbeat_fresh: bool
    armed: bool | None
    mode: str | None
    position_age_s: float | None
    mission_items: int | None  # MISSION_COUNT of the last download, home included (None: not read yet)
    shore_heartbeat_age_s: float | None = None


@dataclass(frozen=True)
class Refusal:
    """Why the companion does not engage: the COMMAND_ACK result and the STATUSTEXT reason."""

    result: int
    reason: str

    @property
    def text(self) -> str:
        return f"companion: not engaged: {self.reason}"


def engage_refusal(backend: Backend, fc: FcView, *, position_max_age_s: float,
                   shore_max_age_s: float | None = None) -> Refusal | None:  # fmt: skip
    """None if the companion may engage now, else the first reason it may not.

    ``shore_max_age_s`` (steering back-end): the shore's HEARTBEAT (SYSID_MYGCS) must be this fresh, because the
    companion's RC override feeds the flight controller's GCS failsafe and must never stand in for a dead shore.
    """
    if not fc.heartbeat_fresh:
        return Refusal(mavlink.MAV_RESULT_TEMPORARILY_REJECTED, "no heartbeat from the flight controller")
    if not fc.armed:
        return Refusal(mavlink.MAV_RESULT_DENIED, "vehicle not armed")
    if fc.mode != backend.fc_mode:
        return Refusal(mavlink.MAV_RESULT_DENIED, f"mode {fc.mode or 'unknown'}, needs {backend.fc_mode}")
    if fc.position_age_s is None or fc.position_age_s > position_max_age_s:
        return Refusal(mavlink.MAV_RESULT_TEMPORARILY_REJECTED, "no fresh position")
    if shore_max_age_s is not None and (fc.shore_heartbeat_age_s is None or fc.shore_heartbeat_age_s > shore_max_age_s):
        return Refusal(mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
                       "no shore heartbeat (the steering back-end's RC override would hide a lost shore link)")
    if fc.mission_items is not None and fc.mission_items <= 1:
        return Refusal(mavlink.MAV_RESULT_DENIED, "no mission")
    return None
