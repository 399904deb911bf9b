"""Command line of the experiments: ``python -m experiments <command>``.

Commands:
  campaign   many closed-loop runs from a campaign file, serially or on Ray (``experiments.campaign.cli``)
  paper      run the paper's Fig. 6 study and write the figure and metrics tables

``python -m sim campaign ...`` and ``python -m autopilot paper ...`` are aliases of these two, kept for one release.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

# only argparse and the paper's flags: the campaign and the study import their modules once they run
from experiments.paper_cli import add_command as add_paper_command

PROG = "python -m experiments"
BLAS_THREADS_ENV = "OPENBLAS_NUM_THREADS"  # numpy's and scipy's OpenBLAS read it when they load


def build_parser(prog: str = PROG) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True, metavar="command")
    # listed for --help; main hands "campaign ..." to the campaign's own parser before this one parses
    commands.add_parser("campaign", add_help=False, help="many closed-loop runs from a campaign file (TOML), serially "
                        "or on Ray; 'campaign --help' for its options")  # fmt: skip
    add_paper_command(commands)
    return parser


def main(argv: Sequence[str] | None = None, *, prog: str = PROG) -> int:
    """Run one command; ``prog`` names the command in usage and error lines (the aliases keep their own)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["campaign"]:
        if "numpy" not in sys.modules:  # read when numpy loads (so: a command line, not a call from loaded code)
            # a run is one thread's work (campaigns run in parallel as processes, on Ray): a second OpenBLAS
            # thread only spins on the controllers' small matrices, for a third more CPU per run
            os.environ.setdefault(BLAS_THREADS_ENV, "1")
        from experiments.campaign.cli import main as campaign_main

        return campaign_main(args[1:], prog=f"{prog} campaign")
    parsed = build_parser(prog).parse_args(args)
    code: int = parsed.run(parsed)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
