"""The simulator's defaults that ``python -m sim --help`` shows, in a module that imports neither numpy nor pymavlink
(so that ``--help`` and a bad flag answer at once). Their modules import them from here: one source of truth."""

from __future__ import annotations

import os
from pathlib import Path

PROG = "usv-sim"
#: the line ``python -m sim`` prints once its links listen (``sim.process`` and the launcher wait for it)
READY_PREFIX = f"{PROG}: ready"
#: cap on a group (SRn_) stream's rate in wall time (Hz), used by ``sim.telemetry``
DEFAULT_MAX_WALL_HZ = 50.0
#: cap on a stream asked for by MAV_CMD_SET_MESSAGE_INTERVAL (Hz), used by ``sim.telemetry``
DEFAULT_MAX_REQUESTED_WALL_HZ = 1000.0
#: the mission upload's item re-request timer and retry count (``sim.mission_server``): ArduPilot asks again for
#: the item it waits for 1 s after its last request (MissionItemProtocol::update: 1000 ms plus the link's stream
#: slowdown, which only a filling radio buffer raises); 5 retries end a stalled upload after 6 s (ArduPilot: 8 s
#: after the last item it accepted)
DEFAULT_ITEM_TIMEOUT_S = 1.0
DEFAULT_MAX_RETRIES = 5


def default_params_path() -> Path:
    """``$XDG_STATE_HOME/usv-sim/params.json`` (``~/.local/state/...`` without XDG_STATE_HOME)."""
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")
    return Path(base) / "usv-sim" / "params.json"
