"""``python -m stack``: the whole system in one command (``make run``).

Commands (default ``up``):
  up        the simulator (or nothing, for a real FC), the companion and the shore app, wired together
  boat      the boat side alone: the simulator or a real FC's companion (on the boat's computer)
  boat logs push  send the companion's engagement logs not yet sent to the shore app (--shore URL, --token
            TOKEN or $USV_SHORE_TOKEN: an operator's API token)
  shore     the shore app alone (on the shore laptop)
  check-fc  read the flight controller's parameters and say what is wrong for this deployment
            (--setup-signing: first install the deployment's MAVLink 2 signing key on it)
  rotate-key  make a new signing key (a running simulator stack restarts with it; a real FC then needs
            check-fc --setup-signing)
  install-service boat|shore  write the systemd unit that starts that side at boot (this venv, this config)

Options: ``--config FILE`` (default deploy/sim.toml), ``--set section.key=value`` (repeatable). The launcher
waits until each part answers, prints the shore app's address and the first-run login, and on Ctrl-C or SIGTERM
stops every part (process groups, newest first) and exits 0. A part that cannot start, does not answer in time or
exits stops the rest: exit 1 with its last output. A bad command line or config: one ``stack: error:`` line, exit 2.
"""

from __future__ import annotations

import argparse
import re
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

from gcs.errors import SigningKeyError
from stack.config import ConfigError, DeployConfig, load_config
from stack.logs_push import TOKEN_ENV
from stack.parts import GROUPS, PartUnavailable, plan
from stack.service import EXIT_USAGE, UnitError
from stack.signing import UNSIGNED_WARNING, KeyWatch, SigningState, prepare, previous_path, rotate
from stack.supervisor import PartFailed, Stack

PROG = "stack"
EXIT_FAILED = 1
COMMANDS = (*GROUPS, "check-fc", "rotate-key", "install-service")
#: how often a running stack looks whether its signing key file was replaced (stack rotate-key)
_KEY_CHECK_S = 1.0
#: lines of the shore app's output that tell a first user how to log in (repeated in the ready banner)
_LOGIN_LINE = re.compile(r"first[- ]run|admin account", re.IGNORECASE)
#: what the banner says when the shore app printed no first-run token (its database already has a user)
_KNOWN_USERS = "log in with an account made earlier (the first run prints a one-time token for the admin)"


class UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=f"python -m {PROG}", description=__doc__.split("\n\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n\n")[1])  # fmt: skip
    p.add_argument("command", nargs="?", default="up", choices=COMMANDS, help="what to run (default up)")
    p.add_argument("side", nargs="?", default=None, help="install-service: boat or shore; boat: logs")
    p.add_argument("action", nargs="?", default=None, help="boat logs: push")
    p.add_argument("--config", type=Path, default=None, help="deployment TOML (default deploy/sim.toml)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="config override, e.g. shore.port=8080 or sim.speedup=10 (repeatable)")  # fmt: skip
    p.add_argument("--fc", default=None, metavar="CONNECTION",
                   help="check-fc: the flight controller to read (default: vehicle.shore of the config)")
    p.add_argument("--timeout", type=float, default=10.0,
                   help="check-fc: seconds to wait for the FC; logs push: for each answer (default 10)")
    p.add_argument("--shore", default=None, metavar="URL",
                   help="logs push: the shore app (default: the config's, http://shore.host:shore.port)")
    p.add_argument("--token", default=None, help=f"logs push: an operator's API token (default ${TOKEN_ENV})")
    p.add_argument("--setup-signing", action="store_true",
                   help="check-fc: install the deployment's signing key on the FC first (SETUP_SIGNING; disarmed)")
    p.add_argument("--user", default=None, help="install-service: the unprivileged user it runs as (default: you)")
    p.add_argument("--out", type=Path, default=Path("."), help="install-service: where to write the unit (default .)")
    return p


class _Echo:
    """Lines from every part's output threads, printed whole and in order of arrival."""

    def __init__(self) -> None:
        self._lock = threading.Lock()

    def __call__(self, line: str) -> None:
        with self._lock:
            print(line, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        if args.command == "install-service":
            from stack.install_service import install_service

            return install_service(args.side, args.config, args.set, args.user, args.out)
        if args.command == "boat" and args.side == "logs":
            return _logs_push(args)
        if args.action is not None or args.shore is not None or args.token is not None:
            raise UsageError("--shore, --token and a third word are for `boat logs push` only")
        if args.side is not None or args.user is not None:
            raise UsageError(f"unexpected {args.side or '--user'!r}: a side and --user are for install-service only")
        config = load_config(args.config, args.set)
        if args.setup_signing and args.command != "check-fc":
            raise UsageError("--setup-signing goes with check-fc")
        if args.command == "check-fc":
            return _check_fc(config, args.fc, args.timeout, args.setup_signing)
        if args.command == "rotate-key":
            return _rotate_key(config)
        return _run(config, args.command)
    except (UsageError, ConfigError, UnitError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE
    except SigningKeyError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_FAILED


def _logs_push(args: argparse.Namespace) -> int:
    import os
    from urllib.parse import urlsplit

    from stack.logs_push import PushStopped, push
    from stack.parts import companion_log_dir

    if args.action != "push":
        raise UsageError(f"{' '.join(['boat logs', *filter(None, [args.action])])}: expected `boat logs push`")
    config = load_config(args.config, args.set)
    shore = args.shore or config.shore_url
    if urlsplit(shore).scheme not in ("http", "https") or not urlsplit(shore).netloc:
        raise UsageError(f"--shore {shore!r}: expected http://HOST:PORT")
    token = args.token or os.environ.get(TOKEN_ENV, "")
    if not token.strip():
        raise UsageError(f"no API token: pass --token TOKEN or set {TOKEN_ENV} (an operator's, from the page)")
    if not 0 < args.timeout <= 600:
        raise UsageError(f"--timeout {args.timeout!r}: expected seconds in (0, 600]")
    log_dir = companion_log_dir(config)

    def say(line: str) -> None:
        print(f"{PROG}: {line}", file=sys.stderr if line.startswith(("error", "warning")) else sys.stdout, flush=True)

    try:
        outcome = push(log_dir, shore, token.strip(), config.vehicle.system_id, args.timeout, say)
    except PushStopped as exc:
        say(f"error: {exc}")
        return EXIT_FAILED
    say(f"{outcome.sent} log(s) sent, {outcome.already} the shore had already, {outcome.failed} not sent "
        f"({log_dir} -> {shore})")  # fmt: skip
    return EXIT_FAILED if outcome.failed else 0


def _rotate_key(config: DeployConfig) -> int:
    old, new = rotate(config)
    print(f"{PROG}: new signing key {new.path} (fingerprint {new.fingerprint}; the old one was "
          f"{old or 'none'}, kept as {previous_path(new.path).name})", flush=True)  # fmt: skip
    if config.sim.enabled:
        print(f"{PROG}: a running simulator stack restarts with it within a few seconds; the next start uses it",
              flush=True)  # fmt: skip
    else:
        print(f"{PROG}: the flight controller still holds the old key: run `python -m {PROG} check-fc "
              "--setup-signing` with it disarmed, copy the new key file to the other machine, then restart the "
              "stack on both", flush=True)  # fmt: skip
    return 0


def _check_fc(config: DeployConfig, url: str | None, timeout_s: float, setup: bool = False) -> int:
    from gcs.signing import load_signing_key
    from stack.check_fc import FcUnreadable, check_fc, setup_signing
    from stack.config import check_connection
    from stack.fc_rules import Expectations, RuleSeverity, has_errors

    if not 0 < timeout_s <= 600:
        raise UsageError(f"--timeout {timeout_s!r}: expected seconds in (0, 600]")
    url = check_connection("--fc", url) if url is not None else config.vehicle.shore
    expect = Expectations(config.vehicle.system_id, config.vehicle.gcs_system_id, config.companion.backend)
    path = config.signing_key_path
    if setup and path is None:
        raise UsageError("--setup-signing: signing is off (stack.signing = false)")
    state = prepare(config, may_make=setup) if path is not None and (setup or path.exists()) else None
    for line in state.lines() if state is not None else ():
        print(f"{PROG}: {line}", flush=True)
    if path is not None and state is None:
        print(f"{PROG}: no signing key yet ({path}): the stack's first run makes one", flush=True)
    key = None if state is None else load_signing_key(state.path)
    try:
        if setup and key is not None:
            previous = previous_path(state.path) if state is not None else None
            old = (load_signing_key(previous),) if previous is not None and previous.exists() else ()
            print(f"{PROG}: installing the signing key on vehicle {expect.system_id} on {url} (SETUP_SIGNING)",
                  flush=True)  # fmt: skip
            print(f"{PROG}: {setup_signing(url, expect.system_id, key, old, timeout_s)}", flush=True)
        print(f"{PROG}: reading the parameters of vehicle {expect.system_id} on {url} "
              f"(companion back-end {expect.backend})", flush=True)  # fmt: skip
        findings = check_fc(url, expect, timeout_s, signing_key=key,
                            key_fingerprint=None if state is None else state.fingerprint,
                            signing_on=path is not None)  # fmt: skip
    except FcUnreadable as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_FAILED
    for finding in findings:
        print(finding, flush=True)
    errors = sum(f.severity is RuleSeverity.ERROR for f in findings)
    warnings = sum(f.severity is RuleSeverity.WARNING for f in findings)
    print(f"{PROG}: {errors} error(s), {warnings} warning(s)", flush=True)
    return EXIT_FAILED if has_errors(findings) else 0


def _run(config: DeployConfig, group: str) -> int:
    echo = _Echo()
    try:
        specs = plan(config, group)
    except PartUnavailable as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_FAILED
    # the shore laptop of a real boat must be given the boat's key: it would not speak to the FC with its own
    signing = prepare(config, may_make=group != "shore" or config.sim.enabled)
    if signing is None:
        print(f"{PROG}: WARNING: {UNSIGNED_WARNING} (stack.signing = false)", file=sys.stderr, flush=True)
    for line in signing.lines() if signing is not None else ():
        echo(f"{PROG}: {line}")
    watch = KeyWatch(signing.path) if signing is not None else None
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        stop.set()

    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, on_signal)
    stack = Stack(echo)
    try:
        try:
            stack.start(specs, config.stack.ready_timeout_s, stop)
        except PartFailed as exc:
            if stop.is_set():
                echo(f"{PROG}: stopped while starting")
                return 0
            print(f"{PROG}: error: {exc}", file=sys.stderr, flush=True)
            return EXIT_FAILED
        echo(_banner(config, stack, signing))
        next_key_check = time.monotonic() + _KEY_CHECK_S
        while not stop.wait(0.2):
            gone = stack.exited()
            if gone is not None:
                print(f"{PROG}: error: {gone.name} exited with code {gone.poll()}; stopping the rest\n{gone.tail()}",
                      file=sys.stderr, flush=True)  # fmt: skip
                return EXIT_FAILED
            if watch is not None and time.monotonic() >= next_key_check:
                next_key_check = time.monotonic() + _KEY_CHECK_S
                changed = watch.changed()
                if changed is not None:
                    try:
                        _key_changed(config, stack, changed, echo, stop)
                    except PartFailed as exc:
                        print(f"{PROG}: error: {exc}", file=sys.stderr, flush=True)
                        return EXIT_FAILED
        echo(f"{PROG}: stopping")
        return 0
    finally:
        stack.stop()
        if stack.stopped:
            echo(f"{PROG}: stopped " + ", ".join(f"{name} ({describe_exit(code)})"
                                                  for name, code in stack.stopped.items()))  # fmt: skip


def describe_exit(code: int) -> str:
    """``exit N``, or the signal that ended the process (uvicorn re-raises the SIGTERM it shut down on)."""
    if code >= 0:
        return f"exit {code}"
    try:
        return signal.Signals(-code).name
    except ValueError:
        return f"signal {-code}"


def _key_changed(config: DeployConfig, stack: Stack, state: SigningState, echo: _Echo,
                 stop: threading.Event) -> None:  # fmt: skip
    """The key file now holds another key (``stack rotate-key``): with the simulator, every part restarts with it
    (they must change keys together); with a real FC the parts keep the key they hold, the FC having it too."""
    if "sim" not in [part.name for part in stack.parts]:
        echo(f"{PROG}: the signing key file changed (fingerprint {state.fingerprint}); the parts keep the old key "
             f"until the FC has the new one: run `python -m {PROG} check-fc --setup-signing`, then restart")
        return
    echo(f"{PROG}: the signing key changed (fingerprint {state.fingerprint}): restarting every part with it")
    specs = [part.spec for part in stack.parts]
    stack.stop()
    stack.start(specs, config.stack.ready_timeout_s, stop)  # PartFailed: the stack stops, as at the first start
    echo(_banner(config, stack, state))


def _banner(config: DeployConfig, stack: Stack, signing: SigningState | None = None) -> str:
    names = [part.name for part in stack.parts]
    lines = [f"{PROG}: ready"]
    if "shore" in names:
        lines.append(f"  shore app   {config.shore_url}   <- open this in a browser")
        login = [line for line in stack.part("shore").output().splitlines() if _LOGIN_LINE.search(line)]
        for line in login or [_KNOWN_USERS]:
            lines.append(f"  login       {line.strip()}")
    v = config.vehicle
    if "sim" in names:
        s = config.sim
        lines.append(f"  vehicle     simulator, system {v.system_id}, {s.model} boat, speed-up {s.speedup:g}")
    else:
        lines.append(f"  vehicle     flight controller, system {v.system_id}")
    lines.append(f"  links       shore app -> {v.shore}, companion -> {v.companion}")
    if signing is not None:
        lines.append(f"  signing     MAVLink 2 signed, key fingerprint {signing.fingerprint} ({signing.path})")
    else:
        lines.append(f"  signing     OFF: {UNSIGNED_WARNING}")
    if "companion" in names:
        lines.append(f"  companion   {config.companion.backend} back-end; engage it from the shore app")
    lines.append("  Ctrl-C stops everything")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
