"""Ground-control library and command line: connection, telemetry, missions, commands, emergency stop, parameters.

The public names, importable from ``gcs`` (loaded on first use, so ``python -m gcs --help`` stays quick)::

    from gcs import Connection, Vehicle, load_mission, GcsError

    with Connection("udpout:127.0.0.1:14550") as conn:
        boat = Vehicle.wait(conn)
        boat.missions.upload(load_mission("lake.plan").items)

Each name lives in one capability module (``gcs.connection``, ``gcs.vehicle``, ``gcs.state``, ``gcs.commands``,
``gcs.estop``, ``gcs.mission_transfer``, ``gcs.mission_protocol``, ``gcs.params``, ``gcs.mission_files``,
``gcs.files.model``, ``gcs.signing``, ``gcs.tlog``) and the exceptions in ``gcs.errors``;
``tests/gcs/test_errors.py`` guards this list.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from gcs import errors as _errors

if TYPE_CHECKING:  # the same names, seen by type checkers (at run time ``__getattr__`` loads them on first use)
    from gcs.commands import CommandResult as CommandResult
    from gcs.commands import CommandTimeouts as CommandTimeouts
    from gcs.connection import Connection as Connection
    from gcs.connection import LinkState as LinkState
    from gcs.connection import VehicleLink as VehicleLink
    from gcs.errors import CommandDenied as CommandDenied
    from gcs.errors import CommandError as CommandError
    from gcs.errors import CommandTimeout as CommandTimeout
    from gcs.errors import CommandUnsupported as CommandUnsupported
    from gcs.errors import GcsError as GcsError
    from gcs.errors import LinkError as LinkError
    from gcs.errors import LinkLost as LinkLost
    from gcs.errors import LinkTimeout as LinkTimeout
    from gcs.errors import LogDownloadError as LogDownloadError
    from gcs.errors import MissionCancelled as MissionCancelled
    from gcs.errors import MissionError as MissionError
    from gcs.errors import MissionFileError as MissionFileError
    from gcs.errors import MissionRejected as MissionRejected
    from gcs.errors import MissionTransferTimeout as MissionTransferTimeout
    from gcs.errors import MissionVerifyFailed as MissionVerifyFailed
    from gcs.errors import ParamError as ParamError
    from gcs.errors import ParamRejected as ParamRejected
    from gcs.errors import ParamTimeout as ParamTimeout
    from gcs.errors import SigningKeyError as SigningKeyError
    from gcs.errors import SurveyError as SurveyError
    from gcs.estop import EmergencyStop as EmergencyStop
    from gcs.estop import EstopReport as EstopReport
    from gcs.files.model import MissionPlan as MissionPlan
    from gcs.mission_files import dump_mission as dump_mission
    from gcs.mission_files import load_mission as load_mission
    from gcs.mission_files import parse_mission as parse_mission
    from gcs.mission_files import save_mission as save_mission
    from gcs.mission_protocol import MissionTimeouts as MissionTimeouts
    from gcs.mission_transfer import MissionClient as MissionClient
    from gcs.mission_transfer import UploadReport as UploadReport
    from gcs.params import ParamClient as ParamClient
    from gcs.params import ParamTimeouts as ParamTimeouts
    from gcs.params import ParamValue as ParamValue
    from gcs.signing import load_signing_key as load_signing_key
    from gcs.state import StateTracker as StateTracker
    from gcs.state import VehicleState as VehicleState
    from gcs.tlog import TlogWriter as TlogWriter
    from gcs.tlog import read_tlog as read_tlog
    from gcs.vehicle import Vehicle as Vehicle
    from usvcore.rover_modes import RoverMode as RoverMode

_LAZY = {
    "Connection": "gcs.connection",
    "LinkState": "gcs.connection",
    "VehicleLink": "gcs.connection",
    "Vehicle": "gcs.vehicle",
    "StateTracker": "gcs.state",
    "VehicleState": "gcs.state",
    "CommandResult": "gcs.commands",
    "CommandTimeouts": "gcs.commands",
    "EmergencyStop": "gcs.estop",
    "EstopReport": "gcs.estop",
    "MissionClient": "gcs.mission_transfer",
    "MissionTimeouts": "gcs.mission_protocol",
    "UploadReport": "gcs.mission_transfer",
    "ParamClient": "gcs.params",
    "ParamTimeouts": "gcs.params",
    "ParamValue": "gcs.params",
    "RoverMode": "usvcore.rover_modes",
    "MissionPlan": "gcs.files.model",
    "load_mission": "gcs.mission_files",
    "save_mission": "gcs.mission_files",
    "parse_mission": "gcs.mission_files",
    "dump_mission": "gcs.mission_files",
    "load_signing_key": "gcs.signing",
    "TlogWriter": "gcs.tlog",
    "read_tlog": "gcs.tlog",
}

__all__ = sorted([*_LAZY, *(name for name in _errors.__all__ if name[0].isupper())])


def __getattr__(name: str) -> object:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
    elif name in __all__:
        value = getattr(_errors, name)
    else:
        raise AttributeError(f"module 'gcs' has no attribute {name!r}")
    globals()[name] = value  # once loaded, a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
