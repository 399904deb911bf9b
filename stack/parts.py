"""What each part of the stack is: the table the launcher starts from (command line, readiness, who provides it).

Pure: a ``DeployConfig`` in, ``PartSpec`` values out, no process started. ``supervisor`` runs them. A part whose
package is not in this checkout (the companion before ``autopilot/companion/`` exists, the shore app before
``web/__main__.py``) is named with what provides it, before anything is started.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from dataclasses import dataclass
from pathlib import Path

from autopilot.companion.process import READY_PREFIX as COMPANION_READY
from sim.cli_defaults import READY_PREFIX as SIM_READY
from stack.config import DeployConfig, listening_twin
from usvcore import companion_contract as contract

#: the system id the launcher's readiness probe uses: not a GCS id the FC watches, so it never feeds a failsafe
PROBE_SYSTEM_ID = 250
#: the order parts start in (they stop in reverse): the vehicle first, the shore app last
PART_ORDER = ("sim", "companion", "shore")
#: the parts each launcher command starts (those the config enables)
GROUPS = {"up": PART_ORDER, "boat": ("sim", "companion"), "shore": ("shore",)}


@dataclass(frozen=True)
class OutputReady:
    """Ready once ``text`` appears on the part's standard output."""

    text: str

    def describe(self) -> str:
        return f"its line {self.text!r}"


@dataclass(frozen=True)
class HeartbeatReady:
    """Ready once a HEARTBEAT from ``(system_id, component_id)`` of ``mav_type`` is heard through ``url``."""

    url: str
    system_id: int
    component_id: int
    mav_type: int
    signing_key: Path | None = None  # the probe signs with it (a signing FC drops an unsigned listener's frames)

    def describe(self) -> str:
        return f"a HEARTBEAT from component {self.system_id}/{self.component_id} on {self.url}"


@dataclass(frozen=True)
class HttpReady:
    """Ready once ``url`` answers HTTP with any status below 500."""

    url: str

    def describe(self) -> str:
        return f"an HTTP answer from {self.url}"


Readiness = OutputReady | HeartbeatReady | HttpReady


@dataclass(frozen=True)
class PartSpec:
    """One process of the stack: ``python -m <argv...>`` and how to tell it is answering."""

    name: str
    argv: tuple[str, ...]  # after the interpreter
    ready: Readiness
    module: str  # must be importable, else the part is missing from this checkout
    provided_by: str  # what brings it, for the missing-part message
    files: tuple[tuple[Path, str], ...] = ()  # files written before the start (path, text)
    dirs: tuple[Path, ...] = ()  # directories made before the start

    @property
    def command(self) -> list[str]:
        return [sys.executable, *self.argv]

    def missing(self) -> str | None:
        """Why this part cannot start from this checkout, or None."""
        try:
            found = importlib.util.find_spec(self.module) is not None
        except ImportError:
            found = False
        if found:
            return None
        words = self.argv[1:3] if len(self.argv) > 2 and not self.argv[2].startswith("-") else self.argv[1:2]
        shown = " ".join(["python -m", *words])
        return (f"{self.name}: `{shown}` is not available in this checkout (no module {self.module}); it comes "
                f"with {self.provided_by}")  # fmt: skip


class PartUnavailable(RuntimeError):
    """A part the command needs is not in this checkout; the message says which and what provides it."""


def toml_value(value: bool | int | float | str) -> str:
    """``value`` as a TOML literal, the form ``--set KEY=VALUE`` of the simulator and the companion reads."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return json.dumps(value) if isinstance(value, str) else repr(value)


def _set_args(table: dict) -> list[str]:
    args: list[str] = []
    for key, value in table.items():
        args += ["--set", f"{key}={toml_value(value)}"]
    return args


def _signing_args(config: DeployConfig) -> list[str]:
    """``--signing-key FILE`` (a path: the key never appears on a command line) or nothing when unsigned."""
    path = config.signing_key_path
    return [] if path is None else ["--signing-key", str(path)]


def sim_spec(config: DeployConfig) -> PartSpec:
    sim = config.sim
    params_path = config.state_dir / "sim-params.json"
    radio = f",radio={sim.shore_radio}" if sim.shore_radio else ""  # the shore link through a simulated radio
    argv = ["-m", "sim", "--speedup", f"{sim.speedup:g}", "--seed", str(sim.seed), "--params", str(params_path),
            "--link", listening_twin("vehicle.shore", config.vehicle.shore) + radio,
            "--link", listening_twin("vehicle.companion", config.vehicle.companion),
            "--set", f"vessel.model={toml_value(sim.model)}"]  # fmt: skip
    if sim.home is not None:
        argv += [f"--home={sim.home[0]!r},{sim.home[1]!r}"]  # one word: a southern latitude is not an option
    if sim.truth_hz > 0:
        argv += ["--truth-hz", f"{sim.truth_hz:g}"]
    argv += _set_args(dict(sim.settings))
    argv += _signing_args(config)
    params = {"SYSID_MYGCS": config.vehicle.gcs_system_id, **sim.params}
    params_text = json.dumps({"version": 1, "params": params}, indent=1, sort_keys=True) + "\n"
    return PartSpec("sim", tuple(argv), OutputReady(SIM_READY), "sim.__main__", "the simulator (sim/)",
                    files=((params_path, params_text),))  # fmt: skip


def companion_log_dir(config: DeployConfig) -> Path:
    """Where the stack's companion writes its engagement logs (``stack boat logs push`` sends them from there)."""
    return config.state_dir / "companion"


def companion_spec(config: DeployConfig) -> PartSpec:
    c = config.companion
    argv = ["-m", "autopilot", "run", "--fc", config.vehicle.companion, "--backend", c.backend,
            "--log-dir", str(companion_log_dir(config))]  # fmt: skip
    if c.config:
        argv += ["--config", c.config]
    argv += _set_args(dict(c.settings))
    argv += _signing_args(config)
    if not config.sim.enabled:  # on the boat, its computer to itself: real-time scheduling (autopilot.companion.cli)
        argv.append("--realtime")
    if config.sim.enabled:  # the simulator also serves the shore address: hear the companion there
        ready: Readiness = HeartbeatReady(config.vehicle.shore, config.vehicle.system_id, contract.COMPONENT_ID,
                                          contract.HEARTBEAT_TYPE, config.signing_key_path)  # fmt: skip
    else:  # on the boat the shore link is the radio's far end: the companion's own word that it listens
        ready = OutputReady(COMPANION_READY)
    return PartSpec("companion", tuple(argv), ready, "autopilot.companion",
                    "the companion autopilot (issue 9, autopilot/companion/)",
                    dirs=(companion_log_dir(config),))  # fmt: skip


def shore_spec(config: DeployConfig) -> PartSpec:
    s = config.shore
    argv = ["-m", "web", "--vehicle", config.vehicle.shore, "--host", s.host, "--port", str(s.port),
            "--stop-port", str(s.stop_port),
            "--db", str(config.shore_db)]  # fmt: skip
    if s.config:
        argv += ["--config", s.config]
    argv += _signing_args(config)
    return PartSpec("shore", tuple(argv), HttpReady(config.shore_url + "/"), "web.__main__",
                    "the shore app (issue 10, web/)", dirs=(config.shore_db.parent,))  # fmt: skip


_BUILDERS = {"sim": sim_spec, "companion": companion_spec, "shore": shore_spec}


def enabled(config: DeployConfig, name: str) -> bool:
    return bool(getattr(config, name).enabled)


def plan(config: DeployConfig, group: str) -> list[PartSpec]:
    """The parts ``group`` starts under ``config``, in start order; PartUnavailable naming every missing one."""
    if group not in GROUPS:
        raise ValueError(f"unknown group {group!r}; one of {', '.join(GROUPS)}")
    specs = [_BUILDERS[name](config) for name in GROUPS[group] if enabled(config, name)]
    if not specs:
        raise PartUnavailable(f"nothing to start: every part of {group!r} is disabled in the deployment config")
    missing = [why for spec in specs if (why := spec.missing()) is not None]
    if missing:
        raise PartUnavailable("; ".join(missing) + ". Disable it in the deployment config (e.g. --set "
                              "companion.enabled=false) to run the rest.")  # fmt: skip
    return specs


__all__ = [
    "GROUPS", "HeartbeatReady", "HttpReady", "OutputReady", "PART_ORDER",
    "PartSpec", "PartUnavailable", "PROBE_SYSTEM_ID", "Readiness", "companion_spec", "plan", "shore_spec",
    "sim_spec",
]  # fmt: skip
