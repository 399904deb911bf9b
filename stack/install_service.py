"""``python -m stack install-service boat|shore``: check the user and the config, write the unit, say how to enable it.

The I/O around ``stack.service`` (which is pure): the interpreter is this process's (the venv the stack runs from),
the config and the working directory are made absolute, the user must exist and not be root. Bad input raises
``UnitError`` or ``ConfigError`` (one ``stack: error:`` line, exit 2); a unit that cannot be written exits 1.
"""

from __future__ import annotations

import grp
import os
import pwd
import sys
from collections.abc import Sequence
from pathlib import Path

from stack.config import DEFAULT_CONFIG_PATH, load_config
from stack.service import SERIAL_GROUP, SIDES, UnitError, UnitSettings, render_unit, unit_settings

PROG = "stack"


def _account(name: str | None) -> tuple[str, str, int]:
    """(user, primary group, uid) of ``name`` (default: whoever runs this); UnitError for a missing user or root."""
    try:
        entry = pwd.getpwuid(os.getuid()) if name is None else pwd.getpwnam(name)
    except KeyError:
        raise UnitError(f"--user {name!r}: no such user on this machine (make one: sudo useradd --create-home "
                        f"--groups {SERIAL_GROUP} {name})") from None  # fmt: skip
    if entry.pw_uid == 0:
        who = "you run this as root" if name is None else f"--user {name!r} is root"
        raise UnitError(f"{who}: the service runs as an unprivileged user; pass --user NAME")
    try:
        group = grp.getgrgid(entry.pw_gid).gr_name
    except KeyError:
        raise UnitError(f"user {entry.pw_name!r}: primary group {entry.pw_gid} has no name on this machine") from None
    try:
        grp.getgrnam(SERIAL_GROUP)
    except KeyError:
        raise UnitError(f"no group {SERIAL_GROUP!r} on this machine: the service needs it for the serial "
                        "devices") from None  # fmt: skip
    return entry.pw_name, group, entry.pw_uid


def install_service(side: str | None, config_arg: Path | None, overrides: Sequence[str], user: str | None,
                    out: Path) -> int:  # fmt: skip
    if side not in SIDES:
        raise UnitError(f"install-service {side!r}: expected one of {', '.join(SIDES)} "
                        "(python -m stack install-service boat --config deploy/my-boat.toml)")  # fmt: skip
    if overrides:
        raise UnitError("install-service takes no --set: the service reads only the config file, so put the "
                        "settings there")  # fmt: skip
    config_path = config_arg if config_arg is not None else (DEFAULT_CONFIG_PATH if DEFAULT_CONFIG_PATH.exists()
                                                              else None)  # fmt: skip
    config = load_config(config_path)
    name, group, uid = _account(user)
    settings = unit_settings(config, side, python=os.path.abspath(sys.executable),
                             config_path=None if config_path is None else str(config_path.resolve()),
                             working_dir=str(Path.cwd().resolve()), user=name, group=group)  # fmt: skip
    target = out.resolve() / f"{settings.name}.service"
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(target.name + ".tmp")
        tmp.write_text(render_unit(settings), encoding="utf-8")
        os.replace(tmp, target)
    except OSError as exc:
        print(f"{PROG}: error: cannot write {exc.filename or target}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    for line in _instructions(settings, target, uid, config.sim.enabled):
        print(line, flush=True)
    return 0


def _instructions(s: UnitSettings, target: Path, uid: int, simulated: bool) -> list[str]:
    lines = [f"{PROG}: wrote {target}", f"  runs     {' '.join(s.command)}",
             f"  as       {s.user} (groups {s.group}, {SERIAL_GROUP}) in {s.working_dir}"]  # fmt: skip
    if s.serial_device is not None:
        lines.append(f"  after    {s.serial_device} appears (and stops when it goes)")
    if simulated and s.side == "boat":
        lines.append("  note     this config runs the bundled simulator (sim.enabled = true), not a real FC")
    not_owned = [d for d in s.writable if not (os.path.isdir(d) and os.stat(d).st_uid == uid)]
    if not_owned:
        lines.append(f"  first    the service writes only {', '.join(s.writable)}: make "
                     f"{'them' if len(not_owned) > 1 else 'it'} {s.user}'s:")  # fmt: skip
        lines += [f"           sudo mkdir -p {d} && sudo chown -R {s.user}:{s.group} {d}" for d in not_owned]
    lines += [
        f"  enable   sudo cp {target} /etc/systemd/system/ && sudo systemctl daemon-reload && sudo systemctl "
        f"enable --now {s.name}",
        f"  watch    systemctl status {s.name}; journalctl -u {s.name} -f",
    ]
    return lines


__all__ = ["install_service"]
