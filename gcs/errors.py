"""The ground-control library's exceptions: one family, caught broadly or precisely (httpx style).

::

    GcsError
    ├── LinkError                     the MAVLink link itself
    │   ├── LinkLost                  a vehicle that was heard stopped sending HEARTBEAT
    │   └── LinkTimeout               no vehicle heard at all within the time allowed
    ├── CommandError                  a COMMAND_LONG that did not succeed (carries the command name)
    │   ├── CommandDenied             the vehicle answered with a MAV_RESULT other than ACCEPTED (name in message)
    │   ├── CommandTimeout            no final COMMAND_ACK after every retry
    │   └── CommandUnsupported        the vehicle answered MAV_RESULT_UNSUPPORTED
    ├── MissionError                  a mission transfer that failed (item, MAV_MISSION_RESULT name, vehicle state)
    │   ├── MissionTransferTimeout    the vehicle stopped answering during the transfer
    │   ├── MissionRejected           the vehicle answered with a MISSION_ACK other than ACCEPTED
    │   ├── MissionCancelled          the caller cancelled; MAV_MISSION_OPERATION_CANCELLED was sent
    │   └── MissionVerifyFailed       the mission read back after an upload (or clear) differs from the one sent
    ├── ParamError                    a parameter read, set or fetch that did not succeed (names the parameter)
    │   ├── ParamTimeout              no PARAM_VALUE after every retry
    │   └── ParamRejected             the vehicle answered a PARAM_SET holding another value (``value``)
    ├── LogDownloadError              a log download (LOG_REQUEST_*) that did not complete (log id, bytes, why)
    ├── MissionFileError              a mission file that cannot be read ("file:line: field: reason")
    ├── SigningKeyError               a signing key file that cannot be used ("file: reason"; also a ValueError and
    │                                 a usvcore.signing.KeyFileError, what the shared key-file rules raise)
    └── SurveyError                   a survey that cannot be planned ("field: reason"; also a ValueError)

Every message names what was wrong; raw MAV_RESULT / MAV_MISSION_RESULT integers never reach users, only their
names from the MAVLink enums.
"""

from __future__ import annotations

from usvcore.signing_key import KeyFileError


def _enum_name(enum: str, value: int | str | None) -> str | None:
    """'MAV_RESULT_DENIED' for (MAV_RESULT, 2); a string is passed through; None stays None."""
    if value is None or isinstance(value, str):
        return value
    return _name_of(enum, value)


def _name_of(enum: str, value: int) -> str:
    # the dialect is imported here, when a name is wanted: at the top it cost every CLI's --help 0.1-0.15 s
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    entry = mavlink.enums[enum].get(int(value))
    return entry.name if entry is not None else f"{enum} {int(value)}"


def mav_result_name(result: int) -> str:
    """The MAV_RESULT enum name for ``result`` (e.g. 'MAV_RESULT_DENIED')."""
    return _name_of("MAV_RESULT", result)


def mission_result_name(result: int) -> str:
    """The MAV_MISSION_RESULT enum name for ``result`` (e.g. 'MAV_MISSION_INVALID_PARAM5_X')."""
    return _name_of("MAV_MISSION_RESULT", result)


class GcsError(Exception):
    """Base of every error the ground-control library raises."""


# --- link ---------------------------------------------------------------------------------------------------
class LinkError(GcsError):
    """The MAVLink link failed (could not open, or the vehicle is not heard)."""


class LinkLost(LinkError):
    """A vehicle that had been heard stopped sending HEARTBEAT."""


class LinkTimeout(LinkError):
    """No vehicle was heard within the time allowed."""


# --- commands -----------------------------------------------------------------------------------------------
class CommandError(GcsError):
    """A command did not succeed. ``command`` is its name (e.g. 'COMPONENT_ARM_DISARM')."""

    def __init__(self, command: str, message: str, *, result: str | None = None) -> None:
        self.command = command
        self.result = result  # MAV_RESULT name, when the vehicle answered
        super().__init__(f"{command}: {message}")


class CommandDenied(CommandError):
    """The vehicle answered with a final MAV_RESULT other than ACCEPTED."""

    def __init__(self, command: str, result: int | str, detail: str = "") -> None:
        name = _enum_name("MAV_RESULT", result)
        suffix = f" ({detail})" if detail else ""
        super().__init__(command, f"refused by vehicle: {name}{suffix}", result=name)


class CommandTimeout(CommandError):
    """No final COMMAND_ACK arrived after ``attempts`` sends."""

    def __init__(self, command: str, attempts: int, timeout_s: float, detail: str = "") -> None:
        self.attempts = attempts
        self.timeout_s = timeout_s
        suffix = f" ({detail})" if detail else ""
        super().__init__(command, f"no COMMAND_ACK after {attempts} attempts in {timeout_s:.1f} s{suffix}")


class CommandUnsupported(CommandError):
    """The vehicle does not support the command (it answered MAV_RESULT_UNSUPPORTED)."""

    def __init__(self, command: str, detail: str) -> None:
        super().__init__(command, f"unsupported: {detail}", result="MAV_RESULT_UNSUPPORTED")


# --- missions -----------------------------------------------------------------------------------------------
class MissionError(GcsError):
    """A mission transfer failed.

    ``item_seq`` is the item concerned (None when the failure is not about one item), ``result`` the
    MAV_MISSION_RESULT name (None if the vehicle never answered), ``vehicle_state`` says what the vehicle now holds
    (e.g. "vehicle keeps its previous mission").
    """

    def __init__(
        self, message: str, *, item_seq: int | None = None, result: int | str | None = None, vehicle_state: str = ""
    ) -> None:
        self.item_seq = item_seq
        self.result = _enum_name("MAV_MISSION_RESULT", result)
        self.vehicle_state = vehicle_state
        self.reason = message
        text = message
        if vehicle_state:
            text = f"{text}; {vehicle_state}"
        super().__init__(text)


class MissionTransferTimeout(MissionError):
    """The vehicle stopped answering during a mission transfer (after the spec's retries)."""


class MissionRejected(MissionError):
    """The vehicle answered with a MISSION_ACK other than MAV_MISSION_ACCEPTED."""


class MissionCancelled(MissionError):
    """The caller cancelled a transfer; MAV_MISSION_OPERATION_CANCELLED was sent to the vehicle."""


class MissionVerifyFailed(MissionError):
    """The mission read back after an upload differs from the one sent (``item_seq`` is the first difference)."""


# --- parameters ---------------------------------------------------------------------------------------------
class ParamError(GcsError):
    """A parameter operation failed. ``name`` is the parameter (None for a whole-table fetch)."""

    def __init__(self, name: str | None, message: str) -> None:
        self.name = name
        self.reason = message
        super().__init__(f"{name}: {message}" if name else message)


class ParamTimeout(ParamError):
    """No PARAM_VALUE answered the request after every retry."""


class ParamRejected(ParamError):
    """The vehicle answered a PARAM_SET holding another value than the one sent; ``value`` is what it holds."""

    def __init__(self, name: str, message: str, *, value: float) -> None:
        self.value = value
        super().__init__(name, message)


# --- log download -------------------------------------------------------------------------------------------
class LogDownloadError(GcsError):
    """A LOG_REQUEST_LIST or LOG_REQUEST_DATA left unanswered after every retry, or answered with other bytes."""


# --- files --------------------------------------------------------------------------------------------------
class MissionFileError(GcsError):
    """A mission file cannot be read or written. Message: ``file:line: field: reason`` (parts omitted if unknown)."""

    def __init__(self, path: str, line: int | None, field: str | None, reason: str) -> None:
        self.path = str(path)
        self.line = line
        self.field = field
        self.reason = reason
        where = self.path if line is None else f"{self.path}:{line}"
        text = f"{where}: {field}: {reason}" if field else f"{where}: {reason}"
        super().__init__(text)


# --- signing ------------------------------------------------------------------------------------------------
class SigningKeyError(GcsError, KeyFileError):
    """A signing key file that cannot be used. The message names the file and what is wrong (``source``, ``reason``);
    ``usvcore.signing.KeyFileError`` (a ValueError) is what the shared key-file rules raise, this its library kind."""


class SurveyError(GcsError, ValueError):
    """A survey that cannot be planned (``gcs.survey``). ``field`` names the input at fault (``spacing_m``,
    ``area.coordinates[0]``, ``turn_radius_m``, ``exclusions[1]`` ...); the message is ``"field: reason"``."""

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")


__all__ = [
    "CommandDenied",
    "CommandError",
    "CommandTimeout",
    "CommandUnsupported",
    "GcsError",
    "LinkError",
    "LinkLost",
    "LinkTimeout",
    "LogDownloadError",
    "MissionCancelled",
    "MissionError",
    "MissionFileError",
    "MissionRejected",
    "MissionTransferTimeout",
    "MissionVerifyFailed",
    "ParamError",
    "ParamRejected",
    "ParamTimeout",
    "SigningKeyError",
    "SurveyError",
    "mav_result_name",
    "mission_result_name",
]
