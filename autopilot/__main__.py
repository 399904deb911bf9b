"""Command line of the companion autopilot: ``python -m autopilot <command>``.

Commands:
  paper      run the paper's Fig. 6 study and write the figure and metrics tables
  identify   identify K and T from a turning-circle or zigzag log (CSV)
  maneuver   simulate a zigzag or turning-circle log of a Nomoto boat
  run        the companion autopilot: follow the flight controller's mission with the MPC when engaged
  identify-vehicle   turning circle + zigzag on a vehicle over MAVLink, identify K and T, write a config
  plot       draw a companion engagement log
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from autopilot.companion.cli import add_commands as add_companion_commands
from autopilot.identify_cli import add_commands as add_identification_commands
from autopilot.paper import AFTER_S


def _duration(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > AFTER_S):
        raise argparse.ArgumentTypeError(f"must be more than {AFTER_S:g} s (metrics are taken after {AFTER_S:g} s)")
    return value


def _run_paper(args: argparse.Namespace) -> int:
    from autopilot.paper import markdown_table, run_study, write_outputs

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        print(f"error: --out {out} exists and is not a directory", file=sys.stderr)
        return 2
    try:  # fail before the study, not after it
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"error: cannot create --out {out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    study = run_study(duration_s=args.duration)
    try:
        paths = write_outputs(study, out, figure=not args.no_figure)
    except OSError as exc:
        print(f"error: cannot write the results to --out {out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(markdown_table(study), end="")
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m autopilot", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True, metavar="command")
    paper = commands.add_parser("paper", help="the paper's Fig. 6 study: figure and metrics table")
    paper.add_argument("--out", required=True, help="output directory (created if missing)")
    paper.add_argument("--duration", type=_duration, default=120.0, help="simulated seconds (default 120)")
    paper.add_argument("--no-figure", action="store_true", help="write only the tables")
    paper.set_defaults(run=_run_paper)
    add_identification_commands(commands)
    add_companion_commands(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    raise SystemExit(main())
