"""Ground-control library and command line: connection, telemetry, missions, commands, emergency stop, parameters.

The public names, importable from ``gcs`` (loaded on first use, so ``python -m gcs --help`` stays quick)::

    from gcs import Connection, Vehicle, load_mission, GcsError

    with Connection("udpout:127.0.0.1:14550") as conn:
        boat = Vehicle.wait(conn)
        boat.missions.upload(load_mission("lake.plan").items)

Each name lives in one capability module (``gcs.connection``, ``gcs.vehicle``, ``gcs.state``, ``gcs.commands``,
``gcs.estop``, ``gcs.mission_transfer``, ``gcs.params``, ``gcs.mission_files``, ``gcs.signing``, ``gcs.tlog``) and
the exceptions in ``gcs.errors``; ``tests/gcs/test_errors.py`` guards this list.
"""

from __future__ import annotations

import importlib

from gcs import errors as _errors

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
    "MissionTimeouts": "gcs.mission_transfer",
    "UploadReport": "gcs.mission_transfer",
    "ParamClient": "gcs.params",
    "ParamTimeouts": "gcs.params",
    "ParamValue": "gcs.params",
    "RoverMode": "gcs.modes",
    "MissionPlan": "gcs.mission_files",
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
