"""The systemd unit that starts one side of the stack at boot (``python -m stack install-service boat|shore``).

Pure: ``unit_settings`` turns a loaded deployment config and the install-time facts (interpreter, config file,
working directory, user) into ``UnitSettings``; ``render_unit`` turns those into the unit text. The CLI in
``stack.__main__`` does the I/O (checking the user, writing the file). The units in ``deploy/systemd/`` are this
template rendered for the example install (tests/stack/test_service.py keeps them equal).

Why each line is there:

- ``Restart=on-failure`` after ``RestartSec``, at most ``StartLimitBurst`` starts per ``StartLimitIntervalSec``:
  a companion computer that boots before the FC is powered retries every ready timeout, a crash loop stops. Exit 2
  is a bad config or command line, which a restart does not fix (``RestartPreventExitStatus``). RestartSteps= and
  RestartMaxDelaySec= (an exponential back-off) need systemd 254; Debian 12 / Raspberry Pi OS bookworm has 252.
- ``KillMode=mixed``: SIGTERM reaches the launcher only, which stops its parts newest first (each in a process
  group of its own, ``stack.supervisor``); whatever is left when ``TimeoutStopSec`` ends is SIGKILLed.
- ``BindsTo=`` / ``After=`` the serial device's unit (a FC on a UART, a radio on USB): the side starts once the
  device exists and stops when it goes; ``WantedBy=`` that device starts it again when a USB radio is plugged back.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import PurePosixPath

from stack.config import DeployConfig
from stack.parts import GROUPS, enabled
from stack.supervisor import PART_STOP_TIMEOUT_S

SIDES = ("boat", "shore")
#: the group that owns serial devices on Debian and Raspberry Pi OS
SERIAL_GROUP = "dialout"
RESTART_S = 5
START_LIMIT_INTERVAL_S = 600
START_LIMIT_BURST = 10
#: the launcher's exit code for a bad config or command line (``python -m stack`` uses it): no restart
EXIT_USAGE = 2
#: characters a path may hold in a unit file without quoting (no space, quote, backslash, ``%`` specifier, ``$``)
_PLAIN_PATH = re.compile(r"^/[\w@+=:,./-]*$")
_DESCRIPTIONS = {"boat": "USV boat side: MPC companion autopilot", "shore": "USV shore app"}


class UnitError(ValueError):
    """A setting the unit cannot carry; the message names it."""


@dataclass(frozen=True)
class UnitSettings:
    """Everything the unit says, as absolute paths and names."""

    side: str
    python: str  # the interpreter of the venv the stack is installed in
    config: str | None  # the deployment file; None: the built-in defaults
    working_dir: str  # relative paths of the config are from here, as when started by hand
    user: str
    group: str
    writable: tuple[str, ...]  # the only paths the service may write (state directory, shore database)
    serial_device: str | None  # the side's serial device, e.g. /dev/ttyAMA0
    parts: int  # how many processes the launcher runs (sizes the stop timeout)

    @property
    def name(self) -> str:
        return f"usv-{self.side}"

    @property
    def command(self) -> tuple[str, ...]:
        config = ("--config", self.config) if self.config is not None else ()
        return (self.python, "-m", "stack", self.side, *config)

    @property
    def stop_timeout_s(self) -> int:
        # each part: SIGTERM and a bounded wait, then SIGKILL and a bounded join of its output (supervisor.Part.stop)
        return int(self.parts * 2 * PART_STOP_TIMEOUT_S + 10)


def serial_device(connection: str) -> str | None:
    """The device of a serial connection string (``/dev/ttyAMA0,921600`` -> ``/dev/ttyAMA0``), else None."""
    if not connection.startswith("/dev/"):
        return None
    return connection.split(",", 1)[0]


def device_unit(path: str) -> str:
    """systemd's device unit for ``path`` (``systemd-escape --path --suffix=device``).

    >>> device_unit("/dev/serial/by-id/usb-FTDI_A1-if00-port0")
    'dev-serial-by\\\\x2did-usb\\\\x2dFTDI_A1\\\\x2dif00\\\\x2dport0.device'
    """
    parts = [p for p in path.split("/") if p]
    if not parts:
        raise UnitError(f"{path!r} is not a device path")
    escaped = "-".join("".join(_escape_char(c, i == 0 and j == 0) for j, c in enumerate(part))
                       for i, part in enumerate(parts))  # fmt: skip
    return escaped + ".device"


def _escape_char(char: str, first: bool) -> str:
    if (char.isascii() and (char.isalnum() or char in ":_.")) and not (first and char == "."):
        return char
    return "".join(f"\\x{byte:02x}" for byte in char.encode("utf-8"))


def _side_serial(config: DeployConfig, side: str) -> str | None:
    if side == "boat":  # the companion's wire to a real FC (the simulator's links are network addresses)
        use = not config.sim.enabled and config.companion.enabled
        return serial_device(config.vehicle.companion) if use else None
    return serial_device(config.vehicle.shore) if config.shore.enabled else None


def _absolute(base: str, path: str) -> str:
    p = PurePosixPath(path)
    return str(p if p.is_absolute() else PurePosixPath(base) / p)


def unit_settings(config: DeployConfig, side: str, *, python: str, config_path: str | None, working_dir: str,
                  user: str, group: str) -> UnitSettings:  # fmt: skip
    """The unit for ``side`` under ``config``; UnitError naming what it cannot carry."""
    if side not in SIDES:
        raise UnitError(f"side {side!r}: expected one of {', '.join(SIDES)}")
    parts = sum(enabled(config, name) for name in GROUPS[side])
    if parts == 0:
        raise UnitError(f"nothing to start: every part of {side!r} is disabled in the deployment config")
    state = _absolute(working_dir, config.stack.state_dir)
    writable = [state]
    if side == "shore":
        db_dir = _absolute(working_dir, str(config.shore_db.parent))
        if db_dir != state and not db_dir.startswith(state + "/"):
            writable.append(db_dir)
    settings = UnitSettings(side, python, config_path, working_dir, user, group, tuple(writable),
                            _side_serial(config, side), parts)  # fmt: skip
    paths = [("the interpreter", python), ("--config", config_path), ("the working directory", working_dir),
             ("the device", settings.serial_device), *(("a writable directory", w) for w in writable)]  # fmt: skip
    for what, path in paths:
        if path is not None and not _PLAIN_PATH.match(path):
            raise UnitError(f"{what} {path!r}: a unit file path must be absolute, without spaces, quotes, "
                            "backslashes, '%' or '$'; move it to such a path")  # fmt: skip
    for directory in writable:
        if any(directory == t or directory.startswith(t + "/") for t in ("/tmp", "/var/tmp")):
            raise UnitError(f"state directory {directory!r}: the service has a private /tmp (PrivateTmp), so what it "
                            "wrote there would vanish; set stack.state_dir (and shore.db) elsewhere")  # fmt: skip
    for what, name in (("user", user), ("group", group)):
        if not re.fullmatch(r"[a-z_][a-z0-9_-]*\$?", name):
            raise UnitError(f"{what} {name!r} is not a name systemd accepts")
    return settings


def render_unit(s: UnitSettings) -> str:
    """The unit file text."""
    after = ["network-online.target"]
    device_lines: list[str] = []
    wanted_by = ["multi-user.target"]
    if s.serial_device is not None:
        device = device_unit(s.serial_device)
        after.append(device)
        device_lines = [f"BindsTo={device}"]
        wanted_by.append(device)
    hardening = [
        "NoNewPrivileges=yes",
        "ProtectSystem=strict",
        f"ReadWritePaths={' '.join(s.writable)}",
        "ProtectHome=read-only",
        "PrivateTmp=yes",
        *([] if s.serial_device is not None else ["PrivateDevices=yes"]),  # a serial device must stay visible
        "ProtectKernelTunables=yes",
        "ProtectKernelModules=yes",
        "ProtectControlGroups=yes",
        "RestrictSUIDSGID=yes",
        "RestrictRealtime=yes",
        "LockPersonality=yes",
        "RestrictAddressFamilies=AF_UNIX AF_INET AF_INET6",
    ]
    lines = [
        f"# {s.name}.service: written by `python -m stack install-service {s.side}` (stack/service.py).",
        f"# Install: sudo cp {s.name}.service /etc/systemd/system/ && sudo systemctl daemon-reload "
        f"&& sudo systemctl enable --now {s.name}",
        f"# Logs: journalctl -u {s.name} -f",
        "",
        "[Unit]",
        f"Description={_DESCRIPTIONS[s.side]} (python -m stack {s.side})",
        "Wants=network-online.target",
        f"After={' '.join(after)}",
        *device_lines,
        f"StartLimitIntervalSec={START_LIMIT_INTERVAL_S}",
        f"StartLimitBurst={START_LIMIT_BURST}",
        "",
        "[Service]",
        "Type=exec",
        f"User={s.user}",
        f"Group={s.group}",
        f"SupplementaryGroups={SERIAL_GROUP}",
        f"WorkingDirectory={s.working_dir}",
        "Environment=PYTHONUNBUFFERED=1",
        f"ExecStart={' '.join(s.command)}",
        "Restart=on-failure",
        f"RestartSec={RESTART_S}",
        f"RestartPreventExitStatus={EXIT_USAGE}",
        "KillMode=mixed",
        "KillSignal=SIGTERM",
        f"TimeoutStopSec={s.stop_timeout_s}",
        # the shore's stop process (nice -5) and the boat's companion (SCHED_RR) take a higher CPU priority at start
        # (usvcore.priority); this capability is the only one the unit grants, and nothing in the unit runs as root
        "AmbientCapabilities=CAP_SYS_NICE",
        "CapabilityBoundingSet=CAP_SYS_NICE",
        "StandardOutput=journal",
        "StandardError=journal",
        f"SyslogIdentifier={s.name}",
        *hardening,
        "",
        "[Install]",
        f"WantedBy={' '.join(wanted_by)}",
    ]
    return "\n".join(lines) + "\n"


__all__ = ["SERIAL_GROUP", "SIDES", "UnitError", "UnitSettings", "device_unit", "render_unit", "serial_device",
           "unit_settings"]  # fmt: skip
