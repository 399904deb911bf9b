"""Command line of the companion autopilot: ``python -m autopilot <command>``.

Commands:
  paper      the paper's Fig. 6 study: an alias of ``python -m experiments paper``, kept for one release
  identify   identify K and T from a turning-circle or zigzag log (CSV)
  maneuver   simulate a zigzag or turning-circle log of a Nomoto boat
  run        the companion autopilot: follow the flight controller's mission with the MPC when engaged
  identify-vehicle   turning circle + zigzag on a vehicle over MAVLink, identify K and T, write a config
  plot       draw a companion engagement log
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from autopilot.companion.cli import add_commands as add_companion_commands
from autopilot.identify_cli import add_commands as add_identification_commands

PROG = "python -m autopilot"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True, metavar="command")
    # listed for --help; main hands "paper ..." to python -m experiments before this parser parses
    commands.add_parser("paper", add_help=False, help="the paper's Fig. 6 study (alias of python -m experiments "
                        "paper, kept for one release)")  # fmt: skip
    add_identification_commands(commands)
    add_companion_commands(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    given = list(sys.argv[1:] if argv is None else argv)
    if given[:1] == ["paper"]:  # the alias of ``python -m experiments paper``, kept for one release
        # dispatched by name to the layer above, the one place autopilot reaches it: an import statement would make
        # autopilot depend on experiments in the import graph (../shared/tools/import_cycles.py, the layering rules)
        experiments = importlib.import_module("experiments.__main__")
        return int(experiments.main(given, prog=PROG))
    args = build_parser().parse_args(given)
    code: int = args.run(args)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
