"""``python -m sim`` / ``usv-sim``: the simulated boat behind a simulated ArduPilot Rover flight controller.

By default, like SITL, it serves the shore on ``udpin:127.0.0.1:14550`` and the companion on
``udpin:127.0.0.1:14551``. It prints one ``usv-sim: link N ...`` line per link, then ``usv-sim: ready ...`` once it
is answering; SIGINT/SIGTERM stop it cleanly. Bad arguments give one ``usv-sim: error: ...`` line and exit 2; a
link that cannot be opened exits 1; an exception in the physics or the navigator stops the run with a STATUSTEXT
and an error line saying when and in which mode, then its traceback, and exit 3.

``python -m sim campaign SPEC.toml --out DIR ...`` is an alias of ``python -m experiments campaign`` (a campaign of
many closed-loop runs), kept for one release.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import math
import signal
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path

# only what the parser needs: numpy, pymavlink's dialect and the simulator are imported once a run starts (_main),
# so that --help and a bad flag answer at once (tests/test_cli_imports.py)
from sim.cli_defaults import (
    DEFAULT_ITEM_TIMEOUT_S,
    DEFAULT_MAX_REQUESTED_WALL_HZ,
    DEFAULT_MAX_RETRIES,
    DEFAULT_MAX_WALL_HZ,
    PROG,
    READY_PREFIX,
    default_params_path,
)
from sim.clock import Pacer, check_speedup
from sim.link_spec import parse_link

DEFAULT_LINKS = ("udpin:127.0.0.1:14550", "udpin:127.0.0.1:14551")
EXIT_USAGE = 2
EXIT_SIMULATION = 3  # the physics or the navigator raised mid-run (exit 1: a link could not be opened)


class UsageError(Exception):
    """A bad command line; the message is the one line printed."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse prints the whole usage otherwise)
        raise UsageError(message)


def _home(text: str) -> tuple[float, float]:
    lat_text, sep, lon_text = text.partition(",")
    try:
        if not sep:
            raise ValueError
        lat, lon = float(lat_text), float(lon_text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--home {text!r}: expected LAT,LON in degrees, e.g. 45.7745,126.678"
        ) from None
    if not (-89.0 <= lat <= 89.0 and -180.0 <= lon <= 180.0):
        raise argparse.ArgumentTypeError(f"--home {text!r}: latitude must be in [-89, 89], longitude in [-180, 180]")
    return lat, lon


def _speedup(text: str) -> float:
    try:
        return check_speedup(float(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--speedup {text!r}: {exc}") from None


def _params_file(text: str) -> Path:
    path = Path(text)
    if not path.name or path.is_dir():
        raise argparse.ArgumentTypeError(f"--params {text!r} is a directory; give a file name, e.g. {text}/params.json")
    return path


def _number(flag: str, low: float, high: float, unit: str, *, low_open: bool = False) -> Callable[[str], float]:
    """An argparse type: a float in [low, high] (``(low, high]`` with ``low_open``), else an error naming ``flag``."""
    bounds = f"{'(' if low_open else '['}{low:g}, {high:g}]"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (low < value <= high if low_open else low <= value <= high):  # also refuses nan
            raise argparse.ArgumentTypeError(f"{flag} {text!r}: expected {unit} in {bounds}")
        return value

    return parse


def _link(text: str):
    try:
        return parse_link(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description=__doc__.split("\n\n")[0],
                epilog=f"{PROG} campaign SPEC.toml --out DIR ...: an alias of python -m experiments campaign, kept "
                "for one release")  # fmt: skip
    p.add_argument("--link", action="append", type=_link, metavar="CONNECTION",
                   help="udpin:HOST:PORT, udpout:HOST:PORT, tcpin:HOST:PORT, tcp:HOST:PORT or /dev/ttyX[,BAUD]; "
                        "add ,radio=sik[:NAME=VALUE,...] for a simulated SiK radio on it (sim.radio_model); "
                        f"repeatable (default: {' and '.join(DEFAULT_LINKS)})")  # fmt: skip
    p.add_argument("--speedup", type=_speedup, default=1.0, help="simulated seconds per wall second (default 1)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the config's)")
    p.add_argument("--config", type=Path, default=None, help="TOML config file (default: sim/default.toml)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="config override, e.g. environment.current_speed_m_s=0.2 (repeatable)",
    )
    p.add_argument("--home", type=_home, default=None, metavar="LAT,LON", help="home position (degrees)")
    p.add_argument(
        "--params",
        type=_params_file,
        default=None,
        help=f"parameter file, read at start and written on every change (default {default_params_path()})",
    )
    p.add_argument(
        "--signing-key",
        type=Path,
        default=None,
        metavar="FILE",
        help="MAVLink 2 signing key file (64 hex digits, or a passphrase whose SHA-256 is the key)",
    )
    p.add_argument(
        "--max-stream-hz",
        type=_number("--max-stream-hz", 0.0, 100_000.0, "wall Hz", low_open=True),
        default=DEFAULT_MAX_WALL_HZ,
        help=f"cap on any one group (SRn_) stream's rate in wall time, Hz (default {DEFAULT_MAX_WALL_HZ:g})",
    )
    p.add_argument(
        "--max-requested-hz",
        type=_number("--max-requested-hz", 0.0, 100_000.0, "wall Hz", low_open=True),
        default=DEFAULT_MAX_REQUESTED_WALL_HZ,
        help="cap in wall time on a stream a peer set with MAV_CMD_SET_MESSAGE_INTERVAL, Hz (default "
        f"{DEFAULT_MAX_REQUESTED_WALL_HZ:g}: a companion's 12.5 Hz keeps its simulated rate up to speed-up 80)",
    )
    p.add_argument(
        "--mission-timeout",
        type=_number("--mission-timeout", 0.05, 60.0, "wall seconds"),
        default=DEFAULT_ITEM_TIMEOUT_S,
        metavar="WALL_SECONDS",
        help=f"re-request a missing mission upload item after this long, {DEFAULT_MAX_RETRIES} times, then cancel "
        f"(default {DEFAULT_ITEM_TIMEOUT_S:g}, ArduPilot's; wall clock, as the uploader lives in wall time)",
    )
    p.add_argument(
        "--truth-hz",
        type=_number("--truth-hz", 0.0, 1000.0, "simulated Hz"),
        default=0.0,
        metavar="HZ",
        help="also send the true disturbance (NAMED_VALUE_FLOAT SIM_D rad/s^2, SIM_CUR_N, SIM_CUR_E m/s) at this "
        "simulated rate, for checking an observer (default 0: off)",
    )
    p.add_argument(
        "--stop-after",
        type=_number("--stop-after", 0.0, math.inf, "simulated seconds"),
        default=None,
        metavar="SIM_SECONDS",
        help="exit after this much simulated time (benchmarks)",
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["campaign"]:  # the alias of ``python -m experiments campaign``, kept for one release
        # dispatched by name to the layer above, the one place sim reaches it: an import statement would make sim
        # depend on experiments in the import graph (../shared/tools/import_cycles.py, the layering rules)
        experiments = importlib.import_module("experiments.__main__")
        return int(experiments.main(args, prog=PROG))
    try:
        return _main(argv)
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    from sim.config import ConfigError, load_config, with_overrides
    from sim.flight_controller import FlightController
    from sim.links import RadioTransport, open_links
    from sim.navigator import Navigator
    from sim.params import ParamStore
    from sim.radio_model import DIRECTIONS
    from sim.routing import Router
    from sim.runner import CONTROL_DT_S, Runner, SimulationError, send_on
    from sim.statustext import Severity
    from sim.world import World

    specs = args.link or [parse_link(text) for text in DEFAULT_LINKS]
    try:
        config = load_config(args.config, args.set)
        if args.seed is not None:
            config = with_overrides(config, seed=args.seed)
        if args.home is not None:
            config = with_overrides(config, home_lat_deg=args.home[0], home_lon_deg=args.home[1])
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    key = None
    if args.signing_key is not None:
        from usvcore.signing import load_signing_key  # the one rule for key files, shared with the shore side

        try:
            key = load_signing_key(args.signing_key)
        except ValueError as exc:
            raise UsageError(str(exc)) from None

    warnings: list[str] = []

    def warn(line: str) -> None:
        warnings.append(line)
        print(f"{PROG}: warning: {line}", file=sys.stderr, flush=True)

    params = ParamStore(args.params or default_params_path(), warn=warn)
    system_id = params.get_int("SYSID_THISMAV")
    try:
        links = open_links(specs, system_id=system_id)
    except OSError as exc:
        print(f"{PROG}: error: {exc.strerror or exc}", file=sys.stderr, flush=True)
        return 1
    try:
        if key is not None:
            streams: dict[tuple[int, int, int], int] = {}  # one replay table for every link, as ArduPilot keeps
            for link in links:
                link.enable_signing(key, streams=streams)
        world = World(config)
        fc = FlightController(
            world, Navigator(world.frame), params, send=functools.partial(send_on, links),
            link_count=len(links), rudder_limit_rad=config.vessel.rudder_limit_rad,
            max_wall_hz=args.max_stream_hz, max_requested_wall_hz=args.max_requested_hz,
            home_alt_m=config.home_alt_m, truth_hz=args.truth_hz,
            mission_item_timeout_s=args.mission_timeout,
        )  # fmt: skip
        for link in links:  # a simulated radio's signal fades with the boat's distance from home
            if isinstance(link.transport, RadioTransport):
                link.transport.distance_m = fc.distance_from_home_m
        runner = Runner(fc, links, Router(system_id), Pacer(args.speedup), control_dt_s=CONTROL_DT_S,
                        stop_after_s=args.stop_after)  # fmt: skip
        for line in warnings:
            fc.statustext(Severity.WARNING, line)
        stopping: list[int] = []

        def _stop(signum, _frame) -> None:
            stopping.append(signum)

        signal.signal(signal.SIGINT, _stop)
        signal.signal(signal.SIGTERM, _stop)
        for link in links:
            print(f"{PROG}: link {link.index} {link.name}" + (" signed" if link.signing else ""), flush=True)
        print(f"{READY_PREFIX} sysid={system_id} speedup={args.speedup:g} seed={config.seed} "
              f"home={config.home_lat_deg:.7f},{config.home_lon_deg:.7f} model={config.vessel.model}",
              flush=True)  # fmt: skip
        started = time.monotonic()
        try:
            runner.run(lambda: bool(stopping))
        except SimulationError as exc:
            fc.statustext(Severity.EMERGENCY, f"usv-sim {exc}")  # every ground station learns why it went silent
            print(f"{PROG}: error: {exc}\n{PROG}: traceback of the cause:\n"
                  f"{''.join(traceback.format_exception(exc.__cause__))}", file=sys.stderr, flush=True)  # fmt: skip
            return EXIT_SIMULATION
        wall = time.monotonic() - started
        print(f"{PROG}: stopped after {fc.time_s:.1f} s simulated in {wall:.1f} s wall", flush=True)
        for link in links:  # what a simulated radio did to the frames: the true loss a ground station estimates
            if isinstance(link.transport, RadioTransport):
                model = link.transport.model
                print(f"{PROG}: radio on link {link.index}: " + "; ".join(
                    f"{d} {model.stats(d).summary()}" for d in DIRECTIONS), flush=True)  # fmt: skip
        if runner.stats.step_errors:  # the vehicle was made safe and kept answering, but the run had a bug
            print(f"{PROG}: error: the boat's step failed {runner.stats.step_errors} times (see STEP ERROR above)",
                  file=sys.stderr, flush=True)
            return EXIT_SIMULATION
        return 0
    finally:
        for link in links:
            link.close()


if __name__ == "__main__":
    sys.exit(main())
