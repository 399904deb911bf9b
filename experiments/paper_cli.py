"""``paper``: the paper's Fig. 6 study from the command line (``python -m experiments paper --out DIR``).

The study's modules (OSQP, scipy, matplotlib) are imported only when the command runs, so ``--help`` and a bad flag
answer at once (tests/test_cli_imports.py).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


def _duration(text: str) -> float:
    from experiments.paper import AFTER_S

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > AFTER_S):
        raise argparse.ArgumentTypeError(f"must be more than {AFTER_S:g} s (metrics are taken after {AFTER_S:g} s)")
    return value


def _run_paper(args: argparse.Namespace) -> int:
    from experiments.paper import markdown_table, run_study, write_outputs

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


def add_command(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``paper`` on a sub-command parser."""
    paper = commands.add_parser("paper", help="the paper's Fig. 6 study: figure and metrics table")
    paper.add_argument("--out", required=True, help="output directory (created if missing)")
    paper.add_argument("--duration", type=_duration, default=120.0, help="simulated seconds (default 120)")
    paper.add_argument("--no-figure", action="store_true", help="write only the tables")
    paper.set_defaults(run=_run_paper)
