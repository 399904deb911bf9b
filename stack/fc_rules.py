"""What an ArduPilot Rover flight controller must be set to for this stack, as rules over its parameter table.

Pure: parameter values (name -> number, as PARAM_VALUE carries them) and what the deployment expects in, a list of
``Finding`` out. ``stack.check_fc`` reads the table from a vehicle and prints the findings. The facts are
ArduPilot Rover's (its parameter documentation; docs/design/ardupilot.md):

- SYSID_MYGCS (``MAV_GCS_SYSID`` in newer firmware): the one system id whose HEARTBEATs feed the GCS failsafe
  and whose RC_CHANNELS_OVERRIDE / MANUAL_CONTROL are obeyed. It must be the shore app's id, or the failsafe
  watches nobody and the shore app cannot take the sticks.
- FS_GCS_ENABLE (0 off, 1 on, 2 on but continue an AUTO mission), FS_TIMEOUT (s), FS_ACTION (0 nothing, 1 RTL,
  2 Hold, 3 SmartRTL or RTL, 4 SmartRTL or Hold): what a boat does when the shore link dies.
- FENCE_ENABLE (0 off, Rover's default), FENCE_ACTION (0 report only, 1 RTL or Hold, 2 Hold, 3 SmartRTL or RTL or
  Hold, 4 SmartRTL or Hold, 5 Terminate, 6 Loiter or Hold): whether the fence uploaded with a plan is enforced, and
  how (docs/design/ardupilot.md#geofence). A fence is the crew's choice: these are warnings, never errors.
- RC_OVERRIDE_TIME (s; 0 disables overrides, -1 never times out): how long the last rudder of a dead companion
  stays on the steering back-end.
- GUIDED (yaw-rate back-end): SET_ATTITUDE_TARGET's thrust is a fraction of WP_SPEED (CRUISE_SPEED when 0), so
  one of them must be positive, and CRUISE_THROTTLE must be set for the speed loop's feed-forward; the target
  times out after 3 s by itself (not a parameter), which is the hold the stack relies on when the companion dies.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass

#: newer ArduPilot renamed SYSID_MYGCS; either name is accepted
GCS_ID_NAMES = ("SYSID_MYGCS", "MAV_GCS_SYSID")
#: a shore link silent longer than this leaves the boat unwatched for too long (s)
MAX_FS_TIMEOUT_S = 10.0
#: an RC override a dead companion leaves behind should not steer for longer than this (s)
MAX_RC_OVERRIDE_TIME_S = 3.0
FS_ACTIONS = {0: "nothing", 1: "RTL", 2: "Hold", 3: "SmartRTL or RTL", 4: "SmartRTL or Hold"}
FRAME_CLASS_BOAT = 2
FENCE_ACTIONS = {0: "report only", 1: "RTL (or Hold)", 2: "Hold", 3: "SmartRTL (or RTL, or Hold)",
                 4: "SmartRTL (or Hold)", 5: "disarm (Terminate)", 6: "Loiter (or Hold)"}  # fmt: skip


class RuleSeverity(enum.Enum):
    ERROR = "error"  # the stack is unsafe or will not work: fix before the water
    WARNING = "warning"  # works, but not as this deployment intends
    OK = "ok"


@dataclass(frozen=True)
class Finding:
    severity: RuleSeverity
    param: str
    value: float | None  # None: the FC does not have the parameter
    message: str

    def __str__(self) -> str:
        shown = "absent" if self.value is None else f"{self.value:g}"
        return f"{self.severity.value:7s} {self.param} = {shown}: {self.message}"


@dataclass(frozen=True)
class Expectations:
    """What the deployment expects of the FC (from its config)."""

    system_id: int
    gcs_system_id: int
    backend: str  # "yaw-rate" or "steering"


def signing_finding(fc_signs: bool, key_fingerprint: str | None, signing_on: bool = True) -> Finding:
    """Whether the FC's frames carry signatures our key checks (``fc_signs``), against whether this deployment
    signs (``signing_on``) and with which key (``key_fingerprint``, None when it has none yet)."""
    if signing_on and key_fingerprint is None:
        return Finding(RuleSeverity.ERROR, "signing", 0.0, "stack.signing is on but there is no key yet: the stack's "
                       "first run makes one, `check-fc --setup-signing` makes and installs it")  # fmt: skip
    if key_fingerprint is None:
        if fc_signs:
            return Finding(RuleSeverity.WARNING, "signing", 1.0, "the FC signs but stack.signing = false")
        return Finding(RuleSeverity.WARNING, "signing", 0.0, "MAVLink links UNSIGNED: anyone on the radio can command "
                       "the boat (stack.signing = false)")  # fmt: skip
    if fc_signs:
        return Finding(RuleSeverity.OK, "signing", 1.0, f"the FC signs with this deployment's key ({key_fingerprint})")
    return Finding(RuleSeverity.ERROR, "signing", 0.0, f"the FC's frames are not signed with this deployment's key "
                   f"({key_fingerprint}): it has no key (it obeys anyone on the radio) or another one (it ignores "
                   "the shore app); install the key with `python -m stack check-fc --setup-signing`")  # fmt: skip


def check_params(params: Mapping[str, float], expect: Expectations) -> list[Finding]:
    """Every rule's finding for this parameter table (errors first)."""
    findings = [
        *_system_ids(params, expect),
        *_gcs_failsafe(params),
        *(_rc_override(params) if expect.backend == "steering" else _guided(params)),
        *_frame(params),
        *_arming(params),
        *_fence(params),
    ]
    order = {RuleSeverity.ERROR: 0, RuleSeverity.WARNING: 1, RuleSeverity.OK: 2}
    return sorted(findings, key=lambda f: order[f.severity])


def has_errors(findings: list[Finding]) -> bool:
    return any(f.severity is RuleSeverity.ERROR for f in findings)


def _system_ids(params: Mapping[str, float], expect: Expectations) -> list[Finding]:
    out = []
    this = params.get("SYSID_THISMAV")
    if this is not None and int(this) != expect.system_id:
        out.append(Finding(RuleSeverity.ERROR, "SYSID_THISMAV", this, f"the deployment expects system "
                           f"{expect.system_id} (vehicle.system_id); the companion and the shore app address "
                           "that id"))  # fmt: skip
    elif this is not None:
        out.append(Finding(RuleSeverity.OK, "SYSID_THISMAV", this, "matches vehicle.system_id"))
    name = next((n for n in GCS_ID_NAMES if n in params), None)
    if name is None:
        out.append(Finding(RuleSeverity.ERROR, GCS_ID_NAMES[0], None, "not reported: cannot tell whose heartbeat feeds "
                           "the GCS failsafe"))  # fmt: skip
    elif int(params[name]) != expect.gcs_system_id:
        out.append(Finding(RuleSeverity.ERROR, name, params[name], f"must be the shore app's system id "
                           f"{expect.gcs_system_id} (vehicle.gcs_system_id): only that id's HEARTBEATs feed the GCS "
                           "failsafe and only its RC override is obeyed"))  # fmt: skip
    else:
        out.append(Finding(RuleSeverity.OK, name, params[name], "the shore app's system id"))
    return out


def _gcs_failsafe(params: Mapping[str, float]) -> list[Finding]:
    enable = params.get("FS_GCS_ENABLE")
    if enable is None:
        return [Finding(RuleSeverity.ERROR, "FS_GCS_ENABLE", None, "not reported: is this ArduPilot Rover?")]
    if int(enable) == 0:
        return [Finding(RuleSeverity.ERROR, "FS_GCS_ENABLE", enable, "GCS failsafe off: a dead shore app or radio "
                        "leaves the boat running; set 1 (or 2 to finish AUTO missions)")]  # fmt: skip
    out = [Finding(RuleSeverity.OK, "FS_GCS_ENABLE", enable,
                   "on" if int(enable) == 1 else "on; an AUTO mission continues, GUIDED and MANUAL fail safe")]
    timeout = params.get("FS_TIMEOUT")
    if timeout is None:
        out.append(Finding(RuleSeverity.WARNING, "FS_TIMEOUT", None, "not reported: the failsafe delay is unknown"))
    elif timeout > MAX_FS_TIMEOUT_S:
        out.append(Finding(RuleSeverity.WARNING, "FS_TIMEOUT", timeout, f"the boat runs {timeout:g} s unwatched after "
                           f"the shore link dies; {MAX_FS_TIMEOUT_S:g} s or less is usual"))  # fmt: skip
    else:
        out.append(Finding(RuleSeverity.OK, "FS_TIMEOUT", timeout, f"failsafe after {timeout:g} s of silence"))
    action = params.get("FS_ACTION")
    if action is None:
        out.append(Finding(RuleSeverity.ERROR, "FS_ACTION", None, "not reported: what the failsafe does is unknown"))
    elif int(action) == 0:
        out.append(Finding(RuleSeverity.ERROR, "FS_ACTION", action, "failsafe does nothing: set 2 (Hold) or 1 (RTL)"))
    elif int(action) not in FS_ACTIONS:
        out.append(Finding(RuleSeverity.WARNING, "FS_ACTION", action, "not an action this check knows (1-4)"))
    else:
        out.append(Finding(RuleSeverity.OK, "FS_ACTION", action, f"the failsafe switches to {FS_ACTIONS[int(action)]}"))
    return out


def _rc_override(params: Mapping[str, float]) -> list[Finding]:
    timeout = params.get("RC_OVERRIDE_TIME")
    if timeout is None:
        return [Finding(RuleSeverity.WARNING, "RC_OVERRIDE_TIME", None,
                        "not reported: ArduPilot's default 3 s assumed")]  # fmt: skip
    if timeout == 0:
        return [Finding(RuleSeverity.ERROR, "RC_OVERRIDE_TIME", timeout, "0 disables RC override: the steering "
                        "back-end cannot steer; set 1-3 s")]  # fmt: skip
    if timeout < 0:
        return [Finding(RuleSeverity.ERROR, "RC_OVERRIDE_TIME", timeout, "overrides never time out: a dead companion's "
                        "last rudder stays on; set 1-3 s")]  # fmt: skip
    if timeout > MAX_RC_OVERRIDE_TIME_S:
        return [Finding(RuleSeverity.WARNING, "RC_OVERRIDE_TIME", timeout, f"a dead companion's last rudder stays on "
                        f"for {timeout:g} s; {MAX_RC_OVERRIDE_TIME_S:g} s or less is safer")]  # fmt: skip
    return [Finding(RuleSeverity.OK, "RC_OVERRIDE_TIME", timeout, f"a dead companion's rudder is released after "
                    f"{timeout:g} s")]  # fmt: skip


def _guided(params: Mapping[str, float]) -> list[Finding]:
    wp, cruise = params.get("WP_SPEED"), params.get("CRUISE_SPEED")
    out = []
    if wp is None and cruise is None:
        out.append(Finding(RuleSeverity.ERROR, "CRUISE_SPEED", None, "neither WP_SPEED nor CRUISE_SPEED reported: "
                           "GUIDED's thrust is a fraction of them"))  # fmt: skip
    elif not (wp or 0) > 0 and not (cruise or 0) > 0:
        out.append(Finding(RuleSeverity.ERROR, "CRUISE_SPEED", cruise, "WP_SPEED and CRUISE_SPEED are both 0: GUIDED's "
                           "thrust (a fraction of them) moves nothing"))  # fmt: skip
    else:
        speed = wp if (wp or 0) > 0 else cruise
        name = "WP_SPEED" if (wp or 0) > 0 else "CRUISE_SPEED"
        out.append(Finding(RuleSeverity.OK, name, speed, f"GUIDED thrust 1.0 = {speed:g} m/s"))
    throttle = params.get("CRUISE_THROTTLE")
    if throttle is not None and not throttle > 0:
        out.append(Finding(RuleSeverity.ERROR, "CRUISE_THROTTLE", throttle, "0: the speed controller has no "
                           "feed-forward; set the throttle % that gives CRUISE_SPEED"))  # fmt: skip
    return out


def _fence(params: Mapping[str, float]) -> list[Finding]:
    enable = params.get("FENCE_ENABLE")
    if enable is None:
        return []  # firmware built without a fence
    if int(enable) == 0:
        return [Finding(RuleSeverity.WARNING, "FENCE_ENABLE", enable, "fence off: a fence uploaded with a plan is not "
                        "enforced; set 1 (the page's Fence on switches it on until the next boot)")]  # fmt: skip
    out = [Finding(RuleSeverity.OK, "FENCE_ENABLE", enable, "the uploaded fence is enforced")]
    action = params.get("FENCE_ACTION")
    if action is None:
        out.append(Finding(RuleSeverity.WARNING, "FENCE_ACTION", None, "not reported: what a breach does is unknown"))
    elif int(action) == 0:
        out.append(Finding(RuleSeverity.WARNING, "FENCE_ACTION", action, "report only: a breach is reported and the "
                           "boat carries on; set 2 (Hold) or 1 (RTL)"))  # fmt: skip
    elif int(action) not in FENCE_ACTIONS:
        out.append(Finding(RuleSeverity.WARNING, "FENCE_ACTION", action, "not an action this check knows (0-6)"))
    else:
        does = "disarms the boat" if int(action) == 5 else f"switches to {FENCE_ACTIONS[int(action)]}"
        out.append(Finding(RuleSeverity.OK, "FENCE_ACTION", action, f"a breach {does}"))
    return out


def _frame(params: Mapping[str, float]) -> list[Finding]:
    frame = params.get("FRAME_CLASS")
    if frame is None:
        return []  # the bundled simulator is a boat and has no FRAME_CLASS
    if int(frame) != FRAME_CLASS_BOAT:
        return [Finding(RuleSeverity.WARNING, "FRAME_CLASS", frame, "not 2 (boat): Rover then drives as a car "
                        "(no pivot at zero speed, other failsafe defaults)")]  # fmt: skip
    return [Finding(RuleSeverity.OK, "FRAME_CLASS", frame, "boat")]


def _arming(params: Mapping[str, float]) -> list[Finding]:
    check = params.get("ARMING_CHECK")
    if check is not None and int(check) == 0:
        return [Finding(RuleSeverity.WARNING, "ARMING_CHECK", check, "pre-arm checks off: the boat arms without a GPS "
                        "fix, which GUIDED and the companion need")]  # fmt: skip
    return []


__all__ = ["Expectations", "Finding", "RuleSeverity", "check_params", "has_errors"]
