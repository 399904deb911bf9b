"""``python -m gcs`` / ``usv-gcs``: the ground-control library from a terminal.

::

    usv-gcs [--connect URL] [--sysid N] [--signing-key FILE] [--tlog FILE] [--timeout S] COMMAND ...

    status                         one state snapshot
    watch [--count N] [--duration S] [--json]   state lines as telemetry arrives (bounded)
    upload FILE                    upload and verify a .waypoints/.txt (QGC WPL 110) or .plan mission (a .plan:
                                   with its geofence and rally points; undone if any list fails)
    download FILE | --out FILE     download the vehicle's mission into FILE (format from the extension; .plan:
                                   with the vehicle's geofence and rally points)
    clear                          clear the vehicle's mission
    arm | disarm [--force] | mode NAME | start | fence on|off | estop
    param [NAME [VALUE]] [--max-time S]   list all parameters ("NAME value" lines; bounded by S, default 60),
                                   read one, or set one
    plan survey AREA.geojson --spacing M [--angle DEG] [--turn-radius M] [--exclude OTHER.geojson ...]
         [--crosshatch] [--speed M_S] --out FILE.plan|FILE.waypoints
                                   plan a survey offline (gcs.plan_cli; no vehicle; bad input exits 2)

Every command ends within a bound, whatever the vehicle sends: the HEARTBEAT wait (``--timeout``), a command's ACK
(5 tries of 0.5 s; 30 s overall while the vehicle answers IN_PROGRESS), a mission transfer (9 s without progress,
300 s overall), a parameter read or set (2.5 s), the parameter list (``param --max-time``, 60 s), the emergency stop
(3 s, then 2.5 s for the HEARTBEAT). Values from the vehicle are checked before they are shown or written: NaN,
infinities and impossible positions are shown as ``-`` (``null`` in JSON) and make the command exit 1; ``download``
refuses to write a mission its own ``upload`` would refuse, naming the item and field.

The default ``--connect udpout:127.0.0.1:14550`` talks to the simulator's default shore link (``python -m sim``
serves ``udpin:127.0.0.1:14550``, as SITL); for a radio use the serial device, for a vehicle that sends to us
``udpin:0.0.0.0:14550``. Exit status 0 only on success; on failure one line ``COMMAND: reason`` on stderr and status 1
(2 for bad usage, as argparse).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO, TypeVar

from gcs.errors import CommandTimeout, GcsError, MissionTransferTimeout, ParamTimeout

if TYPE_CHECKING:  # the link (pymavlink's mavutil, numpy) is imported once a command runs: --help stays quick
    from gcs.commands import CommandResult
    from gcs.files.model import MissionPlan
    from gcs.plan_transfer import PlanUploadReport
    from gcs.state import VehicleState
    from gcs.vehicle import Vehicle

#: an action: (vehicle, args, what _prepare read, stdout) -> exit status
Action = Callable[["Vehicle", argparse.Namespace, Any, TextIO], int]
_N = TypeVar("_N", int, float)

DEFAULT_CONNECT = "udpout:127.0.0.1:14550"
#: a fence report older than this is shown "(stale)" (the shore app's default stale_after_s)
FENCE_STALE_S = 3.0
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
_UNANSWERED = (CommandTimeout, MissionTransferTimeout, ParamTimeout)
_CANCEL_JOIN_S = 10.0  # a cancelled upload sends its CANCELLED ACK and returns at once; bounded anyway


_EPILOG = """\
exit status: 0 success; 1 failure, with one line 'COMMAND: reason' on stderr; 2 bad usage.

examples:
  usv-gcs status                                  the simulator on its default shore link
  usv-gcs --connect /dev/ttyUSB0,57600 watch --duration 10
  usv-gcs --connect udpin:0.0.0.0:14550 upload lake.waypoints
  usv-gcs --sysid 2 --signing-key boat.key estop
  usv-gcs param WP_SPEED 2.5
  usv-gcs plan survey lake.geojson --spacing 10 --turn-radius 5 --out lake.plan
"""


def build_parser() -> argparse.ArgumentParser:
    from usvcore.rover_modes import RoverMode

    formatter = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(prog="usv-gcs", description="Ground control for a MAVLink boat (ArduPilot Rover "
                                     "or the bundled simulator).", epilog=_EPILOG, formatter_class=formatter)
    parser.add_argument(
        "--connect",
        default=DEFAULT_CONNECT,
        metavar="CONNECTION",
        help=f"pymavlink connection string: udpin:/udpout:HOST:PORT, tcp:HOST:PORT, or a serial DEVICE[,BAUD] "
        f"(default {DEFAULT_CONNECT}: the simulator's shore link)",
    )
    parser.add_argument("--sysid", type=_system_id, default=None, metavar="N",
                        help="vehicle system id 1..255 (default: the first vehicle heard)")
    parser.add_argument("--signing-key", type=Path, metavar="FILE",
                        help="MAVLink 2 signing key file (64 hex digits, or a passphrase as MAVProxy's)")
    parser.add_argument("--tlog", type=Path, metavar="FILE", help="record everything received into a .tlog")
    parser.add_argument(
        "--timeout",
        type=_positive,
        default=5.0,
        metavar="S",
        help="seconds to wait for the vehicle's HEARTBEAT (default 5)",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, text: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=text, description=text[0].upper() + text[1:] + ".")

    command("status", "print one state snapshot")
    watch = command("watch", "print state lines as telemetry arrives (bounded by --count/--duration)")
    watch.add_argument("--count", type=_positive_int, default=None, metavar="N",
                       help="stop after N lines (default 10 without --duration)")
    watch.add_argument("--duration", type=_positive, default=None, metavar="S", help="stop after S seconds")
    watch.add_argument("--interval", type=_positive, default=0.5, metavar="S",
                       help="seconds between lines (default 0.5)")
    watch.add_argument("--json", action="store_true", help="one JSON object per line")
    upload = command("upload", "upload a mission file (a .plan: with its geofence and rally points) and verify it")
    upload.add_argument("file", type=Path, metavar="FILE", help="QGC WPL 110 (.waypoints/.txt) or QGC .plan")
    download = command("download", "download the vehicle's mission (.plan: and geofence, rally points) into a file")
    download.add_argument("file", type=Path, metavar="FILE", nargs="?",
                          help="format from the extension: .plan, else QGC WPL 110")
    download.add_argument("--out", type=Path, metavar="FILE", help="the same as FILE")
    command("clear", "clear the vehicle's mission (verified by reading back)")
    command("arm", "arm (confirmed by the vehicle's HEARTBEAT)")
    disarm = command("disarm", "disarm (confirmed by the vehicle's HEARTBEAT)")
    disarm.add_argument("--force", action="store_true", help="force (ArduPilot's 21196): even while moving")
    modes = ", ".join(m.name for m in RoverMode if m is not RoverMode.INITIALISING)
    mode = command("mode", "set the flight mode (confirmed by the vehicle's HEARTBEAT)")
    mode.add_argument("name", metavar="NAME", help=f"a Rover mode: {modes}")
    command("start", "start the mission (MAV_CMD_MISSION_START)")
    fence = command("fence", "switch the vehicle's geofence on or off (MAV_CMD_DO_FENCE_ENABLE; FENCE_ENABLE is "
                    "left as it is, so a reboot goes back to it)")  # fmt: skip
    fence.add_argument("state", choices=("on", "off"), help="on: the vehicle enforces its fence; off: it stops")
    command("estop", "emergency stop: forced disarm + HOLD, repeated until ACKed, disarm confirmed by HEARTBEAT")
    param = command("param", "list the vehicle's parameters, read one, or set one (confirmed by the vehicle)")
    param.add_argument("name", metavar="NAME", nargs="?", help="a parameter name (none: list them all)")
    param.add_argument("value", metavar="VALUE", nargs="?", type=_finite, help="the value to set")
    param.add_argument("--max-time", type=_positive, default=60.0, metavar="S",
                       help="listing: give up after S seconds however the vehicle keeps it busy (default 60)")
    from gcs.plan_cli import add_parser as add_plan

    add_plan(sub)
    return parser  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "download":
        if (args.file is None) == (args.out is None):
            parser.error("download: give the file once, as FILE or --out FILE")
        args.file = args.file or args.out
    out = sys.stdout
    if args.command == "plan":  # offline: no link
        from gcs.plan_cli import run

        return run(args, out, sys.stderr)
    try:
        action = _ACTIONS[args.command]
        prepared = _prepare(args)  # read files before touching the link: a bad file changes nothing
        key = _signing_key(args.signing_key) if args.signing_key else None
        from gcs.connection import Connection
        from gcs.vehicle import Vehicle

        with Connection(args.connect, signing_key=key, tlog_path=str(args.tlog) if args.tlog else None) as conn:
            vehicle = Vehicle.wait(conn, args.sysid, args.timeout)
            try:
                return action(vehicle, args, prepared, out)
            except _UNANSWERED as exc:  # the vehicle went quiet on us: say so when signing is the likely cause
                hint = conn.signing_hint()
                if hint and "signing" not in str(exc):
                    raise GcsError(f"{_one_line(exc)}; signing is the likely cause: {hint}") from exc
                raise
            finally:
                vehicle.close()
    except (GcsError, ValueError, OSError) as exc:
        print(f"{args.command}: {_one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f"{args.command}: interrupted", file=sys.stderr)
        return EXIT_FAILED
    except Exception as exc:  # a bug, not a user error: still one line and status 1, never a traceback
        print(f"{args.command}: internal error: {type(exc).__name__}: {_one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED


# --- actions: (vehicle, args, prepared, out) -> exit status ------------------------------------------------------
def _status(vehicle: Vehicle, args: argparse.Namespace, _prepared: object, out: TextIO) -> int:
    # wait (bounded) for one round of the usual 1-4 Hz streams so the snapshot is not half empty
    deadline = time.monotonic() + min(args.timeout, 2.0)
    while time.monotonic() < deadline and not _has_basics(vehicle.state):
        time.sleep(0.05)
    state = vehicle.state
    out.write(format_state(state) + "\n")
    return _invalid_values(state)


def _invalid_values(state: VehicleState) -> int:
    """EXIT_FAILED, with a line on stderr, when the vehicle sent values that are not values (shown as '-')."""
    if not state.invalid:
        return EXIT_OK
    print(f"state: vehicle {state.system_id} sent invalid values, shown as '-': "
          f"{'; '.join(state.invalid)}", file=sys.stderr)
    return EXIT_FAILED


def _has_basics(s: VehicleState) -> bool:
    return None not in (s.position_age_s, s.heading_age_s, s.gps_age_s, s.battery_age_s)


def _watch(vehicle: Vehicle, args: argparse.Namespace, _prepared: object, out: TextIO) -> int:
    count = args.count if args.count is not None else (None if args.duration else 10)
    end = time.monotonic() + args.duration if args.duration else None
    lines = 0
    while (count is None or lines < count) and (end is None or time.monotonic() < end):
        state = vehicle.state
        out.write((json.dumps(state.to_dict(), allow_nan=False) if args.json else format_state(state)) + "\n")
        out.flush()
        lines += 1
        time.sleep(args.interval if end is None else max(0.0, min(args.interval, end - time.monotonic())))
    return _invalid_values(vehicle.state)


def _upload(vehicle: Vehicle, args: argparse.Namespace, plan: MissionPlan, out: TextIO) -> int:
    for warning in plan.warnings:
        print(f"upload: warning: {warning}", file=sys.stderr)
    # The transfer runs in a worker so that Ctrl-C cancels it by the protocol (MISSION_ACK CANCELLED) and the
    # error then says what the vehicle holds, instead of leaving the vehicle waiting for items.
    from gcs.plan_transfer import upload_plan

    cancel, done = threading.Event(), threading.Event()
    outcome: dict[str, Any] = {}
    started = time.monotonic()

    def work() -> None:
        try:
            outcome["report"] = upload_plan(vehicle.missions, plan, cancel=cancel)
        except BaseException as exc:  # handed to the main thread, raised there
            outcome["error"] = exc
        finally:
            done.set()

    threading.Thread(target=work, name="upload", daemon=True).start()
    try:
        while not done.wait(0.1):  # an Event, not Thread.join: a Ctrl-C inside join() can break the join
            pass
    except KeyboardInterrupt:
        cancel.set()
        done.wait(_CANCEL_JOIN_S)
    if "error" in outcome:
        raise outcome["error"]
    if "report" not in outcome:
        raise KeyboardInterrupt
    report: PlanUploadReport = outcome["report"]
    lists = ((report.fence, "fence items"), (report.rally, "rally points"))
    extra = "".join(f", {r.items} {what}" for r, what in lists if r is not None)
    out.write(f"uploaded {report.mission.items} items to vehicle {vehicle.system_id} in "
              f"{time.monotonic() - started:.2f} s{', verified' if report.mission.verified else ''}{extra}\n")
    return EXIT_OK


def _download(vehicle: Vehicle, args: argparse.Namespace, _prepared: object, out: TextIO) -> int:
    from gcs.files.model import MissionFormat
    from gcs.mission_files import save_mission
    from gcs.plan_transfer import download_plan

    plan = download_plan(vehicle.missions, path=args.file)
    save_mission(plan, args.file)
    extra = f", {len(plan.fence.polygons)} fence polygons, {len(plan.fence.circles)} circles, {len(plan.rally)} " \
            "rally points" if plan.format is MissionFormat.PLAN else ""  # fmt: skip
    out.write(f"downloaded {len(plan.items)} items{extra} from vehicle {vehicle.system_id} into {args.file}\n")
    return EXIT_OK


def _clear(vehicle: Vehicle, _args: argparse.Namespace, _prepared: object, out: TextIO) -> int:
    vehicle.missions.clear()
    out.write(f"cleared the mission of vehicle {vehicle.system_id}\n")
    return EXIT_OK


def _command(call: Callable[[Vehicle, argparse.Namespace], CommandResult], done: str) -> Action:
    def action(vehicle: Vehicle, args: argparse.Namespace, _prepared: object, out: TextIO) -> int:
        result = call(vehicle, args)
        elapsed_ms = result.elapsed_s * 1000
        out.write(f"{done.format(args=args)}: accepted after {result.attempts} sent, {elapsed_ms:.0f} ms\n")
        return EXIT_OK

    return action


def _estop(vehicle: Vehicle, _args: argparse.Namespace, _prepared: object, out: TextIO) -> int:
    report = vehicle.emergency_stop()
    if report.complete:
        out.write(report.summary() + "\n")
        return EXIT_OK
    print(f"estop: {report.summary()}", file=sys.stderr)
    return EXIT_FAILED


def _param(vehicle: Vehicle, args: argparse.Namespace, _prepared: object, out: TextIO) -> int:
    from dataclasses import replace

    from gcs.state import printable

    params = vehicle.params
    if args.name is None:
        params.timeouts = replace(params.timeouts, fetch_total_s=args.max_time)
        values = list(params.fetch_all().values())
    elif args.value is None:
        values = [params.read(args.name)]
    else:
        values = [params.set(args.name, args.value)]
    bad = 0
    for value in values:  # a value the vehicle sent is checked before it is shown
        if value.problem is None:
            out.write(f"{value.name} {value.value:g}\n")
        else:
            bad += 1
            print(f"param: {printable(value.name)} (index {value.index}): {value.problem}: not shown", file=sys.stderr)
    if bad:
        print(f"param: {bad} of {len(values)} values from vehicle {vehicle.system_id} are invalid", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


_ACTIONS: dict[str, Action] = {
    "status": _status,
    "watch": _watch,
    "upload": _upload,
    "download": _download,
    "clear": _clear,
    "arm": _command(lambda v, a: v.arm(), "armed"),
    "disarm": _command(lambda v, a: v.disarm(force=a.force), "disarmed"),
    "mode": _command(lambda v, a: v.set_mode(a.name), "mode {args.name}"),
    "start": _command(lambda v, a: v.start_mission(), "mission started"),
    "fence": _command(lambda v, a: v.fence_enable(a.state == "on"), "fence {args.state}"),
    "estop": _estop,
    "param": _param,
}


# --- helpers ---------------------------------------------------------------------------------------------------
def _prepare(args: argparse.Namespace) -> MissionPlan | None:
    """What a command needs from disk, read and checked before the link opens (upload: the mission)."""
    if args.command == "upload":
        from gcs.mission_files import load_mission

        return load_mission(args.file)
    if args.command == "param" and args.name is not None:
        from gcs.params import check_name

        check_name(args.name)  # a name MAVLink cannot carry fails before the link opens
    if args.command == "mode":
        from usvcore.rover_modes import mode_from_name

        mode_from_name(args.name)  # an unknown name fails here, with the list of valid ones
    return None


def _signing_key(path: Path) -> bytes:
    from gcs.signing import load_signing_key

    return load_signing_key(path)


def format_state(s: VehicleState) -> str:
    """One human line: 'sys 1 connected HOLD disarmed 47.397742,8.545594 hdg 90 1.5 m/s ...'."""

    def num(value: float | None, fmt: str, unit: str = "") -> str:
        return "-" if value is None else f"{value:{fmt}}{unit}"

    armed = "-" if s.armed is None else ("ARMED" if s.armed else "disarmed")
    pos = "-" if s.lat_deg is None else f"{s.lat_deg:.7f},{s.lon_deg:.7f}"
    parts = [
        f"sys {s.system_id}", s.link.value if s.link else "-", s.mode or "-", armed, pos,
        f"hdg {num(s.heading_deg, '.0f')}", num(s.speed_m_s, '.2f', ' m/s'), f"wp {num(s.mission_seq, 'd')}",
        f"xte {num(s.cross_track_error_m, '.2f', ' m')}", f"gps {s.gps_fix or '-'}",
        f"bat {num(s.battery_voltage_v, '.1f', ' V')}", _fence_word(s),
    ]  # fmt: skip
    parts += [f"{v.name}={num(v.value, '.3g')}" for v in s.named_values]
    if s.messages:
        last = s.messages[-1]
        parts.append(f"[{last.severity}] {last.text}")
    return " ".join(parts)


def _fence_word(s: VehicleState) -> str:
    """'fence inside' / 'fence BREACHED' / 'fence disabled' / 'fence none' ('fence -' before any report), with
    '(stale)' when its message is older than FENCE_STALE_S."""
    from gcs.fence_status import FenceState, fence_view

    view = fence_view(s, FENCE_STALE_S)
    if view.state is FenceState.UNKNOWN:
        return "fence -"
    word = "BREACHED" if view.state is FenceState.BREACHED else view.state.value
    return f"fence {word}{' (stale)' if view.stale else ''}"


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _number(text: str, kind: Callable[[str], _N]) -> _N:
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not {'an integer' if kind is int else 'a number'}: {text!r}") from None


def _positive(text: str) -> float:
    value = _number(text, float)
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _finite(text: str) -> float:
    value = _number(text, float)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value


def _system_id(text: str) -> int:
    value = _number(text, int)
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"a MAVLink system id is 1..255, got {text}")
    return value


def _positive_int(text: str) -> int:
    value = _number(text, int)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text}")
    return value
