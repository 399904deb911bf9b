"""The companion's commands under ``python -m autopilot`` / ``usv-autopilot``: ``run``, ``identify-vehicle``, ``plot``.

``run`` prints ``usv-autopilot: ready ...`` once it listens, one line per event (engaged, disengaged and why), and
stops cleanly on SIGINT / SIGTERM. Bad arguments or a bad config give one ``error:`` line and exit 2; a link that
cannot be opened exits 1.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

from autopilot.companion.process import PROG
from usvcore.companion_contract import BACKENDS
from usvcore.priority import describe as describe_priority
from usvcore.priority import raise_priority, take_realtime
from usvcore.typed_config import ConfigError

# the config (numpy) and the companion (scipy, OSQP, pymavlink) are imported by the command that needs them, the
# config first: --help and a bad config answer without loading the controller (benchmarks/bench_cli_startup.py)
if TYPE_CHECKING:
    from autopilot.companion.config import CompanionConfig


#: the control loop's scheduling, taken at start where the system allows (root, or CAP_SYS_NICE as the boat's
#: service unit grants): round-robin real-time at this priority with --realtime, else this niceness. On a slow core
#: beside a CPU-bound job, a sample otherwise waited 4-17 ms for the job's time slice to end before the step began,
#: and a step was preempted midway (benchmarks/bench_companion_pinned.py); the whole companion uses under 10 % of a
#: core
CONTROL_RT_PRIORITY = 10
CONTROL_NICE = -5
#: the variables numpy's BLAS (OpenBLAS, or MKL, under OpenMP or not) reads its thread count from
BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _print(text: str) -> None:
    print(f"{PROG}: {text}", flush=True)


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fc", required=True, metavar="CONNECTION",
                        help="flight controller: udpout:127.0.0.1:14551 (the bundled simulator), udpin:HOST:PORT, "
                             "tcp:HOST:PORT or a serial device /dev/ttyAMA0,921600")  # fmt: skip
    parser.add_argument("--backend", choices=BACKENDS, help="actuation back-end (default: the config's, steering)")
    parser.add_argument("--config", metavar="FILE", help="companion config (TOML), e.g. one identify-vehicle wrote")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config key, e.g. --set controller.preset=paper (repeatable)")  # fmt: skip
    parser.add_argument("--signing-key", metavar="FILE",
                        help="MAVLink 2 signing key file (64 hex digits or a passphrase): sign everything, drop "
                             "unsigned and replayed frames (default: unsigned)")  # fmt: skip


def signing_key_from_args(args: argparse.Namespace) -> bytes | None:
    """The key ``--signing-key`` names (None without it); SigningKeyError naming the file if it cannot be used."""
    if not args.signing_key:
        return None
    from gcs.signing import load_signing_key

    return load_signing_key(args.signing_key)


def config_from_args(args: argparse.Namespace) -> CompanionConfig:
    from autopilot.companion.config import load_config

    overrides = list(args.set)
    if args.backend:
        overrides.append(f'backend="{args.backend}"')
    if getattr(args, "log_dir", None):
        overrides.append(f"log_dir={_toml_string(args.log_dir)}")
    return load_config(args.config, overrides)


def _toml_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _run(args: argparse.Namespace) -> int:
    # one BLAS thread, set before numpy loads: the controller's matrices are small, and OpenBLAS's second thread
    # (one per core) spun beside the control thread: pinned to one core, a step took 100 ms of CPU instead of 10
    for name in BLAS_THREADS:
        os.environ.setdefault(name, "1")
    from gcs.errors import LinkError, SigningKeyError

    try:
        config = config_from_args(args)
        key = signing_key_from_args(args)
    except (ConfigError, SigningKeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from autopilot.companion.companion import Companion

    # before the link's threads start (they take this thread's scheduling); real time only when asked (on the boat):
    # beside simulators on a shared computer (tests, a demo at 20x) a real-time companion starves the FC it steers
    if not (args.realtime and take_realtime(CONTROL_RT_PRIORITY)):
        raise_priority(CONTROL_NICE)
    priority = describe_priority()
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        companion = Companion(config, args.fc, say=_print, signing_key=key)
    except LinkError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    with companion:
        _print(f"ready: component 191 of system {config.fc_system_id} on {args.fc}, back-end {config.backend}, "
               f"controller {companion.controller.name}, logs in {config.log_dir}, "
               f"{'signed' if key is not None else 'UNSIGNED'}, {priority}")  # fmt: skip
        stop.wait()
    _print("stopped")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from autopilot.companion.plot import plot_trip

    try:
        out = plot_trip(args.log, args.out)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


def _identify_vehicle(args: argparse.Namespace) -> int:
    from gcs.errors import SigningKeyError

    try:
        config = config_from_args(args)
        key = signing_key_from_args(args)
    except (ConfigError, SigningKeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from autopilot.companion.identify import run_identification

    return run_identification(config, args.fc, Path(args.out), log_dir=Path(args.log_dir or config.log_dir),
                              max_time_s=args.max_time, max_distance_m=args.max_distance, say=_print,
                              signing_key=key)  # fmt: skip


def add_commands(commands: Any) -> None:
    run = commands.add_parser("run", help="the companion autopilot: follow the flight controller's mission with the "
                                          "MPC + disturbance observer when engaged")  # fmt: skip
    add_config_arguments(run)
    run.add_argument("--log-dir", metavar="DIR", help="one CSV per engagement (default: the config's log_dir)")
    run.add_argument("--realtime", action="store_true",
                     help="round-robin real-time scheduling where allowed (on the boat: the stack passes it there); "
                          "without it, nice -5 where allowed")  # fmt: skip
    run.set_defaults(run=_run)

    ident = commands.add_parser(
        "identify-vehicle",
        help="turning circle + zigzag on the vehicle (armed, in the back-end's mode), identify K and T, write a config",
    )
    add_config_arguments(ident)
    ident.add_argument("--out", required=True, metavar="CONFIG.toml", help="the config to write (for run --config)")
    ident.add_argument("--log-dir", metavar="DIR", help="where the maneuver logs go (default: the config's log_dir)")
    ident.add_argument("--max-time", type=float, default=240.0, metavar="S",
                       help="abort after this much flight-controller time (default 240 s)")  # fmt: skip
    ident.add_argument("--max-distance", type=float, default=150.0, metavar="M",
                       help="abort when this far from the start (default 150 m)")  # fmt: skip
    ident.set_defaults(run=_identify_vehicle)

    plot = commands.add_parser("plot", help="draw an engagement log, or a whole trip's in one figure: track on the "
                                            "mission, cross-track error, command, disturbance estimate")  # fmt: skip
    plot.add_argument("log", nargs="+", metavar="LOG",
                      help="engagement-*.csv files from run's log directory, or the directory: one trip, the time "
                           "between engagements shaded")  # fmt: skip
    plot.add_argument("--out", required=True, metavar="FILE.png")
    plot.set_defaults(run=_plot)
